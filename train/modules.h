// The gestyle networks in libtorch: the training mirror of core's runtime
// (gestyle/model/*.h), one module per runtime class, held to it by the parity
// tests in tests/train/modules_test.cc.
//
// Parameter paths are the model file's tensor names (gestyle/model/model.h):
// GestyleNet::named_parameters() yields "ae.encoder.0.weight" ...
// "te.cls", "te.attn.q.weight" ... "td.mlp.2.bias", exactly the runtime's set.
//
// Layouts: motion and latents are [B, channels, time] (torch.nn.Conv1d);
// token sequences are [B, N, kTokenDim] (one token per row). All float32 on
// the CPU.
//
// Dense products go through MatMul(), an autograd function on Eigen's GEMM:
// Debian's libtorch calls the netlib reference BLAS, which is 10-20x slower on
// the transformer's 64-wide products. Convolutions stay on libtorch (oneDNN).
#ifndef GESTYLE_TRAIN_MODULES_H_
#define GESTYLE_TRAIN_MODULES_H_

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "gestyle/model/config.h"

namespace gestyle::train {

// a @ b (transpose_b: a @ b^T) for float32 tensors of rank 2 ([n, k] x
// [k, m]) or rank 3 with equal batch ([B, n, k] x [B, k, m]); differentiable
// in both arguments. Throws c10::Error (TORCH_CHECK) on other shapes.
torch::Tensor MatMul(const torch::Tensor& a, const torch::Tensor& b,
                     bool transpose_b = false);

// torch.nn.functional.linear through MatMul: x [..., in] -> [..., out].
torch::Tensor ApplyLinear(torch::nn::Linear& linear, const torch::Tensor& x);

// ------------------------------------------------------------ Auto-encoder

// ae.encoder: conv(39->64,k1) GeLU, conv(64->32,k3,s2,p1) GeLU,
// conv(32->16,k3,s2,p1) GeLU. [B, 39, T] -> [B, 16, LatentLength(T)].
// The causal geometry (model/config.h) pads each k3 convolution before its
// input only.
class EncoderImpl : public torch::nn::Module {
 public:
  explicit EncoderImpl(model::Geometry geometry = model::Geometry::kCentered);
  torch::Tensor forward(const torch::Tensor& frames);

 private:
  model::Geometry geometry_;
  torch::nn::Conv1d conv0_{nullptr}, conv1_{nullptr}, conv2_{nullptr};
};
TORCH_MODULE(Encoder);

// ae.upper / ae.lower: upsample x2 (linear, align_corners=false), conv k3 p1
// GeLU, upsample x2, conv k3 p1 GeLU, conv k1. [B, 16, L] -> [B, out, frames]
// (the first `frames` <= 4L of the 4L decoded frames).
// The causal geometry: the causal upsampling (model/layers.h
// LayerShape::kUpsample2xCausal) and the convolutions padded before.
class DecoderImpl : public torch::nn::Module {
 public:
  DecoderImpl(int hidden0, int hidden1, int out_channels,
              model::Geometry geometry = model::Geometry::kCentered);
  torch::Tensor forward(const torch::Tensor& latents, int64_t frames);

 private:
  model::Geometry geometry_;
  torch::nn::Conv1d conv0_{nullptr}, conv1_{nullptr}, conv2_{nullptr};
};
TORCH_MODULE(Decoder);

class AutoencoderImpl : public torch::nn::Module {
 public:
  explicit AutoencoderImpl(
      model::Geometry geometry = model::Geometry::kCentered);
  model::Geometry geometry() const { return geometry_; }
  Encoder encoder{nullptr};
  Decoder upper{nullptr};
  Decoder lower{nullptr};

