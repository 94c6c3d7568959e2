// The style transformer (paper §3.4, eq. 2-4 and 19; DESIGN.md "Model" and
// "Streaming semantics"): an encoder TE with band-masked self-attention, a
// decoder TD with cross-attention from content to style, and the soft (or
// hard) token swapper.
//
// Every block is single-head pre-LN with dg = 64 and one LayerNorm whose
// parameters serve both of its normalisations:
//   x1 = x + Wo Attn(LN(x)),  out = x1 + W2 GeLU(W1 LN(x1) + b1) + b2,
// attention softmax(Q K^T / 8) V with Q, K, V = W{q,k,v} h + b{q,k,v}.
//
// Positions. TE's input sequence is [CLS, g_0, g_1, ...]: CLS sits at
// sequence position 0 and content token n (its absolute index from the start
// of the clip or stream) at position n + 1. The sinusoidal encoding
// pe[p][2i] = sin(p / 10000^(2i/64)), pe[p][2i+1] = cos(same), computed in
// double and cast to float, is added to every element, CLS included.
//
// Mask. Token n attends tokens m with |m - n| <= kOmega and m - n <= f, where
// f in [0, kOmega] is the future limit (f = kOmega: the plain band), and the
// CLS token iff n + 1 <= kOmega (position 0 is within the band). The CLS row
// itself attends every position. TE's output for token n is therefore a
// function of tokens [n - kOmega, n + f] and of n alone, which is what makes
// streaming exact with bounded memory (AttendToken / EncodeToken below).
//
// TD: queries from LN(c) for c = TE(content), keys and values from LN(TE(gs))
// (same LN parameters), no mask, residual on c. CLS outputs never enter TD.
// Swaps, two operations on TD's output d: the soft swap (eq. 4) weighs the
// style tokens by w = softmax(d . TE(gs)^T) (raw dot product) and returns
// gs w, a blend of the raw auto-encoder style tokens; the hard swap (eq. 19)
// returns the arg-max style token instead (ties: the lowest index). Which
// one a request runs is the caller's choice (stylize::Method).
#ifndef GESTYLE_MODEL_TRANSFORMER_H_
#define GESTYLE_MODEL_TRANSFORMER_H_

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gestyle/model/config.h"
#include "gestyle/model/layers.h"

namespace gestyle::model {

using VecRef = Eigen::Ref<Vec>;
using ConstVecRef = Eigen::Ref<const Vec>;

// Sequence position of content token n (CLS is at position 0).
constexpr int64_t TokenPosition(int64_t token_index) { return token_index + 1; }

// Whether content token n attends the CLS token.
constexpr bool AttendsCls(int64_t token_index) {
  return TokenPosition(token_index) <= kOmega;
}

// Content tokens attended by token n under future limit f, inclusive, before
// clipping to the tokens that exist: [n - kOmega, n + min(f, kOmega)].
struct TokenBand {
  int64_t first;
  int64_t last;
};
constexpr TokenBand AttentionBand(int64_t token_index, int future_limit) {
  const int f = future_limit < kOmega ? future_limit : kOmega;
  return {token_index - kOmega, token_index + f};
}
inline constexpr int kMaxBandTokens = 2 * kOmega + 1;

// The sin and cos of a T / d_i for one block of kPositionTablePositions
// positions (a = position / T): PositionEncoding past its table builds them
// once per block and then reads them at every position of the block. The
// caller owns one per sequence it walks (a stream's TokenWorkspace, one
// Forward's local), so no state is shared between callers or threads.
inline constexpr int64_t kPositionTablePositions = 4096;
struct PositionBlock {
  int64_t a = -1;                           // none yet
  std::array<double, kTokenDim> sin_cos{};  // sin, cos of a T / d_i
};

// Writes the kTokenDim-element sinusoidal encoding of sequence position
// `position` (>= 0) to `out`. Past the first kPositionTablePositions
// positions (about 9 minutes at 60 fps) it works in `block`, which keeps
// the encoding of the block's start for the positions after it; the result
// does not depend on what `block` held. Never allocates.
void PositionEncoding(int64_t position, PositionBlock& block, VecRef out);
// The same with a block of its own (one-off positions).
void PositionEncoding(int64_t position, VecRef out);

// Parameters of one transformer block; module paths <prefix>.norm,
// <prefix>.attn.{q,k,v,out}, <prefix>.mlp.{0,2}.
struct BlockParams {
  LayerNorm norm{kTokenDim};
  Linear q{kTokenDim, kTokenDim};
  Linear k{kTokenDim, kTokenDim};
  Linear v{kTokenDim, kTokenDim};
  Linear out{kTokenDim, kTokenDim};
  Linear mlp0{kTokenDim, kTokenDim};
  Linear mlp2{kTokenDim, kTokenDim};

