// Offline stylization: a whole content clip through the model.
//
// Steps: resample to the model rate (unless IsModelRate(fps)); model
// representation (Hips yaw kept aside); edge padding (kEdgePaddingFrames
// copies of the first frame's representation before the clip, of the last's
// after it); encoder; tokens; the transfer of the content tokens (pipeline's
// kFirstContentToken); per-token transfer by the chosen method with the band
// mask and future limit (transfer.h); cross-fade merge; upper and lower
// decoders; the padding cropped; back to a full skeleton
// (motion::RepresentationDecoder onto the resampled content); resample to the
// input rate, the last pose held where the model-rate clip ends before the
// input's last frame. Then, per frame at the input rate, against the input
// frame itself, the anchoring of anchor.h: every translation and non-profile
// rotation from the content; the Hips turned about world up (in its parent's
// frame) to the content's yaw, which also removes any twist the decoded swing
// holds; the Hips height set so that the lowest profile foot joint is exactly
// as high as the content's; then the foot lock (foot_lock.h) holds the
// estimated feet where they touch the floor, frame by frame and causally.
// With LowerBody::kContent the Hips and legs are the content's instead.
//
// The output has the content's skeleton, frame count and fps. A clip
// shorter than a token (model::kMinFrames), down to one frame, is stylized
// like any other: the edge padding gives the model enough frames.
//
// Baselines use band-limited content statistics so that every method
// streams exactly: for token n the content mean/std per latent channel are
// taken over the latents of content tokens n-omega..n+f (with f = omega and
// a clip of at most omega+1 tokens this is the whole clip, i.e. eq. 17/18 as
// written).
#ifndef GESTYLE_STYLIZE_PIPELINE_H_
#define GESTYLE_STYLIZE_PIPELINE_H_

#include <algorithm>
#include <cstdint>

#include "absl/status/statusor.h"
#include "gestyle/model/config.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/motion.h"
#include "gestyle/motion/rig.h"
#include "gestyle/stylize/anchor.h"
#include "gestyle/stylize/style.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle::stylize {

// Frames of edge padding at the model rate: the model runs on the clip
// (or stream) extended by this many copies of its first model frame before
// it and of its last after it, and the padding is cropped from the output.
// The encoder's zero padding, its strided convolutions, the replicated end
// token and the decoder's zero padding distort the frames within about
// three latents (12 frames) of a sequence's ends, which showed as pops in
// the first and last output frames; with the padding they fall in frames
// that are dropped. A multiple of the token stride, so that token
// boundaries stay on the same frames and the streaming latency does not
// change.
inline constexpr int kEdgePaddingFrames = 24;
static_assert(kEdgePaddingFrames % model::kFramesPerTokenStride == 0);

// The padding is for the convolutions only; the style transfer sees the
// content tokens, [kFirstContentToken, LastContentToken] (those that start
// on a content frame), as the whole sequence: their positions and bands
// count from the first of them, as for an unpadded clip. Still-pose
// padding tokens in the attention bands pulled the last tokens' transfer
// away (more so the longer the padding), and a padding token's own transfer
// is whatever style token fits a still pose. Each token outside the range
// takes the transfer of the nearest content token instead, so the padding
// extends the transferred clip as it extends the clip.
//
// In the causal geometry the first content frame's latent is merged from
// the token before (tokens.h: the oldest covering one), so that token, which
// ends on content frames, is a content token too: otherwise it would take
// the first content token's transfer and make the stream's first frames
// wait for frame 12 + 8 f.
inline constexpr int64_t kFirstContentToken =
    kEdgePaddingFrames / model::kFramesPerTokenStride;
constexpr int64_t FirstContentToken(model::Geometry geometry) {
  return geometry == model::Geometry::kCausal ? kFirstContentToken - 1
                                              : kFirstContentToken;
}
// For a clip of `frames` model frames (>= 1).
constexpr int64_t LastContentToken(int64_t frames) {
  return (kEdgePaddingFrames + frames - 1) / model::kFramesPerTokenStride;
}
// The token whose transfer token n of the padded clip takes.
constexpr int64_t EdgeTokenSource(int64_t n, int64_t last_content_token,
                                  model::Geometry geometry) {
  return std::clamp(n, FirstContentToken(geometry), last_content_token);
}

struct StylizeOptions {
  Method method = Method::kSoft;
  int lookahead_tokens = model::kMaxLookahead;  // f in 0..omega
  float strength = kDefaultStrength;            // 0..1, transfer.h
  // The content's rig (motion/rig.h): detected by default. A clip on
  // another rig than the model's is retargeted onto the model skeleton and
  // the result back onto its own rig, units and axes.
  motion::RigOptions rig = {};
  // The Hips and legs: estimated by the model, or the content's own
  // (anchor.h).
  LowerBody lower_body = LowerBody::kEstimated;
  // The estimated feet held on the floor (foot_lock.h); false leaves the
  // lower decoder's legs as they are (the evaluation's comparison row).
  bool foot_lock = true;
  // Diagnostics (the evaluation's reconstruction row): the upper decoder's
  // frames as they are, without UpperBlend; at strength 0 that is the
  // auto-encoder's reconstruction of the content.
  bool raw_decoder_output = false;
};

// Errors: InvalidArgument (messages start "content clip: ") when the content
// skeleton fits no rig profile (DescribeRig: naming the missing joints) or
// its rig options are invalid, the clip is empty, has an
// invalid fps, frame arrays that
// do not match num_frames or a non-finite value (naming frame and joint);
// FailedPrecondition when the style was built with another model;
// InvalidArgument for a lookahead outside 0..omega or a style without a
// bank.
absl::StatusOr<motion::Motion> StylizeOffline(const model::Model& model,
                                              const Style& style,
                                              const motion::Motion& content,
                                              const StylizeOptions& options);

}  // namespace gestyle::stylize

#endif  // GESTYLE_STYLIZE_PIPELINE_H_
