#include "gestyle/stylize/style.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "gestyle/enum_names.h"
#include "gestyle/model/config.h"
#include "gestyle/model/safetensors.h"
#include "gestyle/model/tokens.h"
#include "gestyle/motion/reference_skeleton.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rig.h"

namespace gestyle::stylize {
namespace {

constexpr double kModelRateTolerance = 1e-5;

absl::Status StyleError(const absl::Status& status) {
  return absl::InvalidArgumentError(
      absl::StrCat("style clip: ", status.message()));
}

// Per-channel mean and sqrt(population variance + kStatEpsilon) of the
// columns of `latents`, accumulated in double.
void LatentStats(const model::ConstMatRef& latents, Eigen::VectorXf* mean,
                 Eigen::VectorXf* std_dev) {
  const Eigen::MatrixXd z = latents.cast<double>();
  const Eigen::VectorXd mu = z.rowwise().mean();
  const Eigen::VectorXd var =
      (z.colwise() - mu).array().square().rowwise().mean();
  *mean = mu.cast<float>();
  *std_dev = (var.array() + kStatEpsilon).sqrt().matrix().cast<float>();
}

}  // namespace

constexpr EnumName<Method> kMethodNames[] = {{Method::kSoft, "soft"},
                                             {Method::kHard, "hard"},
                                             {Method::kAvatarNet, "avatarnet"},
                                             {Method::kAdaIN, "adain"}};

absl::StatusOr<Method> ParseMethod(std::string_view name) {
  if (std::optional<Method> v = ValueOf(kMethodNames, name)) return *v;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown method '", std::string(name),
                   "'; expected soft, hard, avatarnet or adain"));
}

std::string_view MethodName(Method method) {
  return NameOf(kMethodNames, method, "unknown");
}

bool IsModelRate(double fps) {
  return std::isfinite(fps) && std::abs(fps - model::kModelFps) <=
                                   kModelRateTolerance * model::kModelFps;
}

int Style::num_tokens() const {
  return bank == nullptr ? 0 : static_cast<int>(bank->size());
}

size_t Style::bytes() const {
  size_t floats = static_cast<size_t>(latent_mean.size()) +
                  static_cast<size_t>(latent_std.size()) +
                  static_cast<size_t>(whitened_unit_tokens.size());
  if (code.has_value()) {
    floats += static_cast<size_t>(code->mean().size() + code->gain().size());
  }
  size_t total = sizeof(Style) + model_id.capacity();
  if (bank != nullptr) {
    floats += static_cast<size_t>(bank->tokens().size() +
                                  bank->encoded().size() + bank->keys().size() +
                                  bank->values().size() + bank->cls().size());
    total += sizeof(model::StyleBank) + bank->model_id().capacity();
  }
  return total + floats * sizeof(float);
}

