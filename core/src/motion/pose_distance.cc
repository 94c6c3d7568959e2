#include "gestyle/motion/pose_distance.h"

#include <cstddef>
#include <numeric>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/rotation.h"

namespace gestyle::motion {

absl::StatusOr<std::vector<double>> DistanceFromFirstPose(
    const Motion& motion, PoseDistanceKind kind, absl::Span<const int> joints) {
  const int num_joints = motion.num_joints();
  if (num_joints == 0) {
    return absl::InvalidArgumentError(
        "pose distance: the skeleton has no joints");
  }
  if (motion.num_frames < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "pose distance: negative frame count ", motion.num_frames));
  }
  const std::size_t expected =
      static_cast<std::size_t>(motion.num_frames) * num_joints;
  if (motion.rotations.size() != expected ||
      motion.translations.size() != expected) {
    return absl::InvalidArgumentError(absl::StrCat(
        "pose distance: ", motion.rotations.size(), " rotations and ",
        motion.translations.size(), " translations for ", motion.num_frames,
        " frames of ", num_joints, " joints (expected ", expected, " each)"));
  }
  std::vector<int> all;
  if (joints.empty()) {
    all.resize(num_joints);
    std::iota(all.begin(), all.end(), 0);
    joints = all;
  }
  for (std::size_t i = 0; i < joints.size(); ++i) {
    if (joints[i] < 0 || joints[i] >= num_joints) {
      return absl::InvalidArgumentError(
          absl::StrCat("pose distance: joint index ", joints[i], " at ", i,
                       " is outside [0, ", num_joints, ")"));
    }
  }

  // Frame 0 is the reference itself: exactly 0, free of rounding.
  std::vector<double> out(motion.num_frames, 0.0);
  if (motion.num_frames <= 1) return out;
  const double scale = 1.0 / static_cast<double>(joints.size());
  if (kind == PoseDistanceKind::kJointRotation) {
    const absl::Span<const Eigen::Quaterniond> first =
        FrameRotations(motion, 0);
    for (int f = 1; f < motion.num_frames; ++f) {
      const absl::Span<const Eigen::Quaterniond> pose =
          FrameRotations(motion, f);
      double sum = 0.0;
      for (int j : joints) sum += GeodesicAngle(first[j], pose[j]);
      out[f] = sum * scale;
    }
    return out;
  }
  std::vector<Eigen::Vector3d> first(num_joints), pose(num_joints);
  ForwardKinematics(motion.skeleton, FrameRotations(motion, 0),
                    FrameTranslations(motion, 0), absl::MakeSpan(first));
  for (int f = 1; f < motion.num_frames; ++f) {
    ForwardKinematics(motion.skeleton, FrameRotations(motion, f),
                      FrameTranslations(motion, f), absl::MakeSpan(pose));
    double sum = 0.0;
    for (int j : joints) sum += (pose[j] - first[j]).norm();
    out[f] = sum * scale;
  }
  return out;
}

}  // namespace gestyle::motion
