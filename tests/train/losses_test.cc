#include "train/losses.h"

#include <cmath>
#include <vector>

#include "Eigen/Geometry"
#include "gestyle/model/config.h"
#include "gestyle/motion/rotation.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::train {
namespace {

constexpr double kPi = 3.14159265358979323846;

bool AllFinite(const torch::Tensor& t) {
  return torch::isfinite(t).all().item<bool>();
}

TEST(LossesTest, GeodesicAnglesMatchCoreIncludingLongRotationVectors) {
  torch::manual_seed(5);
  // 2 joints x 40 frames; angles up to ~2 pi (continuous rotation vectors
  // may exceed pi) and some identical pairs.
  torch::Tensor axis_a = torch::randn({1, 2, 3, 40});
  torch::Tensor axis_b = torch::randn({1, 2, 3, 40});
  axis_a = axis_a / axis_a.norm(2, 2, true) *
           (torch::rand({1, 2, 1, 40}) * (2 * kPi - 0.2));
  axis_b = axis_b / axis_b.norm(2, 2, true) *
           (torch::rand({1, 2, 1, 40}) * (2 * kPi - 0.2));
  const torch::Tensor a = axis_a.reshape({1, 6, 40});
  torch::Tensor b = axis_b.reshape({1, 6, 40});
  b.narrow(2, 0, 5).copy_(a.narrow(2, 0, 5));
  const torch::Tensor angles = GeodesicAngles(a, b);
  ASSERT_EQ(angles.sizes(), (std::vector<int64_t>{1, 2, 40}));
  auto aa = a.accessor<float, 3>();
  auto bb = b.accessor<float, 3>();
  auto got = angles.accessor<float, 3>();
  for (int j = 0; j < 2; ++j) {
    for (int t = 0; t < 40; ++t) {
      const Eigen::Vector3d va(aa[0][3 * j][t], aa[0][3 * j + 1][t],
                               aa[0][3 * j + 2][t]);
      const Eigen::Vector3d vb(bb[0][3 * j][t], bb[0][3 * j + 1][t],
                               bb[0][3 * j + 2][t]);
      const double expected =
          motion::GeodesicAngle(motion::RotationVectorToQuaternion(va),
                                motion::RotationVectorToQuaternion(vb));
      EXPECT_NEAR(got[0][j][t], expected, 2e-5) << j << " " << t;
    }
  }
}

TEST(LossesTest, GeodesicAngleGradientIsFiniteAtZeroDifference) {
  const torch::Tensor a = torch::zeros({1, 3, 4});
  const torch::Tensor b = torch::zeros({1, 3, 4}, torch::requires_grad());
  GeodesicAngles(a, b).square().sum().backward();
  EXPECT_TRUE(AllFinite(b.grad()));
  EXPECT_LT(b.grad().abs().max().item<float>(), 1e-5);
  EXPECT_LT(GeodesicAngles(a, b).max().item<float>(), 1e-5);
}

TEST(LossesTest, RotationVectorToQuaternionIsTheExpMap) {
  const torch::Tensor r = torch::tensor({0.3f, -1.2f, 2.0f}).view({1, 3});
  const torch::Tensor q = RotationVectorToQuaternion(r);
  const Eigen::Quaterniond expected =
      motion::RotationVectorToQuaternion(Eigen::Vector3d(0.3, -1.2, 2.0));
  EXPECT_NEAR(q[0][0].item<float>(), expected.w(), 1e-6);
  EXPECT_NEAR(q[0][1].item<float>(), expected.x(), 1e-6);
  EXPECT_NEAR(q[0][2].item<float>(), expected.y(), 1e-6);
  EXPECT_NEAR(q[0][3].item<float>(), expected.z(), 1e-6);
}

TEST(LossesTest, TokenDistanceIsTheMeanPerTokenL2Norm) {
  torch::Tensor a = torch::zeros({2, 2, model::kTokenDim});
  torch::Tensor b = torch::zeros({2, 2, model::kTokenDim});
  b[0][0][0] = 3.f;
  b[0][0][1] = 4.f;   // token norms 5 and 0 -> 2.5
  b[1][1][7] = -1.f;  // token norms 0 and 1 -> 0.5
  EXPECT_FLOAT_EQ(TokenDistance(a, b).item<float>(), (2.5f + 0.5f) / 2.f);
  EXPECT_FLOAT_EQ(TokenDistance(b, b).item<float>(), 0.f);
}

TEST(LossesTest, SelfSimilarityIsCosine) {
  torch::Tensor keys = torch::zeros({1, 3, model::kTokenDim});
  keys[0][0][0] = 1.f;
  keys[0][1][0] = 2.f;
  keys[0][2][1] = -3.f;
  const torch::Tensor m = SelfSimilarity(keys)[0];
  const torch::Tensor expected =
      torch::tensor({1.f, 1.f, 0.f, 1.f, 1.f, 0.f, 0.f, 0.f, 1.f}).view({3, 3});
  EXPECT_TRUE(torch::allclose(m, expected, 1e-6, 1e-6));
}

TEST(LossesTest, StructureLossIsZeroForIdenticalKeysAndFrobeniusOtherwise) {
  torch::manual_seed(2);
  const torch::Tensor k = torch::randn({2, 9, model::kTokenDim});
  EXPECT_EQ(StructureLoss(k, k.clone()).item<float>(), 0.f);
  // m(a) = I, m(b) = all ones: difference has two off-diagonal -1s.
  torch::Tensor a = torch::zeros({1, 2, model::kTokenDim});
  a[0][0][0] = 1.f;
  a[0][1][1] = 1.f;
  torch::Tensor b = torch::zeros({1, 2, model::kTokenDim});
  b[0][0][0] = 1.f;
  b[0][1][0] = 5.f;
  EXPECT_NEAR(StructureLoss(a, b).item<float>(), std::sqrt(2.0), 1e-6);
}

TEST(LossesTest, AppearanceLossIsTheL2DistanceOfClsOutputs) {
  torch::manual_seed(3);
  const torch::Tensor c = torch::randn({3, model::kTokenDim});
  EXPECT_EQ(AppearanceLoss(c, c.clone()).item<float>(), 0.f);
  torch::Tensor a = torch::zeros({1, model::kTokenDim});
  torch::Tensor b = torch::zeros({1, model::kTokenDim});
  b[0][5] = 3.f;
  b[0][9] = -4.f;
  EXPECT_FLOAT_EQ(AppearanceLoss(a, b).item<float>(), 5.f);
}

// TE and TD reduced to their residual paths (TE(g) = g + p, TD(c) = c), and
// tokens far larger than the positions: every swap of a clip by itself then
// picks each token's own copy exactly.
class ExactTransferTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::manual_seed(1);
    torch::NoGradGuard no_grad;
    for (auto* block : {&net_->te->attn->out, &net_->te->mlp->fc2,
                        &net_->td->attn->out, &net_->td->mlp->fc2}) {
      (*block)->weight.zero_();
      (*block)->bias.zero_();
    }
  }
  // Tokens 100 e_{first + 3n}: orthogonal, norm 100.
  static torch::Tensor Orthogonal(int64_t n, int64_t first) {
    torch::Tensor t = torch::zeros({1, n, model::kTokenDim});
    for (int64_t i = 0; i < n; ++i) t[0][i][(first + 3 * i) % 64] = 100.f;
    return t;
  }
  GestyleNet net_;
};

