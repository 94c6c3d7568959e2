#include "gestyle/model/kernels.h"

#include <cstdint>
#include <cstdlib>
#include <random>
#include <vector>

#include "gtest/gtest.h"

namespace gestyle::model {
namespace {

std::vector<float> Random(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::vector<float> v(n);
  for (float& x : v) x = u(rng);
  return v;
}

struct Problem {
  int64_t rows, depth, cols;
  std::vector<float> w, packed, bias, x, out;
  int64_t ldx, ldo;

  Problem(int64_t r, int64_t d, int64_t c, uint32_t seed)
      : rows(r), depth(d), cols(c), ldx(d + 3), ldo(r + 5) {
    w = Random(static_cast<size_t>(r * d), seed);
    // The packed layout: leading dimension PackedRows(r), zero rows below.
    packed.assign(static_cast<size_t>(PackedRows(r) * d), 0.f);
    for (int64_t k = 0; k < d; ++k) {
      for (int64_t i = 0; i < r; ++i) {
        packed[static_cast<size_t>(k * PackedRows(r) + i)] =
            w[static_cast<size_t>(k * r + i)];
      }
    }
    bias = Random(static_cast<size_t>(r), seed + 1);
    x = Random(static_cast<size_t>(ldx * c), seed + 2);
    out = Random(static_cast<size_t>(ldo * c), seed + 3);
  }

  GemmArgs Args(bool accumulate) {
    GemmArgs a;
    a.w = packed.data();
    a.ldw = PackedRows(rows);
    a.rows = rows;
    a.depth = depth;
    a.bias = bias.data();
    a.x = x.data();
    a.ldx = ldx;
    a.cols = cols;
    a.out = out.data();
    a.ldo = ldo;
    a.accumulate = accumulate;
    return a;
  }

  // bias + W x (+ before) in double, straight from the definition.
  double Expected(const std::vector<float>& before, int64_t i, int64_t c,
                  bool accumulate) const {
    double acc = bias[static_cast<size_t>(i)];
    if (accumulate) acc += before[static_cast<size_t>(c * ldo + i)];
    for (int64_t k = 0; k < depth; ++k) {
      acc += static_cast<double>(w[static_cast<size_t>(k * rows + i)]) *
             x[static_cast<size_t>(c * ldx + k)];
    }
    return acc;
  }
};

class GemmTest : public ::testing::TestWithParam<KernelIsa> {};

TEST_P(GemmTest, MatchesTheDefinitionOnEveryShapeOfTheModel) {
  if (!KernelIsaSupported(GetParam())) {
    GTEST_SKIP() << "this CPU has no " << KernelIsaName(GetParam());
  }
  // The layers' shapes (rows 16..64, 39 and 24 with a partial vector), odd
  // sizes, and widths from one column (a stream's GEMV) to many.
  const int64_t shapes[][2] = {{64, 39}, {32, 192}, {16, 96}, {39, 64},
                               {24, 32}, {64, 64},  {1, 1},   {17, 5},
                               {70, 3},  {128, 64}};
  for (const auto& s : shapes) {
    for (int64_t cols : {1, 2, 5, 6, 7, 8, 13, 100}) {
      for (bool accumulate : {false, true}) {
        SCOPED_TRACE(::testing::Message()
                     << s[0] << "x" << s[1] << " cols " << cols
                     << (accumulate ? " accumulate" : ""));
        Problem p(s[0], s[1], cols, static_cast<uint32_t>(s[0] * 7 + cols));
        const std::vector<float> before = p.out;
        Gemm(GetParam(), p.Args(accumulate));
        for (int64_t c = 0; c < cols; ++c) {
          for (int64_t i = 0; i < p.rows; ++i) {
            const double e = p.Expected(before, i, c, accumulate);
            ASSERT_NEAR(p.out[static_cast<size_t>(c * p.ldo + i)], e,
                        1e-5 * (1 + std::abs(e)) * static_cast<double>(s[1]))
                << "row " << i << " col " << c;
          }
          // Rows between columns (the leading dimension's slack) untouched.
          for (int64_t i = p.rows; i < p.ldo; ++i) {
            ASSERT_EQ(p.out[static_cast<size_t>(c * p.ldo + i)],
                      before[static_cast<size_t>(c * p.ldo + i)]);
          }
        }
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    Isas, GemmTest, ::testing::Values(KernelIsa::kAvx2, KernelIsa::kAvx512),
    [](const auto& info) { return std::string(KernelIsaName(info.param)); });

// The AVX-512 kernel's accumulation order does not depend on the width: a
// column's result is the same computed alone (a stream) or among many (an
// offline pass). The baseline agrees to rounding.
TEST(KernelIsaTest, Avx512GivesTheSameBitsAtEveryWidth) {
  if (!KernelIsaSupported(KernelIsa::kAvx512)) {
    GTEST_SKIP() << "this CPU has no AVX-512: only the baseline runs";
  }
  for (const auto& s : {std::pair<int64_t, int64_t>{64, 192}, {39, 64}}) {
    Problem wide(s.first, s.second, 100, 3);
    Problem baseline = wide;
    Problem single = wide;
    Gemm(KernelIsa::kAvx512, wide.Args(false));
    Gemm(KernelIsa::kAvx2, baseline.Args(false));
    for (int64_t c = 0; c < single.cols; ++c) {
      GemmArgs a = single.Args(false);
      a.x += c * a.ldx;
      a.out += c * a.ldo;
      a.cols = 1;
      Gemm(KernelIsa::kAvx512, a);
    }
    EXPECT_EQ(single.out, wide.out);
    for (size_t i = 0; i < wide.out.size(); ++i) {
      ASSERT_NEAR(baseline.out[i], wide.out[i], 1e-4f) << i;
    }
  }
  if (std::getenv("GESTYLE_ISA") == nullptr) {
    EXPECT_EQ(ActiveKernelIsa(), KernelIsa::kAvx512);
  }
}

}  // namespace
}  // namespace gestyle::model
