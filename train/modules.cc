#include "train/modules.h"

#include <cmath>
#include <limits>
#include <vector>

#include "Eigen/Core"
#include "gestyle/model/config.h"
#include "gestyle/model/tokens.h"
#include "gestyle/model/transformer.h"

namespace gestyle::train {
namespace {

namespace F = torch::nn::functional;
using model::kTokenDim;
using RowMat =
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMap = Eigen::Map<RowMat>;
using ConstRowMap = Eigen::Map<const RowMat>;

// out[i] = op(a[i]) op(b[i]) over the batch of contiguous rank-3 tensors,
// op = transpose where asked. Returns [batch, rows, cols].
torch::Tensor Gemm(const torch::Tensor& a, bool transpose_a,
                   const torch::Tensor& b, bool transpose_b) {
  const int64_t batch = a.size(0);
  const int64_t a_rows = a.size(1), a_cols = a.size(2);
  const int64_t b_rows = b.size(1), b_cols = b.size(2);
  const int64_t rows = transpose_a ? a_cols : a_rows;
  const int64_t inner = transpose_a ? a_rows : a_cols;
  const int64_t cols = transpose_b ? b_rows : b_cols;
  TORCH_CHECK(inner == (transpose_b ? b_cols : b_rows),
              "MatMul: inner dimensions differ");
  torch::Tensor out = torch::empty({batch, rows, cols}, a.options());
  const float* pa = a.data_ptr<float>();
  const float* pb = b.data_ptr<float>();
  float* pc = out.data_ptr<float>();
  for (int64_t i = 0; i < batch; ++i) {
    ConstRowMap ma(pa + i * a_rows * a_cols, a_rows, a_cols);
    ConstRowMap mb(pb + i * b_rows * b_cols, b_rows, b_cols);
    RowMap mc(pc + i * rows * cols, rows, cols);
    if (!transpose_a && !transpose_b) {
      mc.noalias() = ma * mb;
    } else if (!transpose_a) {
      mc.noalias() = ma * mb.transpose();
    } else if (!transpose_b) {
      mc.noalias() = ma.transpose() * mb;
    } else {
      mc.noalias() = ma.transpose() * mb.transpose();
    }
  }
  return out;
}

class MatMulFunction : public torch::autograd::Function<MatMulFunction> {
 public:
  // a, b: contiguous rank-3 float tensors of equal batch.
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx,
                               torch::Tensor a, torch::Tensor b,
                               bool transpose_b) {
    ctx->save_for_backward({a, b});
    ctx->saved_data["transpose_b"] = transpose_b;
    return Gemm(a, false, b, transpose_b);
  }

  static torch::autograd::tensor_list backward(
      torch::autograd::AutogradContext* ctx,
      torch::autograd::tensor_list grad_outputs) {
    const auto saved = ctx->get_saved_variables();
    const torch::Tensor& a = saved[0];
    const torch::Tensor& b = saved[1];
    const bool transpose_b = ctx->saved_data["transpose_b"].toBool();
    const torch::Tensor grad = grad_outputs[0].contiguous();
    torch::Tensor grad_a, grad_b;
    if (transpose_b) {
      // C = A B^T: dA = dC B, dB = dC^T A.
      if (ctx->needs_input_grad(0)) grad_a = Gemm(grad, false, b, false);
      if (ctx->needs_input_grad(1)) grad_b = Gemm(grad, true, a, false);
    } else {
      // C = A B: dA = dC B^T, dB = A^T dC.
      if (ctx->needs_input_grad(0)) grad_a = Gemm(grad, false, b, true);
      if (ctx->needs_input_grad(1)) grad_b = Gemm(a, true, grad, false);
    }
    return {grad_a, grad_b, torch::Tensor()};
  }
};

torch::nn::Conv1d MakeConv(int in, int out, int kernel, int stride,
                           int padding) {
  return torch::nn::Conv1d(torch::nn::Conv1dOptions(in, out, kernel)
                               .stride(stride)
                               .padding(padding));
}

torch::Tensor Upsample2x(const torch::Tensor& x) {
  return F::interpolate(x, F::InterpolateFuncOptions()
                               .scale_factor(std::vector<double>{2.0})
                               .mode(torch::kLinear)
                               .align_corners(false));
}

// LayerShape::kUpsample2xCausal: out[2j] = (x[j-1] + x[j]) / 2, out[2j+1] =
// x[j], x[-1] = x[0].
torch::Tensor Upsample2xCausal(const torch::Tensor& x) {
  const int64_t length = x.size(2);
  const torch::Tensor before =
      torch::cat({x.narrow(2, 0, 1), x.narrow(2, 0, length - 1)}, 2);
  const torch::Tensor even = 0.5 * (before + x);
  return torch::stack({even, x}, 3).reshape({x.size(0), x.size(1), 2 * length});
}

// The causal geometry's padding of a k3 convolution: kernel - 1 zeros before.
torch::Tensor PadBefore(const torch::Tensor& x, int kernel) {
  return F::pad(x, F::PadFuncOptions({kernel - 1, 0}));
}

torch::nn::Linear MakeLinear() {
  return torch::nn::Linear(torch::nn::LinearOptions(kTokenDim, kTokenDim));
}

torch::nn::LayerNorm MakeNorm() {
  return torch::nn::LayerNorm(
      torch::nn::LayerNormOptions({kTokenDim}).eps(model::kLayerNormEps));
}

}  // namespace

