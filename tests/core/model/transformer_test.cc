#include "gestyle/model/transformer.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <random>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::model {
namespace {

using ::testing::HasSubstr;
using MatD = Eigen::MatrixXd;
using VecD = Eigen::VectorXd;

Mat RandomMat(Eigen::Index rows, Eigen::Index cols, uint32_t seed,
              float scale = 1.f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-scale, scale);
  Mat m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

void RandomLinear(Linear& lin, uint32_t seed, float scale) {
  const Mat w = RandomMat(lin.out_features(), lin.in_features(), seed, scale);
  std::vector<float> torch(static_cast<size_t>(w.size()));
  for (int o = 0; o < w.rows(); ++o) {
    for (int i = 0; i < w.cols(); ++i) torch[o * w.cols() + i] = w(o, i);
  }
  lin.SetTorchWeight(torch);
  lin.mutable_bias() = RandomMat(lin.out_features(), 1, seed + 1, 0.2f);
}

// Attention logits of a few units, so that masks and softmaxes matter.
BlockParams RandomBlock(uint32_t seed) {
  BlockParams b;
  b.norm.mutable_weight() =
      Vec::Ones(kTokenDim) + RandomMat(kTokenDim, 1, seed, 0.5f);
  b.norm.mutable_bias() = RandomMat(kTokenDim, 1, seed + 1, 0.5f);
  RandomLinear(b.q, seed + 2, 0.2f);
  RandomLinear(b.k, seed + 4, 0.2f);
  RandomLinear(b.v, seed + 6, 0.2f);
  RandomLinear(b.out, seed + 8, 0.2f);
  RandomLinear(b.mlp0, seed + 10, 0.2f);
  RandomLinear(b.mlp2, seed + 12, 0.2f);
  return b;
}

StyleTransformer RandomTransformer(uint32_t seed) {
  return StyleTransformer(
      StyleEncoder(RandomBlock(seed), RandomMat(kTokenDim, 1, seed + 50)),
      StyleDecoder(RandomBlock(seed + 100)));
}

// ---- Reference implementation in double, from the definitions.

VecD NaivePe(int64_t p) {
  VecD pe(kTokenDim);
  for (int i = 0; i < kTokenDim / 2; ++i) {
    const double a = p / std::pow(10000.0, 2.0 * i / kTokenDim);
    pe[2 * i] = std::sin(a);
    pe[2 * i + 1] = std::cos(a);
  }
  return pe;
}

VecD NaiveLn(const LayerNorm& ln, const VecD& x) {
  const double mean = x.mean();
  const double var = (x.array() - mean).square().mean();
  return ((x.array() - mean) / std::sqrt(var + 1e-5) *
              ln.weight().cast<double>().array() +
          ln.bias().cast<double>().array())
      .matrix();
}

VecD NaiveLinear(const Linear& l, const VecD& x) {
  return l.weight().cast<double>() * x + l.bias().cast<double>();
}

VecD NaiveGelu(VecD x) {
  for (double& v : x) v = 0.5 * v * (1 + std::erf(v / std::sqrt(2.0)));
  return x;
}

// out = x + Wo softmax(masked q.k / 8) V, then + MLP(LN(.)).
VecD NaiveBlockRow(const BlockParams& b, const VecD& x, const VecD& q,
                   const std::vector<VecD>& keys,
                   const std::vector<VecD>& values) {
  std::vector<double> s(keys.size());
  double m = -std::numeric_limits<double>::infinity();
  for (size_t j = 0; j < keys.size(); ++j) {
    s[j] = q.dot(keys[j]) / 8.0;
    m = std::max(m, s[j]);
  }
  double total = 0;
  for (double& v : s) total += (v = std::exp(v - m));
  VecD ctx = VecD::Zero(kTokenDim);
  for (size_t j = 0; j < keys.size(); ++j) ctx += s[j] / total * values[j];
  VecD y = x + NaiveLinear(b.out, ctx);
  return y + NaiveLinear(b.mlp2,
                         NaiveGelu(NaiveLinear(b.mlp0, NaiveLn(b.norm, y))));
}

// TE on [CLS, tokens] with positions 0 and first + i + 1. Sequence element
// r attends c iff r is CLS, or |pos_c - pos_r| <= omega and pos_c - pos_r <=
// f.
MatD NaiveEncoder(const StyleEncoder& te, const Mat& tokens, int64_t first,
                  int f, VecD* cls_out = nullptr) {
  const BlockParams& b = te.block();
  const int n = static_cast<int>(tokens.cols());
  std::vector<VecD> x(n + 1), q(n + 1), k(n + 1), v(n + 1);
  std::vector<int64_t> pos(n + 1);
  pos[0] = 0;
  x[0] = te.cls().cast<double>() + NaivePe(0);
  for (int i = 0; i < n; ++i) {
    pos[i + 1] = first + i + 1;
    x[i + 1] = tokens.col(i).cast<double>() + NaivePe(pos[i + 1]);
  }
  for (int r = 0; r <= n; ++r) {
    const VecD h = NaiveLn(b.norm, x[r]);
    q[r] = NaiveLinear(b.q, h);
    k[r] = NaiveLinear(b.k, h);
    v[r] = NaiveLinear(b.v, h);
  }
  MatD out(kTokenDim, n);
  for (int r = 0; r <= n; ++r) {
    std::vector<VecD> keys, values;
    for (int c = 0; c <= n; ++c) {
      const int64_t d = pos[c] - pos[r];
      if (r == 0 || (std::abs(d) <= kOmega && d <= f)) {
        keys.push_back(k[c]);
        values.push_back(v[c]);
      }
    }
    const VecD y = NaiveBlockRow(b, x[r], q[r], keys, values);
    if (r == 0) {
      if (cls_out != nullptr) *cls_out = y;
    } else {
      out.col(r - 1) = y;
    }
  }
  return out;
}

// TD + swap. Returns swapped tokens; `weights` gets the M x N blend weights.
MatD NaiveTransfer(const StyleTransformer& t, const MatD& content_encoded,
                   const MatD& style_encoded, const Mat& style_tokens,
                   bool hard, MatD* weights) {
  const BlockParams& b = t.decoder().block();
  const int n = static_cast<int>(content_encoded.cols());
  const int m = static_cast<int>(style_encoded.cols());
  std::vector<VecD> keys(m), values(m);
  for (int j = 0; j < m; ++j) {
    const VecD h = NaiveLn(b.norm, style_encoded.col(j));
    keys[j] = NaiveLinear(b.k, h);
    values[j] = NaiveLinear(b.v, h);
  }
  MatD out(kTokenDim, n);
  weights->setZero(m, n);
  for (int i = 0; i < n; ++i) {
    const VecD c = content_encoded.col(i);
    const VecD dec =
        NaiveBlockRow(b, c, NaiveLinear(b.q, NaiveLn(b.norm, c)), keys, values);
    VecD sim = style_encoded.transpose() * dec;
    if (hard) {
      Eigen::Index best;
      sim.maxCoeff(&best);
      (*weights)(best, i) = 1;
    } else {
      const Eigen::ArrayXd e = (sim.array() - sim.maxCoeff()).exp();
      weights->col(i) = (e / e.sum()).matrix();
    }
    out.col(i) = style_tokens.cast<double>() * weights->col(i);
  }
  return out;
}

double RelErr(const Mat& a, const MatD& b) {
  EXPECT_EQ(a.rows(), b.rows());
  EXPECT_EQ(a.cols(), b.cols());
  if (a.rows() != b.rows() || a.cols() != b.cols()) return 1e30;
  return ((a.cast<double>() - b).array().abs() / (1 + b.array().abs()))
      .maxCoeff();
}

// ---- Tests.

TEST(TransformerTest, ParameterCountsMatchThePaper) {
  const StyleTransformer t;
  EXPECT_EQ(t.encoder().ParameterCount(), kTransformerEncoderParams);
  EXPECT_EQ(t.decoder().ParameterCount(), kTransformerDecoderParams);
  EXPECT_EQ(t.ParameterCount(), 50240);
}

TEST(PositionEncodingTest, IsTheVaswaniSinusoid) {
  Vec pe(kTokenDim);
  PositionEncoding(0, pe);
  for (int i = 0; i < kTokenDim; ++i) EXPECT_EQ(pe[i], i % 2 == 0 ? 0.f : 1.f);
  PositionEncoding(1, pe);
  EXPECT_FLOAT_EQ(pe[0], std::sin(1.0));
  EXPECT_FLOAT_EQ(pe[1], std::cos(1.0));
  EXPECT_FLOAT_EQ(pe[2], std::sin(1.0 / std::pow(10000.0, 2.0 / 64)));
  for (int64_t p : {int64_t{37}, int64_t{4095}, int64_t{4096}, int64_t{123456},
                    int64_t{5000000}}) {
    PositionEncoding(p, pe);
    EXPECT_LT(RelErr(pe, NaivePe(p)), 1e-7) << p;
  }
}

// Past the table PositionEncoding keeps its block start in the caller's
// PositionBlock: one block walked across block boundaries, forwards and
// back, gives the bits of a fresh block at every position.
TEST(PositionEncodingTest, AReusedBlockGivesTheBitsOfAFreshOne) {
  PositionBlock block;
  Vec reused(kTokenDim), fresh(kTokenDim);
  for (int64_t p :
       {int64_t{10}, kPositionTablePositions, kPositionTablePositions + 1,
        2 * kPositionTablePositions - 1, 2 * kPositionTablePositions,
        kPositionTablePositions + 7, int64_t{5000000}, int64_t{3}}) {
    PositionEncoding(p, block, reused);
    PositionBlock own;
    PositionEncoding(p, own, fresh);
    EXPECT_EQ(reused, fresh) << p;
  }
}

struct EncoderCase {
  int n;
  int64_t first;
  int f;
};

class EncoderForwardTest : public ::testing::TestWithParam<EncoderCase> {};

TEST_P(EncoderForwardTest, MatchesNaiveMaskedAttention) {
  const EncoderCase c = GetParam();
  const StyleTransformer t = RandomTransformer(1);
  const Mat tokens = RandomMat(kTokenDim, c.n, 2);
  Mat out(kTokenDim, c.n);
  Vec cls;
  t.encoder().Forward(tokens, c.first, c.f, out, &cls);
  VecD naive_cls;
  const MatD expected =
      NaiveEncoder(t.encoder(), tokens, c.first, c.f, &naive_cls);
  EXPECT_LT(RelErr(out, expected), 1e-5);
  EXPECT_LT(RelErr(cls, naive_cls), 1e-5);
}

INSTANTIATE_TEST_SUITE_P(
    Cases, EncoderForwardTest,
    ::testing::Values(EncoderCase{1, 0, kOmega}, EncoderCase{5, 0, kOmega},
                      EncoderCase{50, 0, kOmega}, EncoderCase{50, 0, 0},
                      EncoderCase{50, 0, 3}, EncoderCase{30, 7, 5},
                      EncoderCase{45, 1000000, kOmega},
                      EncoderCase{45, 1000000, 0}));

TEST(EncoderMaskTest, TokenIgnoresContentOutsideItsBand) {
  const StyleTransformer t = RandomTransformer(3);
  const int n = 70, i = 35;
  const Mat tokens = RandomMat(kTokenDim, n, 4);
  for (const int f : {kOmega, 3, 0}) {
    const Mat base = t.encoder().Forward(tokens, 0, f);
    for (int j = 0; j < n; ++j) {
      // A random change: a constant offset would vanish in the LayerNorm.
      Mat changed = tokens;
      changed.col(j) += RandomMat(kTokenDim, 1, 1000 + j, 0.25f);
      const Mat out = t.encoder().Forward(changed, 0, f);
      const bool in_band = std::abs(j - i) <= kOmega && j - i <= f;
      if (in_band) {
        EXPECT_NE(out.col(i), base.col(i)) << "f=" << f << " j=" << j;
      } else {
        EXPECT_EQ(out.col(i), base.col(i)) << "f=" << f << " j=" << j;
      }
    }
  }
}

TEST(EncoderMaskTest, ClsReachesOnlyTheFirstOmegaTokens) {
  BlockParams block = RandomBlock(5);
  const Mat tokens = RandomMat(kTokenDim, 40, 6);
  const StyleEncoder a(block, RandomMat(kTokenDim, 1, 7));
  const StyleEncoder b(block, RandomMat(kTokenDim, 1, 8));
  const Mat out_a = a.Forward(tokens, 0, kOmega);
  const Mat out_b = b.Forward(tokens, 0, kOmega);
  for (int i = 0; i < 40; ++i) {
    if (AttendsCls(i)) {
      EXPECT_NE(out_a.col(i), out_b.col(i)) << i;
    } else {
      EXPECT_EQ(out_a.col(i), out_b.col(i)) << i;
    }
  }
  EXPECT_TRUE(AttendsCls(kOmega - 1));
  EXPECT_FALSE(AttendsCls(kOmega));
}

TEST(EncoderTokenTest, WindowedTokensEqualTheWholeSequence) {
  const StyleTransformer t = RandomTransformer(9);
  const int n = 60;
  const Mat tokens = RandomMat(kTokenDim, n, 10);
  TokenWorkspace ws;
  Vec out(kTokenDim);
  for (const int64_t first : {int64_t{0}, int64_t{123456}}) {
    for (const int f : {kOmega, 5, 0}) {
      const Mat full = t.encoder().Forward(tokens, first, f);
      float worst_tight = 0, worst_wide = 0;
      for (int i = 0; i < n; ++i) {
        // Exactly the band, clipped to the sequence.
        const int lo = std::max(0, i - kOmega);
        const int hi = std::min(n - 1, i + f);
        ASSERT_TRUE(t.encoder()
                        .EncodeToken(tokens.middleCols(lo, hi - lo + 1),
                                     first + lo, first + i, f, out, &ws)
                        .ok());
        worst_tight =
            std::max(worst_tight, (out - full.col(i)).cwiseAbs().maxCoeff());
        // The whole sequence as the window.
        ASSERT_TRUE(t.encoder()
                        .EncodeToken(tokens, first, first + i, f, out, &ws)
                        .ok());
        worst_wide =
            std::max(worst_wide, (out - full.col(i)).cwiseAbs().maxCoeff());
      }
      EXPECT_LE(worst_tight, 1e-6) << "first=" << first << " f=" << f;
      EXPECT_LE(worst_wide, 1e-6) << "first=" << first << " f=" << f;
    }
  }
}

TEST(EncoderTokenTest, CachedProjectionsEqualTheWholeSequence) {
  // The streaming engine's path: project each token once, attend later.
  const StyleTransformer t = RandomTransformer(11);
  const int n = 50, f = 4;
  const int64_t first = 777;
  const Mat tokens = RandomMat(kTokenDim, n, 12);
  const Mat full = t.encoder().Forward(tokens, first, f);
  TokenWorkspace ws;
  Mat x(kTokenDim, n), k(kTokenDim, n), v(kTokenDim, n);
  for (int i = 0; i < n; ++i) {
    t.encoder().ProjectToken(tokens.col(i), first + i, x.col(i), k.col(i),
                             v.col(i), &ws);
  }
  Vec out(kTokenDim);
  for (int i = 0; i < n; ++i) {
    const TokenBand band = AttentionBand(first + i, f);
    const int lo =
        static_cast<int>(std::max<int64_t>(band.first, first) - first);
    const int hi =
        static_cast<int>(std::min<int64_t>(band.last, first + n - 1) - first);
    ASSERT_TRUE(t.encoder()
                    .AttendToken(x.col(i), k.middleCols(lo, hi - lo + 1),
                                 v.middleCols(lo, hi - lo + 1),
                                 AttendsCls(first + i), out, &ws)
                    .ok());
    EXPECT_LE((out - full.col(i)).cwiseAbs().maxCoeff(), 1e-6) << i;
  }
}

TEST(EncoderTokenTest, RefusesBadArguments) {
  const StyleTransformer t = RandomTransformer(13);
  const Mat tokens = RandomMat(kTokenDim, 10, 14);
  TokenWorkspace ws;
  Vec out(kTokenDim);
  absl::Status s = t.encoder().EncodeToken(tokens, 5, 3, kOmega, out, &ws);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("not in the window"));
  s = t.encoder().EncodeToken(tokens, 0, 3, kOmega + 1, out, &ws);
  EXPECT_THAT(s.message(), HasSubstr("future limit"));
  s = t.encoder().EncodeToken(tokens, 0, 3, -1, out, &ws);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  const Mat too_many = RandomMat(kTokenDim, kMaxBandTokens + 1, 15);
  s = t.encoder().AttendToken(tokens.col(0), too_many, too_many, false, out,
                              &ws);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  s = t.encoder().AttendToken(tokens.col(0), tokens.leftCols(3),
                              tokens.leftCols(2), false, out, &ws);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
}