  int64_t ParameterCount() const;
};

class StyleBank;

// Scratch of the per-token paths (EncodeToken, AttendToken, ProjectToken,
// DecodeToken, SoftSwapToken, HardSwapToken), sized at construction so that
// they never allocate. `max_style_tokens` bounds the banks DecodeToken and
// the token swaps accept with it. Owned by the caller, one per stream (it
// also keeps ProjectToken's PositionBlock), never shared between threads.
class TokenWorkspace {
 public:
  explicit TokenWorkspace(int64_t max_style_tokens = 0);
  int64_t max_style_tokens() const { return style_scores_.size(); }

 private:
  friend class StyleEncoder;
  friend class StyleDecoder;
  friend class StyleTransformer;
  Vec h_, q_, ctx_, y_, m_;        // kTokenDim each
  Vec scores_;                     // kMaxBandTokens + 1 (CLS)
  Mat x_band_, k_band_, v_band_;   // kTokenDim x kMaxBandTokens
  Vec style_scores_, similarity_;  // max_style_tokens each
  PositionBlock position_;         // ProjectToken's PositionEncoding
};

// TE. Immutable; the CLS token's own projections are precomputed.
class StyleEncoder {
 public:
  StyleEncoder();  // zero weights, identity LayerNorm
  StyleEncoder(BlockParams block, Vec cls);

  const BlockParams& block() const { return block_; }
  const Vec& cls() const { return cls_; }
  int64_t ParameterCount() const {
    return block_.ParameterCount() + cls_.size();
  }

  // Whole sequence (offline). tokens: kTokenDim x N, column i is the token of
  // absolute index first_index + i; tokens outside the block do not exist.
  // out: kTokenDim x N. cls_out (optional): the CLS output, which attends CLS
  // and all N tokens (a clip summary; meaningful for whole clips).
  // Preconditions: N >= 1, first_index >= 0, 0 <= future_limit <= kOmega.
  void Forward(const ConstMatRef& tokens, int64_t first_index, int future_limit,
               MatRef out, Vec* cls_out) const;
  Mat Forward(const ConstMatRef& tokens, int64_t first_index,
              int future_limit) const;

  // --- Per-token (streaming) paths; none allocates.

  // Cacheable state of content token n = token_index (>= 0): x = g +
  // PE(n + 1), and the attention key and value of LN(x). Every query that
  // attends this token reuses them, so a stream projects each token once
  // and keeps the states of the last 2 kOmega + 1 tokens.
  void ProjectToken(const ConstVecRef& token, int64_t token_index, VecRef x,
                    VecRef key, VecRef value, TokenWorkspace* ws) const;

  // TE output of the token whose ProjectToken state is `x`, given the keys
  // and values (columns, in any order) of exactly the existing tokens of its
  // band AttentionBand(n, f), itself included; include_cls = AttendsCls(n).
  // InvalidArgument unless 1 <= keys.cols() == values.cols() <=
  // kMaxBandTokens and all sizes are kTokenDim.
  absl::Status AttendToken(const ConstVecRef& x, const ConstMatRef& keys,
                           const ConstMatRef& values, bool include_cls,
                           VecRef out, TokenWorkspace* ws) const;

