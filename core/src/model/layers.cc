#include "gestyle/model/layers.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstddef>

#include "gestyle/model/config.h"

namespace gestyle::model {
namespace {

// erf(x) for float: the odd/even rational approximation Eigen (and
// TensorFlow) use for float erf, clamped to [-4, 4] where erf is +-1 in
// float. The scalar and the chunked (SIMD) versions below perform the same
// operations in the same order, so a value's GeLU does not depend on where
// it sits in a buffer.
constexpr float kAlpha[7] = {-2.72614225801306e-10f, 2.77068142495902e-08f,
                             -2.10102402082508e-06f, -5.69250639462346e-05f,
                             -7.34990630326855e-04f, -2.95459980854025e-03f,
                             -1.60960333262415e-02f};
constexpr float kBeta[5] = {-1.45660718464996e-05f, -2.13374055278905e-04f,
                            -1.68282697438203e-03f, -7.37332916720468e-03f,
                            -1.42647390514189e-02f};
constexpr float kInvSqrt2 = 0.70710678118654752440f;

inline float GeluImpl(float v) {
  const float a = v * kInvSqrt2;
  const float x = std::min(std::max(a, -4.f), 4.f);
  const float x2 = x * x;
  float p = x2 * kAlpha[0] + kAlpha[1];
  for (int i = 2; i < 7; ++i) p = x2 * p + kAlpha[i];
  p = x * p;
  float q = x2 * kBeta[0] + kBeta[1];
  for (int i = 2; i < 5; ++i) q = x2 * q + kBeta[i];
  return 0.5f * v * (1.f + p / q);
}

constexpr Eigen::Index kGeluChunk = 64;
using Chunk = Eigen::Array<float, kGeluChunk, 1>;

void GeluChunk(float* data) {
  Eigen::Map<Chunk> v(data);
  const Chunk x = (v * kInvSqrt2).max(-4.f).min(4.f);
  const Chunk x2 = x * x;
  Chunk p = x2 * kAlpha[0] + kAlpha[1];
  for (int i = 2; i < 7; ++i) p = x2 * p + kAlpha[i];
  p = x * p;
  Chunk q = x2 * kBeta[0] + kBeta[1];
  for (int i = 2; i < 5; ++i) q = x2 * q + kBeta[i];
  v = 0.5f * v * (1.f + p / q);
}

void GeluContiguous(float* data, std::ptrdiff_t n) {
  std::ptrdiff_t i = 0;
  for (; i + kGeluChunk <= n; i += kGeluChunk) GeluChunk(data + i);
  for (; i < n; ++i) data[i] = GeluImpl(data[i]);
}

}  // namespace

float Gelu(float x) { return GeluImpl(x); }

void GeluInPlace(MatRef x) {
  if (x.outerStride() == x.rows()) {
    GeluContiguous(x.data(), x.size());
    return;
  }
  for (Eigen::Index c = 0; c < x.cols(); ++c) {
    GeluContiguous(x.col(c).data(), x.rows());
  }
}

void SoftmaxColumnsInPlace(MatRef x) {
  for (Eigen::Index c = 0; c < x.cols(); ++c) {
    auto col = x.col(c).array();
    const float m = col.maxCoeff();
    col = (col - m).exp();
    col *= 1.f / col.sum();
  }
}

// ---------------------------------------------------------------- Conv1d

Conv1d::Conv1d(int in_channels, int out_channels, int kernel, int stride,
               int padding)
    : in_channels_(in_channels),
      out_channels_(out_channels),
      kernel_(kernel),
      stride_(stride),
      padding_(padding),
      weight_(Mat::Zero(out_channels,
                        static_cast<Eigen::Index>(kernel) * in_channels)),
      bias_(Vec::Zero(out_channels)) {
  assert(in_channels > 0 && out_channels > 0 && kernel > 0 && stride > 0 &&
         padding >= 0 && "invalid Conv1d geometry");
}

int64_t Conv1d::OutputLength(int64_t in_length) const {
  const int64_t span = in_length + 2 * static_cast<int64_t>(padding_);
  if (in_length <= 0 || span < kernel_) return 0;
  return (span - kernel_) / stride_ + 1;
}

void Conv1d::Forward(const ConstMatRef& in, MatRef out) const {
  const int64_t t_in = in.cols();
  const int64_t t_out = OutputLength(t_in);
  assert(in.rows() == in_channels_ && "Conv1d input channels");
  assert(out.rows() == out_channels_ && out.cols() == t_out &&
         "Conv1d output shape");
  if (t_out == 0) return;
  out.colwise() = bias_;
  const Eigen::Index in_stride = in.outerStride();
  for (int k = 0; k < kernel_; ++k) {
    // Output t reads input i = t * stride + k - padding; keep 0 <= i < t_in.
    const int64_t shift = static_cast<int64_t>(k) - padding_;
    const int64_t lo = shift >= 0 ? 0 : (-shift + stride_ - 1) / stride_;
    const int64_t last_num = t_in - 1 - shift;
    if (last_num < 0) continue;
    const int64_t hi = std::min<int64_t>(last_num / stride_, t_out - 1);
    if (hi < lo) continue;
    const int64_t n = hi - lo + 1;
    const float* first = in.data() + (lo * stride_ + shift) * in_stride;
    Eigen::Map<const Mat, 0, Eigen::OuterStride<>> taps(
        first, in_channels_, n, Eigen::OuterStride<>(stride_ * in_stride));
    out.middleCols(lo, n).noalias() +=
        weight_.middleCols(static_cast<Eigen::Index>(k) * in_channels_,
                           in_channels_) *
        taps;
  }
}

void Conv1d::ForwardPadded(const ConstMatRef& padded, MatRef out,
                           Activation act) const {
  const Eigen::Index n = out.cols();
  assert(padded.rows() == in_channels_ && out.rows() == out_channels_ &&
         "Conv1d shapes");
  assert(n >= 1 && padded.cols() >= (n - 1) * stride_ + kernel_ &&
         "Conv1d padded input too short");
  if (kernel_ == 1) {
    Eigen::Map<const Mat, 0, Eigen::OuterStride<>> frames(
        padded.data(), in_channels_, n,
        Eigen::OuterStride<>(stride_ * padded.outerStride()));
    out.colwise() = bias_;
    out.noalias() += weight_ * frames;
  } else {
    assert(padded.outerStride() == in_channels_ &&
           "Conv1d padded input must have contiguous columns");
    // Window t is kernel consecutive columns starting at column t * stride:
    // kernel * in_channels contiguous floats, in the order of weight_'s taps.
    Eigen::Map<const Mat, 0, Eigen::OuterStride<>> windows(
        padded.data(), static_cast<Eigen::Index>(kernel_) * in_channels_, n,
        Eigen::OuterStride<>(static_cast<Eigen::Index>(stride_) *
                             in_channels_));
    out.colwise() = bias_;
    out.noalias() += weight_ * windows;
  }
  // Bias first, so that the GEMM accumulates instead of clearing `out`.
  if (act == Activation::kGelu) GeluInPlace(out);
}

void Conv1d::SetTorchWeight(absl::Span<const float> weight) {
  assert(static_cast<Eigen::Index>(weight.size()) == weight_.size() &&
         "Conv1d weight size");
  for (int o = 0; o < out_channels_; ++o) {
    for (int i = 0; i < in_channels_; ++i) {
      for (int k = 0; k < kernel_; ++k) {
        weight_(o, static_cast<Eigen::Index>(k) * in_channels_ + i) =
            weight[(static_cast<size_t>(o) * in_channels_ + i) * kernel_ + k];
      }
    }
  }
}

std::vector<float> Conv1d::TorchWeight() const {
  std::vector<float> w(static_cast<size_t>(weight_.size()));
  for (int o = 0; o < out_channels_; ++o) {
    for (int i = 0; i < in_channels_; ++i) {
      for (int k = 0; k < kernel_; ++k) {
        w[(static_cast<size_t>(o) * in_channels_ + i) * kernel_ + k] =
            weight_(o, static_cast<Eigen::Index>(k) * in_channels_ + i);
      }
    }
  }
  return w;
}

// ------------------------------------------------------------- Upsample2x

void Upsample2x(const ConstMatRef& in, MatRef out) {
  const Eigen::Index n = in.cols();
  assert(n >= 1 && "Upsample2x needs at least one column");
  assert(out.rows() == in.rows() && out.cols() == 2 * n &&
         "Upsample2x output shape");
  for (Eigen::Index j = 0; j < n; ++j) {
    const Eigen::Index prev = j > 0 ? j - 1 : 0;
    const Eigen::Index next = j + 1 < n ? j + 1 : n - 1;
    out.col(2 * j) = 0.25f * in.col(prev) + 0.75f * in.col(j);
    out.col(2 * j + 1) = 0.75f * in.col(j) + 0.25f * in.col(next);
  }
}

// ----------------------------------------------------------------- Linear

Linear::Linear(int in_features, int out_features)
    : weight_(Mat::Zero(out_features, in_features)),
      bias_(Vec::Zero(out_features)) {}

void Linear::Forward(const ConstMatRef& in, MatRef out) const {
  assert(in.rows() == weight_.cols() && out.rows() == weight_.rows() &&
         out.cols() == in.cols() && "Linear shapes");
  out.colwise() = bias_;
  out.noalias() += weight_ * in;
}

void Linear::ForwardAccumulate(const ConstMatRef& in, MatRef out) const {
  assert(in.rows() == weight_.cols() && out.rows() == weight_.rows() &&
         out.cols() == in.cols() && "Linear shapes");
  out.noalias() += weight_ * in;
  out.colwise() += bias_;
}

void Linear::SetTorchWeight(absl::Span<const float> weight) {
  assert(static_cast<Eigen::Index>(weight.size()) == weight_.size() &&
         "Linear weight size");
  weight_ = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic,
                                           Eigen::Dynamic, Eigen::RowMajor>>(
      weight.data(), weight_.rows(), weight_.cols());
}

std::vector<float> Linear::TorchWeight() const {
  std::vector<float> w(static_cast<size_t>(weight_.size()));
  Eigen::Map<
      Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      w.data(), weight_.rows(), weight_.cols()) = weight_;
  return w;
}

// -------------------------------------------------------------- LayerNorm

LayerNorm::LayerNorm(int dim)
    : weight_(Vec::Ones(dim)), bias_(Vec::Zero(dim)) {}

void LayerNorm::Forward(const ConstMatRef& in, MatRef out) const {
  assert(in.rows() == weight_.size() && out.rows() == in.rows() &&
         out.cols() == in.cols() && "LayerNorm shapes");
  const float inv_dim = 1.f / static_cast<float>(in.rows());
  for (Eigen::Index c = 0; c < in.cols(); ++c) {
    const auto x = in.col(c).array();
    const float mean = x.sum() * inv_dim;
    const float var = (x - mean).square().sum() * inv_dim;
    const float inv_std = 1.f / std::sqrt(var + kLayerNormEps);
    out.col(c).array() = (x - mean) * inv_std * weight_.array() + bias_.array();
  }
}

}  // namespace gestyle::model