class SwapTest : public ::testing::Test {
 protected:
  void SetUp() override {
    transformer_ = std::make_unique<StyleTransformer>(RandomTransformer(20));
    style_tokens_ = RandomMat(kTokenDim, 30, 21);
    content_tokens_ = RandomMat(kTokenDim, 25, 22);
    auto bank = StyleBank::Build(*transformer_, style_tokens_, "model-x");
    ASSERT_TRUE(bank.ok()) << bank.status();
    bank_ = *std::move(bank);
  }

  std::unique_ptr<StyleTransformer> transformer_;
  Mat style_tokens_, content_tokens_;
  std::shared_ptr<const StyleBank> bank_;
};

TEST_F(SwapTest, BankHoldsEncodingsKeysValuesAndCls) {
  EXPECT_EQ(bank_->model_id(), "model-x");
  EXPECT_EQ(bank_->size(), 30);
  EXPECT_EQ(bank_->tokens(), style_tokens_);
  VecD cls;
  const MatD encoded =
      NaiveEncoder(transformer_->encoder(), style_tokens_, 0, kOmega, &cls);
  EXPECT_LT(RelErr(bank_->encoded(), encoded), 1e-5);
  EXPECT_LT(RelErr(bank_->cls(), cls), 1e-5);
  const BlockParams& b = transformer_->decoder().block();
  for (int j = 0; j < 30; ++j) {
    const VecD h = NaiveLn(b.norm, encoded.col(j));
    EXPECT_LT(RelErr(bank_->keys().col(j), NaiveLinear(b.k, h)), 1e-5);
    EXPECT_LT(RelErr(bank_->values().col(j), NaiveLinear(b.v, h)), 1e-5);
  }
}

