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

// A matrix in the layout of the product kernel (kernels.h): column-major,
// leading dimension a multiple of kGemmRowAlign, zero rows below. Weights
// are packed once (at load) so that no product repacks them.
class PackedMatrix {
 public:
  PackedMatrix() = default;
  static PackedMatrix Of(const ConstMatRef& a);
  static PackedMatrix OfTranspose(const ConstMatRef& a);

  int64_t rows() const { return rows_; }
  int64_t cols() const { return cols_; }
  int64_t ld() const { return ld_; }
  const float* data() const { return data_.data(); }
  int64_t size() const { return static_cast<int64_t>(data_.size()); }

 private:
  std::vector<float> data_;
  int64_t ld_ = 0;
  int64_t rows_ = 0;
  int64_t cols_ = 0;
};

// out = A x (rows x n) through the product kernel. x: A.cols() x n (any
// outer stride), out: A.rows() x n, not aliasing x.
void MultiplyPacked(const PackedMatrix& a, const ConstMatRef& x, MatRef out);
// The same for a plain matrix whose row count is a multiple of
// kGemmRowAlign (then it is already in the packed layout).
void MultiplyAligned(const ConstMatRef& a, const ConstMatRef& x, MatRef out);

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

  // The one convolution kernel (offline, streaming and tests all use it):
  // one GEMM over overlapping windows of columns, then bias and activation
  // in one pass. `padded` holds the input with its zero padding
  // materialised: column c is input frame c - padding (zero outside the
  // input). Computes the first out.cols() outputs (any count up to
  // OutputLength(T)). Preconditions: padded.cols() >= (out.cols() - 1) *
  // stride + kernel, and contiguous columns (padded.outerStride() ==
  // in_channels) when kernel > 1.
  void ForwardPadded(const ConstMatRef& padded, MatRef out,
                     Activation act) const;

  // Allocating convenience for tests: in (in_channels x T) is copied into a
  // zero-padded buffer and ForwardPadded runs without activation. out:
  // out_channels x OutputLength(T).
  void Forward(const ConstMatRef& in, MatRef out) const;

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
  Mat weight_;           // out x (kernel * in)
  Vec bias_;             // out
  PackedMatrix packed_;  // weight_ for the product kernel
};

// torch.nn.Upsample(scale_factor=2, mode='linear', align_corners=False):
// out[:, 2j]   = 0.75 in[:, j] + 0.25 in[:, max(j-1, 0)],
// out[:, 2j+1] = 0.75 in[:, j] + 0.25 in[:, min(j+1, L-1)].
//
// The one kernel works on the input with its clamped edges materialised:
// `padded` column c is input column c - 1, columns 0 and L + 1 copies of the
// first and last input. It computes outputs first_output .. first_output +
// out.cols() - 1 from a window whose column 0 is padded column
// (first_output + 1) / 2 (the first that output reads; LayerShape below).
void Upsample2xPadded(const ConstMatRef& padded, int64_t first_output,
                      MatRef out);
// The causal upsampling (LayerShape::kUpsample2xCausal) on its padded input:
// column c is input column c - 1, column 0 a copy of the first input (no
// trailing column); the window starts at padded column first_output / 2.
void Upsample2xCausalPadded(const ConstMatRef& padded, int64_t first_output,
                            MatRef out);
// Allocating convenience for tests. in: C x L (L >= 1). out: C x 2L.
void Upsample2x(const ConstMatRef& in, MatRef out);

// ------------------------------------------------------- layer stacks
//
// The auto-encoder's encoder and decoders are stacks of two kinds of layer,
// described once (Encoder::stack(), Decoder::stack()) and walked by both the
// offline pass (ForwardStack) and the streaming pass (streaming.h), so the
// two compute the same thing and the receptive fields come from one place.

// Geometry of one layer. Every layer reads a window of consecutive columns
// of its input with its edges materialised ("padded" columns: input column
// c is padded column c + lead()); the padding is zeros for a convolution
// (torch zero padding) and copies of the edge column for the upsampling
// (its clamped reads).
struct LayerShape {
  // kUpsample2xCausal: the causal geometry's upsampling (config.h
  // Geometry), which reads no later input: out[2j] = (in[j-1] + in[j]) / 2,
  // out[2j+1] = in[j] (in[-1] clamped to in[0]).
  enum class Kind { kConv, kUpsample2x, kUpsample2xCausal };
  Kind kind = Kind::kConv;
  int in_channels = 0;
  int out_channels = 0;
  int kernel = 1;  // kConv only
  int stride = 1;
  int lead_columns = 0;   // padded columns before the first input
  int trail_columns = 0;  // and after the last
  Activation act = Activation::kNone;

