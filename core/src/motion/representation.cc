#include "gestyle/motion/representation.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/rotation.h"

namespace gestyle::motion {
namespace {

constexpr int kProfileJoints = kUpperJoints + kLowerJoints;

absl::StatusOr<int> FindJoint(const Skeleton& skeleton,
                              const SkeletonProfile& profile,
                              std::string_view name) {
  const std::optional<int> index = skeleton.Find(name);
  if (!index.has_value()) {
    return absl::NotFoundError(absl::StrFormat(
        "skeleton lacks joint \"%s\" of profile \"%s\"", name, profile.name));
  }
  return *index;
}

absl::Status CheckArrays(const Motion& motion, std::string_view what) {
  const size_t expected = static_cast<size_t>(std::max(motion.num_frames, 0)) *
                          static_cast<size_t>(motion.num_joints());
  if (motion.num_frames < 0 || motion.rotations.size() != expected ||
      motion.translations.size() != expected) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: motion holds %d rotations and %d translations, expected %d "
        "frames x %d joints",
        what, motion.rotations.size(), motion.translations.size(),
        motion.num_frames, motion.num_joints()));
  }
  return absl::OkStatus();
}

// Rotation of the Hips' parent in world space (identity for a root Hips).
Eigen::Quaterniond HipsParentRotation(
    const Skeleton& skeleton, int hips,
    absl::Span<const Eigen::Quaterniond> local_rotations) {
  const int parent = skeleton.parent(hips);
  if (parent < 0) return Eigen::Quaterniond::Identity();
  return GlobalRotation(skeleton, local_rotations, parent);
}

void WriteVector(const Eigen::Vector3d& v, absl::Span<float> out, int joint) {
  out[3 * joint + 0] = static_cast<float>(v.x());
  out[3 * joint + 1] = static_cast<float>(v.y());
  out[3 * joint + 2] = static_cast<float>(v.z());
}

Eigen::Vector3d ReadVector(absl::Span<const float> in, int joint) {
  return Eigen::Vector3d(in[3 * joint + 0], in[3 * joint + 1],
                         in[3 * joint + 2]);
}

}  // namespace

const SkeletonProfile& BandaiProfile() {
  static const SkeletonProfile profile = {
      .name = "bandai-namco-1",
      .upper = {"Hips", "Spine", "Chest", "Neck", "Head", "Shoulder_L",
                "UpperArm_L", "LowerArm_L", "Hand_L", "Shoulder_R",
                "UpperArm_R", "LowerArm_R", "Hand_R"},
      .lower = {"UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L", "UpperLeg_R",
                "LowerLeg_R", "Foot_R", "Toes_R"},
      .feet = {"Foot_L", "Toes_L", "Foot_R", "Toes_R"},
      .hand_left = "Hand_L",
      .hand_right = "Hand_R",
  };
  return profile;
}

absl::StatusOr<ProfileBinding> ProfileBinding::Bind(
    const Skeleton& skeleton, const SkeletonProfile& profile) {
  ProfileBinding b;
  for (int i = 0; i < kUpperJoints; ++i) {
    absl::StatusOr<int> j = FindJoint(skeleton, profile, profile.upper[i]);
    if (!j.ok()) return j.status();
    b.upper[i] = *j;
  }
  for (int i = 0; i < kLowerJoints; ++i) {
    absl::StatusOr<int> j = FindJoint(skeleton, profile, profile.lower[i]);
    if (!j.ok()) return j.status();
    b.lower[i] = *j;
  }
  for (int i = 0; i < kFootJoints; ++i) {
    absl::StatusOr<int> j = FindJoint(skeleton, profile, profile.feet[i]);
    if (!j.ok()) return j.status();
    b.feet[i] = *j;
  }
  absl::StatusOr<int> left = FindJoint(skeleton, profile, profile.hand_left);
  if (!left.ok()) return left.status();
  absl::StatusOr<int> right = FindJoint(skeleton, profile, profile.hand_right);
  if (!right.ok()) return right.status();
  b.hips = b.upper[0];
  b.hand_left = *left;
  b.hand_right = *right;
  return b;
}

ReferencePose ReferencePose::Identity() {
  ReferencePose r;
  r.upper.fill(Eigen::Quaterniond::Identity());
  r.lower.fill(Eigen::Quaterniond::Identity());
  return r;
}