torch::Tensor MatMul(const torch::Tensor& a, const torch::Tensor& b,
                     bool transpose_b) {
  TORCH_CHECK(a.scalar_type() == torch::kFloat32 &&
                  b.scalar_type() == torch::kFloat32 && a.device().is_cpu() &&
                  b.device().is_cpu(),
              "MatMul: float32 CPU tensors only");
  TORCH_CHECK(a.dim() == b.dim() && (a.dim() == 2 || a.dim() == 3),
              "MatMul: rank-2 or rank-3 operands of equal rank, got ", a.dim(),
              " and ", b.dim());
  if (a.dim() == 2) {
    return MatMulFunction::apply(a.unsqueeze(0).contiguous(),
                                 b.unsqueeze(0).contiguous(), transpose_b)
        .squeeze(0);
  }
  TORCH_CHECK(a.size(0) == b.size(0), "MatMul: batch sizes differ (", a.size(0),
              " and ", b.size(0), ")");
  return MatMulFunction::apply(a.contiguous(), b.contiguous(), transpose_b);
}

torch::Tensor ApplyLinear(torch::nn::Linear& linear, const torch::Tensor& x) {
  const int64_t in = linear->weight.size(1);
  std::vector<int64_t> shape = x.sizes().vec();
  TORCH_CHECK(!shape.empty() && shape.back() == in,
              "ApplyLinear: last dimension must be ", in);
  shape.back() = linear->weight.size(0);
  const torch::Tensor y =
      MatMul(x.reshape({-1, in}), linear->weight, /*transpose_b=*/true) +
      linear->bias;
  return y.reshape(shape);
}

// ------------------------------------------------------------ Auto-encoder

EncoderImpl::EncoderImpl(model::Geometry geometry) : geometry_(geometry) {
  using model::kEncoderChannels;
  using model::kEncoderKernels;
  using model::kEncoderStrides;
  // The causal geometry pads in forward().
  const bool causal = geometry == model::Geometry::kCausal;
  auto padding = [causal](int i) {
    return causal ? 0 : model::kEncoderPadding[i];
  };
  conv0_ = register_module(
      "0", MakeConv(model::kInputChannels, kEncoderChannels[0],
                    kEncoderKernels[0], kEncoderStrides[0], padding(0)));
  conv1_ = register_module(
      "1", MakeConv(kEncoderChannels[0], kEncoderChannels[1],
                    kEncoderKernels[1], kEncoderStrides[1], padding(1)));
  conv2_ = register_module(
      "2", MakeConv(kEncoderChannels[1], kEncoderChannels[2],
                    kEncoderKernels[2], kEncoderStrides[2], padding(2)));
}

torch::Tensor EncoderImpl::forward(const torch::Tensor& frames) {
  TORCH_CHECK(frames.dim() == 3 && frames.size(1) == model::kInputChannels &&
                  frames.size(2) >= 1,
              "Encoder: frames must be [B, ", model::kInputChannels, ", T]");
  torch::Tensor h = torch::gelu(conv0_(frames));
  if (geometry_ == model::Geometry::kCausal) {
    h = torch::gelu(conv1_(PadBefore(h, model::kEncoderKernels[1])));
    return torch::gelu(conv2_(PadBefore(h, model::kEncoderKernels[2])));
  }
  h = torch::gelu(conv1_(h));
  return torch::gelu(conv2_(h));
}

