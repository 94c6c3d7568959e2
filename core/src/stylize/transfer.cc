#include "gestyle/stylize/transfer.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "gestyle/model/config.h"

namespace gestyle::stylize {
namespace {

using model::kLatentDim;
using model::kMaxBandTokens;
using model::kOmega;
using model::kTokenDim;
using model::kTokenLatents;

// Per-token TE state (ProjectToken) of one content token, kept between calls:
// consecutive tokens share all but one band member, so each token is
// projected once instead of once per query that attends it. Inline, in the
// order a query reads them, in a line-aligned slot: 17 cache lines of one
// block, not four vectors on the heap (each straddling an extra line).
using TokenVec = Eigen::Matrix<float, kTokenDim, 1>;
struct alignas(64) CachedToken {
  int64_t index = -1;
  TokenVec raw;  // the token the state was made from
  TokenVec key;
  TokenVec value;
  TokenVec x;
};

// One slot per token of a band plus the token that enters next, so that a
// stream moving forward one token at a time never evicts a band member.
constexpr int kCacheSlots = kMaxBandTokens + 1;

using LatentArrayD = Eigen::Array<double, kLatentDim, 1>;
using LatentArrayF = Eigen::Array<float, kLatentDim, 1>;

bool SameBits(const model::ConstVecRef& a, const TokenVec& b) {
  return std::memcmp(a.data(), b.data(), kTokenDim * sizeof(float)) == 0;
}

}  // namespace

TransferWorkspace::TransferWorkspace(int64_t max_style_tokens)
    : ws(max_style_tokens),
      keys(kTokenDim, kMaxBandTokens),
      values(kTokenDim, kMaxBandTokens),
      encoded(kTokenDim),
      decoded(kTokenDim) {}

struct TokenTransfer::State {
  std::shared_ptr<const model::Model> model;
  std::shared_ptr<const Style> style;
  Method method = Method::kSoft;
  int lookahead = kOmega;
  float strength = 1.0f;

  std::array<CachedToken, kCacheSlots> cache;

  // Baselines: band statistics, fixed-size so that nothing allocates.
  LatentArrayD sum;
  LatentArrayD mu;
  LatentArrayD sum_sq;
  LatentArrayF mean;
  LatentArrayF inv_std;
  model::Vec whitened{kTokenDim};
  model::Vec similarity;

  explicit State(int64_t style_tokens) : similarity(style_tokens) {}

  // Calls f(frame) for the latent frames the band statistics are taken over:
  // the first two frames of each token of `band` and the last two of its last
  // token.
  template <typename F>
  static void ForBandFrames(const model::ConstMatRef& band, F&& f) {
    const Eigen::Index tokens = band.cols();
    for (Eigen::Index i = 0; i < tokens; ++i) {
      for (int k = 0; k < model::kTokenStride; ++k) {
        f(band.col(i).segment<kLatentDim>(k * kLatentDim));
      }
    }
    for (int k = model::kTokenStride; k < kTokenLatents; ++k) {
      f(band.col(tokens - 1).segment<kLatentDim>(k * kLatentDim));
    }
  }

  // Per-channel mean and 1 / sqrt(population variance + kStatEpsilon) of the
  // band's latent frames; two passes in double.
  void BandStats(const model::ConstMatRef& band) {
    const double count =
        static_cast<double>(model::kTokenStride * band.cols() + kTokenLatents -
                            model::kTokenStride);
    sum.setZero();
    ForBandFrames(
        band, [&](const auto& z) { sum += z.template cast<double>().array(); });
    mu = sum / count;
    sum_sq.setZero();
    ForBandFrames(band, [&](const auto& z) {
      sum_sq += (z.template cast<double>().array() - mu).square();
    });
    mean = mu.cast<float>();
    inv_std = (sum_sq / count + kStatEpsilon).sqrt().inverse().cast<float>();
  }

  absl::Status TransformerToken(const model::ConstMatRef& window,
                                int64_t window_first, int64_t token, int64_t lo,
                                int64_t hi, TransferWorkspace& scratch,
                                model::VecRef out) {
    const model::StyleEncoder& te = model->transformer().encoder();
    const model::StyleBank& bank = *style->bank;
    model::TokenWorkspace* ws = &scratch.ws;
    const Eigen::Index count = hi - lo + 1;
    for (int64_t t = lo; t <= hi; ++t) {
      CachedToken& slot = cache[static_cast<size_t>(t % kCacheSlots)];
      const auto raw = window.col(t - window_first);
      if (slot.index != t || !SameBits(raw, slot.raw)) {
        slot.index = t;
        slot.raw = raw;
        te.ProjectToken(raw, t, slot.x, slot.key, slot.value, ws);
      }
      scratch.keys.col(t - lo) = slot.key;
      scratch.values.col(t - lo) = slot.value;
    }
    const CachedToken& query = cache[static_cast<size_t>(token % kCacheSlots)];
    if (absl::Status s =
            te.AttendToken(query.x, scratch.keys.leftCols(count),
                           scratch.values.leftCols(count),
                           model::AttendsCls(token), scratch.encoded, ws);
        !s.ok()) {
      return s;
    }
    if (absl::Status s = model->transformer().DecodeToken(scratch.encoded, bank,
                                                          scratch.decoded, ws);
        !s.ok()) {
      return s;
    }
    return method == Method::kHard ? model::StyleTransformer::HardSwapToken(
                                         scratch.decoded, bank, out, ws)
                                   : model::StyleTransformer::SoftSwapToken(
                                         scratch.decoded, bank, out, ws);
  }

