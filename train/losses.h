// Training losses (paper §3.5, eqs. 5-12; DESIGN.md "Training").
#ifndef GESTYLE_TRAIN_LOSSES_H_
#define GESTYLE_TRAIN_LOSSES_H_

#include <torch/torch.h>

#include <cstdint>

#include "train/modules.h"

namespace gestyle::train {

// ------------------------------------------------------------ Auto-encoder

// Exp map of rotation vectors [..., 3] to unit quaternions [..., 4] as
// (w, x, y, z); smooth (finite value and gradient) at the zero vector.
torch::Tensor RotationVectorToQuaternion(const torch::Tensor& rotation_vectors);

// Geodesic angle between the rotations of two rotation-vector tensors of
// shape [B, 3J, T] (joint j in channels 3j..3j+2, the representation's
// layout): angle = 2 atan2(|vec(q_a^-1 q_b)|, |w(q_a^-1 q_b)|) in [0, pi],
// [B, J, T]. Sign-invariant (q and -q give the same angle); differentiable
// everywhere, with |vec| regularised by 1e-12 so that identical rotations
// have a finite gradient (the angle is then 2e-6 rad, not 0).
torch::Tensor GeodesicAngles(const torch::Tensor& a, const torch::Tensor& b);

// Squared-angle sums of one forward pass, to be pooled over passes of
// different lengths: loss = sum / count.
struct AngleSums {
  torch::Tensor upper_sum;  // sum of squared angles over 13 upper joints
  torch::Tensor lower_sum;  // ... over the 8 leg joints
  int64_t upper_count = 0;  // joint-frames summed
  int64_t lower_count = 0;
};
// The auto-encoder's reconstruction of one batch of equal-length windows:
// upper [B, 39, T] in, both decoders out, compared with upper and lower.
AngleSums AutoencoderAngles(Autoencoder& ae, const torch::Tensor& upper,
                            const torch::Tensor& lower);

// ------------------------------------------------------------- Transformer

// ||a - b||_tau: the mean over tokens of each token's L2 norm, averaged over
// the batch. a, b: [B, N, 64].
torch::Tensor TokenDistance(const torch::Tensor& a, const torch::Tensor& b);

// m(g) of eq. 9: cosine self-similarity of keys [B, N, 64] -> [B, N, N].
torch::Tensor SelfSimilarity(const torch::Tensor& keys);

// Eq. 10: ||m(a) - m(b)||_F (unnormalised Frobenius norm) from keys [B, N,
// 64], averaged over the batch.
torch::Tensor StructureLoss(const torch::Tensor& keys_a,
                            const torch::Tensor& keys_b);

// Eq. 11: ||a - b||_2 of CLS outputs [B, 64], averaged over the batch.
torch::Tensor AppearanceLoss(const torch::Tensor& cls_a,
                             const torch::Tensor& cls_b);

struct LossSwitches {
  bool identity = true;
  bool cyclic = true;
  bool structure = true;
  bool appearance = true;
};

// The terms of eq. 12 (all weights 1); a switched-off term is an undefined
// tensor and does not enter `total`.
struct TransformerLosses {
  torch::Tensor identity, cyclic, structure, appearance;
  torch::Tensor supervised;    // the content recipe only
  torch::Tensor frame, stats;  // the style recipe only
  torch::Tensor total;
};

// One content/style pair (or a batch of pairs of equal lengths) in the roles
// the runtime gives them: anything used as a style is encoded like a style
// bank (positions from 0, full band); anything used as content is encoded
// from absolute token index `content_first_index` with `future_limit`.
//   identity   = ||gc|c - gc||_tau + ||gs|s - gs||_tau            (eq. 5)
//   cyclic     = ||gc|s|c - gc||_tau, gc|s|c = swap of gs|c by gc  (eqs. 6-8)
//   structure  = ||m(gc) - m(gs|c)||_F on TE's keys (CLS excluded) (eq. 10):
//                k_i = Wk LN(g_i + p_i) + bk, the keys TE attends with (the
//                paper's k_i = m_k g_i inside the pre-norm block)
//   appearance = ||CLS(gs) - CLS(gs|c)||_2, both as styles        (eq. 11)
// content_tokens: [B, N, 64], style_tokens: [B, M, 64] (raw auto-encoder
// tokens; no gradient needed through them).
TransformerLosses ComputeTransformerLosses(GestyleNet& net,
                                           const torch::Tensor& content_tokens,
                                           const torch::Tensor& style_tokens,
                                           int64_t content_first_index,
                                           int future_limit,
                                           const LossSwitches& switches);

// The content recipe (TransformerOptions::Recipe::kContent): content tokens
// gc [1, N, 64] against a style library (GestyleNet::EncodeLibrary) that
// holds none of the content's gesture, with `target` [1, N, 64] the raw
// tokens of the real performance of the content in the library's style, row
// n aligned to content token n (DTW).
//   identity   = ||gc|c - gc||_tau (the content half of eq. 5: the style
//                half asks a library to reproduce itself, i.e. to copy)
//   cyclic, structure, appearance as above, with the library as the style;
//   supervised = ||gc|L - target||_tau, weighted by `supervised_weight`.
TransformerLosses ComputeContentRecipeLosses(
    GestyleNet& net, const torch::Tensor& content_tokens,
    const StyleSide& library, const torch::Tensor& target,
    int64_t content_first_index, int future_limit, const LossSwitches& switches,
    double supervised_weight);

// What the style recipe scores an output against, all without gradient.
struct StyleRecipeTarget {
  // The runtime's output at strength 1 is base + kSwapWeight d, d the
  // decoded swap (model/style_code.h): base = c + posture + motion -
  // kSwapWeight c, from the content c and the library's code. [1, 39, T].
  torch::Tensor base;
  // The real styled take's frames, frame t the one DTW aligns with content
  // frame t. [1, 39, T].
  torch::Tensor aligned;
  // Over the whole real take: per channel mean and population std [39], per
  // joint mean speed (rad/s at the model rate) [13].
  torch::Tensor mean, std, speed;
};

// The per-joint speed of frames [1, 39, T] (T >= 2): the mean over
// consecutive frames of each joint's |r(t+1) - r(t)| x fps, [13]; the
// statistics model::PoolUpperStatistics takes.
torch::Tensor JointSpeeds(const torch::Tensor& frames, double fps);

// The style recipe (TransformerOptions::Recipe::kStyle): content tokens gc
// [1, N, 64] of a clip of `frames` frames (`latent_length` latents) against
// a library (as for the content recipe); d = the upper decoder of the
// merged swap, out = target.base + kSwapWeight d, and
//   frame = mean over frames and channels of (out - target.aligned)^2,
//   stats = mean squared difference of out's per-channel mean and std and
//           per-joint speed from the real take's (each term a mean over its
//           entries; speeds in rad/s / 10 so the three are of one size),
// weighted by `frame_weight` and `stats_weight` into `total`.
TransformerLosses ComputeStyleRecipeLosses(
    GestyleNet& net, const torch::Tensor& content_tokens, int64_t latent_length,
    int64_t frames, const StyleSide& library, const StyleRecipeTarget& target,
    int64_t content_first_index, int future_limit, double frame_weight,
    double stats_weight);

}  // namespace gestyle::train

#endif  // GESTYLE_TRAIN_LOSSES_H_