DecoderImpl::DecoderImpl(int hidden0, int hidden1, int out_channels,
                         model::Geometry geometry)
    : geometry_(geometry) {
  const int padding =
      geometry == model::Geometry::kCausal ? 0 : model::kDecoderPadding;
  conv0_ = register_module("0", MakeConv(model::kLatentDim, hidden0,
                                         model::kDecoderKernel, 1, padding));
  conv1_ = register_module(
      "1", MakeConv(hidden0, hidden1, model::kDecoderKernel, 1, padding));
  conv2_ = register_module("2", MakeConv(hidden1, out_channels, 1, 1, 0));
}

torch::Tensor DecoderImpl::forward(const torch::Tensor& latents,
                                   int64_t frames) {
  TORCH_CHECK(latents.dim() == 3 && latents.size(1) == model::kLatentDim &&
                  latents.size(2) >= 1,
              "Decoder: latents must be [B, ", model::kLatentDim, ", L]");
  TORCH_CHECK(frames >= 1 && frames <= 4 * latents.size(2), "Decoder: ", frames,
              " frames from ", latents.size(2), " latents");
  if (geometry_ == model::Geometry::kCausal) {
    constexpr int k = model::kDecoderKernel;
    torch::Tensor h =
        torch::gelu(conv0_(PadBefore(Upsample2xCausal(latents), k)));
    h = torch::gelu(conv1_(PadBefore(Upsample2xCausal(h), k)));
    return conv2_(h.narrow(2, 0, frames));
  }
  torch::Tensor h = torch::gelu(conv0_(Upsample2x(latents)));
  h = torch::gelu(conv1_(Upsample2x(h)));
  return conv2_(h.narrow(2, 0, frames));
}

AutoencoderImpl::AutoencoderImpl(model::Geometry geometry)
    : geometry_(geometry) {
  encoder = register_module("encoder", Encoder(geometry));
  upper = register_module("upper", Decoder(model::kUpperDecoderChannels[0],
                                           model::kUpperDecoderChannels[1],
                                           model::kUpperChannels, geometry));
  lower = register_module("lower", Decoder(model::kLowerDecoderChannels[0],
                                           model::kLowerDecoderChannels[1],
                                           model::kLowerChannels, geometry));
}

// ------------------------------------------------------------------ Tokens

torch::Tensor Tokenize(const torch::Tensor& latents) {
  TORCH_CHECK(latents.dim() == 3 && latents.size(1) == model::kLatentDim &&
                  latents.size(2) >= model::kTokenStride,
              "Tokenize: latents must be [B, ", model::kLatentDim,
              ", L] with L >= ", model::kTokenStride);
  const int64_t length = latents.size(2);
  const int64_t tokens = model::TokenCount(length);
  std::vector<int64_t> index;
  index.reserve(tokens * model::kTokenLatents);
  for (int64_t n = 0; n < tokens; ++n) {
    for (int j = 0; j < model::kTokenLatents; ++j) {
      index.push_back(std::min(n * model::kTokenStride + j, length - 1));
    }
  }
  const torch::Tensor idx = torch::tensor(index, torch::kInt64);
  return latents.transpose(1, 2).index_select(1, idx).reshape(
      {latents.size(0), tokens, kTokenDim});
}

torch::Tensor Merge(const torch::Tensor& tokens, int64_t latent_length,
                    model::Geometry geometry) {
  TORCH_CHECK(tokens.dim() == 3 && tokens.size(2) == kTokenDim &&
                  tokens.size(1) >= 1 &&
                  model::TokenCount(latent_length) == tokens.size(1),
              "Merge: ", tokens.size(1), " tokens do not make ", latent_length,
              " latents");
  const int64_t n_tokens = tokens.size(1);
  // weights[k, 4n + j]: share of token n's slot j in latent k = 2n + j.
  torch::Tensor weights =
      torch::zeros({latent_length, n_tokens * model::kTokenLatents});
  auto w = weights.accessor<float, 2>();
  if (geometry == model::Geometry::kCausal) {
    for (int64_t k = 0; k < latent_length; ++k) {
      const int64_t n = model::FirstTokenOfLatent(k);
      w[k][n * model::kTokenLatents + (k - n * model::kTokenStride)] = 1.f;
    }
  } else {
    std::vector<float> total(latent_length, 0.f);
    for (int64_t n = 0; n < n_tokens; ++n) {
      for (int j = 0; j < model::kTokenLatents; ++j) {
        const int64_t k = n * model::kTokenStride + j;
        if (k < latent_length) total[k] += model::kMergeWeights[j];
      }
    }
    for (int64_t n = 0; n < n_tokens; ++n) {
      for (int j = 0; j < model::kTokenLatents; ++j) {
        const int64_t k = n * model::kTokenStride + j;
        if (k < latent_length) {
          w[k][n * model::kTokenLatents + j] =
              model::kMergeWeights[j] / total[k];
        }
      }
    }
  }
  const torch::Tensor slots = tokens.reshape(
      {tokens.size(0), n_tokens * model::kTokenLatents, model::kLatentDim});
  return torch::matmul(weights, slots).transpose(1, 2);
}