  // torch's symmetric padding.
  static constexpr LayerShape Conv(int in, int out, int kernel, int stride,
                                   int padding, Activation act) {
    return {Kind::kConv, in, out, kernel, stride, padding, padding, act};
  }
  // All the padding before the input: output t reads inputs up to t *
  // stride, none later.
  static constexpr LayerShape CausalConv(int in, int out, int kernel,
                                         int stride, Activation act) {
    return {Kind::kConv, in, out, kernel, stride, kernel - 1, 0, act};
  }
  static constexpr LayerShape Upsample(int channels) {
    return {Kind::kUpsample2x, channels, channels, 2, 1, 1, 1,
            Activation::kNone};
  }
  static constexpr LayerShape CausalUpsample(int channels) {
    return {Kind::kUpsample2xCausal, channels, channels, 2, 1, 1, 0,
            Activation::kNone};
  }

  constexpr bool upsample() const { return kind != Kind::kConv; }
  // Padded columns before the first input and after the last.
  constexpr int lead() const { return lead_columns; }
  constexpr int trail() const { return trail_columns; }
  // Outputs for `in` input columns (0 for none).
  constexpr int64_t OutputLength(int64_t in) const {
    if (in <= 0) return 0;
    if (upsample()) return 2 * in;
    const int64_t span = in + lead() + trail();
    return span < kernel ? 0 : (span - kernel) / stride + 1;
  }
  // The receptive field of output `out`: padded columns FirstPadded(out) ..
  // FirstPadded(out) + Window() - 1.
  constexpr int64_t FirstPadded(int64_t out) const {
    switch (kind) {
      case Kind::kUpsample2x:
        return (out + 1) / 2;
      case Kind::kUpsample2xCausal:
        return out / 2;
      case Kind::kConv:
        break;
    }
    return out * stride;
  }
  constexpr int Window() const { return kernel; }
  // Last input column output `out` reads (before the trailing padding).
  constexpr int64_t LastInput(int64_t out) const {
    return FirstPadded(out) + Window() - 1 - lead();
  }
  // Input columns an output waits for beyond its own position (the input
  // column at its time, out * in / out rate rounded down): 1 for a k3 p1
  // or k3 s2 p1 convolution and for the upsampling, 0 for a k1 one and for
  // the causal layers.
  constexpr int Delay() const {
    switch (kind) {
      case Kind::kUpsample2x:
        return 1;
      case Kind::kUpsample2xCausal:
        return 0;
      case Kind::kConv:
        break;
    }
    return kernel - 1 - lead();
  }
};

// A layer of a stack: its geometry and, for a convolution, its weights (a
// view: the stack's owner outlives it).
struct Layer {
  LayerShape shape;
  const Conv1d* conv = nullptr;  // kConv only

  // Outputs first_output .. first_output + out.cols() - 1 from a window of
  // padded columns starting at FirstPadded(first_output).
  void Forward(const ConstMatRef& window, int64_t first_output,
               MatRef out) const;
  // Writes the padding of `padded`: the lead, columns [0, lead), before
  // the first input at column lead; the trail, columns [end, end + trail),
  // after the last input at column end - 1. Zeros, or copies of that input.
  void FillLead(MatRef padded) const;
  void FillTrail(MatRef padded, int64_t end) const;
};

// Runs a whole sequence through a stack: in (stack[0].in_channels x T,
// T >= 1). out: stack.back().out_channels x n with n at most the stack's
// output length; only the intermediate columns those outputs read are
// computed. Allocates its buffers.
void ForwardStack(absl::Span<const Layer> stack, const ConstMatRef& in,
                  MatRef out);
// Output columns of a stack for T input columns.
int64_t StackOutputLength(absl::Span<const Layer> stack, int64_t t);
// Last input column that output `out` of the stack reads.
int64_t StackLastInput(absl::Span<const Layer> stack, int64_t out);
int64_t StackLastInput(absl::Span<const LayerShape> stack, int64_t out);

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
  // out = W in + b, or out += W in + b.
  void Apply(const ConstMatRef& in, MatRef out, bool accumulate) const;

  Mat weight_;  // out x in
  Vec bias_;
  PackedMatrix packed_;  // weight_ for the product kernel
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
