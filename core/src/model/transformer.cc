#include "gestyle/model/transformer.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace gestyle::model {
namespace {

// Columns per batch in the whole-sequence decoder and swapper: bounds the
// M x batch score matrices whatever the clip length, and keeps them in cache.
constexpr Eigen::Index kBatch = 256;

// 10000^(2i/64) for i = 0..31, in double.
const std::array<double, kTokenDim / 2>& PositionDivisors() {
  static const std::array<double, kTokenDim / 2> divisors = [] {
    std::array<double, kTokenDim / 2> d{};
    for (int i = 0; i < kTokenDim / 2; ++i) {
      d[i] = std::pow(10000.0, (2.0 * i) / static_cast<double>(kTokenDim));
    }
    return d;
  }();
  return divisors;
}

// Softmax over the first n entries of `s`, in place.
void SoftmaxInPlace(VecRef s) {
  auto a = s.array();
  const float m = a.maxCoeff();
  a = (a - m).exp();
  a *= 1.f / a.sum();
}

Eigen::Index ArgMax(const ConstVecRef& s) {
  Eigen::Index best = 0;
  s.maxCoeff(&best);  // first maximum
  return best;
}

bool AllFinite(const ConstMatRef& m) { return m.allFinite(); }

}  // namespace

namespace {

// sin and cos of position / 10000^(2i/64), interleaved.
void ComputePositionEncodingDouble(int64_t position,
                                   std::array<double, kTokenDim>& out) {
  const auto& div = PositionDivisors();
  const double p = static_cast<double>(position);
  for (int i = 0; i < kTokenDim / 2; ++i) {
    const double angle = p / div[i];
    out[2 * i] = std::sin(angle);
    out[2 * i + 1] = std::cos(angle);
  }
}

void ComputePositionEncoding(int64_t position, VecRef out) {
  std::array<double, kTokenDim> e;
  ComputePositionEncodingDouble(position, e);
  for (int i = 0; i < kTokenDim; ++i) out[i] = static_cast<float>(e[i]);
}

// The encodings of the first positions (about 9 minutes of motion at 60
// fps), computed once per process: 64 double sin/cos per token would
// otherwise cost about as much as the token's attention.
constexpr int64_t kTablePositions = kPositionTablePositions;

const Mat& PositionTable() {
  static const Mat table = [] {
    Mat t(kTokenDim, kTablePositions);
    for (int64_t p = 0; p < kTablePositions; ++p) {
      ComputePositionEncoding(p, t.col(p));
    }
    return t;
  }();
  return table;
}

}  // namespace

// Past the table (a stream of more than 9 minutes), position p = a T + b
// with b < T: sin and cos of the angle sums from those of a T / d, computed
// once per block of T positions into the caller's `block`, and the table's
// of b / d. The result differs from the direct sin / cos by about a float
// rounding; offline and streaming both come here, so they agree.
void PositionEncoding(int64_t position, PositionBlock& block, VecRef out) {
  assert(out.size() == kTokenDim && position >= 0 && "PositionEncoding");
  const Mat& table = PositionTable();
  if (position < kTablePositions) {
    out = table.col(position);
    return;
  }
  const int64_t a = position / kTablePositions;
  const int64_t b = position % kTablePositions;
  if (block.a != a) {
    ComputePositionEncodingDouble(a * kTablePositions, block.sin_cos);
    block.a = a;
  }
  const auto tb = table.col(b);
  for (int i = 0; i < kTokenDim / 2; ++i) {
    const double sa = block.sin_cos[2 * i];
    const double ca = block.sin_cos[2 * i + 1];
    const double sb = tb[2 * i];
    const double cb = tb[2 * i + 1];
    out[2 * i] = static_cast<float>(sa * cb + ca * sb);
    out[2 * i + 1] = static_cast<float>(ca * cb - sa * sb);
  }
}

void PositionEncoding(int64_t position, VecRef out) {
  PositionBlock block;
  PositionEncoding(position, block, out);
}

int64_t BlockParams::ParameterCount() const {
  return norm.ParameterCount() + q.ParameterCount() + k.ParameterCount() +
         v.ParameterCount() + out.ParameterCount() + mlp0.ParameterCount() +
         mlp2.ParameterCount();
}

