#include "gestyle/model/layers.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::model {
namespace {

using MatD = Eigen::MatrixXd;

Mat RandomMat(Eigen::Index rows, Eigen::Index cols, uint32_t seed,
              float scale = 1.f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-scale, scale);
  Mat m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

std::vector<float> RandomVector(size_t n, uint32_t seed, float scale = 1.f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-scale, scale);
  std::vector<float> v(n);
  for (float& x : v) x = u(rng);
  return v;
}

// Max |a - b| / (1 + |b|).
double RelErr(const Mat& a, const MatD& b) {
  EXPECT_EQ(a.rows(), b.rows());
  EXPECT_EQ(a.cols(), b.cols());
  if (a.rows() != b.rows() || a.cols() != b.cols()) return 1e30;
  double worst = 0;
  for (Eigen::Index i = 0; i < a.size(); ++i) {
    const double d = std::abs(a.data()[i] - b.data()[i]);
    worst = std::max(worst, d / (1.0 + std::abs(b.data()[i])));
  }
  return worst;
}

// torch.nn.Conv1d by definition, weight [out][in][k] row-major, in double.
MatD NaiveConv(const Mat& in, const std::vector<float>& w,
               const std::vector<float>& b, int cout, int k, int stride,
               int pad) {
  const int cin = static_cast<int>(in.rows());
  const int t_in = static_cast<int>(in.cols());
  const int t_out = (t_in + 2 * pad - k) / stride + 1;
  MatD out(cout, t_out);
  for (int o = 0; o < cout; ++o) {
    for (int t = 0; t < t_out; ++t) {
      double acc = b[o];
      for (int i = 0; i < cin; ++i) {
        for (int j = 0; j < k; ++j) {
          const int src = t * stride + j - pad;
          if (src < 0 || src >= t_in) continue;
          acc += static_cast<double>(w[(o * cin + i) * k + j]) * in(i, src);
        }
      }
      out(o, t) = acc;
    }
  }
  return out;
}

struct ConvCase {
  int cin, cout, k, stride, pad;
};

class ConvTest : public ::testing::TestWithParam<ConvCase> {};

