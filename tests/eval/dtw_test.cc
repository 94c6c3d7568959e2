#include "gestyle/eval/dtw.h"

#include <cmath>
#include <limits>
#include <random>
#include <utility>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::eval {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Pair;
using Path = std::vector<std::pair<int, int>>;

Eigen::MatrixXd Column(std::initializer_list<double> values) {
  Eigen::MatrixXd m(values.size(), 1);
  int i = 0;
  for (double v : values) m(i++, 0) = v;
  return m;
}

Eigen::MatrixXd Random(int frames, int dims, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd m(frames, dims);
  // A random walk, so that neighbouring frames are similar as in motion.
  for (int d = 0; d < dims; ++d) {
    double v = 0;
    for (int f = 0; f < frames; ++f) m(f, d) = (v += normal(rng));
  }
  return m;
}

// A path is valid if it starts at (0, 0), ends at (n - 1, m - 1) and every
// step advances i, j or both by exactly one.
void ExpectValidPath(const Path& path, int n, int m) {
  ASSERT_FALSE(path.empty());
  EXPECT_EQ(path.front(), std::make_pair(0, 0));
  EXPECT_EQ(path.back(), std::make_pair(n - 1, m - 1));
  for (size_t k = 1; k < path.size(); ++k) {
    const int di = path[k].first - path[k - 1].first;
    const int dj = path[k].second - path[k - 1].second;
    EXPECT_TRUE((di == 0 || di == 1) && (dj == 0 || dj == 1) && di + dj > 0)
        << "step " << k;
  }
}

double PathCost(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y,
                const Path& path) {
  double sum = 0;
  for (const auto& [i, j] : path) sum += (x.row(i) - y.row(j)).norm();
  return sum;
}

TEST(DtwTest, HandComputedCaseWithTieBreak) {
  // Distances |x_i - y_j| for x = 0 1 2, y = 0 2:
  //   i=0: 0 2   cumulative: 0 2
  //   i=1: 1 1               1 1 (from (0,0))
  //   i=2: 2 0               3 1 (up (1,1) = 1 ties diagonal (1,0) = 1;
  //                               up wins)
  absl::StatusOr<DtwResult> r = Dtw(Column({0, 1, 2}), Column({0, 2}));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_DOUBLE_EQ(r->distance, 1.0);
  EXPECT_THAT(r->path, ElementsAre(Pair(0, 0), Pair(1, 1), Pair(2, 1)));
}

TEST(DtwTest, WarpsAShiftedSequenceToZeroCost) {
  absl::StatusOr<DtwResult> r =
      Dtw(Column({0, 0, 1, 2, 3}), Column({0, 1, 2, 3, 3}));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_DOUBLE_EQ(r->distance, 0.0);
  EXPECT_THAT(r->path, ElementsAre(Pair(0, 0), Pair(1, 0), Pair(2, 1),
                                   Pair(3, 2), Pair(4, 3), Pair(4, 4)));
}

TEST(DtwTest, UsesEuclideanDistanceAcrossDimensions) {
  Eigen::MatrixXd x(1, 2), y(2, 2);
  x << 0, 0;
  y << 3, 4, 6, 8;
  absl::StatusOr<DtwResult> r = Dtw(x, y);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_DOUBLE_EQ(r->distance, 5.0 + 10.0);
  EXPECT_THAT(r->path, ElementsAre(Pair(0, 0), Pair(0, 1)));
}

TEST(DtwTest, IdenticalSequencesAlignOnTheDiagonal) {
  const Eigen::MatrixXd x = Random(40, 6, 7);
  for (auto fn : {+[](const Eigen::MatrixXd&a, const Eigen::MatrixXd&b) {
                    return Dtw(a, b);
                  },
                  +[](const Eigen::MatrixXd&a, const Eigen::MatrixXd&b) {
                    return FastDtw(a, b, 1);
                  }}) {
    absl::StatusOr<DtwResult> r = fn(x, x);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_DOUBLE_EQ(r->distance, 0.0);
    ASSERT_EQ(r->path.size(), 40u);
    for (int k = 0; k < 40; ++k) EXPECT_EQ(r->path[k], std::make_pair(k, k));
  }
}

TEST(FastDtwTest, EqualsExactDtwWhenTheRadiusCoversTheGrid) {
  // n, m >= radius + 2 so FastDTW recurses, but the widened coarse path
  // covers every coarse cell, so the window is the whole grid.
  for (unsigned seed = 1; seed <= 6; ++seed) {
    const int n = 20 + 3 * seed, m = 31 - seed;
    const Eigen::MatrixXd x = Random(n, 3, seed);
    const Eigen::MatrixXd y = Random(m, 3, 100 + seed);
    absl::StatusOr<DtwResult> exact = Dtw(x, y);
    absl::StatusOr<DtwResult> fast = FastDtw(x, y, 18);
    ASSERT_TRUE(exact.ok()) << exact.status();
    ASSERT_TRUE(fast.ok()) << fast.status();
    EXPECT_DOUBLE_EQ(fast->distance, exact->distance) << "seed " << seed;
    EXPECT_EQ(fast->path, exact->path) << "seed " << seed;
  }
}

