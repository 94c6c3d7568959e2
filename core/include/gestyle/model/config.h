// Architecture sizes of the gestyle model (DESIGN.md "Model"; paper §3.2-3.4
// and Appendix A). Every shape the loader checks and every buffer the runtime
// sizes derives from these constants; nothing else in the model code spells a
// size.
//
// Layout used throughout the runtime: column-major Eigen float matrices of
// channels x time, so column t is frame t (or latent frame t, or token t) and
// one frame is contiguous in memory.
//
// Binding conventions (the offline pipeline, the streaming engine and the
// trainer rely on them):
// - Encoder: conv(39->64,k1,s1,p0)+GeLU, conv(64->32,k3,s2,p1)+GeLU,
//   conv(32->16,k3,s2,p1)+GeLU; convolutions exactly as torch.nn.Conv1d with
//   zero padding; exact (erf) GeLU. T frames give L = ceil(ceil(T/2)/2)
//   latent frames.
// - Decoders: Upsample x2 (torch linear, align_corners=False), conv k3 p1 +
//   GeLU, Upsample x2, conv k3 p1 + GeLU, conv k1 (no activation); 4L frames
//   out, cropped to T by Decode(latents, T).
// - Tokens: token n = latent frames 2n..2n+3 concatenated, n = 0..floor(L/2)-1
//   (paper eq. 1); frames past the end replicate the last latent frame.
// - Style transformer: one pre-LN block per encoder / decoder, single head,
//   scale 1/sqrt(64), band mask of half-width kOmega with a per-call future
//   limit f in [0, kOmega].
#ifndef GESTYLE_MODEL_CONFIG_H_
#define GESTYLE_MODEL_CONFIG_H_

#include <cstdint>

namespace gestyle::model {

// The time geometry of the convolutions and tokens. kCentered is the
// paper's (symmetric padding, linear upsampling, the tokens cross-faded):
// an output frame waits for 21 model frames at lookahead 0. kCausal (the
// real-time model) pads every convolution before its input only, upsamples
// from past latents only and takes each latent from the oldest token that
// holds it (tokens.h): an output frame waits for at most 4 model frames.
// The parameter shapes are the same; the model file says which (model.h).
enum class Geometry { kCentered, kCausal };

// Motion channels: 13 upper joints (Hips first) and 8 leg joints, 3 each.
inline constexpr int kInputChannels = 39;
inline constexpr int kUpperChannels = kInputChannels;
inline constexpr int kLowerChannels = 24;

// Auto-encoder.
inline constexpr int kLatentDim = 16;  // dz
inline constexpr int kEncoderChannels[3] = {64, 32, 16};
inline constexpr int kEncoderKernels[3] = {1, 3, 3};
inline constexpr int kEncoderStrides[3] = {1, 2, 2};
inline constexpr int kEncoderPadding[3] = {0, 1, 1};
// Hidden widths of the two conv k3 layers of each decoder; the final conv k1
// maps the last to kUpperChannels / kLowerChannels.
inline constexpr int kUpperDecoderChannels[2] = {32, 64};
inline constexpr int kLowerDecoderChannels[2] = {16, 32};
inline constexpr int kDecoderKernel = 3;
inline constexpr int kDecoderPadding = 1;

// Tokens.
inline constexpr int kTokenLatents = 4;                       // w
inline constexpr int kTokenStride = 2;                        // h
inline constexpr int kTokenDim = kTokenLatents * kLatentDim;  // dg = 64
static_assert(kTokenDim == 64);

// Style transformer.
inline constexpr int kOmega = 20;  // band half-width of the encoder mask
inline constexpr int kMaxLookahead = kOmega;      // largest future limit f
inline constexpr float kAttentionScale = 0.125f;  // 1 / sqrt(kTokenDim)
inline constexpr float kLayerNormEps = 1e-5f;     // torch.nn.LayerNorm default

// Time scales.
inline constexpr int kModelFps = 60;
inline constexpr int kFramesPerLatent = 4;
inline constexpr int kFramesPerTokenStride = kFramesPerLatent * kTokenStride;
inline constexpr int kFramesPerToken = kFramesPerLatent * kTokenLatents;  // 16
static_assert(kFramesPerTokenStride == 8);
// Shortest sequence the model itself runs on: one token's worth of frames
// (L >= 4, N >= 2). A style clip must hold that much; content clips and
// streams of any length from one frame pass, since the pipelines edge-pad
// them (stylize/pipeline.h).
inline constexpr int kMinFrames = kFramesPerToken;

// Parameter counts (paper §3: 23.7 K + 50.2 K, 296 KB as float32).
inline constexpr int64_t kAutoencoderParams = 23743;
inline constexpr int64_t kTransformerEncoderParams = 25152;  // with CLS
inline constexpr int64_t kTransformerDecoderParams = 25088;
inline constexpr int64_t kModelParams = 73983;
static_assert(kAutoencoderParams + kTransformerEncoderParams +
                  kTransformerDecoderParams ==
              kModelParams);

// Latent frames produced by the encoder for `frames` input frames.
constexpr int64_t LatentLength(int64_t frames) {
  const int64_t half = (frames + 1) / 2;
  return (half + 1) / 2;
}

// Gesture tokens of a latent sequence of `latents` frames (paper eq. 1).
constexpr int64_t TokenCount(int64_t latents) { return latents / kTokenStride; }

}  // namespace gestyle::model

#endif  // GESTYLE_MODEL_CONFIG_H_
