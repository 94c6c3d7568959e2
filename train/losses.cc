#include "train/losses.h"

#include <optional>
#include <utility>
#include <vector>

#include "gestyle/model/config.h"
#include "gestyle/model/style_code.h"
#include "gestyle/motion/representation.h"

namespace gestyle::train {
namespace {

namespace F = torch::nn::functional;

// A [B, 3J, T] tensor as [B, J, 3, T]: the vector components of a joint
// on dimension 2, time innermost (contiguous, so elementwise ops vectorise).
torch::Tensor JointVectors(const torch::Tensor& x) {
  TORCH_CHECK(x.dim() == 3 && x.size(1) % 3 == 0,
              "GeodesicAngles: input must be [B, 3J, T]");
  return x.reshape({x.size(0), x.size(1) / 3, 3, x.size(2)});
}

// Exp map on dimension `dim` (size 3) of `r`: w with that dimension of size
// 1, and the vector part.
std::pair<torch::Tensor, torch::Tensor> ExpMap(const torch::Tensor& r,
                                               int64_t dim) {
  const torch::Tensor theta2 = (r * r).sum(dim, /*keepdim=*/true);
  const torch::Tensor small = theta2 < 1e-8;
  // Both branches of torch::where are differentiated; keep the unused one
  // finite (sqrt at 0 has an infinite derivative).
  const torch::Tensor theta =
      torch::sqrt(torch::where(small, torch::ones_like(theta2), theta2));
  const torch::Tensor half = 0.5 * theta;
  const torch::Tensor w =
      torch::where(small, 1.0 - theta2 / 8.0, torch::cos(half));
  const torch::Tensor s =
      torch::where(small, 0.5 - theta2 / 48.0, torch::sin(half) / theta);
  return {w, s * r};
}

}  // namespace

torch::Tensor RotationVectorToQuaternion(const torch::Tensor& r) {
  const auto [w, v] = ExpMap(r, -1);
  return torch::cat({w, v}, -1);
}

torch::Tensor GeodesicAngles(const torch::Tensor& a, const torch::Tensor& b) {
  TORCH_CHECK(a.sizes() == b.sizes(), "GeodesicAngles: shapes differ");
  const auto [wa, va] = ExpMap(JointVectors(a), 2);
  const auto [wb, vb] = ExpMap(JointVectors(b), 2);
  // q_a^-1 q_b = (wa wb + va.vb, wa vb - wb va - va x vb).
  const torch::Tensor w = (wa * wb).squeeze(2) + (va * vb).sum(2);
  const torch::Tensor v = wa * vb - wb * va - torch::cross(va, vb, 2);
  const torch::Tensor v_norm = torch::sqrt((v * v).sum(2) + 1e-12);
  return 2.0 * torch::atan2(v_norm, torch::abs(w));
}

AngleSums AutoencoderAngles(Autoencoder& ae, const torch::Tensor& upper,
                            const torch::Tensor& lower) {
  TORCH_CHECK(upper.dim() == 3 && lower.dim() == 3 &&
                  upper.size(2) == lower.size(2) &&
                  upper.size(0) == lower.size(0),
              "AutoencoderAngles: upper and lower windows differ in shape");
  const int64_t frames = upper.size(2);
  const torch::Tensor latents = ae->encoder(upper);
  const torch::Tensor upper_angles =
      GeodesicAngles(upper, ae->upper(latents, frames));
  const torch::Tensor lower_angles =
      GeodesicAngles(lower, ae->lower(latents, frames));
  return {upper_angles.square().sum(), lower_angles.square().sum(),
          upper_angles.numel(), lower_angles.numel()};
}

torch::Tensor TokenDistance(const torch::Tensor& a, const torch::Tensor& b) {
  TORCH_CHECK(a.sizes() == b.sizes() && a.dim() == 3,
              "TokenDistance: operands must be [B, N, 64] of equal shape");
  return (a - b).norm(2, -1).mean(-1).mean();
}

torch::Tensor SelfSimilarity(const torch::Tensor& keys) {
  const torch::Tensor unit =
      F::normalize(keys, F::NormalizeFuncOptions().p(2).dim(-1).eps(1e-12));
  return MatMul(unit, unit, /*transpose_b=*/true);
}

torch::Tensor StructureLoss(const torch::Tensor& keys_a,
                            const torch::Tensor& keys_b) {
  TORCH_CHECK(keys_a.sizes() == keys_b.sizes() && keys_a.dim() == 3,
              "StructureLoss: keys must be [B, N, 64] of equal shape");
  const torch::Tensor diff = SelfSimilarity(keys_a) - SelfSimilarity(keys_b);
  return diff.flatten(1).norm(2, -1).mean();
}

torch::Tensor AppearanceLoss(const torch::Tensor& cls_a,
                             const torch::Tensor& cls_b) {
  TORCH_CHECK(cls_a.sizes() == cls_b.sizes() && cls_a.dim() == 2,
              "AppearanceLoss: CLS outputs must be [B, 64] of equal shape");
  return (cls_a - cls_b).norm(2, -1).mean();
}

namespace {

// The terms of both recipes against an encoded style side. `style_tokens`
// (the paper's recipe) adds the style half of the identity term; `target`
// (the content recipe) the supervised term.
TransformerLosses LossesAgainst(GestyleNet& net, const torch::Tensor& gc,
                                const StyleSide& style,
                                const torch::Tensor* style_tokens,
                                const torch::Tensor* target,
                                double supervised_weight,
                                int64_t content_first_index, int future_limit,
                                const LossSwitches& switches) {
  TransformerLosses out;
  const EncoderOutput content = net->te(gc, content_first_index, future_limit);
  std::optional<StyleSide> content_as_style;
  auto ContentAsStyle = [&]() -> const StyleSide& {
    if (!content_as_style.has_value()) content_as_style = net->EncodeStyle(gc);
    return *content_as_style;
  };
  // swap(x | s): x's TE output decoded against style s, blended from s.
  auto Swap = [&](const torch::Tensor& encoded, const StyleSide& s) {
    return SoftSwap(net->td(encoded, s.encoded), s.encoded, s.tokens);
  };

  std::vector<torch::Tensor> terms;
  if (switches.identity) {
    const torch::Tensor gcc = Swap(content.tokens, ContentAsStyle());
    out.identity = TokenDistance(gcc, gc);
    if (style_tokens != nullptr) {
      const torch::Tensor gs_content =
          net->te(*style_tokens, content_first_index, future_limit).tokens;
      const torch::Tensor gss = Swap(gs_content, style);
      out.identity = out.identity + TokenDistance(gss, *style_tokens);
    }
    terms.push_back(out.identity);
  }
  const bool need_gsc = switches.cyclic || switches.structure ||
                        switches.appearance || target != nullptr;
  if (need_gsc) {
    const torch::Tensor gsc = Swap(content.tokens, style);
    if (switches.cyclic || switches.structure) {
      const EncoderOutput transferred =
          net->te(gsc, content_first_index, future_limit);
      if (switches.cyclic) {
        const torch::Tensor gcsc = Swap(transferred.tokens, ContentAsStyle());
        out.cyclic = TokenDistance(gcsc, gc);
        terms.push_back(out.cyclic);
      }
      if (switches.structure) {
        out.structure = StructureLoss(content.keys, transferred.keys);
        terms.push_back(out.structure);
      }
    }
    if (switches.appearance) {
      out.appearance = AppearanceLoss(style.cls, net->EncodeStyle(gsc).cls);
      terms.push_back(out.appearance);
    }
    if (target != nullptr) {
      out.supervised = TokenDistance(gsc, *target);
      terms.push_back(supervised_weight * out.supervised);
    }
  }
  TORCH_CHECK(!terms.empty(), "every transformer loss is switched off");
  out.total = terms[0];
  for (size_t i = 1; i < terms.size(); ++i) out.total = out.total + terms[i];
  return out;
}

}  // namespace

TransformerLosses ComputeTransformerLosses(GestyleNet& net,
                                           const torch::Tensor& gc,
                                           const torch::Tensor& gs,
                                           int64_t content_first_index,
                                           int future_limit,
                                           const LossSwitches& switches) {
  return LossesAgainst(net, gc, net->EncodeStyle(gs), &gs, nullptr, 0.0,
                       content_first_index, future_limit, switches);
}

TransformerLosses ComputeContentRecipeLosses(
    GestyleNet& net, const torch::Tensor& content_tokens,
    const StyleSide& library, const torch::Tensor& target,
    int64_t content_first_index, int future_limit, const LossSwitches& switches,
    double supervised_weight) {
  TORCH_CHECK(target.sizes() == content_tokens.sizes(),
              "ComputeContentRecipeLosses: target and content tokens differ "
              "in shape");
  return LossesAgainst(net, content_tokens, library, nullptr, &target,
                       supervised_weight, content_first_index, future_limit,
                       switches);
}

torch::Tensor JointSpeeds(const torch::Tensor& frames, double fps) {
  TORCH_CHECK(frames.dim() == 3 && frames.size(0) == 1 &&
                  frames.size(1) == motion::kUpperChannels &&
                  frames.size(2) >= 2,
              "JointSpeeds: frames must be [1, 39, T >= 2]");
  const int64_t t = frames.size(2);
  const torch::Tensor step =
      frames.narrow(2, 1, t - 1) - frames.narrow(2, 0, t - 1);
  return torch::sqrt(
             step.reshape({motion::kUpperJoints, 3, t - 1}).square().sum(1) +
             1e-12)
             .mean(1) *
         fps;
}

TransformerLosses ComputeStyleRecipeLosses(
    GestyleNet& net, const torch::Tensor& content_tokens, int64_t latent_length,
    int64_t frames, const StyleSide& library, const StyleRecipeTarget& target,
    int64_t content_first_index, int future_limit, double frame_weight,
    double stats_weight) {
  TransformerLosses out;
  const torch::Tensor swapped = net->TransferTokens(
      content_tokens, content_first_index, future_limit, library);
  const torch::Tensor decoded =
      net->ae->upper(Merge(swapped, latent_length, net->geometry()), frames);
  const torch::Tensor result = target.base + model::kSwapWeight * decoded;
  out.frame = (result - target.aligned).square().mean();
  const torch::Tensor r = result.squeeze(0);
  const torch::Tensor mean = r.mean(1);
  const torch::Tensor spread =
      torch::sqrt((r - mean.unsqueeze(1)).square().mean(1) + 1e-12);
  const torch::Tensor speed = JointSpeeds(result, model::kModelFps);
  out.stats = (mean - target.mean).square().mean() +
              (spread - target.std).square().mean() +
              (0.1 * (speed - target.speed)).square().mean();
  out.total = frame_weight * out.frame + stats_weight * out.stats;
  return out;
}

}  // namespace gestyle::train