TokenWorkspace::TokenWorkspace(int64_t max_style_tokens)
    : h_(kTokenDim),
      q_(kTokenDim),
      ctx_(kTokenDim),
      y_(kTokenDim),
      m_(kTokenDim),
      scores_(kMaxBandTokens + 1),
      x_band_(kTokenDim, kMaxBandTokens),
      k_band_(kTokenDim, kMaxBandTokens),
      v_band_(kTokenDim, kMaxBandTokens),
      style_scores_(std::max<int64_t>(max_style_tokens, 0)),
      similarity_(std::max<int64_t>(max_style_tokens, 0)) {}

// ------------------------------------------------------------ StyleEncoder

StyleEncoder::StyleEncoder()
    : StyleEncoder(BlockParams{}, Vec::Zero(kTokenDim)) {}

StyleEncoder::StyleEncoder(BlockParams block, Vec cls)
    : block_(std::move(block)), cls_(std::move(cls)) {
  assert(cls_.size() == kTokenDim && "CLS token size");
  cls_x_.resize(kTokenDim);
  PositionEncoding(0, cls_x_);
  cls_x_ += cls_;
  Vec h(kTokenDim);
  block_.norm.Forward(cls_x_, h);
  cls_query_.resize(kTokenDim);
  cls_key_.resize(kTokenDim);
  cls_value_.resize(kTokenDim);
  block_.q.Forward(h, cls_query_);
  block_.k.Forward(h, cls_key_);
  block_.v.Forward(h, cls_value_);
}

void StyleEncoder::AttentionContext(const ConstVecRef& q,
                                    const ConstMatRef& keys,
                                    const ConstMatRef& values, bool include_cls,
                                    VecRef scores, VecRef ctx) const {
  const Eigen::Index n = keys.cols();
  const Eigen::Index total = n + (include_cls ? 1 : 0);
  assert(total >= 1 && scores.size() >= total && "attention scores buffer");
  auto s = scores.head(total);
  s.head(n).noalias() = keys.transpose() * q;
  if (include_cls) s[n] = cls_key_.dot(q);
  s *= kAttentionScale;
  SoftmaxInPlace(s);
  ctx.noalias() = values * s.head(n);
  if (include_cls) ctx += s[n] * cls_value_;
}

void StyleEncoder::Forward(const ConstMatRef& tokens, int64_t first_index,
                           int future_limit, MatRef out, Vec* cls_out) const {
  const Eigen::Index n = tokens.cols();
  assert(tokens.rows() == kTokenDim && n >= 1 && "StyleEncoder input shape");
  assert(out.rows() == kTokenDim && out.cols() == n &&
         "StyleEncoder output shape");
  assert(first_index >= 0 && future_limit >= 0 && future_limit <= kOmega &&
         "StyleEncoder positions");
  Mat x(kTokenDim, n), h(kTokenDim, n), q(kTokenDim, n), k(kTokenDim, n),
      v(kTokenDim, n), ctx(kTokenDim, n);
  PositionBlock position_block;  // consecutive positions: one block at a time
  for (Eigen::Index i = 0; i < n; ++i) {
    PositionEncoding(TokenPosition(first_index + i), position_block, x.col(i));
  }
  x += tokens;
  block_.norm.Forward(x, h);
  block_.q.Forward(h, q);
  block_.k.Forward(h, k);
  block_.v.Forward(h, v);

  Vec scores(kMaxBandTokens + 1);
  const int64_t last_index = first_index + n - 1;
  for (Eigen::Index i = 0; i < n; ++i) {
    const int64_t index = first_index + i;
    const TokenBand band = AttentionBand(index, future_limit);
    const Eigen::Index lo = std::max(band.first, first_index) - first_index;
    const Eigen::Index hi = std::min(band.last, last_index) - first_index;
    AttentionContext(q.col(i), k.middleCols(lo, hi - lo + 1),
                     v.middleCols(lo, hi - lo + 1), AttendsCls(index), scores,
                     ctx.col(i));
  }
  out = x;
  block_.out.ForwardAccumulate(ctx, out);
  block_.norm.Forward(out, h);
  block_.mlp0.Forward(h, q);  // q reused as the MLP hidden layer
  GeluInPlace(q);
  block_.mlp2.ForwardAccumulate(q, out);

  if (cls_out != nullptr) {
    // The CLS row attends CLS and every token.
    Vec all_scores(n + 1), cls_ctx(kTokenDim), y(kTokenDim), hy(kTokenDim),
        m(kTokenDim);
    AttentionContext(cls_query_, k, v, /*include_cls=*/true, all_scores,
                     cls_ctx);
    y = cls_x_;
    block_.out.ForwardAccumulate(cls_ctx, y);
    block_.norm.Forward(y, hy);
    block_.mlp0.Forward(hy, m);
    GeluInPlace(m);
    block_.mlp2.ForwardAccumulate(m, y);
    *cls_out = std::move(y);
  }
}