TEST_P(ConvTest, MatchesNaiveConvolutionForEveryLength) {
  const ConvCase c = GetParam();
  Conv1d conv(c.cin, c.cout, c.k, c.stride, c.pad);
  const std::vector<float> w =
      RandomVector(static_cast<size_t>(c.cout) * c.cin * c.k, 1);
  const std::vector<float> b = RandomVector(c.cout, 2);
  conv.SetTorchWeight(w);
  for (int o = 0; o < c.cout; ++o) conv.mutable_bias()[o] = b[o];
  EXPECT_EQ(conv.TorchWeight(), w);
  EXPECT_EQ(conv.ParameterCount(),
            static_cast<int64_t>(c.cout) * c.cin * c.k + c.cout);

  for (int t : {1, 2, 3, 4, 5, 7, 8, 16, 33}) {
    if (t + 2 * c.pad < c.k) {
      EXPECT_EQ(conv.OutputLength(t), 0);
      continue;
    }
    SCOPED_TRACE(::testing::Message() << "T=" << t);
    const Mat in = RandomMat(c.cin, t, 100 + t);
    const MatD expected = NaiveConv(in, w, b, c.cout, c.k, c.stride, c.pad);
    ASSERT_EQ(conv.OutputLength(t), expected.cols());
    Mat out(c.cout, expected.cols());
    conv.Forward(in, out);
    EXPECT_LT(RelErr(out, expected), 1e-5);

    // The padded fast path, with and without GeLU, all or some outputs.
    Mat padded = Mat::Zero(c.cin, t + 2 * c.pad + c.stride);
    padded.middleCols(c.pad, t) = in;
    for (const Eigen::Index n : {expected.cols(), (expected.cols() + 1) / 2}) {
      Mat fast(c.cout, n);
      conv.ForwardPadded(padded, fast, Activation::kNone);
      EXPECT_LT(RelErr(fast, expected.leftCols(n)), 1e-5);
      conv.ForwardPadded(padded, fast, Activation::kGelu);
      Mat gelu = out.leftCols(n);
      GeluInPlace(gelu);
      EXPECT_LT((fast - gelu).cwiseAbs().maxCoeff(), 1e-5);
    }

    // The same input as a block of a taller matrix (outer stride != rows).
    Mat tall = RandomMat(c.cin + 5, t, 7);
    tall.middleRows(2, c.cin) = in;
    Mat out_strided(c.cout, expected.cols());
    conv.Forward(tall.middleRows(2, c.cin), out_strided);
    EXPECT_EQ(out_strided, out);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Geometries, ConvTest,
    ::testing::Values(ConvCase{39, 64, 1, 1, 0}, ConvCase{64, 32, 3, 2, 1},
                      ConvCase{32, 16, 3, 2, 1}, ConvCase{16, 32, 3, 1, 1},
                      ConvCase{64, 39, 1, 1, 0}, ConvCase{5, 7, 5, 3, 2},
                      ConvCase{3, 4, 4, 2, 0}));

TEST(Conv1dTest, TorchWeightElementReachesOnlyItsOutputInputAndTap) {
  // weight[o=1][i=2][k=0] of a k3 p1 conv: out[1, t] = in[2, t - 1].
  Conv1d conv(3, 2, 3, 1, 1);
  std::vector<float> w(2 * 3 * 3, 0.f);
  w[(1 * 3 + 2) * 3 + 0] = 1.f;
  conv.SetTorchWeight(w);
  Mat in = RandomMat(3, 6, 3);
  Mat out(2, 6);
  conv.Forward(in, out);
  EXPECT_TRUE(out.row(0).isZero(0));
  EXPECT_EQ(out(1, 0), 0.f);
  for (int t = 1; t < 6; ++t) EXPECT_EQ(out(1, t), in(2, t - 1)) << t;
}

// PyTorch's linear upsampling by its definition (align_corners=False):
// src = (dst + 0.5) / scale - 0.5 clamped at 0, lerp between floor(src) and
// the next index (clamped to the last).
MatD NaiveUpsample(const Mat& in) {
  const int l = static_cast<int>(in.cols());
  MatD out(in.rows(), 2 * l);
  for (int d = 0; d < 2 * l; ++d) {
    double src = (d + 0.5) / 2.0 - 0.5;
    if (src < 0) src = 0;
    const int i0 = static_cast<int>(std::floor(src));
    const int i1 = std::min(i0 + 1, l - 1);
    const double lambda = src - i0;
    for (int c = 0; c < in.rows(); ++c) {
      out(c, d) = (1 - lambda) * in(c, i0) + lambda * in(c, i1);
    }
  }
  return out;
}

TEST(Upsample2xTest, MatchesTorchLinearUpsampling) {
  for (int l : {1, 2, 3, 8, 17}) {
    const Mat in = RandomMat(16, l, 10 + l);
    Mat out(16, 2 * l);
    Upsample2x(in, out);
    EXPECT_LT(RelErr(out, NaiveUpsample(in)), 1e-6) << "L=" << l;
  }
}

TEST(GeluTest, MatchesErfDefinition) {
  double worst = 0;
  for (double x = -12; x <= 12; x += 1.0 / 1024) {
    const double expected = 0.5 * x * (1 + std::erf(x / std::sqrt(2.0)));
    const double got = Gelu(static_cast<float>(x));
    worst =
        std::max(worst, std::abs(got - expected) / (1 + std::abs(expected)));
  }
  EXPECT_LT(worst, 1e-6);
  EXPECT_EQ(Gelu(0.f), 0.f);
  EXPECT_FLOAT_EQ(Gelu(100.f), 100.f);
  EXPECT_EQ(Gelu(-100.f), 0.f);
  EXPECT_TRUE(std::isnan(Gelu(std::numeric_limits<float>::quiet_NaN())));
}

TEST(GeluTest, InPlaceOnBlocksMatchesScalar) {
  Mat m = RandomMat(10, 7, 4, 5.f);
  const Mat original = m;
  GeluInPlace(m.middleRows(1, 8));  // strided
  for (Eigen::Index c = 0; c < m.cols(); ++c) {
    for (Eigen::Index r = 0; r < m.rows(); ++r) {
      const float expected =
          (r >= 1 && r < 9) ? Gelu(original(r, c)) : original(r, c);
      EXPECT_EQ(m(r, c), expected);
    }
  }
}

// The SIMD and scalar paths agree to float rounding; whether they agree bit
// for bit depends on the optimiser (it does at -O3, not at -O2).
TEST(GeluTest, ContiguousBuffersMatchScalar) {
  // Long enough for the SIMD chunks and a scalar tail.
  Mat m = RandomMat(64, 5, 15, 6.f);
  m(3, 1) = 1e-30f;
  m(4, 1) = -3.9999f;
  m(5, 1) = 40.f;
  const Mat original = m;
  GeluInPlace(m.leftCols(5));
  for (Eigen::Index i = 0; i < m.size(); ++i) {
    EXPECT_NEAR(m.data()[i], Gelu(original.data()[i]), 1e-6f)
        << original.data()[i];
  }
  Mat tail = original.topRows(7);
  GeluInPlace(tail);
  EXPECT_LE((tail - m.topRows(7)).cwiseAbs().maxCoeff(), 1e-6f);
}

TEST(LinearTest, MatchesNaiveAndUsesTorchRowMajorWeights) {
  Linear lin(5, 3);
  const std::vector<float> w = RandomVector(15, 5);
  lin.SetTorchWeight(w);
  lin.mutable_bias() << 0.5f, -1.f, 2.f;
  EXPECT_EQ(lin.TorchWeight(), w);
  EXPECT_EQ(lin.torch_weight_shape(), (std::vector<int64_t>{3, 5}));
  const Mat in = RandomMat(5, 9, 6);
  MatD expected(3, 9);
  for (int o = 0; o < 3; ++o) {
    for (int t = 0; t < 9; ++t) {
      double acc = lin.bias()[o];
      for (int i = 0; i < 5; ++i) acc += double{w[o * 5 + i]} * in(i, t);
      expected(o, t) = acc;
    }
  }
  Mat out(3, 9);
  lin.Forward(in, out);
  EXPECT_LT(RelErr(out, expected), 1e-6);

  Mat acc = RandomMat(3, 9, 8);
  const MatD expected_acc = acc.cast<double>() + expected;
  lin.ForwardAccumulate(in, acc);
  EXPECT_LT(RelErr(acc, expected_acc), 1e-6);
}

TEST(LayerNormTest, MatchesNaiveBiasedVarianceNormalisation) {
  LayerNorm norm(64);
  const std::vector<float> w = RandomVector(64, 9);
  const std::vector<float> b = RandomVector(64, 10);
  for (int i = 0; i < 64; ++i) {
    norm.mutable_weight()[i] = 1 + w[i];
    norm.mutable_bias()[i] = b[i];
  }
  Mat in = RandomMat(64, 12, 11, 3.f);
  in.col(3).array() += 100.f;  // a large offset must not hurt precision
  MatD expected(64, 12);
  for (int c = 0; c < 12; ++c) {
    const Eigen::VectorXd x = in.col(c).cast<double>();
    const double mean = x.mean();
    const double var = (x.array() - mean).square().mean();
    for (int i = 0; i < 64; ++i) {
      expected(i, c) =
          (x[i] - mean) / std::sqrt(var + 1e-5) * norm.weight()[i] +
          norm.bias()[i];
    }
  }
  Mat out(64, 12);
  norm.Forward(in, out);
  EXPECT_LT(RelErr(out, expected), 1e-5);
  norm.Forward(in, in);  // in place
  EXPECT_EQ(in, out);
}

TEST(SoftmaxTest, ColumnsMatchNaiveAndSurviveLargeInputs) {
  Mat m = RandomMat(7, 4, 12, 5.f);
  m.col(2).array() += 1000.f;
  const Mat original = m;
  SoftmaxColumnsInPlace(m);
  for (int c = 0; c < 4; ++c) {
    const Eigen::VectorXd x = original.col(c).cast<double>();
    const Eigen::ArrayXd e = (x.array() - x.maxCoeff()).exp();
    const Eigen::VectorXd expected = (e / e.sum()).matrix();
    EXPECT_LT(RelErr(m.col(c), expected), 1e-6);
    EXPECT_NEAR(m.col(c).sum(), 1.f, 1e-6);
    EXPECT_TRUE((m.col(c).array() >= 0).all());
  }
}

}  // namespace
}  // namespace gestyle::model
