#include "gestyle/stylize/pipeline.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include "Eigen/Geometry"
#include "absl/strings/str_cat.h"
#include "gestyle/model/config.h"
#include "gestyle/model/tokens.h"
#include "gestyle/model/transformer.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rotation.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle::stylize {
namespace {

absl::Status ContentError(const absl::Status& status) {
  return absl::InvalidArgumentError(
      absl::StrCat("content clip: ", status.message()));
}

// Twist about world up of G_parent q_hips q_ref_hips^-1: the Hips yaw of the
// representation (representation.h).
double HipsYaw(const motion::Skeleton& skeleton,
               absl::Span<const Eigen::Quaterniond> rotations, int hips,
               const Eigen::Quaterniond& hips_reference) {
  const int parent = skeleton.parent(hips);
  const Eigen::Quaterniond g_parent =
      parent < 0 ? Eigen::Quaterniond::Identity()
                 : motion::GlobalRotation(skeleton, rotations, parent);
  return motion::SplitSwingTwist(
             g_parent * rotations[hips] * hips_reference.conjugate(),
             Eigen::Vector3d::UnitY())
      .twist_angle;
}

// Transferred tokens of the whole clip by `method`. Soft and hard swaps run
// the whole-sequence transformer, which equals TokenTransfer per token to
// GEMM rounding; the baselines run TokenTransfer itself.
absl::Status TransferTokens(const model::Model& model, const Style& style,
                            const model::Mat& tokens,
                            const StylizeOptions& options, model::Mat* out) {
  out->resize(model::kTokenDim, tokens.cols());
  if (options.method == Method::kSoft || options.method == Method::kHard) {
    return model.transformer().Transfer(
        tokens, 0, options.lookahead_tokens, *style.bank,
        options.method == Method::kHard ? model::Swap::kHard
                                        : model::Swap::kSoft,
        *out);
  }
  // Non-owning handles: `transfer` does not outlive this call.
  absl::StatusOr<TokenTransfer> transfer = TokenTransfer::Create(
      std::shared_ptr<const model::Model>(std::shared_ptr<const void>(),
                                          &model),
      std::shared_ptr<const Style>(std::shared_ptr<const void>(), &style),
      options.method, options.lookahead_tokens);
  if (!transfer.ok()) return transfer.status();
  for (Eigen::Index n = 0; n < tokens.cols(); ++n) {
    absl::Status s = transfer->Transfer(tokens, 0, n, out->col(n));
    if (!s.ok()) return s;
  }
  return absl::OkStatus();
}

// Makes `out` (the stylized clip at the content's rate and frame count) agree
// with `content` wherever the model does not speak, frame by frame: every
// translation and every non-profile rotation from the content, the Hips yaw
// (rotated about world up in the Hips' parent frame) equal to the content's,
// and the Hips height such that the lowest foot joint is as high as the
// content's. The decoded Hips swing may hold a twist of its own, so the yaw
// needs setting even where DecodeClip put the content's; the translations and
// other rotations need copying only after resampling, which interpolates them
// between the content's frames (`decoded_on_content` is false).
void AnchorToContent(const motion::Motion& content,
                     const motion::ProfileBinding& binding,
                     const Eigen::Quaterniond& hips_reference,
                     bool decoded_on_content, motion::Motion& out) {
  const motion::Skeleton& skeleton = content.skeleton;
  const int joints = skeleton.num_joints();
  std::vector<bool> profile(static_cast<size_t>(joints), false);
  for (int j : binding.upper) profile[j] = true;
  for (int j : binding.lower) profile[j] = true;
  const int hips = binding.hips;
  const int hips_parent = skeleton.parent(hips);
  for (int f = 0; f < content.num_frames; ++f) {
    const auto content_rotations = motion::FrameRotations(content, f);
    const auto content_translations = motion::FrameTranslations(content, f);
    if (!decoded_on_content) {
      for (int j = 0; j < joints; ++j) {
        out.translation(f, j) = content.translation(f, j);
        if (!profile[j]) out.rotation(f, j) = content.rotation(f, j);
      }
    }
    const double content_yaw =
        HipsYaw(skeleton, content_rotations, hips, hips_reference);
    const double out_yaw =
        HipsYaw(skeleton, motion::FrameRotations(out, f), hips, hips_reference);
    const Eigen::Quaterniond g_parent =
        hips_parent < 0
            ? Eigen::Quaterniond::Identity()
            : motion::GlobalRotation(skeleton, motion::FrameRotations(out, f),
                                     hips_parent);
    // Left-multiplying the Hips' global rotation by a rotation about world
    // up adds to its twist and keeps its swing.
    const Eigen::Quaterniond turn(
        Eigen::AngleAxisd(content_yaw - out_yaw, Eigen::Vector3d::UnitY()));
    out.rotation(f, hips) =
        (g_parent.conjugate() * turn * g_parent * out.rotation(f, hips))
            .normalized();
    double floor = std::numeric_limits<double>::infinity();
    for (int foot : binding.feet) {
      floor =
          std::min(floor, motion::GlobalPosition(skeleton, content_rotations,
                                                 content_translations, foot)
                              .y());
    }
    motion::PlaceOnFloor(out, f, hips, binding.feet, floor);
  }
}

}  // namespace