TEST_F(ExactTransferTest, IdentityLossVanishesWhenSelfTransferIsExact) {
  const torch::Tensor gc = Orthogonal(12, 0);
  const torch::Tensor gs = Orthogonal(9, 1);
  const TransformerLosses l =
      ComputeTransformerLosses(net_, gc, gs, 0, model::kOmega, {});
  EXPECT_EQ(l.identity.item<float>(), 0.f);
  // Content and style differ, so the structure term does not vanish (the
  // CLS output of this reduced TE is cls + p whatever the tokens, so the
  // appearance term does).
  EXPECT_GT(l.structure.item<float>(), 0.1f);
}

TEST_F(ExactTransferTest, CyclicLossVanishesForAClipAgainstItself) {
  const torch::Tensor g = Orthogonal(12, 2);
  const TransformerLosses l =
      ComputeTransformerLosses(net_, g, g, 0, model::kOmega, {});
  EXPECT_EQ(l.identity.item<float>(), 0.f);
  EXPECT_EQ(l.cyclic.item<float>(), 0.f);
  EXPECT_EQ(l.structure.item<float>(), 0.f);
  EXPECT_LT(l.appearance.item<float>(), 1e-4f);
  // Zero distances still give finite gradients.
  l.total.backward();
  for (const auto& p : net_->named_parameters()) {
    if (p.value().grad().defined()) {
      EXPECT_TRUE(AllFinite(p.value().grad())) << p.key();
    }
  }
}

TEST(TransformerLossesTest, RandomNetworkHasPositiveLossesAndSwitchesWork) {
  torch::manual_seed(4);
  GestyleNet net;
  // Small tokens: with unit-variance ones (norm 8) every self-swap is
  // already one-hot and the identity term exactly 0.
  const torch::Tensor gc = 0.2 * torch::randn({1, 15, model::kTokenDim});
  const torch::Tensor gs = 0.2 * torch::randn({1, 11, model::kTokenDim});
  const TransformerLosses all =
      ComputeTransformerLosses(net, gc, gs, 123456, 5, {});
  for (const torch::Tensor* t :
       {&all.identity, &all.cyclic, &all.structure, &all.appearance}) {
    ASSERT_TRUE(t->defined());
    EXPECT_GT(t->item<float>(), 1e-3f);
  }
  EXPECT_NEAR(all.total.item<float>(),
              all.identity.item<float>() + all.cyclic.item<float>() +
                  all.structure.item<float>() + all.appearance.item<float>(),
              1e-4);
  LossSwitches some;
  some.identity = false;
  some.appearance = false;
  const TransformerLosses part =
      ComputeTransformerLosses(net, gc, gs, 123456, 5, some);
  EXPECT_FALSE(part.identity.defined());
  EXPECT_FALSE(part.appearance.defined());
  EXPECT_NEAR(part.cyclic.item<float>(), all.cyclic.item<float>(), 1e-5);
  EXPECT_NEAR(part.total.item<float>(),
              all.cyclic.item<float>() + all.structure.item<float>(), 1e-4);
}

}  // namespace
}  // namespace gestyle::train
