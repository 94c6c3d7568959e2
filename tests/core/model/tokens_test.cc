#include "gestyle/model/tokens.h"

#include <cstdint>
#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::model {
namespace {

Mat RandomMat(Eigen::Index rows, Eigen::Index cols, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-3.f, 3.f);
  Mat m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

TEST(TokensTest, TokenCountIsFloorOfHalf) {
  EXPECT_EQ(TokenCount(4), 2);
  EXPECT_EQ(TokenCount(5), 2);
  EXPECT_EQ(TokenCount(6), 3);
  EXPECT_EQ(TokenCount(LatentLength(kMinFrames)), 2);
  EXPECT_EQ(LatentLength(kMinFrames), kTokenLatents);
}

TEST(TokensTest, TokenNConcatenatesLatents2nTo2nPlus3) {
  for (int l = 2; l <= 12; ++l) {
    const Mat z = RandomMat(kLatentDim, l, l);
    const Mat g = Tokenize(z);
    ASSERT_EQ(g.rows(), kTokenDim);
    ASSERT_EQ(g.cols(), l / 2);
    for (int n = 0; n < g.cols(); ++n) {
      for (int j = 0; j < kTokenLatents; ++j) {
        const int k = std::min(2 * n + j, l - 1);  // past the end: last frame
        for (int c = 0; c < kLatentDim; ++c) {
          ASSERT_EQ(g(16 * j + c, n), z(c, k)) << "L=" << l << " n=" << n;
        }
      }
    }
  }
}

TEST(TokensTest, MergeOfTokenizeIsIdentity) {
  for (int l = 2; l <= 41; ++l) {
    const Mat z = RandomMat(kLatentDim, l, 100 + l);
    EXPECT_EQ(Merge(Tokenize(z), l), z) << "L=" << l;
  }
}

// The causal geometry: Merge(Tokenize(z)) is z too, and latent k is the
// oldest covering token's slot alone, so no latent reads a token whose last
// latent is past k + 1.
TEST(TokensTest, CausalMergeTakesTheOldestCoveringToken) {
  for (int l = 2; l <= 41; ++l) {
    const Mat z = RandomMat(kLatentDim, l, 300 + l);
    EXPECT_EQ(Merge(Tokenize(z), l, Geometry::kCausal), z) << "L=" << l;
    const Mat g = RandomMat(kTokenDim, TokenCount(l), 400 + l);
    const Mat merged = Merge(g, l, Geometry::kCausal);
    for (int k = 0; k < l; ++k) {
      const int64_t n = FirstTokenOfLatent(k);
      EXPECT_EQ(LastTokenOfLatent(k, Geometry::kCausal), n);
      EXPECT_LE(LastLatentOfToken(n), std::max(k + 1, 3)) << "k=" << k;
      EXPECT_EQ(merged.col(k),
                g.col(n).segment((k - 2 * n) * kLatentDim, kLatentDim))
          << "L=" << l << " k=" << k;
    }
  }
}

TEST(TokensTest, MergeIsTheWeightedAverageOfCoveringTokens) {
  const float weights[4] = {1, 2, 2, 1};
  for (int l : {4, 5, 10, 11}) {
    const int n_tokens = l / 2;
    const Mat g = RandomMat(kTokenDim, n_tokens, 7 * l);
    const Mat z = Merge(g, l);
    ASSERT_EQ(z.cols(), l);
    for (int k = 0; k < l; ++k) {
      Eigen::VectorXd sum = Eigen::VectorXd::Zero(kLatentDim);
      double total = 0;
      for (int n = 0; n < n_tokens; ++n) {
        const int j = k - 2 * n;
        if (j < 0 || j > 3) continue;
        sum += weights[j] * g.col(n).segment(16 * j, 16).cast<double>();
        total += weights[j];
      }
      ASSERT_GT(total, 0) << "latent " << k << " is covered";
      const Eigen::VectorXd expected = sum / total;
      EXPECT_LT((z.col(k).cast<double>() - expected).cwiseAbs().maxCoeff(),
                1e-5)
          << "L=" << l << " k=" << k;
    }
  }
}

TEST(TokensTest, MergingAWindowReproducesItsInterior) {
  const int l = 40;
  const Mat g = RandomMat(kTokenDim, l / 2, 3);
  const Mat full = Merge(g, l);
  // Tokens [n0, n1) merged alone give latents 2 n0 ..; exact from 2 n0 + 2
  // (from 0 at the start) to 2 n1 - 1.
  for (const auto& [n0, n1] : {std::pair{0, 6}, std::pair{5, 12}}) {
    const Mat part = Merge(g.middleCols(n0, n1 - n0), 2 * (n1 - n0));
    const int first = n0 == 0 ? 0 : 2 * n0 + 2;
    for (int k = first; k <= 2 * n1 - 1; ++k) {
      EXPECT_EQ(part.col(k - 2 * n0), full.col(k)) << n0 << " " << k;
    }
    if (n0 > 0) {
      EXPECT_NE(part.col(1), full.col(2 * n0 + 1));
    }
  }
}

}  // namespace
}  // namespace gestyle::model