// ------------------------------------------------------------- Transformer

torch::Tensor PositionEncodings(int64_t first_position, int64_t count) {
  torch::Tensor out = torch::empty({count, kTokenDim});
  auto o = out.accessor<float, 2>();
  for (int i = 0; i < kTokenDim / 2; ++i) {
    const double divisor =
        std::pow(10000.0, (2.0 * i) / static_cast<double>(kTokenDim));
    for (int64_t p = 0; p < count; ++p) {
      const double angle = static_cast<double>(first_position + p) / divisor;
      o[p][2 * i] = static_cast<float>(std::sin(angle));
      o[p][2 * i + 1] = static_cast<float>(std::cos(angle));
    }
  }
  return out;
}

torch::Tensor EncoderMask(int64_t first_index, int64_t count,
                          int future_limit) {
  TORCH_CHECK(
      first_index >= 0 && future_limit >= 0 && future_limit <= model::kOmega,
      "EncoderMask: first index ", first_index, ", future limit ",
      future_limit);
  torch::Tensor mask = torch::zeros({count + 1, count + 1}, torch::kBool);
  auto m = mask.accessor<bool, 2>();
  for (int64_t j = 0; j <= count; ++j) m[0][j] = true;
  for (int64_t i = 0; i < count; ++i) {
    const int64_t index = first_index + i;
    m[i + 1][0] = model::AttendsCls(index);
    const model::TokenBand band = model::AttentionBand(index, future_limit);
    const int64_t lo = std::max<int64_t>(band.first - first_index, 0);
    const int64_t hi = std::min<int64_t>(band.last - first_index, count - 1);
    for (int64_t j = lo; j <= hi; ++j) m[i + 1][j + 1] = true;
  }
  return mask;
}

AttentionImpl::AttentionImpl() {
  q = register_module("q", MakeLinear());
  k = register_module("k", MakeLinear());
  v = register_module("v", MakeLinear());
  out = register_module("out", MakeLinear());
}

MlpImpl::MlpImpl() {
  fc0 = register_module("0", MakeLinear());
  fc2 = register_module("2", MakeLinear());
}

torch::Tensor MlpImpl::forward(const torch::Tensor& x) {
  return ApplyLinear(fc2, torch::gelu(ApplyLinear(fc0, x)));
}

StyleEncoderImpl::StyleEncoderImpl() {
  // ViT's class-token initialisation scale.
  cls = register_parameter("cls", torch::randn({kTokenDim}) * 0.02);
  norm = register_module("norm", MakeNorm());
  attn = register_module("attn", Attention());
  mlp = register_module("mlp", Mlp());
}

EncoderOutput StyleEncoderImpl::forward(const torch::Tensor& tokens,
                                        int64_t first_index, int future_limit) {
  TORCH_CHECK(
      tokens.dim() == 3 && tokens.size(2) == kTokenDim && tokens.size(1) >= 1,
      "StyleEncoder: tokens must be [B, N, ", kTokenDim, "], N >= 1");
  const int64_t batch = tokens.size(0);
  const int64_t n = tokens.size(1);
  const torch::Tensor mask = EncoderMask(first_index, n, future_limit);
  const torch::Tensor x_tokens =
      tokens +
      PositionEncodings(model::TokenPosition(first_index), n).unsqueeze(0);
  const torch::Tensor x_cls = (cls + PositionEncodings(0, 1).squeeze(0))
                                  .view({1, 1, kTokenDim})
                                  .expand({batch, 1, kTokenDim});
  const torch::Tensor x = torch::cat({x_cls, x_tokens}, 1);
  const torch::Tensor h = norm(x);
  const torch::Tensor q = ApplyLinear(attn->q, h);
  const torch::Tensor k = ApplyLinear(attn->k, h);
  const torch::Tensor v = ApplyLinear(attn->v, h);
  const torch::Tensor scores =
      (MatMul(q, k, /*transpose_b=*/true) * model::kAttentionScale)
          .masked_fill(mask.logical_not(),
                       -std::numeric_limits<float>::infinity());
  const torch::Tensor y =
      x + ApplyLinear(attn->out, MatMul(torch::softmax(scores, -1), v));
  const torch::Tensor out = y + mlp(norm(y));
  return {out.slice(1, 1), out.select(1, 0), k.slice(1, 1)};
}

