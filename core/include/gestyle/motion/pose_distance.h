// How far each pose of a clip is from its first pose: the curves of the
// paper's Figure 1, which show how a style reshapes the timing and extent
// of a gesture.
#ifndef GESTYLE_MOTION_POSE_DISTANCE_H_
#define GESTYLE_MOTION_POSE_DISTANCE_H_

#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/motion/motion.h"

namespace gestyle::motion {

enum class PoseDistanceKind {
  // Mean over the joints of |P_j(t) - P_j(0)|, P the global joint positions
  // by forward kinematics, in the motion's length unit. The paper's Figure
  // 1 measure ("mean Euclidean distance of every joint's position against
  // those of the initial pose").
  kJointPosition,
  // Mean over the joints of GeodesicAngle(q_j(t), q_j(0)) of the local
  // rotations, in radians: insensitive to bone lengths and root travel.
  kJointRotation,
};

// One value per frame (so value 0 is 0), the mean taken over `joints`, or
// over every joint when `joints` is empty. InvalidArgument when the frame
// arrays are not num_frames * num_joints long, the skeleton has no joints,
// or a joint index is out of range. A clip of no frames gives no values.
// Memory: the result plus two poses.
absl::StatusOr<std::vector<double>> DistanceFromFirstPose(
    const Motion& motion, PoseDistanceKind kind,
    absl::Span<const int> joints = {});

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_POSE_DISTANCE_H_
