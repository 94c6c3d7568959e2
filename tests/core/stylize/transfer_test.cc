#include "gestyle/stylize/transfer.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "gestyle/model/config.h"
#include "gestyle/model/model.h"
#include "gestyle/model/tokens.h"
#include "gestyle/model/transformer.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/stylize/style.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::stylize {
namespace {

using model::kLatentDim;
using model::kOmega;
using model::kTokenDim;
using model::Mat;
using model::Vec;
using ::testing::HasSubstr;

constexpr Method kAllMethods[] = {Method::kSoft, Method::kHard,
                                  Method::kAvatarNet, Method::kAdaIN};

motion::Motion LoadClip(const std::string& name) {
  absl::StatusOr<motion::Motion> m =
      motion::ReadBvhFile(gestyle::testing::BundledClip(name).string());
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? *std::move(m) : motion::Motion();
}

// Latents of a bundled clip at the model rate.
Mat ClipLatents(const model::Model& model, const std::string& name) {
  absl::StatusOr<motion::Motion> at60 =
      motion::Resample(LoadClip(name), model::kModelFps);
  EXPECT_TRUE(at60.ok());
  absl::StatusOr<motion::ModelClip> clip =
      motion::EncodeClip(*at60, model.reference());
  EXPECT_TRUE(clip.ok());
  return model.encoder().Forward(clip->upper);
}

// Tokens of random latents in the encoder's output range (GeLU >= -0.17).
Mat RandomTokens(int64_t tokens, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-0.17f, 1.5f);
  Mat latents(kLatentDim, 2 * tokens + 1);
  for (Eigen::Index i = 0; i < latents.size(); ++i) latents.data()[i] = u(rng);
  return model::Tokenize(latents);
}

bool IsStyleToken(const Vec& v, const Mat& style_tokens, Eigen::Index* which) {
  for (Eigen::Index m = 0; m < style_tokens.cols(); ++m) {
    if (v == style_tokens.col(m)) {
      *which = m;
      return true;
    }
  }
  return false;
}

class TransferTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    model_ = new std::shared_ptr<const model::Model>(
        std::make_shared<const model::Model>(model::Model::RandomInit(1)));
    absl::StatusOr<std::shared_ptr<const Style>> style =
        BuildStyle(**model_, LoadClip("bye_happy_001"));
    ASSERT_TRUE(style.ok()) << style.status();
    style_ = new std::shared_ptr<const Style>(*std::move(style));
    work_ = new TransferWorkspace((*style_)->bank->size());
  }
  static void TearDownTestSuite() {
    delete model_;
    delete style_;
    delete work_;
  }

  static const std::shared_ptr<const model::Model>& model() { return *model_; }
  static const std::shared_ptr<const Style>& style() { return *style_; }
  // The callers' work memory (TokenTransfer::Transfer), one for the suite.
  static TransferWorkspace& work() { return *work_; }

  static TokenTransfer Make(Method method, int lookahead) {
    absl::StatusOr<TokenTransfer> t =
        TokenTransfer::Create(model(), style(), method, lookahead);
    EXPECT_TRUE(t.ok()) << t.status();
    return *std::move(t);
  }

  // Every token of `tokens` transferred with the whole sequence as window.
  static Mat TransferAll(TokenTransfer& t, const Mat& tokens) {
    Mat out(kTokenDim, tokens.cols());
    for (Eigen::Index n = 0; n < tokens.cols(); ++n) {
      Vec v(kTokenDim);
      absl::Status s = t.Transfer(tokens, 0, n, work(), v);
      EXPECT_TRUE(s.ok()) << s;
      out.col(n) = v;
    }
    return out;
  }

 private:
  static std::shared_ptr<const model::Model>* model_;
  static std::shared_ptr<const Style>* style_;
  static TransferWorkspace* work_;
};
std::shared_ptr<const model::Model>* TransferTest::model_ = nullptr;
std::shared_ptr<const Style>* TransferTest::style_ = nullptr;
TransferWorkspace* TransferTest::work_ = nullptr;

