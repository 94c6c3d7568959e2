// Per-token style transfer: the one definition of every method, shared by
// the offline pipeline and the stream session so that both compute the
// same thing.
//
// Content token n (absolute index from the start of the clip / stream) is
// transferred from the raw auto-encoder content tokens of its band
// model::AttentionBand(n, f) clamped to the tokens that exist:
//   soft / hard: TE of token n over the band (positions absolute, CLS when
//     model::AttendsCls(n)), TD against the style bank, soft or hard swap of
//     the raw style tokens (eq. 3-4, 19);
//   adain: every latent frame of token n is re-normalised
//     sigma_s * (z - mu_c) / sigma_c + mu_s, with mu_c / sigma_c the
//     per-channel mean / population std of the band's latent frames (the
//     first two latent frames of each band token plus the last two of the
//     band's last token) and mu_s / sigma_s the style clip's (eq. 17);
//   avatarnet: token n whitened per latent frame with the band statistics
//     above, normalised to unit length, matched by cosine to the style's
//     whitened unit tokens; the raw style token of the best match (eq. 18).
// Strength s in [0, 1] blends the result with the content token itself:
//   out = s * transferred + (1 - s) * content token n,
// so s = 0 gives the content's own latent and s = 1 the method as the paper
// defines it; UpperBlend then blends the decoded upper body with the
// content's own, so that s = 0 is the content itself.
// With f = omega and a clip of at most omega+1 tokens every band is the
// whole clip, which is eq. 17 / 18 as the paper writes them (token 0's band
// ends at token omega, so longer clips see band-limited statistics).
#ifndef GESTYLE_STYLIZE_TRANSFER_H_
#define GESTYLE_STYLIZE_TRANSFER_H_

#include <array>
#include <cstdint>
#include <memory>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "gestyle/model/layers.h"
#include "gestyle/model/model.h"
#include "gestyle/model/style_code.h"
#include "gestyle/model/transformer.h"
#include "gestyle/motion/representation.h"
#include "gestyle/stylize/style.h"

namespace gestyle::stylize {

// The ranges of a stylization's settings, each checked in one place: the
// stylizers here call these, and gestyle_wire calls them for the request
// fields (putting the field's name in its own message). Messages start
// with "<who>: ".

// InvalidArgument "<who>: lookahead F tokens outside [0, kMaxLookahead]"
// for a lookahead outside 0..model::kMaxLookahead (omega). 64-bit, so that
// a wire value is checked before it is narrowed.
absl::Status CheckLookahead(int64_t lookahead_tokens, absl::string_view who);

// The input rates a stream accepts, frames per second (StreamOptions's
// input_fps; StreamConfig.input_fps on the wire).
inline constexpr double kMinInputFps = 1;
inline constexpr double kMaxInputFps = 1000;
// InvalidArgument "<who>: input fps R is outside [1, 1000]" for a rate that
// is not finite or outside kMinInputFps..kMaxInputFps.
absl::Status CheckInputFps(double fps, absl::string_view who);

// The checks every stylizer (TokenTransfer, StylizeOffline, StreamSession)
// makes of its model, style and lookahead, in this order: InvalidArgument
// for a null model, a null style or one without a bank; FailedPrecondition
// when the style was built with another model (naming both); CheckLookahead.
absl::Status CheckTransferArguments(const model::Model* model,
                                    const Style* style, int lookahead_tokens,
                                    absl::string_view who);

// The service's default strength, chosen by the style-recognition judge and
// the error against the real styled takes (docs/RESULTS.md): with the style
// code, 0.7 is where the dataset-2 locomotion outputs are recognised as
// their target style (99 %) at 0.86x the unchanged content's error; 0.4 is
// recognised half as often.
inline constexpr float kDefaultStrength = 0.7f;

// The lookahead of a stream whose config leaves it out (proto3's 0), and so
// the default of both tools (`gestyle stylize`, `gestyle-client`): the
// lowest latency. model::kMaxLookahead gives the offline result.
inline constexpr int kDefaultLookahead = 0;

// InvalidArgument "<who>: strength S is outside [0, 1]" for a value outside
// [0, 1] or not finite.
absl::Status CheckStrength(float strength, absl::string_view who);

// The strength blend of a transferred token with the content's own token,
// the one definition for every method and both paths (TokenTransfer per
// token, the whole-clip swaps of StylizeOffline per column), so that a
// stream and the offline run round alike:
//   out = s * out + (1 - s) * content.
// s = 1 leaves `out` untouched (the method exactly); at s = 0 the callers
// run no method at all and take the content token. content, out: kTokenDim.
void BlendTokenStrength(float strength, const model::ConstVecRef& content,
                        model::VecRef out);

// The whole-clip path of the soft and hard swaps: TE over content tokens
// [0, N) with the band mask and `lookahead_tokens`, TD against `bank`, then
// the swap `method` names (eq. 4 for kSoft, eq. 19 for kHard). Equals
// TokenTransfer at strength 1 token by token, to GEMM rounding (<= ~1e-5).
// tokens: kTokenDim x N raw auto-encoder tokens. out: kTokenDim x N.
// weights (optional): M x N, column n the weights of the bank's tokens in
// output token n (one-hot for kHard). InvalidArgument for the baselines
// (they swap nothing: run TokenTransfer), an output of another shape, and
// the transformer's errors (model::StyleTransformer::EncodeDecode).
absl::Status SwapClipTokens(const model::StyleTransformer& transformer,
                            const model::StyleBank& bank, Method method,
                            const model::ConstMatRef& tokens,
                            int lookahead_tokens, model::MatRef out,
                            model::Mat* weights = nullptr);

// The last step of every method, per decoded frame in frame order: the
// decoded upper body blended with the content's own at the strength, with
// the style's code (model/style_code.h) for the soft and hard swaps when the
// style has one:
//   out = (1 - s) c + s (decoded [+ code(t)]),
// so s = 0 returns the content's upper body unchanged, not its
// reconstruction, and s runs smoothly to the full style. Holds the code's
// slow track of the content: one per stream or offline run, fed every
// content frame once, in order.
class UpperBlend {
 public:
  UpperBlend(const Style& style, Method method, float strength);
  // content: the content frame's representation; decoded: the decoder's
  // frame, overwritten. Both motion::kUpperChannels long.
  void Frame(absl::Span<const float> content, absl::Span<float> decoded);
  bool has_code() const { return code_ != nullptr; }