TEST_F(SwapTest, BankRefusesEmptyOrNonFiniteTokens) {
  EXPECT_EQ(
      StyleBank::Build(*transformer_, Mat(kTokenDim, 0), "m").status().code(),
      absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      StyleBank::Build(*transformer_, Mat::Zero(32, 4), "m").status().code(),
      absl::StatusCode::kInvalidArgument);
  Mat bad = style_tokens_;
  bad(5, 7) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(StyleBank::Build(*transformer_, bad, "m").status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(SwapTest, SoftSwapIsAConvexBlendOfStyleTokens) {
  for (const int f : {kOmega, 2}) {
    Mat decoded(kTokenDim, 25), out(kTokenDim, 25);
    Mat weights;
    ASSERT_TRUE(
        transformer_->EncodeDecode(content_tokens_, 0, f, *bank_, decoded)
            .ok());
    StyleTransformer::SoftSwap(decoded, *bank_, out, &weights);
    ASSERT_EQ(weights.rows(), 30);
    ASSERT_EQ(weights.cols(), 25);
    EXPECT_TRUE((weights.array() >= 0).all());
    for (int i = 0; i < 25; ++i) EXPECT_NEAR(weights.col(i).sum(), 1.0, 1e-5);
    // Recomputed independently: weights and output.
    MatD naive_weights;
    const MatD content_encoded =
        NaiveEncoder(transformer_->encoder(), content_tokens_, 0, f);
    const MatD expected = NaiveTransfer(
        *transformer_, content_encoded, bank_->encoded().cast<double>(),
        style_tokens_, /*hard=*/false, &naive_weights);
    EXPECT_LT(RelErr(weights, naive_weights), 1e-5);
    EXPECT_LT(RelErr(out, expected), 1e-5);
    EXPECT_LT(
        RelErr(out, style_tokens_.cast<double>() * weights.cast<double>()),
        1e-5);
    // Not degenerate: some token blends several style tokens.
    EXPECT_LT(weights.colwise().maxCoeff().minCoeff(), 0.9f);
  }
}

TEST_F(SwapTest, HardSwapReturnsExactStyleTokens) {
  Mat decoded(kTokenDim, 25), out(kTokenDim, 25);
  Mat weights;
  ASSERT_TRUE(
      transformer_->EncodeDecode(content_tokens_, 0, kOmega, *bank_, decoded)
          .ok());
  StyleTransformer::HardSwap(decoded, *bank_, out, &weights);
  MatD naive_weights;
  const MatD content_encoded =
      NaiveEncoder(transformer_->encoder(), content_tokens_, 0, kOmega);
  NaiveTransfer(*transformer_, content_encoded, bank_->encoded().cast<double>(),
                style_tokens_, /*hard=*/true, &naive_weights);
  for (int i = 0; i < 25; ++i) {
    Eigen::Index best;
    EXPECT_EQ(weights.col(i).maxCoeff(&best), 1.f);
    EXPECT_EQ(weights.col(i).sum(), 1.f);
    EXPECT_EQ(out.col(i), style_tokens_.col(best)) << i;
    EXPECT_EQ(naive_weights(best, i), 1.0) << "arg-max of token " << i;
  }
}

TEST_F(SwapTest, PerTokenTransferEqualsTheWholeSequence) {
  using WholeSwap =
      void (*)(const ConstMatRef&, const StyleBank&, MatRef, Mat*);
  using TokenSwap = absl::Status (*)(const ConstVecRef&, const StyleBank&,
                                     VecRef, TokenWorkspace*);
  struct SwapCase {
    const char* name;
    WholeSwap whole;
    TokenSwap token;
    Mat full;
  };
  SwapCase swaps[] = {
      {"soft", &StyleTransformer::SoftSwap, &StyleTransformer::SoftSwapToken,
       Mat(kTokenDim, 25)},
      {"hard", &StyleTransformer::HardSwap, &StyleTransformer::HardSwapToken,
       Mat(kTokenDim, 25)},
  };
  Mat decoded(kTokenDim, 25);
  ASSERT_TRUE(
      transformer_->EncodeDecode(content_tokens_, 0, kOmega, *bank_, decoded)
          .ok());
  for (SwapCase& swap : swaps) swap.whole(decoded, *bank_, swap.full, nullptr);

  TokenWorkspace ws(bank_->size());
  Vec encoded(kTokenDim), decoded_token(kTokenDim), out(kTokenDim);
  for (int i = 0; i < 25; ++i) {
    ASSERT_TRUE(transformer_->encoder()
                    .EncodeToken(content_tokens_, 0, i, kOmega, encoded, &ws)
                    .ok());
    ASSERT_TRUE(
        transformer_->DecodeToken(encoded, *bank_, decoded_token, &ws).ok());
    EXPECT_LE((decoded_token - decoded.col(i)).cwiseAbs().maxCoeff(), 1e-5)
        << i;
    for (const SwapCase& swap : swaps) {
      ASSERT_TRUE(swap.token(decoded_token, *bank_, out, &ws).ok());
      EXPECT_LE((out - swap.full.col(i)).cwiseAbs().maxCoeff(), 1e-5)
          << swap.name << " " << i;
    }
  }
}

TEST_F(SwapTest, RefusesBadArguments) {
  TokenWorkspace small(bank_->size() - 1);
  TokenWorkspace ws(bank_->size());
  Vec encoded = Vec::Zero(kTokenDim), out(kTokenDim);
  Vec short_out(kTokenDim - 1);
  absl::Status s = transformer_->DecodeToken(encoded, *bank_, out, &small);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("workspace"));
  EXPECT_EQ(transformer_->DecodeToken(encoded, *bank_, short_out, &ws).code(),
            absl::StatusCode::kInvalidArgument);
  for (const auto token_swap :
       {&StyleTransformer::SoftSwapToken, &StyleTransformer::HardSwapToken}) {
    s = token_swap(encoded, *bank_, out, &small);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(s.message(), HasSubstr("workspace"));
    EXPECT_EQ(token_swap(encoded, *bank_, short_out, &ws).code(),
              absl::StatusCode::kInvalidArgument);
  }
  Mat full(kTokenDim, 25);
  EXPECT_FALSE(
      transformer_->EncodeDecode(content_tokens_, -1, kOmega, *bank_, full)
          .ok());
  s = transformer_->EncodeDecode(content_tokens_, 0, kOmega + 1, *bank_, full);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("future limit"));
  Mat wrong(kTokenDim, 24);
  EXPECT_FALSE(
      transformer_->EncodeDecode(content_tokens_, 0, kOmega, *bank_, wrong)
          .ok());
  s = transformer_->EncodeDecode(content_tokens_.topRows(kTokenDim - 1), 0,
                                 kOmega, *bank_, full);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("content tokens"));
  Mat none(kTokenDim, 0);
  EXPECT_FALSE(
      transformer_
          ->EncodeDecode(content_tokens_.leftCols(0), 0, kOmega, *bank_, none)
          .ok());
}

}  // namespace
}  // namespace gestyle::model