Mat StyleEncoder::Forward(const ConstMatRef& tokens, int64_t first_index,
                          int future_limit) const {
  Mat out(kTokenDim, tokens.cols());
  Forward(tokens, first_index, future_limit, out, nullptr);
  return out;
}

void StyleEncoder::ProjectToken(const ConstVecRef& token, int64_t token_index,
                                VecRef x, VecRef key, VecRef value,
                                TokenWorkspace* ws) const {
  assert(token.size() == kTokenDim && x.size() == kTokenDim &&
         key.size() == kTokenDim && value.size() == kTokenDim &&
         "ProjectToken sizes");
  PositionEncoding(TokenPosition(token_index), ws->position_, x);
  x += token;
  block_.norm.Forward(x, ws->h_);
  block_.k.Forward(ws->h_, key);
  block_.v.Forward(ws->h_, value);
}

absl::Status StyleEncoder::AttendToken(const ConstVecRef& x,
                                       const ConstMatRef& keys,
                                       const ConstMatRef& values,
                                       bool include_cls, VecRef out,
                                       TokenWorkspace* ws) const {
  if (x.size() != kTokenDim || out.size() != kTokenDim ||
      keys.rows() != kTokenDim || values.rows() != kTokenDim) {
    return absl::InvalidArgumentError(absl::StrCat(
        "AttendToken: token vectors must have ", kTokenDim, " elements"));
  }
  if (keys.cols() != values.cols() || keys.cols() < 1 ||
      keys.cols() > kMaxBandTokens) {
    return absl::InvalidArgumentError(absl::StrCat(
        "AttendToken: ", keys.cols(), " keys and ", values.cols(),
        " values; need the same count in [1, ", kMaxBandTokens, "]"));
  }
  block_.norm.Forward(x, ws->h_);
  block_.q.Forward(ws->h_, ws->q_);
  AttentionContext(ws->q_, keys, values, include_cls, ws->scores_, ws->ctx_);
  ws->y_ = x;
  block_.out.ForwardAccumulate(ws->ctx_, ws->y_);
  block_.norm.Forward(ws->y_, ws->h_);
  block_.mlp0.Forward(ws->h_, ws->m_);
  GeluInPlace(ws->m_);
  block_.mlp2.ForwardAccumulate(ws->m_, ws->y_);
  out = ws->y_;
  return absl::OkStatus();
}

absl::Status StyleEncoder::EncodeToken(const ConstMatRef& window,
                                       int64_t window_first,
                                       int64_t query_index, int future_limit,
                                       VecRef out, TokenWorkspace* ws) const {
  if (window.rows() != kTokenDim || out.size() != kTokenDim) {
    return absl::InvalidArgumentError(
        absl::StrCat("EncodeToken: tokens must have ", kTokenDim, " elements"));
  }
  if (future_limit < 0 || future_limit > kOmega) {
    return absl::InvalidArgumentError(
        absl::StrCat("EncodeToken: future limit ", future_limit,
                     " outside [0, ", kOmega, "]"));
  }
  const int64_t window_last = window_first + window.cols() - 1;
  if (window_first < 0 || query_index < window_first ||
      query_index > window_last) {
    return absl::InvalidArgumentError(absl::StrCat(
        "EncodeToken: query token ", query_index, " is not in the window [",
        window_first, ", ", window_last, "]"));
  }
  const TokenBand band = AttentionBand(query_index, future_limit);
  const int64_t lo = std::max(band.first, window_first);
  const int64_t hi = std::min(band.last, window_last);
  const Eigen::Index count = hi - lo + 1;
  for (int64_t t = lo; t <= hi; ++t) {
    const Eigen::Index j = t - lo;
    ProjectToken(window.col(t - window_first), t, ws->x_band_.col(j),
                 ws->k_band_.col(j), ws->v_band_.col(j), ws);
  }
  return AttendToken(ws->x_band_.col(query_index - lo),
                     ws->k_band_.leftCols(count), ws->v_band_.leftCols(count),
                     AttendsCls(query_index), out, ws);
}