  // TE output of token `query_index` from a window of raw tokens: column j
  // of `window` is the token of absolute index window_first + j. Tokens of
  // the band that lie outside the window are taken not to exist (the window
  // must reach the clip's or stream's ends, or cover the band). Equals
  // Forward() on the whole sequence (to GEMM rounding, <= ~1e-6). Projects
  // every band token on each call (~40 token projections); a stream should
  // cache ProjectToken states and call AttendToken instead. InvalidArgument
  // when the query is not in the window, window_first < 0 or future_limit is
  // outside [0, kOmega].
  absl::Status EncodeToken(const ConstMatRef& window, int64_t window_first,
                           int64_t query_index, int future_limit, VecRef out,
                           TokenWorkspace* ws) const;

 private:
  // Softmax attention of query q over `keys` (and CLS when include_cls):
  // ctx = sum_m p_m v_m. Both paths run exactly this code per token.
  void AttentionContext(const ConstVecRef& q, const ConstMatRef& keys,
                        const ConstMatRef& values, bool include_cls,
                        VecRef scores, VecRef ctx) const;

  BlockParams block_;
  Vec cls_;
  Vec cls_x_;      // cls + PE(0)
  Vec cls_query_;  // Wq LN(cls_x) + bq
  Vec cls_key_;
  Vec cls_value_;
};

// TD. Immutable.
class StyleDecoder {
 public:
  StyleDecoder();
  explicit StyleDecoder(BlockParams block);

  const BlockParams& block() const { return block_; }
  int64_t ParameterCount() const { return block_.ParameterCount(); }

  // Keys and values of the style tokens' encodings E = TE(gs) (kTokenDim x
  // M): Wk LN(E) + bk and Wv LN(E) + bv.
  void StyleKeysValues(const ConstMatRef& style_encoded, MatRef keys,
                       MatRef values) const;

  // content_encoded: kTokenDim x N (TE outputs, CLS excluded), attending
  // the bank's keys and values. out: kTokenDim x N; must not alias the
  // inputs.
  void Forward(const ConstMatRef& content_encoded, const StyleBank& bank,
               MatRef out) const;
  // The same against any keys and values (kTokenDim x M each), the keys
  // given transposed (M x kTokenDim, PackedMatrix::OfTranspose).
  void Forward(const ConstMatRef& content_encoded,
               const PackedMatrix& keys_transposed, const ConstMatRef& values,
               MatRef out) const;

 private:
  friend class StyleTransformer;
  // One column; ws->style_scores_ must hold bank.size() elements.
  void DecodeToken(const ConstVecRef& content_encoded, const StyleBank& bank,
                   VecRef out, TokenWorkspace* ws) const;

  BlockParams block_;
};

// TE + TD + the two swappers.
class StyleTransformer {
 public:
  StyleTransformer() = default;
  StyleTransformer(StyleEncoder encoder, StyleDecoder decoder);

  const StyleEncoder& encoder() const { return encoder_; }
  const StyleDecoder& decoder() const { return decoder_; }
  int64_t ParameterCount() const {
    return encoder_.ParameterCount() + decoder_.ParameterCount();
  }

  // --- Whole sequence (offline).

  // TD(TE(content), TE(gs)) of content tokens [first_index, first_index + N)
  // (content_tokens: kTokenDim x N, raw auto-encoder tokens; TE with the
  // band mask and `future_limit`): what a swap compares with the bank.
  // decoded: kTokenDim x N. InvalidArgument on shape mismatch, an empty
  // input, first_index < 0 or future_limit outside [0, kOmega].
  absl::Status EncodeDecode(const ConstMatRef& content_tokens,
                            int64_t first_index, int future_limit,
                            const StyleBank& bank, MatRef decoded) const;