ReferencePose MeanReferencePose(absl::Span<const Motion* const> motions,
                                const ProfileBinding& binding) {
  std::array<int, kProfileJoints> joints;
  std::copy(binding.upper.begin(), binding.upper.end(), joints.begin());
  std::copy(binding.lower.begin(), binding.lower.end(),
            joints.begin() + kUpperJoints);
  int max_joint = 0;
  for (int j : joints) max_joint = std::max(max_joint, j);

  std::array<Eigen::Vector4d, kProfileJoints> sum;
  std::array<Eigen::Vector4d, kProfileJoints> first;
  sum.fill(Eigen::Vector4d::Zero());
  bool have_first = false;
  for (const Motion* motion : motions) {
    if (motion == nullptr || motion->num_joints() <= max_joint ||
        !CheckArrays(*motion, "MeanReferencePose").ok()) {
      continue;
    }
    for (int f = 0; f < motion->num_frames; ++f) {
      for (int k = 0; k < kProfileJoints; ++k) {
        const Eigen::Vector4d q = motion->rotation(f, joints[k]).coeffs();
        if (!have_first) first[k] = q;
        sum[k] += q.dot(first[k]) < 0.0 ? -q : q;
      }
      have_first = true;
    }
  }
  ReferencePose out = ReferencePose::Identity();
  for (int k = 0; k < kProfileJoints; ++k) {
    const double norm = sum[k].norm();
    if (!have_first || !(norm > 1e-12)) continue;
    Eigen::Quaterniond mean;
    mean.coeffs() = sum[k] / norm;
    if (k < kUpperJoints) {
      out.upper[k] = mean;
    } else {
      out.lower[k - kUpperJoints] = mean;
    }
  }
  return out;
}

RepresentationEncoder::RepresentationEncoder(const Skeleton& skeleton,
                                             const ProfileBinding& binding,
                                             const ReferencePose& reference)
    : skeleton_(&skeleton), binding_(binding), reference_(reference) {
  previous_.fill(Eigen::Quaterniond::Identity());
}

void RepresentationEncoder::Reset() {
  previous_.fill(Eigen::Quaterniond::Identity());
}

double RepresentationEncoder::EncodeFrame(
    absl::Span<const Eigen::Quaterniond> local_rotations,
    absl::Span<float> upper, absl::Span<float> lower) {
  const bool sizes_ok =
      local_rotations.size() == static_cast<size_t>(skeleton_->num_joints()) &&
      upper.size() == static_cast<size_t>(kUpperChannels) &&
      lower.size() == static_cast<size_t>(kLowerChannels);
  assert(sizes_ok && "EncodeFrame: span sizes do not match");
  if (!sizes_ok) return std::numeric_limits<double>::quiet_NaN();

  const Eigen::Quaterniond parent =
      HipsParentRotation(*skeleton_, binding_.hips, local_rotations);
  const Eigen::Quaterniond h =
      parent * local_rotations[binding_.hips] * reference_.upper[0].conjugate();
  const SwingTwist st = SplitSwingTwist(h, Eigen::Vector3d::UnitY());
  previous_[0] = NearestHemisphere(st.swing, previous_[0]);
  WriteVector(QuaternionToRotationVector(previous_[0]), upper, 0);

  for (int i = 1; i < kUpperJoints; ++i) {
    const Eigen::Quaterniond rel =
        reference_.upper[i].conjugate() * local_rotations[binding_.upper[i]];
    previous_[i] = NearestHemisphere(rel, previous_[i]);
    WriteVector(QuaternionToRotationVector(previous_[i]), upper, i);
  }
  for (int i = 0; i < kLowerJoints; ++i) {
    Eigen::Quaterniond& prev = previous_[kUpperJoints + i];
    const Eigen::Quaterniond rel =
        reference_.lower[i].conjugate() * local_rotations[binding_.lower[i]];
    prev = NearestHemisphere(rel, prev);
    WriteVector(QuaternionToRotationVector(prev), lower, i);
  }
  return st.twist_angle;
}

void DecodeFrame(const Skeleton& skeleton, const ProfileBinding& binding,
                 const ReferencePose& reference, absl::Span<const float> upper,
                 absl::Span<const float> lower, double hips_yaw,
                 absl::Span<Eigen::Quaterniond> local_rotations) {
  const bool sizes_ok =
      local_rotations.size() == static_cast<size_t>(skeleton.num_joints()) &&
      upper.size() == static_cast<size_t>(kUpperChannels) &&
      lower.size() == static_cast<size_t>(kLowerChannels);
  assert(sizes_ok && "DecodeFrame: span sizes do not match");
  if (!sizes_ok) return;

  // The Hips last, so that G_parent is read after every profile joint is
  // final even on a skeleton where one of them is an ancestor of the Hips.
  for (int i = 1; i < kUpperJoints; ++i) {
    local_rotations[binding.upper[i]] =
        reference.upper[i] * RotationVectorToQuaternion(ReadVector(upper, i));
  }
  for (int i = 0; i < kLowerJoints; ++i) {
    local_rotations[binding.lower[i]] =
        reference.lower[i] * RotationVectorToQuaternion(ReadVector(lower, i));
  }
  const Eigen::Quaterniond parent = HipsParentRotation(
      skeleton, binding.hips, absl::MakeConstSpan(local_rotations));
  const Eigen::Quaterniond twist(
      Eigen::AngleAxisd(hips_yaw, Eigen::Vector3d::UnitY()));
  local_rotations[binding.hips] =
      parent.conjugate() * twist *
      RotationVectorToQuaternion(ReadVector(upper, 0)) * reference.upper[0];
}

