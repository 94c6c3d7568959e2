#include "gestyle/model/autoencoder.h"

#include <cassert>

namespace gestyle::model {

Encoder::Encoder(Geometry geometry)
    : geometry_(geometry),
      layers_{
          Conv1d(kInputChannels, kEncoderChannels[0], kEncoderKernels[0],
                 kEncoderStrides[0], kEncoderPadding[0]),
          Conv1d(kEncoderChannels[0], kEncoderChannels[1], kEncoderKernels[1],
                 kEncoderStrides[1], kEncoderPadding[1]),
          Conv1d(kEncoderChannels[1], kEncoderChannels[2], kEncoderKernels[2],
                 kEncoderStrides[2], kEncoderPadding[2])} {
  static_assert(kEncoderChannels[2] == kLatentDim);
}

std::array<Layer, Encoder::kStackLayers> Encoder::stack() const {
  const std::array<LayerShape, kStackLayers> shapes = StackShapes(geometry_);
  return {Layer{shapes[0], &layers_[0]}, Layer{shapes[1], &layers_[1]},
          Layer{shapes[2], &layers_[2]}};
}

Mat Encoder::Forward(const ConstMatRef& frames) const {
  assert(frames.rows() == kInputChannels && frames.cols() >= 1 &&
         "Encoder input shape");
  Mat latents(kLatentDim, LatentLength(frames.cols()));
  const std::array<Layer, kStackLayers> layers = stack();
  ForwardStack(layers, frames, latents);
  return latents;
}

int64_t Encoder::ParameterCount() const {
  int64_t n = 0;
  for (const Conv1d& c : layers_) n += c.ParameterCount();
  return n;
}

Decoder Decoder::Upper(Geometry geometry) {
  return Decoder(kUpperDecoderChannels[0], kUpperDecoderChannels[1],
                 kUpperChannels, geometry);
}

Decoder Decoder::Lower(Geometry geometry) {
  return Decoder(kLowerDecoderChannels[0], kLowerDecoderChannels[1],
                 kLowerChannels, geometry);
}

// The Conv1d paddings are torch's (Conv1d::Forward, the weights' tests); the
// stack's shapes carry the geometry's.
Decoder::Decoder(int hidden0, int hidden1, int out_channels, Geometry geometry)
    : geometry_(geometry),
      layers_{Conv1d(kLatentDim, hidden0, kDecoderKernel, 1, kDecoderPadding),
              Conv1d(hidden0, hidden1, kDecoderKernel, 1, kDecoderPadding),
              Conv1d(hidden1, out_channels, 1, 1, 0)} {}

std::array<Layer, Decoder::kStackLayers> Decoder::stack() const {
  const std::array<LayerShape, kStackLayers> shapes =
      StackShapes(layers_[0].out_channels(), layers_[1].out_channels(),
                  layers_[2].out_channels(), geometry_);
  return {Layer{shapes[0]}, Layer{shapes[1], &layers_[0]}, Layer{shapes[2]},
          Layer{shapes[3], &layers_[1]}, Layer{shapes[4], &layers_[2]}};
}

Mat Decoder::Decode(const ConstMatRef& latents, int64_t frames) const {
  assert(latents.rows() == kLatentDim && latents.cols() >= 1 &&
         "Decoder input shape");
  assert(frames >= 1 && frames <= 4 * latents.cols() && "Decoder frames");
  Mat out(out_channels(), frames);
  const std::array<Layer, kStackLayers> layers = stack();
  ForwardStack(layers, latents, out);
  return out;
}

int64_t Decoder::ParameterCount() const {
  int64_t n = 0;
  for (const Conv1d& c : layers_) n += c.ParameterCount();
  return n;
}

}  // namespace gestyle::model