  // Swaps of EncodeDecode's output against the same bank. decoded, out:
  // kTokenDim x N; out must not alias decoded. weights (optional): M x N,
  // column n the weights of the style tokens in output token n (one-hot for
  // the hard swap).
  // Soft (eq. 4): out = gs softmax(TE(gs)^T decoded), column by column.
  static void SoftSwap(const ConstMatRef& decoded, const StyleBank& bank,
                       MatRef out, Mat* weights = nullptr);
  // Hard (eq. 19): out column n = the style token of the largest score.
  static void HardSwap(const ConstMatRef& decoded, const StyleBank& bank,
                       MatRef out, Mat* weights = nullptr);

  // --- Per token (streaming); none allocates.

  // TD output for one TE output (EncodeToken / AttendToken result).
  // InvalidArgument when the bank holds more tokens than
  // ws->max_style_tokens() or a vector does not have kTokenDim elements.
  absl::Status DecodeToken(const ConstVecRef& content_encoded,
                           const StyleBank& bank, VecRef decoded,
                           TokenWorkspace* ws) const;

  // SoftSwap / HardSwap of one DecodeToken output (the whole-sequence swap
  // to GEMM rounding). The errors of DecodeToken.
  static absl::Status SoftSwapToken(const ConstVecRef& decoded,
                                    const StyleBank& bank, VecRef out,
                                    TokenWorkspace* ws);
  static absl::Status HardSwapToken(const ConstVecRef& decoded,
                                    const StyleBank& bank, VecRef out,
                                    TokenWorkspace* ws);

 private:
  StyleEncoder encoder_;
  StyleDecoder decoder_;
};

// Everything derivable from a style clip once (DESIGN.md "Streaming
// semantics"): its tokens gs, TE(gs) (full band f = kOmega, positions from
// 0), TD's keys and values of LN(TE(gs)), and the CLS output. Immutable and
// shared read-only between streams.
class StyleBank {
 public:
  // style_tokens: kTokenDim x M raw auto-encoder tokens of one clip, M >= 1.
  // InvalidArgument when empty, of the wrong height or not finite.
  static absl::StatusOr<std::shared_ptr<const StyleBank>> Build(
      const StyleTransformer& transformer, const ConstMatRef& style_tokens,
      std::string model_id);
  // A style library: each clip's tokens are encoded by TE on their own
  // (positions from 0, full band) and the bank is their union, columns in
  // the order given; the CLS output is the mean of the clips' CLS outputs.
  // One clip is Build(transformer, clip, model_id) exactly.
  // InvalidArgument for no clips or as above for any clip (naming it).
  static absl::StatusOr<std::shared_ptr<const StyleBank>> Build(
      const StyleTransformer& transformer, const std::vector<Mat>& clip_tokens,
      std::string model_id);

  const std::string& model_id() const { return model_id_; }
  int64_t size() const { return tokens_.cols(); }  // M
  const Mat& tokens() const { return tokens_; }    // gs, kTokenDim x M
  const Mat& encoded() const { return encoded_; }  // TE(gs), kTokenDim x M
  const Mat& keys() const { return keys_; }        // kTokenDim x M
  const Mat& values() const { return values_; }    // kTokenDim x M
  const Vec& cls() const { return cls_; }          // CLS output of TE
  // keys()^T and encoded()^T (M x kTokenDim) for the product kernel: the
  // attention scores and the swap similarities of TD.
  const PackedMatrix& keys_transposed() const { return keys_t_; }
  const PackedMatrix& encoded_transposed() const { return encoded_t_; }

  StyleBank(const StyleBank&) = delete;
  StyleBank& operator=(const StyleBank&) = delete;

 private:
  StyleBank() = default;
  std::string model_id_;
  Mat tokens_, encoded_, keys_, values_;
  PackedMatrix keys_t_, encoded_t_;
  Vec cls_;
};

}  // namespace gestyle::model

#endif  // GESTYLE_MODEL_TRANSFORMER_H_