StyleDecoderImpl::StyleDecoderImpl() {
  norm = register_module("norm", MakeNorm());
  attn = register_module("attn", Attention());
  mlp = register_module("mlp", Mlp());
}

torch::Tensor StyleDecoderImpl::forward(const torch::Tensor& content_encoded,
                                        const torch::Tensor& style_encoded) {
  TORCH_CHECK(content_encoded.dim() == 3 && style_encoded.dim() == 3 &&
                  content_encoded.size(2) == kTokenDim &&
                  style_encoded.size(2) == kTokenDim &&
                  style_encoded.size(1) >= 1,
              "StyleDecoder: inputs must be [B, N, ", kTokenDim, "]");
  const torch::Tensor hc = norm(content_encoded);
  const torch::Tensor hs = norm(style_encoded);
  const torch::Tensor q = ApplyLinear(attn->q, hc);
  const torch::Tensor k = ApplyLinear(attn->k, hs);
  const torch::Tensor v = ApplyLinear(attn->v, hs);
  const torch::Tensor p = torch::softmax(
      MatMul(q, k, /*transpose_b=*/true) * model::kAttentionScale, -1);
  const torch::Tensor y =
      content_encoded + ApplyLinear(attn->out, MatMul(p, v));
  return y + mlp(norm(y));
}

torch::Tensor SoftSwap(const torch::Tensor& decoded,
                       const torch::Tensor& style_encoded,
                       const torch::Tensor& style_tokens) {
  const torch::Tensor weights =
      torch::softmax(MatMul(decoded, style_encoded, /*transpose_b=*/true), -1);
  return MatMul(weights, style_tokens);
}

GestyleNetImpl::GestyleNetImpl(model::Geometry geometry) {
  ae = register_module("ae", Autoencoder(geometry));
  te = register_module("te", StyleEncoder());
  td = register_module("td", StyleDecoder());
}

torch::Tensor GestyleNetImpl::EncodeTokens(const torch::Tensor& frames) {
  return Tokenize(ae->encoder(frames));
}

StyleSide GestyleNetImpl::EncodeStyle(const torch::Tensor& style_tokens) {
  EncoderOutput e = te(style_tokens, 0, model::kOmega);
  return {style_tokens, e.tokens, e.cls};
}

StyleSide GestyleNetImpl::EncodeLibrary(
    const std::vector<torch::Tensor>& clip_tokens) {
  TORCH_CHECK(!clip_tokens.empty(), "EncodeLibrary: no clips");
  if (clip_tokens.size() == 1) return EncodeStyle(clip_tokens[0]);
  std::vector<torch::Tensor> encoded, cls;
  for (const torch::Tensor& t : clip_tokens) {
    EncoderOutput e = te(t, 0, model::kOmega);
    encoded.push_back(e.tokens);
    cls.push_back(e.cls);
  }
  return {torch::cat(clip_tokens, 1), torch::cat(encoded, 1),
          torch::stack(cls, 0).mean(0)};
}

torch::Tensor GestyleNetImpl::TransferTokens(
    const torch::Tensor& content_tokens, int64_t first_index, int future_limit,
    const StyleSide& style) {
  const torch::Tensor encoded =
      te(content_tokens, first_index, future_limit).tokens;
  return SoftSwap(td(encoded, style.encoded), style.encoded, style.tokens);
}

TransferOutput Transfer(GestyleNet& net, const torch::Tensor& content_upper,
                        const torch::Tensor& style_upper, int future_limit) {
  TORCH_CHECK(
      content_upper.dim() == 3 && content_upper.size(2) >= model::kMinFrames &&
          style_upper.dim() == 3 && style_upper.size(2) >= model::kMinFrames,
      "Transfer: clips need at least ", model::kMinFrames, " frames");
  const int64_t frames = content_upper.size(2);
  const torch::Tensor latents = net->ae->encoder(content_upper);
  const StyleSide style = net->EncodeStyle(net->EncodeTokens(style_upper));
  const torch::Tensor swapped =
      net->TransferTokens(Tokenize(latents), 0, future_limit, style);
  const torch::Tensor merged = Merge(swapped, latents.size(2), net->geometry());
  return {net->ae->upper(merged, frames), net->ae->lower(merged, frames)};
}

}  // namespace gestyle::train