// ------------------------------------------------------------ StyleDecoder

StyleDecoder::StyleDecoder() = default;

StyleDecoder::StyleDecoder(BlockParams block) : block_(std::move(block)) {}

void StyleDecoder::StyleKeysValues(const ConstMatRef& style_encoded,
                                   MatRef keys, MatRef values) const {
  Mat h(kTokenDim, style_encoded.cols());
  block_.norm.Forward(style_encoded, h);
  block_.k.Forward(h, keys);
  block_.v.Forward(h, values);
}

void StyleDecoder::Forward(const ConstMatRef& content_encoded,
                           const StyleBank& bank, MatRef out) const {
  Forward(content_encoded, bank.keys_transposed(), bank.values(), out);
}

void StyleDecoder::Forward(const ConstMatRef& content_encoded,
                           const PackedMatrix& keys_transposed,
                           const ConstMatRef& values, MatRef out) const {
  const Eigen::Index n = content_encoded.cols();
  const Eigen::Index m = keys_transposed.rows();
  assert(content_encoded.rows() == kTokenDim && out.rows() == kTokenDim &&
         out.cols() == n && keys_transposed.cols() == kTokenDim &&
         values.rows() == kTokenDim && values.cols() == m && m >= 1 &&
         "StyleDecoder shapes");
  const Eigen::Index batch = std::min(n, kBatch);
  Mat h(kTokenDim, batch), q(kTokenDim, batch), ctx(kTokenDim, batch),
      s(m, batch);
  for (Eigen::Index c0 = 0; c0 < n; c0 += batch) {
    const Eigen::Index b = std::min(batch, n - c0);
    const auto c = content_encoded.middleCols(c0, b);
    auto hb = h.leftCols(b);
    auto qb = q.leftCols(b);
    auto sb = s.leftCols(b);
    auto yb = out.middleCols(c0, b);
    block_.norm.Forward(c, hb);
    block_.q.Forward(hb, qb);
    MultiplyPacked(keys_transposed, qb, sb);
    sb *= kAttentionScale;
    SoftmaxColumnsInPlace(sb);
    MultiplyAligned(values, sb, ctx.leftCols(b));
    yb = c;
    block_.out.ForwardAccumulate(ctx.leftCols(b), yb);
    block_.norm.Forward(yb, hb);
    block_.mlp0.Forward(hb, qb);
    GeluInPlace(qb);
    block_.mlp2.ForwardAccumulate(qb, yb);
  }
}

void StyleDecoder::DecodeToken(const ConstVecRef& content_encoded,
                               const StyleBank& bank, VecRef out,
                               TokenWorkspace* ws) const {
  auto s = ws->style_scores_.head(bank.size());
  block_.norm.Forward(content_encoded, ws->h_);
  block_.q.Forward(ws->h_, ws->q_);
  MultiplyPacked(bank.keys_transposed(), ws->q_, s);
  s *= kAttentionScale;
  SoftmaxInPlace(s);
  MultiplyAligned(bank.values(), s, ws->ctx_);
  out = content_encoded;
  block_.out.ForwardAccumulate(ws->ctx_, out);
  block_.norm.Forward(out, ws->h_);
  block_.mlp0.Forward(ws->h_, ws->m_);
  GeluInPlace(ws->m_);
  block_.mlp2.ForwardAccumulate(ws->m_, out);
}

// -------------------------------------------------------- StyleTransformer

StyleTransformer::StyleTransformer(StyleEncoder encoder, StyleDecoder decoder)
    : encoder_(std::move(encoder)), decoder_(std::move(decoder)) {}