 private:
  model::Geometry geometry_;
};
TORCH_MODULE(Autoencoder);

// ------------------------------------------------------------------ Tokens

// [B, 16, L] (L >= 2) -> [B, TokenCount(L), 64]: token n = latents 2n..2n+3
// concatenated, frames past the end replicating latent L-1 (model/tokens.h).
torch::Tensor Tokenize(const torch::Tensor& latents);
// Inverse cross-fade with kMergeWeights: [B, N, 64] -> [B, 16, L],
// TokenCount(L) == N; the causal geometry takes the oldest covering token's
// slot (model/tokens.h).
torch::Tensor Merge(const torch::Tensor& tokens, int64_t latent_length,
                    model::Geometry geometry = model::Geometry::kCentered);

// ------------------------------------------------------------- Transformer

// Sinusoidal encodings of sequence positions first .. first+count-1, computed
// in double and rounded to float: [count, 64].
torch::Tensor PositionEncodings(int64_t first_position, int64_t count);

// Attention mask of TE over [CLS, g_first, ..., g_first+count-1]: [count+1,
// count+1] bool, true where row attends column (model/transformer.h "Mask").
torch::Tensor EncoderMask(int64_t first_index, int64_t count, int future_limit);

// <prefix>.attn.{q,k,v,out}.
class AttentionImpl : public torch::nn::Module {
 public:
  AttentionImpl();
  torch::nn::Linear q{nullptr}, k{nullptr}, v{nullptr}, out{nullptr};
};
TORCH_MODULE(Attention);

// <prefix>.mlp.{0,2} (torch.nn.Sequential(Linear, GELU, Linear) numbering).
class MlpImpl : public torch::nn::Module {
 public:
  MlpImpl();
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::Linear fc0{nullptr}, fc2{nullptr};
};
TORCH_MODULE(Mlp);

struct EncoderOutput {
  torch::Tensor tokens;  // [B, N, 64] TE outputs of the gesture tokens
  torch::Tensor cls;     // [B, 64] TE output of the CLS token
  torch::Tensor keys;    // [B, N, 64] Wk LN(g + p) + bk of the gesture tokens
};

// te: learnable CLS at position 0, gesture token n (absolute index
// first_index + i for row i) at position n + 1, band mask with future limit.
class StyleEncoderImpl : public torch::nn::Module {
 public:
  StyleEncoderImpl();
  // tokens: [B, N, 64], N >= 1; every row of the batch shares the positions.
  EncoderOutput forward(const torch::Tensor& tokens, int64_t first_index,
                        int future_limit);

  torch::Tensor cls;
  torch::nn::LayerNorm norm{nullptr};
  Attention attn{nullptr};
  Mlp mlp{nullptr};
};
TORCH_MODULE(StyleEncoder);

// td: cross-attention from LN(content) to LN(style) with the same LayerNorm,
// no mask. [B, N, 64] x [B, M, 64] -> [B, N, 64].
class StyleDecoderImpl : public torch::nn::Module {
 public:
  StyleDecoderImpl();
  torch::Tensor forward(const torch::Tensor& content_encoded,
                        const torch::Tensor& style_encoded);

  torch::nn::LayerNorm norm{nullptr};
  Attention attn{nullptr};
  Mlp mlp{nullptr};
};
TORCH_MODULE(StyleDecoder);

// Soft swap (eq. 4): softmax over style tokens of decoded . style_encoded^T
// (raw dot product) blending the raw style tokens. [B, N, 64].
torch::Tensor SoftSwap(const torch::Tensor& decoded,
                       const torch::Tensor& style_encoded,
                       const torch::Tensor& style_tokens);

// TE and TD of one style clip as the runtime's StyleBank holds them:
// positions from 0, full band.
struct StyleSide {
  torch::Tensor tokens;   // gs [B, M, 64]
  torch::Tensor encoded;  // TE(gs)
  torch::Tensor cls;      // CLS output
};

// The whole model: ae, te, td.
class GestyleNetImpl : public torch::nn::Module {
 public:
  explicit GestyleNetImpl(
      model::Geometry geometry = model::Geometry::kCentered);

  model::Geometry geometry() const { return ae->geometry(); }

  // Upper-body frames [B, 39, T] -> tokens [B, N, 64].
  torch::Tensor EncodeTokens(const torch::Tensor& frames);
  StyleSide EncodeStyle(const torch::Tensor& style_tokens);
  // A style library as model::StyleBank::Build(clips) holds it: each clip
  // [1, M_i, 64] through TE on its own (positions from 0, full band), the
  // clips' tokens concatenated in the order given, CLS = the mean of theirs.
  StyleSide EncodeLibrary(const std::vector<torch::Tensor>& clip_tokens);
  // Swapped tokens of content tokens [B, N, 64] (absolute first index,
  // future limit) against a style.
  torch::Tensor TransferTokens(const torch::Tensor& content_tokens,
                               int64_t first_index, int future_limit,
                               const StyleSide& style);

  Autoencoder ae{nullptr};
  StyleEncoder te{nullptr};
  StyleDecoder td{nullptr};
};
TORCH_MODULE(GestyleNet);

// Model::Transfer in torch: content upper body [B, 39, T] (T >= kMinFrames),
// positions from 0, against style upper body [B, 39, T_s]; returns the upper
// [B, 39, T] and lower [B, 24, T] bodies.
struct TransferOutput {
  torch::Tensor upper;
  torch::Tensor lower;
};
TransferOutput Transfer(GestyleNet& net, const torch::Tensor& content_upper,
                        const torch::Tensor& style_upper, int future_limit);

}  // namespace gestyle::train

#endif  // GESTYLE_TRAIN_MODULES_H_