TEST(FastDtwTest, ShortSequencesAreAlignedExactly) {
  // Fewer than radius + 2 frames: the exact fallback, whatever the other
  // sequence's length.
  const Eigen::MatrixXd x = Random(2, 2, 3);
  const Eigen::MatrixXd y = Random(50, 2, 4);
  absl::StatusOr<DtwResult> exact = Dtw(x, y);
  absl::StatusOr<DtwResult> fast = FastDtw(x, y, 1);
  ASSERT_TRUE(exact.ok() && fast.ok());
  EXPECT_DOUBLE_EQ(fast->distance, exact->distance);
  EXPECT_EQ(fast->path, exact->path);
}

TEST(FastDtwTest, SmallRadiusGivesAValidPathNoBetterThanTheOptimum) {
  for (int radius : {0, 1, 2}) {
    for (auto [n, m] :
         {std::pair{301, 250}, std::pair{128, 129}, std::pair{7, 300}}) {
      const Eigen::MatrixXd x = Random(n, 6, n + radius);
      const Eigen::MatrixXd y = Random(m, 6, m + 1000);
      absl::StatusOr<DtwResult> exact = Dtw(x, y);
      absl::StatusOr<DtwResult> fast = FastDtw(x, y, radius);
      ASSERT_TRUE(exact.ok()) << exact.status();
      ASSERT_TRUE(fast.ok()) << fast.status();
      ExpectValidPath(fast->path, n, m);
      EXPECT_NEAR(fast->distance, PathCost(x, y, fast->path), 1e-9);
      EXPECT_GE(fast->distance, exact->distance - 1e-9)
          << "radius " << radius << ", " << n << " x " << m;
    }
  }
}

TEST(FastDtwTest, FindsTheWarpOfATimeStretchedSignal) {
  // y is x played 1.5 times slower; both sample the same smooth curve, so the
  // optimal warp costs little and FastDTW (radius 1) stays within 10% of it.
  const int n = 200, m = 300;
  Eigen::MatrixXd x(n, 2), y(m, 2);
  for (int i = 0; i < n; ++i)
    x.row(i) << std::sin(0.05 * i), std::cos(0.03 * i);
  for (int j = 0; j < m; ++j) {
    const double t = j / 1.5;
    y.row(j) << std::sin(0.05 * t), std::cos(0.03 * t);
  }
  absl::StatusOr<DtwResult> exact = Dtw(x, y);
  absl::StatusOr<DtwResult> fast = FastDtw(x, y);
  ASSERT_TRUE(exact.ok() && fast.ok());
  EXPECT_LE(fast->distance, 1.1 * exact->distance + 1e-9);
  ExpectValidPath(fast->path, n, m);
}

TEST(DtwTest, RefusesBadInput) {
  const Eigen::MatrixXd ok = Random(5, 2, 1);
  Eigen::MatrixXd nan = ok;
  nan(3, 1) = std::numeric_limits<double>::quiet_NaN();
  struct Case {
    const char* name;
    Eigen::MatrixXd x, y;
    int radius;
    const char* message;
  };
  const Case cases[] = {
      {"empty", Eigen::MatrixXd(0, 2), ok, 1, "empty"},
      {"dims", ok, Random(5, 3, 2), 1, "dimensions"},
      {"no dims", Eigen::MatrixXd(4, 0), Eigen::MatrixXd(4, 0), 1,
       "dimensions"},
      {"nan", ok, nan, 1, "second sequence frame 3 is not finite"},
      {"radius", ok, ok, -1, "radius"},
  };
  for (const Case& c : cases) {
    absl::StatusOr<DtwResult> r = FastDtw(c.x, c.y, c.radius);
    ASSERT_FALSE(r.ok()) << c.name;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << c.name;
    EXPECT_THAT(r.status().message(), HasSubstr(c.message)) << c.name;
    if (c.radius >= 0) {
      EXPECT_FALSE(Dtw(c.x, c.y).ok()) << c.name;
    }
  }
}

TEST(DtwTest, RefusesAnExactGridAboveTheCellLimit) {
  const Eigen::MatrixXd x = Eigen::MatrixXd::Zero(1 << 13, 1);
  const Eigen::MatrixXd y = Eigen::MatrixXd::Zero((1 << 13) + 1, 1);
  absl::StatusOr<DtwResult> r = Dtw(x, y);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("cells"));
  // FastDTW aligns the same sequences in linear space.
  absl::StatusOr<DtwResult> fast = FastDtw(x, y, 1);
  ASSERT_TRUE(fast.ok()) << fast.status();
  EXPECT_DOUBLE_EQ(fast->distance, 0.0);
}

}  // namespace
}  // namespace gestyle::eval