TEST_F(TransferTest, CreateChecksModelAndLookahead) {
  for (Method m : kAllMethods) {
    absl::StatusOr<TokenTransfer> t =
        TokenTransfer::Create(model(), style(), m, 7);
    ASSERT_TRUE(t.ok()) << t.status();
    EXPECT_EQ(t->method(), m);
    EXPECT_EQ(t->lookahead_tokens(), 7);
  }
  for (int bad : {-1, kOmega + 1}) {
    absl::StatusOr<TokenTransfer> t =
        TokenTransfer::Create(model(), style(), Method::kSoft, bad);
    ASSERT_FALSE(t.ok());
    EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(t.status().message(), HasSubstr("lookahead"));
  }
  auto other =
      std::make_shared<const model::Model>(model::Model::RandomInit(2));
  absl::StatusOr<TokenTransfer> t =
      TokenTransfer::Create(other, style(), Method::kAdaIN, kOmega);
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(t.status().message(), HasSubstr(other->id()));

  EXPECT_FALSE(TokenTransfer::Create(nullptr, style(), Method::kSoft, 0).ok());
  EXPECT_FALSE(TokenTransfer::Create(model(), nullptr, Method::kSoft, 0).ok());
  auto no_stats = std::make_shared<Style>(*style());
  no_stats->latent_std.resize(0);
  EXPECT_TRUE(
      TokenTransfer::Create(model(), no_stats, Method::kSoft, kOmega).ok());
  EXPECT_EQ(TokenTransfer::Create(model(), no_stats, Method::kAdaIN, kOmega)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(TransferTest, RefusesAWindowThatMissesTheBand) {
  const Mat tokens = RandomTokens(60, 1);
  TokenTransfer t = Make(Method::kSoft, kOmega);
  Vec out(kTokenDim);
  // Token 30's band starts at token 10.
  EXPECT_TRUE(t.Transfer(tokens.middleCols(10, 41), 10, 30, work(), out).ok());
  absl::Status s = t.Transfer(tokens.middleCols(11, 40), 11, 30, work(), out);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("band from 10"));
  // Token 5's band starts at token 0, which every window must hold.
  EXPECT_FALSE(t.Transfer(tokens.middleCols(1, 30), 1, 5, work(), out).ok());
  // The token itself outside the window.
  EXPECT_FALSE(t.Transfer(tokens.leftCols(20), 0, 20, work(), out).ok());
  EXPECT_FALSE(t.Transfer(tokens, -1, 3, work(), out).ok());
  Vec short_out(kTokenDim - 1);
  EXPECT_FALSE(t.Transfer(tokens, 0, 3, work(), short_out).ok());
  EXPECT_FALSE(
      t.Transfer(tokens.topRows(kTokenDim - 1), 0, 3, work(), out).ok());
}

// The swaps work in the caller's workspace; one sized for a smaller bank is
// refused with the sizes, not overrun.
TEST_F(TransferTest, RefusesAWorkspaceSizedForASmallerBank) {
  const Mat tokens = RandomTokens(30, 5);
  TransferWorkspace small(style()->bank->size() - 1);
  Vec out(kTokenDim);
  for (Method m : {Method::kSoft, Method::kHard}) {
    TokenTransfer t = Make(m, kOmega);
    const absl::Status s = t.Transfer(tokens, 0, 3, small, out);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << MethodName(m);
    EXPECT_THAT(s.message(), HasSubstr("workspace was sized for"));
  }
}

TEST_F(TransferTest, HardAndAvatarNetReturnExactStyleTokens) {
  const Mat tokens = RandomTokens(50, 2);
  const Mat& gs = style()->bank->tokens();
  for (Method m : {Method::kHard, Method::kAvatarNet}) {
    TokenTransfer t = Make(m, kOmega);
    const Mat out = TransferAll(t, tokens);
    std::vector<bool> used(static_cast<size_t>(gs.cols()), false);
    for (Eigen::Index n = 0; n < out.cols(); ++n) {
      Eigen::Index which = -1;
      ASSERT_TRUE(IsStyleToken(out.col(n), gs, &which))
          << MethodName(m) << " token " << n;
      used[static_cast<size_t>(which)] = true;
    }
    // Different content tokens pick different style tokens.
    EXPECT_GT(std::count(used.begin(), used.end(), true), 1) << MethodName(m);
  }
}

TEST_F(TransferTest, HardSwapPicksTheBestDecodedMatch) {
  const Mat tokens = RandomTokens(45, 3);
  const model::StyleTransformer& tr = model()->transformer();
  const model::StyleBank& bank = *style()->bank;
  const Mat encoded = tr.encoder().Forward(tokens, 0, kOmega);
  Mat decoded(kTokenDim, tokens.cols());
  tr.decoder().Forward(encoded, bank, decoded);
  const Mat scores = bank.encoded().transpose() * decoded;  // M x N

  TokenTransfer t = Make(Method::kHard, kOmega);
  const Mat out = TransferAll(t, tokens);
  for (Eigen::Index n = 0; n < tokens.cols(); ++n) {
    Eigen::Index which = -1;
    ASSERT_TRUE(IsStyleToken(out.col(n), bank.tokens(), &which));
    EXPECT_GE(scores(which, n), scores.col(n).maxCoeff() - 1e-4f)
        << "token " << n;
  }
}

TEST_F(TransferTest, SoftIsAConvexBlendOfStyleTokens) {
  const Mat tokens = RandomTokens(45, 4);
  const model::StyleTransformer& tr = model()->transformer();
  const model::StyleBank& bank = *style()->bank;
  for (int f : {0, 9, kOmega}) {
    const Mat encoded = tr.encoder().Forward(tokens, 0, f);
    Mat decoded(kTokenDim, tokens.cols());
    tr.decoder().Forward(encoded, bank, decoded);
    TokenTransfer t = Make(Method::kSoft, f);
    const Mat out = TransferAll(t, tokens);
    for (Eigen::Index n = 0; n < tokens.cols(); ++n) {
      Eigen::VectorXd s =
          (bank.encoded().transpose() * decoded.col(n)).cast<double>();
      Eigen::VectorXd w = (s.array() - s.maxCoeff()).exp();
      w /= w.sum();
      ASSERT_GE(w.minCoeff(), 0.0);
      const Eigen::VectorXd expected = bank.tokens().cast<double>() * w;
      EXPECT_LE((out.col(n).cast<double>() - expected).cwiseAbs().maxCoeff(),
                1e-5)
          << "f " << f << " token " << n;
    }
    // Inside the convex hull: every channel within the style's range.
    for (int i = 0; i < kTokenDim; ++i) {
      EXPECT_GE(out.row(i).minCoeff(), bank.tokens().row(i).minCoeff() - 1e-6f);
      EXPECT_LE(out.row(i).maxCoeff(), bank.tokens().row(i).maxCoeff() + 1e-6f);
    }
  }
}

TEST_F(TransferTest, SoftAndHardEqualTheWholeSequenceTransformer) {
  const Mat tokens = RandomTokens(70, 5);
  for (Method m : {Method::kSoft, Method::kHard}) {
    for (int f : {0, 3, kOmega}) {
      Mat batched(kTokenDim, tokens.cols());
      ASSERT_TRUE(SwapClipTokens(model()->transformer(), *style()->bank, m,
                                 tokens, f, batched)
                      .ok());
      TokenTransfer t = Make(m, f);
      const Mat out = TransferAll(t, tokens);
      EXPECT_LE((out - batched).cwiseAbs().maxCoeff(), 1e-5f)
          << MethodName(m) << " f " << f;
    }
  }
}

TEST_F(TransferTest, SwapClipTokensRunsTheSwapOfTheMethod) {
  const Mat tokens = RandomTokens(40, 8);
  const model::StyleTransformer& tr = model()->transformer();
  const model::StyleBank& bank = *style()->bank;
  Mat decoded(kTokenDim, tokens.cols());
  ASSERT_TRUE(tr.EncodeDecode(tokens, 0, 5, bank, decoded).ok());
  using SwapFn = void (*)(const model::ConstMatRef&, const model::StyleBank&,
                          model::MatRef, Mat*);
  const std::pair<Method, SwapFn> cases[] = {
      {Method::kSoft, &model::StyleTransformer::SoftSwap},
      {Method::kHard, &model::StyleTransformer::HardSwap}};
  for (const auto& [method, swap] : cases) {
    Mat expected(kTokenDim, tokens.cols()), expected_weights;
    swap(decoded, bank, expected, &expected_weights);
    Mat out(kTokenDim, tokens.cols()), weights;
    ASSERT_TRUE(
        SwapClipTokens(tr, bank, method, tokens, 5, out, &weights).ok());
    EXPECT_EQ(out, expected) << MethodName(method);
    EXPECT_EQ(weights, expected_weights) << MethodName(method);
    EXPECT_EQ(weights.rows(), bank.size());
    EXPECT_EQ(weights.cols(), tokens.cols());
  }
  Mat out(kTokenDim, tokens.cols());
  for (Method m : {Method::kAvatarNet, Method::kAdaIN}) {
    const absl::Status s = SwapClipTokens(tr, bank, m, tokens, 5, out);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(s.message(), HasSubstr(std::string(MethodName(m))));
  }
  Mat wrong(kTokenDim, tokens.cols() - 1);
  EXPECT_EQ(SwapClipTokens(tr, bank, Method::kSoft, tokens, 5, wrong).code(),
            absl::StatusCode::kInvalidArgument);
  const absl::Status far =
      SwapClipTokens(tr, bank, Method::kHard, tokens, kOmega + 1, out);
  EXPECT_EQ(far.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(far.message(), HasSubstr("future limit"));
}

TEST_F(TransferTest, CachedProjectionsEqualEncodeToken) {
  // TokenTransfer keeps the TE state of recent tokens between calls; results
  // must not depend on the order of calls nor survive a change of a token.
  Mat tokens = RandomTokens(60, 6);
  const model::StyleTransformer& tr = model()->transformer();
  model::TokenWorkspace ws(style()->bank->size());
  auto expected = [&](const Mat& toks, int64_t n, int f) {
    Vec enc(kTokenDim), dec(kTokenDim), out(kTokenDim);
    EXPECT_TRUE(tr.encoder().EncodeToken(toks, 0, n, f, enc, &ws).ok());
    EXPECT_TRUE(tr.DecodeToken(enc, *style()->bank, dec, &ws).ok());
    EXPECT_TRUE(
        model::StyleTransformer::SoftSwapToken(dec, *style()->bank, out, &ws)
            .ok());
    return out;
  };
  TokenTransfer t = Make(Method::kSoft, 4);
  Vec out(kTokenDim);
  for (int64_t n : {0, 1, 2, 30, 31, 29, 59, 10, 58}) {
    ASSERT_TRUE(t.Transfer(tokens, 0, n, work(), out).ok());
    EXPECT_EQ(out, expected(tokens, n, 4)) << "token " << n;
  }
  tokens(5, 31) += 0.25f;
  for (int64_t n : {30, 31, 29}) {
    ASSERT_TRUE(t.Transfer(tokens, 0, n, work(), out).ok());
    EXPECT_EQ(out, expected(tokens, n, 4)) << "token " << n;
  }
}

TEST_F(TransferTest, OutputDependsOnTheBandOnly) {
  const Mat tokens = RandomTokens(64, 7);
  constexpr int64_t kToken = 32;
  for (Method m : kAllMethods) {
    for (int f : {0, 5, kOmega}) {
      const int64_t first = kToken - kOmega;
      const int64_t last = kToken + f;
      Vec reference(kTokenDim), out(kTokenDim);
      TokenTransfer t = Make(m, f);
      ASSERT_TRUE(t.Transfer(tokens, 0, kToken, work(), reference).ok());

      for (int64_t outside : {first - 1, last + 1, int64_t{0}, int64_t{63}}) {
        Mat changed = tokens;
        changed.col(outside).array() += 0.5f;
        ASSERT_TRUE(t.Transfer(changed, 0, kToken, work(), out).ok());
        EXPECT_EQ(out, reference)
            << MethodName(m) << " f " << f << " changed " << outside;
        // A fresh transfer with the changed tokens agrees, too.
        TokenTransfer fresh = Make(m, f);
        ASSERT_TRUE(fresh.Transfer(changed, 0, kToken, work(), out).ok());
        EXPECT_EQ(out, reference);
      }
      // A window holding just the band gives the same token.
      ASSERT_TRUE(t.Transfer(tokens.middleCols(first, last - first + 1), first,
                             kToken, work(), out)
                      .ok());
      EXPECT_EQ(out, reference) << MethodName(m) << " f " << f;

      // Changing a token inside the band changes the output (for the hard
      // methods it may keep the same choice, so change it a lot).
      for (int64_t inside : {first, last}) {
        Mat changed = tokens;
        changed.col(inside).array() *= -3.f;
        changed.col(inside).array() += 2.f;
        ASSERT_TRUE(t.Transfer(changed, 0, kToken, work(), out).ok());
        if (m == Method::kSoft || m == Method::kAdaIN) {
          EXPECT_NE(out, reference)
              << MethodName(m) << " f " << f << " changed " << inside;
        }
      }
    }
  }
}

// Latent frames 0 .. 2N+1 that N tokens cover, the last latent frame
// standing in for frames past the end (as the tokenizer replicates it).
Mat CoveredLatents(const Mat& latents) {
  const Eigen::Index n = model::TokenCount(latents.cols());
  Mat covered(kLatentDim, 2 * n + 2);
  for (Eigen::Index k = 0; k < covered.cols(); ++k) {
    covered.col(k) = latents.col(std::min(k, latents.cols() - 1));
  }
  return covered;
}

TEST_F(TransferTest, AdaINOfAShortClipIsEquation17) {
  const Mat latents = ClipLatents(*model(), "guide_normal_001");
  const Mat tokens = model::Tokenize(latents);
  // Every band is the whole clip when it has at most omega + 1 tokens.
  ASSERT_LE(tokens.cols(), kOmega + 1);
  ASSERT_GE(tokens.cols(), 10);

  const Mat z = CoveredLatents(latents);
  Eigen::VectorXd mu_c(kLatentDim), sigma_c(kLatentDim);
  for (int c = 0; c < kLatentDim; ++c) {
    double sum = 0;
    for (Eigen::Index t = 0; t < z.cols(); ++t) sum += z(c, t);
    mu_c[c] = sum / z.cols();
    double sq = 0;
    for (Eigen::Index t = 0; t < z.cols(); ++t) {
      sq += (z(c, t) - mu_c[c]) * (z(c, t) - mu_c[c]);
    }
    sigma_c[c] = std::sqrt(sq / z.cols() + kStatEpsilon);
  }
  const Eigen::VectorXd mu_s = style()->latent_mean.cast<double>();
  const Eigen::VectorXd sigma_s = style()->latent_std.cast<double>();

  TokenTransfer t = Make(Method::kAdaIN, kOmega);
  const Mat out = TransferAll(t, tokens);
  for (Eigen::Index n = 0; n < tokens.cols(); ++n) {
    for (int k = 0; k < model::kTokenLatents; ++k) {
      const Eigen::VectorXd zk = z.col(2 * n + k).cast<double>();
      const Eigen::VectorXd expected =
          (sigma_s.array() * (zk - mu_c).array() / sigma_c.array() +
           mu_s.array())
              .matrix();
      const Eigen::VectorXd got =
          out.col(n).segment(k * kLatentDim, kLatentDim).cast<double>();
      EXPECT_LE((got - expected).cwiseAbs().maxCoeff(), 1e-5)
          << "token " << n << " frame " << k;
    }
  }
  // The merged latents are eq. 17 applied to each latent frame.
  const Mat merged = model::Merge(out, latents.cols());
  for (Eigen::Index k = 0; k < latents.cols(); ++k) {
    const Eigen::VectorXd expected =
        (sigma_s.array() * (latents.col(k).cast<double>() - mu_c).array() /
             sigma_c.array() +
         mu_s.array())
            .matrix();
    EXPECT_LE((merged.col(k).cast<double>() - expected).cwiseAbs().maxCoeff(),
              1e-5)
        << "latent " << k;
  }
}

TEST_F(TransferTest, AvatarNetOfAShortClipIsEquation18) {
  const Mat latents = ClipLatents(*model(), "guide_normal_001");
  const Mat tokens = model::Tokenize(latents);
  ASSERT_LE(tokens.cols(), kOmega + 1);
  const Mat z = CoveredLatents(latents);
  const Eigen::VectorXd mu_c = z.cast<double>().rowwise().mean();
  const Eigen::VectorXd sigma_c =
      ((z.cast<double>().colwise() - mu_c).array().square().rowwise().mean() +
       kStatEpsilon)
          .sqrt();
  const Style& s = *style();
  const Mat& gs = s.bank->tokens();
  TokenTransfer t = Make(Method::kAvatarNet, kOmega);
  const Mat out = TransferAll(t, tokens);
  for (Eigen::Index n = 0; n < tokens.cols(); ++n) {
    Eigen::VectorXd c(kTokenDim);
    for (int i = 0; i < kTokenDim; ++i) {
      const int ch = i % kLatentDim;
      c[i] = (tokens(i, n) - mu_c[ch]) / sigma_c[ch];
    }
    c.normalize();
    Eigen::VectorXd cosine(gs.cols());
    for (Eigen::Index m = 0; m < gs.cols(); ++m) {
      Eigen::VectorXd w(kTokenDim);
      for (int i = 0; i < kTokenDim; ++i) {
        const int ch = i % kLatentDim;
        w[i] = (gs(i, m) - s.latent_mean[ch]) / s.latent_std[ch];
      }
      cosine[m] = c.dot(w.normalized());
    }
    Eigen::Index which = -1;
    ASSERT_TRUE(IsStyleToken(out.col(n), gs, &which)) << "token " << n;
    EXPECT_GE(cosine[which], cosine.maxCoeff() - 1e-5) << "token " << n;
  }
}

TEST_F(TransferTest, BaselinesOfALongClipUseBandStatistics) {
  // Past omega+1 tokens the statistics are the band's: the same content
  // token gets a different AdaIN output in a clip that differs only outside
  // its band.
  Mat tokens = RandomTokens(80, 8);
  TokenTransfer t = Make(Method::kAdaIN, kOmega);
  Vec a(kTokenDim), b(kTokenDim);
  ASSERT_TRUE(t.Transfer(tokens, 0, 0, work(), a).ok());
  ASSERT_TRUE(t.Transfer(tokens, 0, 60, work(), b).ok());
  tokens.rightCols(30).array() += 1.f;  // tokens 50..79
  Vec a2(kTokenDim), b2(kTokenDim);
  ASSERT_TRUE(t.Transfer(tokens, 0, 0, work(), a2).ok());
  EXPECT_EQ(a2, a);  // token 0's band ends at token 20
  ASSERT_TRUE(t.Transfer(tokens, 0, 60, work(), b2).ok());
  EXPECT_NE(b2, b);
}

// The causal model's legs are smoothed by a one-pole low-pass (the paper's
// geometry is left alone): a step in a leg channel rises as 1 - (1 - a)^n,
// a = 1 - exp(-1 / (60 kLowerSmoothingSeconds)), never reading ahead.
TEST(LowerSmoothingTest, OnePoleForTheCausalGeometryIdentityOtherwise) {
  std::array<float, motion::kLowerChannels> frame{};
  LowerSmoothing centered(model::Geometry::kCentered);
  LowerSmoothing causal(model::Geometry::kCausal);
  const float a = static_cast<float>(
      1.0 - std::exp(-1.0 / (model::kModelFps * kLowerSmoothingSeconds)));
  float expected = 0.f;
  for (int t = 0; t < 40; ++t) {
    const float input = t == 0 ? 0.f : 1.f;
    frame.fill(input);
    centered.Frame(absl::MakeSpan(frame));
    EXPECT_EQ(frame[3], input);
    frame.fill(input);
    causal.Frame(absl::MakeSpan(frame));
    if (t > 0) expected += a * (1.f - expected);
    EXPECT_NEAR(frame[3], expected, 1e-6f) << "frame " << t;
  }
  EXPECT_GT(expected, 0.9f);
  // Reset starts from the next frame as it is.
  causal.Reset();
  frame.fill(-2.f);
  causal.Frame(absl::MakeSpan(frame));
  EXPECT_EQ(frame[0], -2.f);
}

TEST(SettingRangesTest, LookaheadIsZeroToOmega) {
  for (int64_t f : {int64_t{0}, int64_t{1}, int64_t{model::kMaxLookahead}}) {
    EXPECT_TRUE(CheckLookahead(f, "test").ok()) << f;
  }
  for (int64_t f :
       {int64_t{-1}, int64_t{model::kMaxLookahead} + 1, int64_t{1} << 32}) {
    const absl::Status s = CheckLookahead(f, "test");
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << f;
  }
  EXPECT_EQ(CheckLookahead(21, "who").message(),
            "who: lookahead 21 tokens outside [0, 20]");
}

TEST(SettingRangesTest, InputFpsIsOneToAThousandAndFinite) {
  for (double fps : {kMinInputFps, 29.97, 60.0, kMaxInputFps}) {
    EXPECT_TRUE(CheckInputFps(fps, "test").ok()) << fps;
  }
  for (double fps : {0.0, 0.999, -3.0, 1000.001, std::nan(""), HUGE_VAL}) {
    EXPECT_EQ(CheckInputFps(fps, "test").code(),
              absl::StatusCode::kInvalidArgument)
        << fps;
  }
  EXPECT_EQ(CheckInputFps(0.5, "stream session").message(),
            "stream session: input fps 0.5 is outside [1, 1000]");
}

TEST(BlendTokenStrengthTest, BlendsTowardsTheContent) {
  const Mat tokens = RandomTokens(2, 7);
  const Vec content = tokens.col(0);
  const Vec styled = tokens.col(1);
  Vec out = styled;
  BlendTokenStrength(1.f, content, out);
  EXPECT_EQ(out, styled);  // strength 1: the method exactly
  out = styled;
  BlendTokenStrength(0.f, content, out);
  EXPECT_EQ(out, content);
  out = styled;
  BlendTokenStrength(0.25f, content, out);
  // To rounding: the compiler may fuse a multiply and the add.
  for (int i = 0; i < kTokenDim; ++i) {
    EXPECT_FLOAT_EQ(out[i], 0.25f * styled[i] + 0.75f * content[i]) << i;
  }
}

}  // namespace
}  // namespace gestyle::stylize
