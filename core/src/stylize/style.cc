#include "gestyle/stylize/style.h"

#include <cmath>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "gestyle/model/config.h"
#include "gestyle/model/tokens.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"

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

absl::StatusOr<Method> ParseMethod(std::string_view name) {
  if (name == "soft") return Method::kSoft;
  if (name == "hard") return Method::kHard;
  if (name == "avatarnet") return Method::kAvatarNet;
  if (name == "adain") return Method::kAdaIN;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown method '", std::string(name),
                   "'; expected soft, hard, avatarnet or adain"));
}

std::string_view MethodName(Method method) {
  switch (method) {
    case Method::kSoft:
      return "soft";
    case Method::kHard:
      return "hard";
    case Method::kAvatarNet:
      return "avatarnet";
    case Method::kAdaIN:
      return "adain";
  }
  return "unknown";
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
  size_t total = sizeof(Style) + model_id.capacity();
  if (bank != nullptr) {
    floats += static_cast<size_t>(bank->tokens().size() +
                                  bank->encoded().size() + bank->keys().size() +
                                  bank->values().size() + bank->cls().size());
    total += sizeof(model::StyleBank) + bank->model_id().capacity();
  }
  return total + floats * sizeof(float);
}

absl::StatusOr<std::shared_ptr<const Style>> BuildStyle(
    const model::Model& model, const motion::Motion& clip) {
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

  const model::Mat latents = model.encoder().Forward(encoded->upper);
  const model::Mat tokens = model::Tokenize(latents);
  absl::StatusOr<std::shared_ptr<const model::StyleBank>> bank =
      model::StyleBank::Build(model.transformer(), tokens, model.id());
  if (!bank.ok()) return StyleError(bank.status());

  auto style = std::make_shared<Style>();
  style->model_id = model.id();
  style->frames = clip.num_frames;
  style->fps = clip.fps;
  style->bank = *std::move(bank);
  LatentStats(latents, &style->latent_mean, &style->latent_std);

  style->whitened_unit_tokens.resize(model::kTokenDim, tokens.cols());
  const Eigen::ArrayXf inv_std = style->latent_std.array().inverse();
  for (Eigen::Index n = 0; n < tokens.cols(); ++n) {
    auto w = style->whitened_unit_tokens.col(n);
    for (int k = 0; k < model::kTokenLatents; ++k) {
      w.segment(k * model::kLatentDim, model::kLatentDim).array() =
          (tokens.col(n)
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