absl::StatusOr<ModelClip> EncodeClip(const Motion& motion,
                                     const ReferencePose& reference) {
  absl::StatusOr<ProfileBinding> binding =
      ProfileBinding::Bind(motion.skeleton);
  if (!binding.ok()) return binding.status();
  if (absl::Status s = CheckArrays(motion, "EncodeClip"); !s.ok()) return s;

  ModelClip clip;
  clip.upper.resize(kUpperChannels, motion.num_frames);
  clip.lower.resize(kLowerChannels, motion.num_frames);
  clip.hips_yaw.resize(motion.num_frames);
  RepresentationEncoder encoder(motion.skeleton, *binding, reference);
  for (int f = 0; f < motion.num_frames; ++f) {
    clip.hips_yaw[f] = encoder.EncodeFrame(
        FrameRotations(motion, f),
        absl::MakeSpan(clip.upper.col(f).data(), kUpperChannels),
        absl::MakeSpan(clip.lower.col(f).data(), kLowerChannels));
  }
  return clip;
}

absl::StatusOr<Motion> DecodeClip(const ModelClip& clip, const Motion& base,
                                  const ReferencePose& reference) {
  absl::StatusOr<ProfileBinding> binding = ProfileBinding::Bind(base.skeleton);
  if (!binding.ok()) return binding.status();
  if (absl::Status s = CheckArrays(base, "DecodeClip"); !s.ok()) return s;
  if (clip.upper.rows() != kUpperChannels ||
      clip.lower.rows() != kLowerChannels) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "DecodeClip: clip has %d upper and %d lower channels, expected %d and "
        "%d",
        clip.upper.rows(), clip.lower.rows(), kUpperChannels, kLowerChannels));
  }
  const int frames = clip.num_frames();
  if (clip.lower.cols() != frames ||
      clip.hips_yaw.size() != static_cast<size_t>(frames) ||
      base.num_frames != frames) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "DecodeClip: frame counts disagree: upper %d, lower %d, hips_yaw %d, "
        "base motion %d",
        frames, clip.lower.cols(), clip.hips_yaw.size(), base.num_frames));
  }
  Motion out = base;
  const size_t n = static_cast<size_t>(out.num_joints());
  for (int f = 0; f < frames; ++f) {
    DecodeFrame(out.skeleton, *binding, reference,
                absl::MakeConstSpan(clip.upper.col(f).data(), kUpperChannels),
                absl::MakeConstSpan(clip.lower.col(f).data(), kLowerChannels),
                clip.hips_yaw[f],
                absl::MakeSpan(out.rotations.data() + f * n, n));
  }
  return out;
}

absl::StatusOr<Eigen::Matrix<double, Eigen::Dynamic, 6>> HandTrajectories(
    const Motion& motion) {
  absl::StatusOr<ProfileBinding> binding =
      ProfileBinding::Bind(motion.skeleton);
  if (!binding.ok()) return binding.status();
  if (absl::Status s = CheckArrays(motion, "HandTrajectories"); !s.ok()) {
    return s;
  }
  constexpr double kMetresPerCm = 0.01;
  const Skeleton& skeleton = motion.skeleton;
  Eigen::Matrix<double, Eigen::Dynamic, 6> out(motion.num_frames, 6);
  for (int f = 0; f < motion.num_frames; ++f) {
    const auto rotations = FrameRotations(motion, f);
    const auto translations = FrameTranslations(motion, f);
    const Eigen::Vector3d hips =
        GlobalPosition(skeleton, rotations, translations, binding->hips);
    const double yaw =
        SplitSwingTwist(GlobalRotation(skeleton, rotations, binding->hips),
                        Eigen::Vector3d::UnitY())
            .twist_angle;
    const Eigen::Quaterniond unyaw(
        Eigen::AngleAxisd(-yaw, Eigen::Vector3d::UnitY()));
    const Eigen::Vector3d ground(hips.x(), 0.0, hips.z());
    const Eigen::Vector3d left =
        unyaw *
        (GlobalPosition(skeleton, rotations, translations, binding->hand_left) -
         ground);
    const Eigen::Vector3d right =
        unyaw * (GlobalPosition(skeleton, rotations, translations,
                                binding->hand_right) -
                 ground);
    out.row(f).head<3>() = kMetresPerCm * left.transpose();
    out.row(f).tail<3>() = kMetresPerCm * right.transpose();
  }
  return out;
}

}  // namespace gestyle::motion
