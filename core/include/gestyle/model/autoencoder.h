// The convolutional motion auto-encoder (paper §3.2, Appendix A; DESIGN.md
// "Model"): an encoder of the 39 upper-body channels to dz = 16 latent
// channels at 1/4 of the frame rate, and two decoders of the same latents,
// to the upper body (39 channels) and to the lower body (24 channels).
//
// Shapes are column-major channels x time (config.h): frames 39 x T, latents
// 16 x L with L = LatentLength(T) = ceil(ceil(T/2)/2).
//
// Receptive fields (the streaming engine relies on them; tested):
// - Encoder: latent k depends on frames [4k-3, 4k+3] only. Encoding a window
//   of frames [4a, e) of a clip (e = 4b, or e = T at the clip's end) gives
//   latents a.., of which a+1.. are exactly the clip's latents (a.. when
//   a = 0): the window's zero padding at its start only reaches latent a.
// - Decoders: frames [4j, 4j+3] depend on latents [j-2, j+2] only. Decoding a
//   window of latents [a, b) of a clip gives frames [4a, 4b), of which the
//   frames of latents a+2 .. b-3 are exactly the clip's (from a when a = 0, up
//   to b-1 when b = L): the window's edge effects reach two latents in.
// The causal geometry (config.h) reads no later frame: latent k depends on
// frames [4k-6, 4k], decoded frames [4j, 4j+3] on latents [j-3, j] (the
// windowing above holds with the margins of these fields).
// "Exactly" means the same arithmetic; results can still differ in the last
// float bit when a GEMM of a different width is blocked differently.
#ifndef GESTYLE_MODEL_AUTOENCODER_H_
#define GESTYLE_MODEL_AUTOENCODER_H_

#include <array>
#include <cstdint>

#include "gestyle/model/config.h"
#include "gestyle/model/layers.h"

namespace gestyle::model {

// The encoder: conv k1 + GeLU, conv k3 s2 + GeLU, conv k3 s2 + GeLU.
class Encoder {
 public:
  static constexpr int kStackLayers = 3;

  explicit Encoder(Geometry geometry = Geometry::kCentered);

  Geometry geometry() const { return geometry_; }

  // frames: kInputChannels x T, T >= 1. Returns kLatentDim x LatentLength(T).
  Mat Forward(const ConstMatRef& frames) const;

  // The layers in order (all convolutions), for the offline and the
  // streaming pass (layers.h, streaming.h). The views point into this
  // encoder.
  std::array<Layer, kStackLayers> stack() const;
  // Their geometry alone (no weights needed: latency bounds).
  static constexpr std::array<LayerShape, kStackLayers> StackShapes(
      Geometry geometry) {
    std::array<LayerShape, kStackLayers> s{};
    int in = kInputChannels;
    for (int i = 0; i < kStackLayers; ++i) {
      s[i] = geometry == Geometry::kCausal
                 ? LayerShape::CausalConv(in, kEncoderChannels[i],
                                          kEncoderKernels[i],
                                          kEncoderStrides[i], Activation::kGelu)
                 : LayerShape::Conv(in, kEncoderChannels[i], kEncoderKernels[i],
                                    kEncoderStrides[i], kEncoderPadding[i],
                                    Activation::kGelu);
      in = kEncoderChannels[i];
    }
    return s;
  }

  // Convolutions in module order: ae.encoder.{0,1,2}.
  const Conv1d& layer(int i) const { return layers_[i]; }
  Conv1d& mutable_layer(int i) { return layers_[i]; }

  int64_t ParameterCount() const;

 private:
  Geometry geometry_;
  std::array<Conv1d, 3> layers_;
};

// Upsample x2, conv k3 + GeLU, upsample x2, conv k3 + GeLU, conv k1:
// kLatentDim -> hidden0 -> hidden1 -> out_channels.
class Decoder {
 public:
  static constexpr int kStackLayers = 5;

  // ae.upper: 16 -> 32 -> 64 -> 39.
  static Decoder Upper(Geometry geometry = Geometry::kCentered);
  // ae.lower: 16 -> 16 -> 32 -> 24.
  static Decoder Lower(Geometry geometry = Geometry::kCentered);

  Decoder(int hidden0, int hidden1, int out_channels,
          Geometry geometry = Geometry::kCentered);

  Geometry geometry() const { return geometry_; }

  int out_channels() const { return layers_[2].out_channels(); }

  // latents: kLatentDim x L, L >= 1. Returns the first `frames` of the 4L
  // decoded frames (1 <= frames <= 4L): out_channels() x frames.
  Mat Decode(const ConstMatRef& latents, int64_t frames) const;

  // The layers in order (upsample, conv, upsample, conv, conv), as
  // Encoder::stack().
  std::array<Layer, kStackLayers> stack() const;
  static constexpr std::array<LayerShape, kStackLayers> StackShapes(
      int hidden0, int hidden1, int out_channels, Geometry geometry) {
    if (geometry == Geometry::kCausal) {
      return {
          LayerShape::CausalUpsample(kLatentDim),
          LayerShape::CausalConv(kLatentDim, hidden0, kDecoderKernel, 1,
                                 Activation::kGelu),
          LayerShape::CausalUpsample(hidden0),
          LayerShape::CausalConv(hidden0, hidden1, kDecoderKernel, 1,
                                 Activation::kGelu),
          LayerShape::Conv(hidden1, out_channels, 1, 1, 0, Activation::kNone)};
    }
    return {
        LayerShape::Upsample(kLatentDim),
        LayerShape::Conv(kLatentDim, hidden0, kDecoderKernel, 1,
                         kDecoderPadding, Activation::kGelu),
        LayerShape::Upsample(hidden0),
        LayerShape::Conv(hidden0, hidden1, kDecoderKernel, 1, kDecoderPadding,
                         Activation::kGelu),
        LayerShape::Conv(hidden1, out_channels, 1, 1, 0, Activation::kNone)};
  }
  static constexpr std::array<LayerShape, kStackLayers> UpperStackShapes(
      Geometry geometry) {
    return StackShapes(kUpperDecoderChannels[0], kUpperDecoderChannels[1],
                       kUpperChannels, geometry);
  }

  // Convolutions in module order: ae.{upper,lower}.{0,1,2}; 0 follows the
  // first upsample, 1 the second, 2 is the final k1 projection.
  const Conv1d& layer(int i) const { return layers_[i]; }
  Conv1d& mutable_layer(int i) { return layers_[i]; }

  int64_t ParameterCount() const;

 private:
  Geometry geometry_;
  std::array<Conv1d, 3> layers_;
};

}  // namespace gestyle::model

#endif  // GESTYLE_MODEL_AUTOENCODER_H_
