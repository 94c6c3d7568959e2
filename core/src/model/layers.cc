#include "gestyle/model/layers.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "gestyle/model/config.h"
#include "gestyle/model/kernels.h"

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

constexpr internal::GeluCoefficients kGeluCoefficients = {
    {kAlpha[0], kAlpha[1], kAlpha[2], kAlpha[3], kAlpha[4], kAlpha[5],
     kAlpha[6]},
    {kBeta[0], kBeta[1], kBeta[2], kBeta[3], kBeta[4]},
    kInvSqrt2,
    4.f};

void GeluContiguous(float* data, std::ptrdiff_t n) {
  if (ActiveKernelIsa() == KernelIsa::kAvx512) {
    internal::GeluAvx512(data, n, kGeluCoefficients);
    return;
  }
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

// ----------------------------------------------------------- PackedMatrix

PackedMatrix PackedMatrix::Of(const ConstMatRef& a) {
  PackedMatrix p;
  p.rows_ = a.rows();
  p.cols_ = a.cols();
  p.ld_ = PackedRows(a.rows());
  p.data_.assign(static_cast<size_t>(p.ld_ * p.cols_), 0.f);
  for (int64_t c = 0; c < p.cols_; ++c) {
    Eigen::Map<Vec>(p.data_.data() + c * p.ld_, p.rows_) = a.col(c);
  }
  return p;
}

PackedMatrix PackedMatrix::OfTranspose(const ConstMatRef& a) {
  return Of(a.transpose());
}

namespace {

// out = bias + A X, or out += bias + A X, through the product kernel
// (kernels.h): A packed (leading dimension lda), X's columns ldx floats
// apart (a convolution's windows overlap), bias null for none.
void Product(const float* a, int64_t lda, int64_t rows, int64_t depth,
             const float* bias, const float* x, int64_t ldx, int64_t cols,
             MatRef out, bool accumulate) {
  assert(out.rows() == rows && out.cols() == cols && "Product shapes");
  GemmArgs gemm;
  gemm.w = a;
  gemm.ldw = lda;
  gemm.rows = rows;
  gemm.depth = depth;
  gemm.bias = bias;
  gemm.x = x;
  gemm.ldx = ldx;
  gemm.cols = cols;
  gemm.out = out.data();
  gemm.ldo = out.outerStride();
  gemm.accumulate = accumulate;
  Gemm(gemm);
}

}  // namespace

void MultiplyPacked(const PackedMatrix& a, const ConstMatRef& x, MatRef out) {
  assert(x.rows() == a.cols() && "MultiplyPacked shapes");
  Product(a.data(), a.ld(), a.rows(), a.cols(), nullptr, x.data(),
          x.outerStride(), x.cols(), out, false);
}

void MultiplyAligned(const ConstMatRef& a, const ConstMatRef& x, MatRef out) {
  assert(a.rows() % kGemmRowAlign == 0 && a.outerStride() == a.rows() &&
         "MultiplyAligned: rows not aligned");
  assert(x.rows() == a.cols() && "MultiplyAligned shapes");
  Product(a.data(), a.outerStride(), a.rows(), a.cols(), nullptr, x.data(),
          x.outerStride(), x.cols(), out, false);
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
      bias_(Vec::Zero(out_channels)),
      packed_(PackedMatrix::Of(weight_)) {
  assert(in_channels > 0 && out_channels > 0 && kernel > 0 && stride > 0 &&
         padding >= 0 && "invalid Conv1d geometry");
}

int64_t Conv1d::OutputLength(int64_t in_length) const {
  const int64_t span = in_length + 2 * static_cast<int64_t>(padding_);
  if (in_length <= 0 || span < kernel_) return 0;
  return (span - kernel_) / stride_ + 1;
}

void Conv1d::Forward(const ConstMatRef& in, MatRef out) const {
  assert(in.rows() == in_channels_ && "Conv1d input channels");
  assert(out.rows() == out_channels_ && out.cols() == OutputLength(in.cols()) &&
         "Conv1d output shape");
  if (out.cols() == 0) return;
  Mat padded = Mat::Zero(in_channels_, in.cols() + 2 * padding_);
  padded.middleCols(padding_, in.cols()) = in;
  ForwardPadded(padded, out, Activation::kNone);
}

void Conv1d::ForwardPadded(const ConstMatRef& padded, MatRef out,
                           Activation act) const {
  const Eigen::Index n = out.cols();
  assert(padded.rows() == in_channels_ && out.rows() == out_channels_ &&
         "Conv1d shapes");
  assert(n >= 1 && padded.cols() >= (n - 1) * stride_ + kernel_ &&
         "Conv1d padded input too short");
  // Window t is kernel consecutive columns starting at column t * stride:
  // kernel * in_channels contiguous floats, in the order of weight_'s taps
  // (for kernel 1, one column of any stride).
  int64_t ldx = stride_ * padded.outerStride();
  if (kernel_ > 1) {
    assert(padded.outerStride() == in_channels_ &&
           "Conv1d padded input must have contiguous columns");
    ldx = static_cast<int64_t>(stride_) * in_channels_;
  }
  Product(packed_.data(), packed_.ld(), out_channels_, weight_.cols(),
          bias_.data(), padded.data(), ldx, n, out, false);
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
  packed_ = PackedMatrix::Of(weight_);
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

void Upsample2xPadded(const ConstMatRef& padded, int64_t first_output,
                      MatRef out) {
  const LayerShape shape = LayerShape::Upsample(static_cast<int>(out.rows()));
  const int64_t base = shape.FirstPadded(first_output);
  assert(padded.rows() == out.rows() && "Upsample2x channels");
  for (Eigen::Index k = 0; k < out.cols(); ++k) {
    const int64_t t = first_output + k;
    const auto c = static_cast<Eigen::Index>(shape.FirstPadded(t) - base);
    assert(c + 1 < padded.cols() && "Upsample2x window too short");
    if (t % 2 == 0) {
      out.col(k) = 0.25f * padded.col(c) + 0.75f * padded.col(c + 1);
    } else {
      out.col(k) = 0.75f * padded.col(c) + 0.25f * padded.col(c + 1);
    }
  }
}

void Upsample2xCausalPadded(const ConstMatRef& padded, int64_t first_output,
                            MatRef out) {
  const LayerShape shape =
      LayerShape::CausalUpsample(static_cast<int>(out.rows()));
  const int64_t base = shape.FirstPadded(first_output);
  assert(padded.rows() == out.rows() && "Upsample2xCausal channels");
  for (Eigen::Index k = 0; k < out.cols(); ++k) {
    const int64_t t = first_output + k;
    const auto c = static_cast<Eigen::Index>(shape.FirstPadded(t) - base);
    assert(c + 1 < padded.cols() && "Upsample2xCausal window too short");
    if (t % 2 == 0) {
      out.col(k) = 0.5f * (padded.col(c) + padded.col(c + 1));
    } else {
      out.col(k) = padded.col(c + 1);
    }
  }
}

void Upsample2x(const ConstMatRef& in, MatRef out) {
  const Eigen::Index n = in.cols();
  assert(n >= 1 && "Upsample2x needs at least one column");
  assert(out.rows() == in.rows() && out.cols() == 2 * n &&
         "Upsample2x output shape");
  const Layer layer{LayerShape::Upsample(static_cast<int>(in.rows()))};
  Mat padded(in.rows(), n + 2);
  padded.middleCols(1, n) = in;
  layer.FillLead(padded);
  layer.FillTrail(padded, n + 1);
  Upsample2xPadded(padded, 0, out);
}

// ---------------------------------------------------------- layer stacks

void Layer::Forward(const ConstMatRef& window, int64_t first_output,
                    MatRef out) const {
  if (shape.kind == LayerShape::Kind::kUpsample2x) {
    Upsample2xPadded(window, first_output, out);
  } else if (shape.kind == LayerShape::Kind::kUpsample2xCausal) {
    Upsample2xCausalPadded(window, first_output, out);
  } else {
    conv->ForwardPadded(window, out, shape.act);
  }
}

void Layer::FillLead(MatRef padded) const {
  const int lead = shape.lead();
  if (shape.upsample()) {
    padded.leftCols(lead).colwise() = padded.col(lead);
  } else {
    padded.leftCols(lead).setZero();
  }
}

void Layer::FillTrail(MatRef padded, int64_t end) const {
  auto trail = padded.middleCols(end, shape.trail());
  if (shape.upsample()) {
    trail.colwise() = padded.col(end - 1);
  } else {
    trail.setZero();
  }
}

int64_t StackOutputLength(absl::Span<const Layer> stack, int64_t t) {
  for (const Layer& layer : stack) t = layer.shape.OutputLength(t);
  return t;
}

int64_t StackLastInput(absl::Span<const LayerShape> stack, int64_t out) {
  for (size_t i = stack.size(); i-- > 0;) out = stack[i].LastInput(out);
  return out;
}

int64_t StackLastInput(absl::Span<const Layer> stack, int64_t out) {
  for (size_t i = stack.size(); i-- > 0;) out = stack[i].shape.LastInput(out);
  return out;
}

void ForwardStack(absl::Span<const Layer> stack, const ConstMatRef& in,
                  MatRef out) {
  const size_t n = stack.size();
  assert(n >= 1 && in.cols() >= 1 && in.rows() == stack[0].shape.in_channels &&
         out.rows() == stack.back().shape.out_channels && "stack shapes");
  // full[i]: columns of layer i's input; need[i]: the ones the outputs asked
  // for read (layer i's input is layer i - 1's output).
  std::vector<int64_t> full(n + 1);
  std::vector<int64_t> need(n + 1);
  full[0] = in.cols();
  for (size_t i = 0; i < n; ++i) {
    full[i + 1] = stack[i].shape.OutputLength(full[i]);
  }
  assert(out.cols() >= 1 && out.cols() <= full[n] && "stack output length");
  need[n] = out.cols();
  for (size_t i = n; i-- > 0;) {
    need[i] = std::min(full[i], stack[i].shape.LastInput(need[i + 1] - 1) + 1);
  }
  // Layer i's input with its padding; the trailing padding only when every
  // column is computed (otherwise no output asked for reads past them).
  auto padded_input = [&](size_t i) {
    const LayerShape& s = stack[i].shape;
    return Mat(s.in_channels, s.lead() + need[i] + s.trail());
  };
  auto fill_padding = [&](size_t i, Mat& padded) {
    stack[i].FillLead(padded);
    if (need[i] == full[i]) {
      stack[i].FillTrail(padded, stack[i].shape.lead() + need[i]);
    }
  };
  Mat buffer = padded_input(0);
  buffer.middleCols(stack[0].shape.lead(), need[0]) = in.leftCols(need[0]);
  fill_padding(0, buffer);
  for (size_t i = 0; i + 1 < n; ++i) {
    Mat next = padded_input(i + 1);
    stack[i].Forward(buffer, 0,
                     next.middleCols(stack[i + 1].shape.lead(), need[i + 1]));
    fill_padding(i + 1, next);
    buffer = std::move(next);
  }
  stack[n - 1].Forward(buffer, 0, out);
}

// ----------------------------------------------------------------- Linear

Linear::Linear(int in_features, int out_features)
    : weight_(Mat::Zero(out_features, in_features)),
      bias_(Vec::Zero(out_features)),
      packed_(PackedMatrix::Of(weight_)) {}

void Linear::Apply(const ConstMatRef& in, MatRef out, bool accumulate) const {
  assert(in.rows() == weight_.cols() && out.cols() == in.cols() &&
         "Linear shapes");
  Product(packed_.data(), packed_.ld(), weight_.rows(), weight_.cols(),
          bias_.data(), in.data(), in.outerStride(), in.cols(), out,
          accumulate);
}

void Linear::Forward(const ConstMatRef& in, MatRef out) const {
  Apply(in, out, false);
}

void Linear::ForwardAccumulate(const ConstMatRef& in, MatRef out) const {
  Apply(in, out, true);
}

void Linear::SetTorchWeight(absl::Span<const float> weight) {
  assert(static_cast<Eigen::Index>(weight.size()) == weight_.size() &&
         "Linear weight size");
  weight_ = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic,
                                           Eigen::Dynamic, Eigen::RowMajor>>(
      weight.data(), weight_.rows(), weight_.cols());
  packed_ = PackedMatrix::Of(weight_);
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
