#include "gestyle/model/autoencoder.h"

#include <cassert>

namespace gestyle::model {
namespace {

int64_t HalfUp(int64_t n) { return (n + 1) / 2; }

}  // namespace

// Buffers that feed a padded convolution carry one zero column on each side.
EncoderWorkspace::EncoderWorkspace(int64_t max_frames)
    : max_frames_(max_frames),
      h0_(kEncoderChannels[0], max_frames + 2),
      h1_(kEncoderChannels[1], HalfUp(max_frames) + 2) {}

Encoder::Encoder()
    : layers_{
          Conv1d(kInputChannels, kEncoderChannels[0], kEncoderKernels[0],
                 kEncoderStrides[0], kEncoderPadding[0]),
          Conv1d(kEncoderChannels[0], kEncoderChannels[1], kEncoderKernels[1],
                 kEncoderStrides[1], kEncoderPadding[1]),
          Conv1d(kEncoderChannels[1], kEncoderChannels[2], kEncoderKernels[2],
                 kEncoderStrides[2], kEncoderPadding[2])} {
  static_assert(kEncoderChannels[2] == kLatentDim);
}

void Encoder::Forward(const ConstMatRef& frames, MatRef latents,
                      EncoderWorkspace* ws) const {
  const int64_t t = frames.cols();
  assert(frames.rows() == kInputChannels && t >= 1 && "Encoder input shape");
  assert(t <= ws->max_frames() && "EncoderWorkspace too small");
  assert(latents.rows() == kLatentDim && latents.cols() == LatentLength(t) &&
         "Encoder output shape");
  const int64_t t1 = HalfUp(t);
  Mat& h0 = ws->h0_;
  h0.col(0).setZero();
  h0.col(t + 1).setZero();
  layers_[0].ForwardPadded(frames, h0.middleCols(1, t), Activation::kGelu);
  Mat& h1 = ws->h1_;
  h1.col(0).setZero();
  h1.col(t1 + 1).setZero();
  layers_[1].ForwardPadded(h0.leftCols(t + 2), h1.middleCols(1, t1),
                           Activation::kGelu);
  layers_[2].ForwardPadded(h1.leftCols(t1 + 2), latents, Activation::kGelu);
}

Mat Encoder::Forward(const ConstMatRef& frames) const {
  EncoderWorkspace ws(frames.cols());
  Mat latents(kLatentDim, LatentLength(frames.cols()));
  Forward(frames, latents, &ws);
  return latents;
}

int64_t Encoder::ParameterCount() const {
  int64_t n = 0;
  for (const Conv1d& c : layers_) n += c.ParameterCount();
  return n;
}

DecoderWorkspace::DecoderWorkspace(const Decoder& decoder, int64_t max_latents)
    : max_latents_(max_latents),
      u1_(kLatentDim, 2 * max_latents + 2),
      h1_(decoder.layer(0).out_channels(), 2 * max_latents),
      u2_(decoder.layer(0).out_channels(), 4 * max_latents + 2),
      h2_(decoder.layer(1).out_channels(), 4 * max_latents) {}

Decoder Decoder::Upper() {
  return Decoder(kUpperDecoderChannels[0], kUpperDecoderChannels[1],
                 kUpperChannels);
}

Decoder Decoder::Lower() {
  return Decoder(kLowerDecoderChannels[0], kLowerDecoderChannels[1],
                 kLowerChannels);
}

Decoder::Decoder(int hidden0, int hidden1, int out_channels)
    : layers_{Conv1d(kLatentDim, hidden0, kDecoderKernel, 1, kDecoderPadding),
              Conv1d(hidden0, hidden1, kDecoderKernel, 1, kDecoderPadding),
              Conv1d(hidden1, out_channels, 1, 1, 0)} {}

void Decoder::Forward(const ConstMatRef& latents, MatRef out,
                      DecoderWorkspace* ws) const {
  const int64_t l = latents.cols();
  assert(latents.rows() == kLatentDim && l >= 1 && "Decoder input shape");
  assert(l <= ws->max_latents() &&
         ws->h2_.rows() == layers_[1].out_channels() &&
         "DecoderWorkspace too small or for another decoder");
  assert(out.rows() == out_channels() && out.cols() >= 1 &&
         out.cols() <= 4 * l && "Decoder output shape");
  const int64_t frames = out.cols();
  Mat& u1 = ws->u1_;
  u1.col(0).setZero();
  u1.col(2 * l + 1).setZero();
  Upsample2x(latents, u1.middleCols(1, 2 * l));
  auto h1 = ws->h1_.leftCols(2 * l);
  layers_[0].ForwardPadded(u1.leftCols(2 * l + 2), h1, Activation::kGelu);
  Mat& u2 = ws->u2_;
  u2.col(0).setZero();
  u2.col(4 * l + 1).setZero();
  Upsample2x(h1, u2.middleCols(1, 4 * l));
  // Only the frames asked for: the last conv is pointwise.
  auto h2 = ws->h2_.leftCols(frames);
  layers_[1].ForwardPadded(u2.leftCols(4 * l + 2), h2, Activation::kGelu);
  layers_[2].ForwardPadded(h2, out, Activation::kNone);
}

Mat Decoder::Decode(const ConstMatRef& latents, int64_t frames) const {
  DecoderWorkspace ws(*this, latents.cols());
  Mat out(out_channels(), frames);
  Forward(latents, out, &ws);
  return out;
}

int64_t Decoder::ParameterCount() const {
  int64_t n = 0;
  for (const Conv1d& c : layers_) n += c.ParameterCount();
  return n;
}

}  // namespace gestyle::model