  // sigma_s (z - mu_c) / sigma_c + mu_s per latent frame (eq. 17).
  void AdaINToken(const model::ConstVecRef& token, model::VecRef out) const {
    const LatentArrayF scale =
        style->latent_std.array().head<kLatentDim>() * inv_std;
    for (int k = 0; k < kTokenLatents; ++k) {
      out.segment<kLatentDim>(k * kLatentDim).array() =
          (token.segment<kLatentDim>(k * kLatentDim).array() - mean) * scale +
          style->latent_mean.array().head<kLatentDim>();
    }
  }

  void AvatarNetToken(const model::ConstVecRef& token, model::VecRef out) {
    for (int k = 0; k < kTokenLatents; ++k) {
      whitened.segment<kLatentDim>(k * kLatentDim).array() =
          (token.segment<kLatentDim>(k * kLatentDim).array() - mean) * inv_std;
    }
    const float norm = whitened.norm();
    if (norm > 0.f) whitened /= norm;
    similarity.noalias() = style->whitened_unit_tokens.transpose() * whitened;
    Eigen::Index best = 0;
    similarity.maxCoeff(&best);  // the first maximum: ties take the lowest
    out = style->bank->tokens().col(best);
  }
};

TokenTransfer::TokenTransfer(std::unique_ptr<State> state)
    : state_(std::move(state)) {}
TokenTransfer::TokenTransfer(TokenTransfer&&) noexcept = default;
TokenTransfer& TokenTransfer::operator=(TokenTransfer&&) noexcept = default;
TokenTransfer::~TokenTransfer() = default;

absl::Status CheckTransferArguments(const model::Model* model,
                                    const Style* style, int lookahead_tokens,
                                    absl::string_view who) {
  if (model == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(who, ": no model"));
  }
  if (style == nullptr || style->bank == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(who, ": no style bank"));
  }
  if (style->model_id != model->id() ||
      style->bank->model_id() != model->id()) {
    return absl::FailedPreconditionError(
        absl::StrCat(who, ": the style was built with model '", style->model_id,
                     "', this model is '", model->id(), "'"));
  }
  return CheckLookahead(lookahead_tokens, who);
}

absl::Status CheckLookahead(int64_t lookahead_tokens, absl::string_view who) {
  if (lookahead_tokens >= 0 && lookahead_tokens <= model::kMaxLookahead) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(
      absl::StrCat(who, ": lookahead ", lookahead_tokens,
                   " tokens outside [0, ", model::kMaxLookahead, "]"));
}

absl::Status CheckInputFps(double fps, absl::string_view who) {
  if (std::isfinite(fps) && fps >= kMinInputFps && fps <= kMaxInputFps) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(
      absl::StrFormat("%s: input fps %g is outside [%g, %g]", who, fps,
                      kMinInputFps, kMaxInputFps));
}

void BlendTokenStrength(float strength, const model::ConstVecRef& content,
                        model::VecRef out) {
  assert(content.size() == kTokenDim && out.size() == kTokenDim &&
         "BlendTokenStrength sizes");
  if (strength == 1.f) return;
  out = strength * out + (1.f - strength) * content;
}

absl::Status CheckStrength(float strength, absl::string_view who) {
  if (std::isfinite(strength) && strength >= 0.f && strength <= 1.f) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(
      absl::StrCat(who, ": strength ", strength, " is outside [0, 1]"));
}

absl::Status SwapClipTokens(const model::StyleTransformer& transformer,
                            const model::StyleBank& bank, Method method,
                            const model::ConstMatRef& tokens,
                            int lookahead_tokens, model::MatRef out,
                            model::Mat* weights) {
  if (method != Method::kSoft && method != Method::kHard) {
    return absl::InvalidArgumentError(
        absl::StrCat("swap: method ", std::string(MethodName(method)),
                     " has no swap (soft and hard only)"));
  }
  if (out.rows() != kTokenDim || out.cols() != tokens.cols()) {
    return absl::InvalidArgumentError(
        absl::StrCat("swap: output is ", out.rows(), " x ", out.cols(),
                     "; need ", kTokenDim, " x ", tokens.cols()));
  }
  model::Mat decoded(kTokenDim, tokens.cols());
  if (absl::Status s =
          transformer.EncodeDecode(tokens, 0, lookahead_tokens, bank, decoded);
      !s.ok()) {
    return s;
  }
  if (method == Method::kHard) {
    model::StyleTransformer::HardSwap(decoded, bank, out, weights);
  } else {
    model::StyleTransformer::SoftSwap(decoded, bank, out, weights);
  }
  return absl::OkStatus();
}

