// The stream's latency (stream_session.h: ModelLatencyFrames,
// InputLatencyFrames), composed from the receptive fields of the model's
// layers and tokens; the session's buffers are sized by it
// (stream_session.cc).
#include <algorithm>
#include <cstdint>

#include "gestyle/model/autoencoder.h"
#include "gestyle/model/config.h"
#include "gestyle/model/streaming.h"
#include "gestyle/model/tokens.h"
#include "gestyle/motion/resample.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/stylize/style.h"

namespace gestyle::stylize {
namespace {

// Model frames of edge padding before and after the content (pipeline.h).
constexpr int64_t kEdgePadding = kEdgePaddingFrames;

// Last model input frame (of the edge-padded stream) that model output
// frame t needs, composed from the receptive fields of the layers
// (Encoder / Decoder::StackShapes; both decoders share their geometry) and
// of the tokens (tokens.h): decoded frame t reads merged latents up to the
// decoder stack's LastInput(t), merged latent m transferred tokens up to
// LastTokenOfLatent(m), transferred token n raw tokens up to n + f, raw
// token n latents up to LastLatentOfToken(n), latent l frames up to the
// encoder stack's LastInput(l), all in frames of the edge-padded stream.
int64_t ModelInputFor(int64_t t, int f, model::Geometry g) {
  const auto encoder = model::Encoder::StackShapes(g);
  const auto decoder = model::Decoder::UpperStackShapes(g);
  const int64_t merged = model::StackLastInput(decoder, t);
  const int64_t token = model::LastTokenOfLatent(merged, g) + f;
  return model::StackLastInput(encoder, model::LastLatentOfToken(token));
}
// The lag repeats every token stride of frames: ModelInputFor(t + 8) ==
// ModelInputFor(t) + 8, as every receptive field above is periodic in it,
// from the first token stride on (in the causal geometry the first token
// makes the first four latents, so frames 0..7 of the padded stream wait
// longer): content frame t is padded frame t + kEdgePadding, past it.
int64_t ModelLag(int64_t t, int f, model::Geometry g) {
  const int64_t padded = t % model::kFramesPerTokenStride + kEdgePadding;
  return ModelInputFor(padded, f, g) - padded;
}

// The latency functions below are pure arithmetic that the server and the CLI
// also call to state a latency (and have no error to return), so a lookahead
// outside 0..kMaxLookahead is taken as the nearest one. A session never has
// one: Create refuses it (CheckTransferArguments, i.e. CheckLookahead).
int ClampLookahead(int f) { return std::clamp(f, 0, model::kMaxLookahead); }

}  // namespace

int ModelLatencyFrames(int lookahead_tokens, model::Geometry geometry) {
  const int f = ClampLookahead(lookahead_tokens);
  int64_t worst = 0;
  for (int64_t t = 0; t < model::kFramesPerTokenStride; ++t) {
    worst = std::max(worst, ModelLag(t, f, geometry));
  }
  return static_cast<int>(worst);
}

// Latency in input frames at `fps` for lookahead f (motion::ResampledLatency
// over the model's lag).
int InputLatencyFrames(int lookahead_tokens, double fps, model::Geometry g) {
  const int f = ClampLookahead(lookahead_tokens);
  if (IsModelRate(fps)) return ModelLatencyFrames(f, g);
  return motion::ResampledLatency(
      [f, g](int64_t t) { return ModelLag(t, f, g); },
      model::kFramesPerTokenStride, model::kModelFps, fps);
}

}  // namespace gestyle::stylize
