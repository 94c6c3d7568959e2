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
// "Exactly" means the same arithmetic; results can still differ in the last
// float bit when a GEMM of a different width is blocked differently.
#ifndef GESTYLE_MODEL_AUTOENCODER_H_
#define GESTYLE_MODEL_AUTOENCODER_H_

#include <array>
#include <cstdint>

#include "gestyle/model/config.h"
#include "gestyle/model/layers.h"

namespace gestyle::model {

class Decoder;

// Scratch buffers of Encoder::Forward for up to `max_frames` frames, so that
// a caller that encodes many windows (a stream) does not allocate.
class EncoderWorkspace {
 public:
  explicit EncoderWorkspace(int64_t max_frames);
  int64_t max_frames() const { return max_frames_; }

 private:
  friend class Encoder;
  int64_t max_frames_;
  Mat h0_;  // 64 x (max_frames + 2): zero column, frames, zero column
  Mat h1_;  // 32 x (ceil(max_frames / 2) + 2), likewise
};

class Encoder {
 public:
  Encoder();

  // frames: kInputChannels x T, T >= 1. latents: kLatentDim x LatentLength(T).
  // Precondition: T <= ws->max_frames().
  void Forward(const ConstMatRef& frames, MatRef latents,
               EncoderWorkspace* ws) const;
  // Allocating convenience for whole clips.
  Mat Forward(const ConstMatRef& frames) const;

  // Layers in module order: ae.encoder.{0,1,2}.
  const Conv1d& layer(int i) const { return layers_[i]; }
  Conv1d& mutable_layer(int i) { return layers_[i]; }

  int64_t ParameterCount() const;

 private:
  std::array<Conv1d, 3> layers_;
};

// Scratch buffers of Decoder::Forward for up to `max_latents` latent frames.
class DecoderWorkspace {
 public:
  DecoderWorkspace(const Decoder& decoder, int64_t max_latents);
  int64_t max_latents() const { return max_latents_; }

 private:
  friend class Decoder;
  int64_t max_latents_;
  Mat u1_;  // kLatentDim x (2L + 2), zero-padded
  Mat h1_;  // hidden0 x 2L
  Mat u2_;  // hidden0 x (4L + 2), zero-padded
  Mat h2_;  // hidden1 x 4L
};

// Upsample x2, conv k3 + GeLU, upsample x2, conv k3 + GeLU, conv k1:
// kLatentDim -> hidden0 -> hidden1 -> out_channels.
class Decoder {
 public:
  // ae.upper: 16 -> 32 -> 64 -> 39.
  static Decoder Upper();
  // ae.lower: 16 -> 16 -> 32 -> 24.
  static Decoder Lower();

  Decoder(int hidden0, int hidden1, int out_channels);

  int out_channels() const { return layers_[2].out_channels(); }

  // latents: kLatentDim x L, L >= 1. out: out_channels() x frames with
  // 1 <= frames <= 4L: the first `frames` of the 4L decoded frames.
  // Precondition: L <= ws->max_latents() and ws was made for this decoder.
  void Forward(const ConstMatRef& latents, MatRef out,
               DecoderWorkspace* ws) const;
  // Allocating convenience: the first `frames` decoded frames (frames <= 4L).
  Mat Decode(const ConstMatRef& latents, int64_t frames) const;

  // Layers in module order: ae.{upper,lower}.{0,1,2}; 0 follows the first
  // upsample, 1 the second, 2 is the final k1 projection.
  const Conv1d& layer(int i) const { return layers_[i]; }
  Conv1d& mutable_layer(int i) { return layers_[i]; }

  int64_t ParameterCount() const;

 private:
  std::array<Conv1d, 3> layers_;
};

}  // namespace gestyle::model

#endif  // GESTYLE_MODEL_AUTOENCODER_H_
