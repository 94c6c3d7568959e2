#include "gestyle/stylize/pipeline.h"

#include <algorithm>
#include <array>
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
#include "gestyle/stylize/transfer.h"

namespace gestyle::stylize {
namespace {

absl::Status ContentError(const absl::Status& status) {
  return absl::InvalidArgumentError(
      absl::StrCat("content clip: ", status.message()));
}

// Twist about world up of G_parent q_hips q_ref_hips^-1, whose angle is the
// Hips yaw of the representation (representation.h): the twist quaternion of
// motion::SplitSwingTwist about Y, without the angle, which turning the Hips
// does not need (its atan2 cost as much as the rest of the yaw step).
Eigen::Quaterniond HipsTwist(const Eigen::Quaterniond& g_parent,
                             const Eigen::Quaterniond& hips,
                             const Eigen::Quaterniond& hips_reference) {
  const Eigen::Quaterniond h = g_parent * hips * hips_reference.conjugate();
  const double norm = std::sqrt(h.w() * h.w() + h.y() * h.y());
  if (norm < 1e-12) return Eigen::Quaterniond::Identity();
  const double sign = h.w() < 0.0 ? -1.0 : 1.0;  // SplitSwingTwist's hemisphere
  return Eigen::Quaterniond(sign * h.w() / norm, 0.0, sign * h.y() / norm, 0.0);
}

// World rotation of joint `joint`'s parent (identity for a root).
Eigen::Quaterniond ParentRotation(
    const motion::Skeleton& skeleton,
    absl::Span<const Eigen::Quaterniond> rotations, int joint) {
  const int parent = skeleton.parent(joint);
  return parent < 0 ? Eigen::Quaterniond::Identity()
                    : motion::GlobalRotation(skeleton, rotations, parent);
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

// q v q^-1 for a unit quaternion, v + 2w (u x v) + 2 u x (u x v); inlined,
// where Eigen's out-of-line _transformVector dominated the floor contact.
inline Eigen::Vector3d Rotate(const Eigen::Quaterniond& q,
                              const Eigen::Vector3d& v) {
  const Eigen::Vector3d u = q.vec();
  const Eigen::Vector3d c = 2.0 * u.cross(v);
  return v + q.w() * c + u.cross(c);
}

// Forward kinematics of just the joints between the root and the feet (the
// feet and their ancestors, in skeleton order), so that per-frame floor
// contact computes each shared ancestor once instead of walking every foot's
// chain to the root (4x fewer quaternion products on the Bandai skeleton).
class FootChain {
 public:
  FootChain(const motion::Skeleton& skeleton,
            const motion::ProfileBinding& binding)
      : skeleton_(&skeleton),
        feet_(binding.feet),
        slot_(static_cast<size_t>(skeleton.num_joints()), -1) {
    std::vector<bool> on(static_cast<size_t>(skeleton.num_joints()), false);
    for (int foot : feet_) {
      for (int k = foot; k >= 0 && !on[k]; k = skeleton.parent(k)) on[k] = true;
    }
    for (int j = 0; j < skeleton.num_joints(); ++j) {
      if (!on[j]) continue;
      slot_[j] = static_cast<int>(chain_.size());
      chain_.push_back(j);
    }
    rotations_.resize(chain_.size());
    positions_.resize(chain_.size());
  }

  // World height of the lowest foot joint in frame `f` of `m`.
  double LowestFoot(const motion::Motion& m, int f) {
    const auto q = motion::FrameRotations(m, f);
    const auto t = motion::FrameTranslations(m, f);
    for (size_t i = 0; i < chain_.size(); ++i) {
      const int j = chain_[i];
      const int p = skeleton_->parent(j);
      if (p < 0) {
        rotations_[i] = q[j];
        positions_[i] = t[j];
      } else {
        const size_t s = static_cast<size_t>(slot_[p]);
        positions_[i] = positions_[s] + Rotate(rotations_[s], t[j]);
        rotations_[i] = rotations_[s] * q[j];
      }
    }
    double lowest = std::numeric_limits<double>::infinity();
    for (int foot : feet_) {
      lowest =
          std::min(lowest, positions_[static_cast<size_t>(slot_[foot])].y());
    }
    return lowest;
  }

  // Global rotation of `joint` (a foot or an ancestor of one) in the frame of
  // the last LowestFoot call.
  const Eigen::Quaterniond& GlobalRotation(int joint) const {
    return rotations_[static_cast<size_t>(slot_[joint])];
  }

 private:
  const motion::Skeleton* skeleton_;
  std::array<int, motion::kFootJoints> feet_;
  std::vector<int> slot_;   // joint -> index in chain_, or -1
  std::vector<int> chain_;  // ascending joint indices
  std::vector<Eigen::Quaterniond> rotations_;
  std::vector<Eigen::Vector3d> positions_;
};

// Makes `out` (the stylized clip at the content's rate and frame count) agree
// with `content` wherever the model does not speak, frame by frame: every
// translation and every non-profile rotation from the content, the Hips yaw
// (rotated about world up in the Hips' parent frame) equal to the content's,
// and the Hips height such that the lowest foot joint is as high as the
// content's (motion::PlaceOnFloor's rule: a vertical world shift, applied to
// the Hips' local translation through its parent's rotation). The decoded
// Hips swing may hold a twist of its own, so the yaw needs setting even where
// DecodeClip put the content's; the translations and other rotations need
// copying only after resampling, which interpolates them between the
// content's frames (`decoded_on_content` is false).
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
  FootChain chain(skeleton, binding);
  for (int f = 0; f < content.num_frames; ++f) {
    if (!decoded_on_content) {
      for (int j = 0; j < joints; ++j) {
        out.translation(f, j) = content.translation(f, j);
        if (!profile[j]) out.rotation(f, j) = content.rotation(f, j);
      }
    }
    const auto content_rotations = motion::FrameRotations(content, f);
    const Eigen::Quaterniond content_twist =
        HipsTwist(ParentRotation(skeleton, content_rotations, hips),
                  content_rotations[hips], hips_reference);
    const Eigen::Quaterniond g_parent =
        ParentRotation(skeleton, motion::FrameRotations(out, f), hips);
    const Eigen::Quaterniond out_twist =
        HipsTwist(g_parent, out.rotation(f, hips), hips_reference);
    // Left-multiplying the Hips' global rotation by a rotation about world
    // up adds to its twist and keeps its swing.
    const Eigen::Quaterniond turn = content_twist * out_twist.conjugate();
    out.rotation(f, hips) =
        (g_parent.conjugate() * turn * g_parent * out.rotation(f, hips))
            .normalized();

    const double floor = chain.LowestFoot(content, f);
    const Eigen::Vector3d world_shift(0.0, floor - chain.LowestFoot(out, f),
                                      0.0);
    out.translation(f, hips) +=
        hips_parent < 0
            ? world_shift
            : chain.GlobalRotation(hips_parent).conjugate() * world_shift;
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
  if (absl::Status s = content.skeleton.Validate(); !s.ok()) {
    return ContentError(s);
  }
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(content.skeleton);
  if (!binding.ok()) return ContentError(binding.status());
  // Floor contact moves the Hips to place the feet.
  for (int foot : binding->feet) {
    int k = foot;
    while (k >= 0 && k != binding->hips) k = content.skeleton.parent(k);
    if (k < 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "content clip: foot joint \"", content.skeleton.joint(foot).name,
          "\" does not descend from \"",
          content.skeleton.joint(binding->hips).name, "\""));
    }
  }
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
