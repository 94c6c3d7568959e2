// Neural-network layers of the gestyle runtime, matching their PyTorch
// counterparts (torch.nn.Conv1d, Upsample(mode='linear'), Linear, LayerNorm,
// GELU) to float32 rounding.
//
// Layout: column-major channels x time (see config.h), so every layer is a
// GEMM over all columns at once. Forward() never allocates: the caller sizes
// `out`, and shape mismatches are programming errors (assert), not input
// errors — the model loader and the public entry points validate sizes.
//
// PyTorch weight layouts are converted in exactly one place per layer:
// SetTorchWeight() / TorchWeight().
#ifndef GESTYLE_MODEL_LAYERS_H_
#define GESTYLE_MODEL_LAYERS_H_

#include <cstdint>
#include <vector>

#include "Eigen/Core"
#include "absl/types/span.h"

namespace gestyle::model {

using Mat = Eigen::MatrixXf;
using Vec = Eigen::VectorXf;
using MatRef = Eigen::Ref<Mat>;
using ConstMatRef = Eigen::Ref<const Mat>;

// Exact GeLU, x * Phi(x) = 0.5 x (1 + erf(x / sqrt(2))) (torch.nn.GELU with
// approximate='none'). erf is a vectorised rational approximation accurate to
// a few float ulp, not the tanh approximation.
float Gelu(float x);
void GeluInPlace(MatRef x);

enum class Activation { kNone, kGelu };

// Column-wise softmax in place (each column sums to 1); max-subtracted, so
// any finite input is safe.
void SoftmaxColumnsInPlace(MatRef x);

// torch.nn.Conv1d(in, out, kernel, stride, padding) with zero padding:
// out[:, t] = b + sum_k W_k in[:, t*stride + k - padding], taps outside the
// input read zero. Output length floor((T + 2 padding - kernel) / stride) + 1.
class Conv1d {
 public:
  Conv1d(int in_channels, int out_channels, int kernel, int stride,
         int padding);

  int in_channels() const { return in_channels_; }
  int out_channels() const { return out_channels_; }
  int kernel() const { return kernel_; }
  int stride() const { return stride_; }
  int padding() const { return padding_; }

  // Output frames for `in_length` input frames (0 when the input is shorter
  // than the kernel allows).
  int64_t OutputLength(int64_t in_length) const;

  // in: in_channels x T. out: out_channels x OutputLength(T).
  void Forward(const ConstMatRef& in, MatRef out) const;

  // The fast path of the auto-encoder: one GEMM over overlapping windows of
  // columns, then bias and activation in one pass. `padded` holds the input
  // with its zero padding materialised: column c is input frame c - padding
  // (zero outside the input). Computes the first out.cols() outputs (any
  // count up to OutputLength(T)), act(Forward(in)) to float rounding.
  // Preconditions: padded.cols() >= (out.cols() - 1) * stride + kernel, and
  // contiguous columns (padded.outerStride() == in_channels) when kernel > 1.
  void ForwardPadded(const ConstMatRef& padded, MatRef out,
                     Activation act) const;

  // PyTorch weight [out, in, kernel], row-major (state-dict order).
  static std::vector<int64_t> TorchWeightShape(int in_channels,
                                               int out_channels, int kernel) {
    return {out_channels, in_channels, kernel};
  }
  std::vector<int64_t> torch_weight_shape() const {
    return TorchWeightShape(in_channels_, out_channels_, kernel_);
  }
  // Precondition: weight.size() == out*in*kernel.
  void SetTorchWeight(absl::Span<const float> weight);
  std::vector<float> TorchWeight() const;

  // Tap k is weight().middleCols(k * in_channels(), in_channels()).
  const Mat& weight() const { return weight_; }
  const Vec& bias() const { return bias_; }
  Vec& mutable_bias() { return bias_; }

  int64_t ParameterCount() const { return weight_.size() + bias_.size(); }

 private:
  int in_channels_;
  int out_channels_;
  int kernel_;
  int stride_;
  int padding_;
  Mat weight_;  // out x (kernel * in)
  Vec bias_;    // out
};

// torch.nn.Upsample(scale_factor=2, mode='linear', align_corners=False):
// out[:, 2j]   = 0.75 in[:, j] + 0.25 in[:, max(j-1, 0)],
// out[:, 2j+1] = 0.75 in[:, j] + 0.25 in[:, min(j+1, L-1)].
// in: C x L (L >= 1). out: C x 2L.
void Upsample2x(const ConstMatRef& in, MatRef out);

// torch.nn.Linear(in, out): y = W x + b on every column.
class Linear {
 public:
  Linear(int in_features, int out_features);

  int in_features() const { return static_cast<int>(weight_.cols()); }
  int out_features() const { return static_cast<int>(weight_.rows()); }

  // in: in_features x N. out: out_features x N; must not alias `in`.
  void Forward(const ConstMatRef& in, MatRef out) const;
  // out += W in + b (residual connections without a temporary).
  void ForwardAccumulate(const ConstMatRef& in, MatRef out) const;

  // PyTorch weight [out, in], row-major.
  std::vector<int64_t> torch_weight_shape() const {
    return {out_features(), in_features()};
  }
  void SetTorchWeight(absl::Span<const float> weight);
  std::vector<float> TorchWeight() const;

  const Mat& weight() const { return weight_; }
  const Vec& bias() const { return bias_; }
  Vec& mutable_bias() { return bias_; }

  int64_t ParameterCount() const { return weight_.size() + bias_.size(); }

 private:
  Mat weight_;  // out x in
  Vec bias_;
};

// torch.nn.LayerNorm(dim) over the channels of each column (biased variance,
// eps = kLayerNormEps).
class LayerNorm {
 public:
  explicit LayerNorm(int dim);

  int dim() const { return static_cast<int>(weight_.size()); }

  // in, out: dim x N; `out` may alias `in`.
  void Forward(const ConstMatRef& in, MatRef out) const;

  const Vec& weight() const { return weight_; }
  const Vec& bias() const { return bias_; }
  Vec& mutable_weight() { return weight_; }
  Vec& mutable_bias() { return bias_; }

  int64_t ParameterCount() const { return weight_.size() + bias_.size(); }

 private:
  Vec weight_;
  Vec bias_;
};

}  // namespace gestyle::model

#endif  // GESTYLE_MODEL_LAYERS_H_