namespace {

// One clip checked and encoded: its latents and tokens at the model rate.
struct EncodedClip {
  Eigen::MatrixXf upper;  // the representation, for the style code
  model::Mat latents;
  model::Mat tokens;
  std::string key;  // canonical order of a library
  int frames = 0;
  double fps = 0;
};

absl::StatusOr<EncodedClip> EncodeStyleClip(const model::Model& model,
                                            const motion::Motion& input) {
  // A style clip on another rig than the model's is retargeted onto the
  // model skeleton first (its rig detected on its own, so that a style may
  // come from another rig than the content).
  absl::StatusOr<motion::RigInfo> rig =
      motion::DescribeRig(input.skeleton, motion::RigOptions{});
  if (!rig.ok()) return StyleError(rig.status());
  motion::Motion retargeted;
  if (!rig->is_model_rig) {
    absl::StatusOr<motion::Retargeter> retargeter = motion::Retargeter::Create(
        input.skeleton, *rig, motion::BandaiReferenceSkeleton(),
        model.reference());
    if (!retargeter.ok()) return StyleError(retargeter.status());
    absl::StatusOr<motion::Motion> on_model = retargeter->ToModel(input);
    if (!on_model.ok()) return StyleError(on_model.status());
    retargeted = *std::move(on_model);
  }
  const motion::Motion& clip = rig->is_model_rig ? input : retargeted;
  if (absl::Status s = clip.skeleton.Validate(); !s.ok()) {
    return StyleError(s);
  }
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(clip.skeleton);
  if (!binding.ok()) return StyleError(binding.status());
  if (clip.num_frames <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "style clip: the clip has no frames; the model needs at "
        "least ",
        model::kMinFrames, " frames at ", model::kModelFps, " fps"));
  }
  if (!std::isfinite(clip.fps) || clip.fps <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "style clip: frame rate ", clip.fps, " is not a positive number"));
  }
  const int model_frames =
      IsModelRate(clip.fps) ? clip.num_frames
                            : motion::ResampledFrameCount(
                                  clip.num_frames, clip.fps, model::kModelFps);
  if (model_frames < model::kMinFrames) {
    return absl::InvalidArgumentError(absl::StrCat(
        "style clip: ", clip.num_frames, " frame(s) at ", clip.fps,
        " fps give ", model_frames, " at the model's ", model::kModelFps,
        " fps; the model needs at least ", model::kMinFrames, " (",
        model::kFramesPerToken, " frames make one token)"));
  }
  if (model_frames > kMaxStyleFrames) {
    return absl::InvalidArgumentError(absl::StrCat(
        "style clip: ", clip.num_frames, " frames at ", clip.fps, " fps give ",
        model_frames, " at the model's ", model::kModelFps,
        " fps, more than the limit of ", kMaxStyleFrames));
  }

  motion::Motion resampled;
  const motion::Motion* at_rate = &clip;
  if (!IsModelRate(clip.fps)) {
    absl::StatusOr<motion::Motion> r = motion::Resample(clip, model::kModelFps);
    if (!r.ok()) return StyleError(r.status());
    resampled = *std::move(r);
    at_rate = &resampled;
  }
  absl::StatusOr<motion::ModelClip> encoded =
      motion::EncodeClip(*at_rate, model.reference());
  if (!encoded.ok()) return StyleError(encoded.status());
  for (int t = 0; t < encoded->num_frames(); ++t) {
    if (!encoded->upper.col(t).allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("style clip: model frame ", t, " (at ", model::kModelFps,
                       " fps) holds a NaN or infinite rotation"));
    }
  }
  EncodedClip out;
  out.latents = model.encoder().Forward(encoded->upper);
  out.tokens = model::Tokenize(out.latents);
  out.key = model::ContentHash(std::string_view(
      reinterpret_cast<const char*>(encoded->upper.data()),
      static_cast<size_t>(encoded->upper.size()) * sizeof(float)));
  if (model.neutral_speed().has_value()) {
    out.upper = std::move(encoded->upper);
  }
  out.frames = clip.num_frames;
  out.fps = clip.fps;
  return out;
}

absl::Status ClipError(const absl::Status& status, size_t index, size_t clips) {
  if (clips == 1) return status;
  return absl::Status(
      status.code(),
      absl::StrCat("style clip ", index, ": ",
                   absl::StripPrefix(status.message(), "style clip: ")));
}

}  // namespace

absl::StatusOr<std::shared_ptr<const Style>> BuildStyle(
    const model::Model& model, const motion::Motion& clip) {
  return BuildStyle(model, absl::MakeConstSpan(&clip, 1));
}

