// Offline stylization: a whole content clip through the model.
//
// Steps: resample to the model rate (unless IsModelRate(fps)); model
// representation (Hips yaw kept aside); encoder; tokens; per-token transfer
// by the chosen method with the band mask and future limit (transfer.h);
// cross-fade merge; upper and lower decoders; back to a full skeleton
// (motion::RepresentationDecoder onto the resampled content); resample to
// the input rate, the last pose held where the model-rate clip ends before
// the input's last frame. Then, per frame at the input rate, against the
// input frame itself, the anchoring of anchor.h: every translation and
// non-profile rotation from the content; the Hips turned about world up (in
// its parent's frame) to the content's yaw, which also removes any twist the
// decoded swing holds; the Hips height set so that the lowest profile foot
// joint is exactly as high as the content's.
//
// The output has the content's skeleton, frame count and fps.
//
// Baselines use band-limited content statistics so that every method
// streams exactly: for token n the content mean/std per latent channel are
// taken over the latents of content tokens n-omega..n+f (with f = omega and
// a clip of at most omega+1 tokens this is the whole clip, i.e. eq. 17/18 as
// written).
#ifndef GESTYLE_STYLIZE_PIPELINE_H_
#define GESTYLE_STYLIZE_PIPELINE_H_

#include "absl/status/statusor.h"
#include "gestyle/model/config.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/motion.h"
#include "gestyle/stylize/style.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle::stylize {

struct StylizeOptions {
  Method method = Method::kSoft;
  int lookahead_tokens = model::kMaxLookahead;  // f in 0..omega
  float strength = kDefaultStrength;            // 0..1, transfer.h
};

// Errors: InvalidArgument (messages start "content clip: ") when the content
// skeleton lacks a model joint (naming it), the clip is empty, shorter than
// model::kMinFrames at the model rate, has an invalid fps, frame arrays that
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