absl::StatusOr<TokenTransfer> TokenTransfer::Create(
    std::shared_ptr<const model::Model> model,
    std::shared_ptr<const Style> style, Method method, int lookahead_tokens,
    float strength) {
  if (absl::Status s = CheckTransferArguments(
          model.get(), style.get(), lookahead_tokens, "token transfer");
      !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckStrength(strength, "token transfer"); !s.ok()) {
    return s;
  }
  const int64_t m = style->bank->size();
  if (method == Method::kAdaIN || method == Method::kAvatarNet) {
    if (style->latent_mean.size() != kLatentDim ||
        style->latent_std.size() != kLatentDim ||
        style->whitened_unit_tokens.rows() != kTokenDim ||
        style->whitened_unit_tokens.cols() != m) {
      return absl::InvalidArgumentError(absl::StrCat(
          "token transfer: the style lacks the statistics of method ",
          std::string(MethodName(method)), " (latent_mean ",
          style->latent_mean.size(), ", latent_std ", style->latent_std.size(),
          ", whitened tokens ", style->whitened_unit_tokens.rows(), " x ",
          style->whitened_unit_tokens.cols(), "; expected ", kLatentDim, ", ",
          kLatentDim, ", ", kTokenDim, " x ", m, ")"));
    }
  }
  auto state = std::make_unique<State>(m);
  state->model = std::move(model);
  state->style = std::move(style);
  state->method = method;
  state->lookahead = lookahead_tokens;
  state->strength = strength;
  return TokenTransfer(std::move(state));
}

Method TokenTransfer::method() const { return state_->method; }
int TokenTransfer::lookahead_tokens() const { return state_->lookahead; }
float TokenTransfer::strength() const { return state_->strength; }

absl::Status TokenTransfer::Transfer(const model::ConstMatRef& window,
                                     int64_t window_first, int64_t token,
                                     TransferWorkspace& work, model::VecRef out,
                                     int64_t first_token) {
  if (window.rows() != kTokenDim || window.cols() < 1 ||
      out.size() != kTokenDim) {
    return absl::InvalidArgumentError(
        absl::StrCat("token transfer: window is ", window.rows(), " x ",
                     window.cols(), " and output ", out.size(), "; need ",
                     kTokenDim, " x K (K >= 1) and ", kTokenDim));
  }
  const int64_t window_last = window_first + window.cols() - 1;
  const model::TokenBand band = model::AttentionBand(token, state_->lookahead);
  const int64_t lo = std::max<int64_t>(band.first, first_token);
  if (window_first < 0 || token < window_first || token > window_last ||
      window_first > lo) {
    return absl::InvalidArgumentError(absl::StrCat(
        "token transfer: window of tokens [", window_first, ", ", window_last,
        "] does not cover token ", token, " and its band from ", lo));
  }
  const int64_t hi = std::min(band.last, window_last);
  State& st = *state_;
  const auto content = window.col(token - window_first);
  if (st.strength == 0.f) {  // the content's own latent; no method runs
    out = content;
    return absl::OkStatus();
  }
  switch (st.method) {
    case Method::kSoft:
    case Method::kHard:
      if (absl::Status s = st.TransformerToken(window, window_first, token, lo,
                                               hi, work, out);
          !s.ok()) {
        return s;
      }
      break;
    case Method::kAdaIN:
      st.BandStats(window.middleCols(lo - window_first, hi - lo + 1));
      st.AdaINToken(content, out);
      break;
    case Method::kAvatarNet:
      st.BandStats(window.middleCols(lo - window_first, hi - lo + 1));
      st.AvatarNetToken(content, out);
      break;
  }
  BlendTokenStrength(st.strength, content, out);
  return absl::OkStatus();
}

LowerSmoothing::LowerSmoothing(model::Geometry geometry) {
  if (geometry == model::Geometry::kCausal) {
    rate_ = static_cast<float>(
        1.0 - std::exp(-1.0 / (model::kModelFps * kLowerSmoothingSeconds)));
  }
}

void LowerSmoothing::Frame(absl::Span<float> lower) {
  assert(lower.size() == state_.size() && "LowerSmoothing::Frame size");
  if (rate_ >= 1.f) return;
  if (first_) {
    std::copy(lower.begin(), lower.end(), state_.begin());
    first_ = false;
    return;
  }
  for (size_t c = 0; c < state_.size(); ++c) {
    state_[c] += rate_ * (lower[c] - state_[c]);
    lower[c] = state_[c];
  }
}

UpperBlend::UpperBlend(const Style& style, Method method, float strength)
    : code_((method == Method::kSoft || method == Method::kHard) &&
                    style.code.has_value()
                ? &*style.code
                : nullptr),
      strength_(strength) {}

void UpperBlend::Frame(absl::Span<const float> content,
                       absl::Span<float> decoded) {
  if (code_ == nullptr) {
    model::StyleCode::Blend(content, strength_, decoded);
    return;
  }
  code_->Apply(content, strength_, state_, decoded);
}

}  // namespace gestyle::stylize