absl::StatusOr<std::shared_ptr<const Style>> BuildStyle(
    const model::Model& model, absl::Span<const motion::Motion> clips) {
  if (clips.empty()) {
    return absl::InvalidArgumentError("style clip: a style needs a clip");
  }
  if (clips.size() > static_cast<size_t>(kMaxStyleClips)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "style clip: ", clips.size(),
        " clips in one style, more than the limit of ", kMaxStyleClips));
  }
  std::vector<EncodedClip> encoded;
  encoded.reserve(clips.size());
  int64_t total_frames = 0;
  for (size_t c = 0; c < clips.size(); ++c) {
    absl::StatusOr<EncodedClip> e = EncodeStyleClip(model, clips[c]);
    if (!e.ok()) return ClipError(e.status(), c, clips.size());
    total_frames += e->latents.cols() * model::kFramesPerLatent;
    if (total_frames > kMaxStyleFrames) {
      return absl::InvalidArgumentError(absl::StrCat(
          "style clip ", c, ": the library's clips hold more than ",
          kMaxStyleFrames, " frames at the model's ", model::kModelFps,
          " fps in all"));
    }
    encoded.push_back(*std::move(e));
  }
  // A canonical order, so that the bank (and every float sum over it) is
  // the same whatever order a client lists the clips in. Clips with equal
  // keys have the same representation, so their relative order cannot
  // change the bank. (std::sort, not std::stable_sort: GCC 12's temporary
  // buffer for the latter trips ASan's alloc-dealloc check.)
  std::sort(
      encoded.begin(), encoded.end(),
      [](const EncodedClip& a, const EncodedClip& b) { return a.key < b.key; });

  std::vector<model::Mat> tokens;
  tokens.reserve(encoded.size());
  Eigen::Index latent_frames = 0, token_count = 0;
  for (const EncodedClip& e : encoded) {
    tokens.push_back(e.tokens);
    latent_frames += e.latents.cols();
    token_count += e.tokens.cols();
  }
  absl::StatusOr<std::shared_ptr<const model::StyleBank>> bank =
      model::StyleBank::Build(model.transformer(), tokens, model.id());
  if (!bank.ok()) return StyleError(bank.status());

  auto style = std::make_shared<Style>();
  style->model_id = model.id();
  style->fps = encoded.front().fps;
  for (const EncodedClip& e : encoded) {
    style->frames += e.frames;
    style->duration_seconds += e.frames / e.fps;
    style->clip_tokens.push_back(static_cast<int>(e.tokens.cols()));
    if (e.fps != style->fps) style->fps = 0;
  }
  style->bank = *std::move(bank);

  model::Mat latents(model::kLatentDim, latent_frames);
  model::Mat all_tokens(model::kTokenDim, token_count);
  Eigen::Index lf = 0, tf = 0;
  for (const EncodedClip& e : encoded) {
    latents.middleCols(lf, e.latents.cols()) = e.latents;
    all_tokens.middleCols(tf, e.tokens.cols()) = e.tokens;
    lf += e.latents.cols();
    tf += e.tokens.cols();
  }
  LatentStats(latents, &style->latent_mean, &style->latent_std);

  if (model.neutral_speed().has_value()) {
    std::vector<const Eigen::MatrixXf*> uppers;
    for (const EncodedClip& e : encoded) uppers.push_back(&e.upper);
    absl::StatusOr<model::UpperStatistics> stats =
        model::PoolUpperStatistics(uppers, model::kModelFps);
    if (!stats.ok()) return StyleError(stats.status());
    style->code.emplace(*model.neutral_speed(), *stats);
  }

  style->whitened_unit_tokens.resize(model::kTokenDim, all_tokens.cols());
  const Eigen::ArrayXf inv_std = style->latent_std.array().inverse();
  for (Eigen::Index n = 0; n < all_tokens.cols(); ++n) {
    auto w = style->whitened_unit_tokens.col(n);
    for (int k = 0; k < model::kTokenLatents; ++k) {
      w.segment(k * model::kLatentDim, model::kLatentDim).array() =
          (all_tokens.col(n)
               .segment(k * model::kLatentDim, model::kLatentDim)
               .array() -
           style->latent_mean.array()) *
          inv_std;
    }
    const float norm = w.norm();
    if (norm > 0.f) w /= norm;
  }
  return std::shared_ptr<const Style>(std::move(style));
}

}  // namespace gestyle::stylize