 private:
  const model::StyleCode* code_;  // the style's, or null
  float strength_;
  model::StyleCode::State state_;
};

// The legs of a causal (real-time) model, per decoded frame in frame order:
// its lower decoder reads no later latent and its latents switch token
// every two (tokens.h), so the legs it estimates jitter at the token rate
// (measured: foot skate 8 cm/s after the foot lock, against 0.3 for the
// paper's geometry, whose symmetric layers smooth them). A one-pole causal
// low-pass of the leg channels at the model rate, time constant
// kLowerSmoothingSeconds, reads no later frame either, so the stated latency
// holds; identity for the paper's geometry. One per stream or offline run.
inline constexpr double kLowerSmoothingSeconds = 0.2;
class LowerSmoothing {
 public:
  explicit LowerSmoothing(model::Geometry geometry);
  // lower: the lower decoder's frame (motion::kLowerChannels), smoothed in
  // place.
  void Frame(absl::Span<float> lower);
  void Reset() { first_ = true; }

 private:
  float rate_ = 1.f;  // 1: identity
  bool first_ = true;
  std::array<float, motion::kLowerChannels> state_{};
};

// The scratch of TokenTransfer's soft and hard swaps (the baselines need
// none): the transformer's per-token workspace, the band's keys and values,
// the encoded and decoded token. Nothing in it outlives a token's transfer.
// Owned by the caller, one per stream or offline run, and never used by two
// threads at once; sized at construction for style banks of up to
// `max_style_tokens` tokens, so that Transfer never allocates.
struct TransferWorkspace {
  explicit TransferWorkspace(int64_t max_style_tokens);
  model::TokenWorkspace ws;
  model::Mat keys, values;      // kTokenDim x kMaxBandTokens
  model::Vec encoded, decoded;  // kTokenDim
};

// Holds the state of one caller (one stream, or one offline run): the
// transformer's projections of the band's tokens. The soft and hard swaps
// work in the caller's TransferWorkspace. Not thread-safe; cheap to create.
class TokenTransfer {
 public:
  // CheckTransferArguments' and CheckStrength's errors; InvalidArgument when
  // a baseline's style lacks its statistics.
  static absl::StatusOr<TokenTransfer> Create(
      std::shared_ptr<const model::Model> model,
      std::shared_ptr<const Style> style, Method method, int lookahead_tokens,
      float strength = 1.0f);

  // window: raw content tokens, kTokenDim x K, column i = token
  // window_first + i; it must hold the band of `token` clamped to the tokens
  // from `first_token` on (a resumed stream's earlier tokens do not exist),
  // and may hold more. work: the caller's, for a bank as large as the
  // style's. out: kTokenDim, the transferred token. InvalidArgument when the
  // window does not cover the band, or (soft and hard) when `work` was sized
  // for a smaller bank.
  absl::Status Transfer(const model::ConstMatRef& window, int64_t window_first,
                        int64_t token, TransferWorkspace& work,
                        model::VecRef out, int64_t first_token = 0);

  Method method() const;
  int lookahead_tokens() const;
  float strength() const;

  TokenTransfer(TokenTransfer&&) noexcept;
  TokenTransfer& operator=(TokenTransfer&&) noexcept;
  ~TokenTransfer();

 private:
  struct State;
  explicit TokenTransfer(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

}  // namespace gestyle::stylize

#endif  // GESTYLE_STYLIZE_TRANSFER_H_