namespace {

// Calls f(c0, scores) for consecutive batches of the columns of `decoded`,
// scores = TE(gs)^T decoded.middleCols(c0, b) (M x b).
template <typename F>
void ForEachScoreBatch(const ConstMatRef& decoded, const StyleBank& bank,
                       F&& f) {
  const Eigen::Index n = decoded.cols();
  const Eigen::Index batch = std::min(n, kBatch);
  Mat s(bank.size(), batch);
  for (Eigen::Index c0 = 0; c0 < n; c0 += batch) {
    const Eigen::Index b = std::min(batch, n - c0);
    auto sb = s.leftCols(b);
    MultiplyPacked(bank.encoded_transposed(), decoded.middleCols(c0, b), sb);
    f(c0, sb);
  }
}

// The checks of the per-token TD and swaps.
absl::Status CheckTokenArguments(const ConstVecRef& in, const VecRef& out,
                                 const StyleBank& bank,
                                 const TokenWorkspace& ws,
                                 absl::string_view who) {
  if (bank.size() > ws.max_style_tokens()) {
    return absl::InvalidArgumentError(absl::StrCat(
        who, ": the style bank has ", bank.size(),
        " tokens but the workspace was sized for ", ws.max_style_tokens()));
  }
  if (in.size() != kTokenDim || out.size() != kTokenDim) {
    return absl::InvalidArgumentError(absl::StrCat(
        who, ": token vectors must have ", kTokenDim, " elements"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status StyleTransformer::EncodeDecode(const ConstMatRef& content_tokens,
                                            int64_t first_index,
                                            int future_limit,
                                            const StyleBank& bank,
                                            MatRef decoded) const {
  const Eigen::Index n = content_tokens.cols();
  if (content_tokens.rows() != kTokenDim || n < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("EncodeDecode: content tokens are ", content_tokens.rows(),
                     " x ", n, "; need ", kTokenDim, " x N with N >= 1"));
  }
  if (decoded.rows() != kTokenDim || decoded.cols() != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("EncodeDecode: output is ", decoded.rows(), " x ",
                     decoded.cols(), "; need ", kTokenDim, " x ", n));
  }
  if (first_index < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("EncodeDecode: negative first token index ", first_index));
  }
  if (future_limit < 0 || future_limit > kOmega) {
    return absl::InvalidArgumentError(
        absl::StrCat("EncodeDecode: future limit ", future_limit,
                     " outside [0, ", kOmega, "]"));
  }
  Mat encoded(kTokenDim, n);
  encoder_.Forward(content_tokens, first_index, future_limit, encoded, nullptr);
  decoder_.Forward(encoded, bank, decoded);
  return absl::OkStatus();
}

void StyleTransformer::SoftSwap(const ConstMatRef& decoded,
                                const StyleBank& bank, MatRef out,
                                Mat* weights) {
  assert(decoded.rows() == kTokenDim && out.rows() == kTokenDim &&
         out.cols() == decoded.cols() && "SoftSwap shapes");
  if (weights != nullptr) weights->setZero(bank.size(), decoded.cols());
  ForEachScoreBatch(decoded, bank, [&](Eigen::Index c0, auto& sb) {
    const Eigen::Index b = sb.cols();
    SoftmaxColumnsInPlace(sb);
    MultiplyAligned(bank.tokens(), sb, out.middleCols(c0, b));
    if (weights != nullptr) weights->middleCols(c0, b) = sb;
  });
}

void StyleTransformer::HardSwap(const ConstMatRef& decoded,
                                const StyleBank& bank, MatRef out,
                                Mat* weights) {
  assert(decoded.rows() == kTokenDim && out.rows() == kTokenDim &&
         out.cols() == decoded.cols() && "HardSwap shapes");
  if (weights != nullptr) weights->setZero(bank.size(), decoded.cols());
  ForEachScoreBatch(decoded, bank, [&](Eigen::Index c0, auto& sb) {
    for (Eigen::Index j = 0; j < sb.cols(); ++j) {
      const Eigen::Index best = ArgMax(sb.col(j));
      out.col(c0 + j) = bank.tokens().col(best);
      if (weights != nullptr) (*weights)(best, c0 + j) = 1.f;
    }
  });
}

absl::Status StyleTransformer::DecodeToken(const ConstVecRef& content_encoded,
                                           const StyleBank& bank,
                                           VecRef decoded,
                                           TokenWorkspace* ws) const {
  if (absl::Status s = CheckTokenArguments(content_encoded, decoded, bank, *ws,
                                           "DecodeToken");
      !s.ok()) {
    return s;
  }
  decoder_.DecodeToken(content_encoded, bank, decoded, ws);
  return absl::OkStatus();
}

absl::Status StyleTransformer::SoftSwapToken(const ConstVecRef& decoded,
                                             const StyleBank& bank, VecRef out,
                                             TokenWorkspace* ws) {
  if (absl::Status s =
          CheckTokenArguments(decoded, out, bank, *ws, "SoftSwapToken");
      !s.ok()) {
    return s;
  }
  auto sim = ws->similarity_.head(bank.size());
  MultiplyPacked(bank.encoded_transposed(), decoded, sim);
  SoftmaxInPlace(sim);
  MultiplyAligned(bank.tokens(), sim, out);
  return absl::OkStatus();
}

absl::Status StyleTransformer::HardSwapToken(const ConstVecRef& decoded,
                                             const StyleBank& bank, VecRef out,
                                             TokenWorkspace* ws) {
  if (absl::Status s =
          CheckTokenArguments(decoded, out, bank, *ws, "HardSwapToken");
      !s.ok()) {
    return s;
  }
  auto sim = ws->similarity_.head(bank.size());
  MultiplyPacked(bank.encoded_transposed(), decoded, sim);
  out = bank.tokens().col(ArgMax(sim));
  return absl::OkStatus();
}

// --------------------------------------------------------------- StyleBank

absl::StatusOr<std::shared_ptr<const StyleBank>> StyleBank::Build(
    const StyleTransformer& transformer, const ConstMatRef& style_tokens,
    std::string model_id) {
  return Build(transformer, std::vector<Mat>{Mat(style_tokens)},
               std::move(model_id));
}

absl::StatusOr<std::shared_ptr<const StyleBank>> StyleBank::Build(
    const StyleTransformer& transformer, const std::vector<Mat>& clip_tokens,
    std::string model_id) {
  if (clip_tokens.empty()) {
    return absl::InvalidArgumentError("style bank: no style clips");
  }
  Eigen::Index m = 0;
  for (size_t c = 0; c < clip_tokens.size(); ++c) {
    const Mat& tokens = clip_tokens[c];
    const std::string which =
        clip_tokens.size() == 1 ? "" : absl::StrCat(" of clip ", c);
    if (tokens.rows() != kTokenDim || tokens.cols() < 1) {
      return absl::InvalidArgumentError(absl::StrCat(
          "style bank: style tokens", which, " are ", tokens.rows(), " x ",
          tokens.cols(), "; need ", kTokenDim, " x M with M >= 1"));
    }
    if (!AllFinite(tokens)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "style bank: style tokens", which, " contain NaN or infinity"));
    }
    m += tokens.cols();
  }
  std::shared_ptr<StyleBank> bank(new StyleBank());
  bank->model_id_ = std::move(model_id);
  bank->tokens_.resize(kTokenDim, m);
  bank->encoded_.resize(kTokenDim, m);
  bank->cls_ = Vec::Zero(kTokenDim);
  Eigen::Index first = 0;
  Vec cls(kTokenDim);
  for (const Mat& tokens : clip_tokens) {
    const Eigen::Index n = tokens.cols();
    bank->tokens_.middleCols(first, n) = tokens;
    // Each clip on its own: its own positions from 0 and its own band, as
    // if it were the only style clip (DESIGN.md "Style bank").
    transformer.encoder().Forward(tokens, 0, kOmega,
                                  bank->encoded_.middleCols(first, n), &cls);
    bank->cls_ += cls;
    first += n;
  }
  if (clip_tokens.size() > 1) {
    bank->cls_ /= static_cast<float>(clip_tokens.size());
  }
  bank->keys_.resize(kTokenDim, m);
  bank->values_.resize(kTokenDim, m);
  transformer.decoder().StyleKeysValues(bank->encoded_, bank->keys_,
                                        bank->values_);
  bank->keys_t_ = PackedMatrix::OfTranspose(bank->keys_);
  bank->encoded_t_ = PackedMatrix::OfTranspose(bank->encoded_);
  return std::shared_ptr<const StyleBank>(std::move(bank));
}

}  // namespace gestyle::model