absl::StatusOr<motion::Motion> StylizeOffline(const model::Model& model,
                                              const Style& style,
                                              const motion::Motion& content,
                                              const StylizeOptions& options) {
  if (options.lookahead_tokens < 0 ||
      options.lookahead_tokens > model::kMaxLookahead) {
    return absl::InvalidArgumentError(
        absl::StrCat("stylize: lookahead ", options.lookahead_tokens,
                     " tokens outside [0, ", model::kMaxLookahead, "]"));
  }
  if (style.bank == nullptr) {
    return absl::InvalidArgumentError("stylize: the style has no bank");
  }
  if (style.model_id != model.id() || style.bank->model_id() != model.id()) {
    return absl::FailedPreconditionError(
        absl::StrCat("stylize: the style was built with model '",
                     style.model_id, "', this model is '", model.id(), "'"));
  }
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(content.skeleton);
  if (!binding.ok()) return ContentError(binding.status());
  if (content.num_frames <= 0) {
    return absl::InvalidArgumentError("content clip: the clip has no frames");
  }
  const size_t samples = static_cast<size_t>(content.num_frames) *
                         static_cast<size_t>(content.num_joints());
  if (content.rotations.size() != samples ||
      content.translations.size() != samples) {
    return absl::InvalidArgumentError(absl::StrCat(
        "content clip: ", content.rotations.size(), " rotations and ",
        content.translations.size(), " translations for ", content.num_frames,
        " frames of ", content.num_joints(), " joints"));
  }
  if (!std::isfinite(content.fps) || content.fps <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "content clip: frame rate ", content.fps, " is not a positive number"));
  }
  for (int f = 0; f < content.num_frames; ++f) {
    for (int j = 0; j < content.num_joints(); ++j) {
      if (!content.rotation(f, j).coeffs().allFinite() ||
          !content.translation(f, j).allFinite()) {
        return absl::InvalidArgumentError(
            absl::StrCat("content clip: frame ", f, ", joint \"",
                         content.skeleton.joint(j).name, "\" is not finite"));
      }
    }
  }
  const bool resample = !IsModelRate(content.fps);
  const int model_frames =
      resample ? motion::ResampledFrameCount(content.num_frames, content.fps,
                                             model::kModelFps)
               : content.num_frames;
  if (model_frames < model::kMinFrames) {
    return absl::InvalidArgumentError(absl::StrCat(
        "content clip: ", content.num_frames, " frame(s) at ", content.fps,
        " fps give ", model_frames, " at the model's ", model::kModelFps,
        " fps; the model needs at least ", model::kMinFrames));
  }

  motion::Motion content60;
  if (resample) {
    absl::StatusOr<motion::Motion> r =
        motion::Resample(content, model::kModelFps);
    if (!r.ok()) return ContentError(r.status());
    content60 = *std::move(r);
  }
  const motion::Motion& base = resample ? content60 : content;

  absl::StatusOr<motion::ModelClip> clip =
      motion::EncodeClip(base, model.reference());
  if (!clip.ok()) return ContentError(clip.status());
  const int frames = clip->num_frames();
  const model::Mat latents = model.encoder().Forward(clip->upper);
  const model::Mat tokens = model::Tokenize(latents);
  model::Mat transferred;
  if (absl::Status s =
          TransferTokens(model, style, tokens, options, &transferred);
      !s.ok()) {
    return s;
  }
  const model::Mat merged = model::Merge(transferred, latents.cols());
  clip->upper = model.upper_decoder().Decode(merged, frames);
  clip->lower = model.lower_decoder().Decode(merged, frames);

  absl::StatusOr<motion::Motion> stylized =
      motion::DecodeClip(*clip, base, model.reference());
  if (!stylized.ok()) return stylized.status();

  motion::Motion out;
  if (resample) {
    absl::StatusOr<motion::Motion> back =
        motion::Resample(*stylized, content.fps);
    if (!back.ok()) return back.status();
    out = *std::move(back);
    // The model-rate clip can end up to one model frame before the input's
    // last frame; the missing frames hold the last pose, as resampling does
    // at a clip's end.
    const size_t n = static_cast<size_t>(out.num_joints());
    const int have = out.num_frames;
    out.rotations.resize(samples);
    out.translations.resize(samples);
    for (int f = have; f < content.num_frames; ++f) {
      std::copy_n(out.rotations.begin() + (have - 1) * n, n,
                  out.rotations.begin() + f * n);
    }
    out.num_frames = content.num_frames;
    out.fps = content.fps;
  } else {
    out = *std::move(stylized);
  }
  AnchorToContent(content, *binding, model.reference().upper[0],
                  /*decoded_on_content=*/!resample, out);
  return out;
}

}  // namespace gestyle::stylize
