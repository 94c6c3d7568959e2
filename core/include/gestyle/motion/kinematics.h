// Forward kinematics and floor contact. The skeleton is depth-first, so a
// pose is one forward loop over joints.
#ifndef GESTYLE_MOTION_KINEMATICS_H_
#define GESTYLE_MOTION_KINEMATICS_H_

#include <vector>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/types/span.h"
#include "gestyle/motion/motion.h"
#include "gestyle/motion/skeleton.h"

namespace gestyle::motion {

// One pose. Inputs: local rotations and translations per joint (size
// num_joints each). Outputs: global positions and, if non-empty, global
// rotations (size num_joints each).
void ForwardKinematics(const Skeleton& skeleton,
                       absl::Span<const Eigen::Quaterniond> local_rotations,
                       absl::Span<const Eigen::Vector3d> local_translations,
                       absl::Span<Eigen::Vector3d> global_positions,
                       absl::Span<Eigen::Quaterniond> global_rotations = {});

// Global positions of every joint at every frame: [frame * num_joints + j].
std::vector<Eigen::Vector3d> GlobalPositions(const Motion& motion);

// Lowest world height (y, up) among `joints` in `global_positions`.
double LowestHeight(absl::Span<const Eigen::Vector3d> global_positions,
                    absl::Span<const int> joints);

// Moves joint `hips` of frame `frame` vertically (in world space) so that
// the lowest of `foot_joints` is exactly at `floor_height`.
void PlaceOnFloor(Motion& motion, int frame, int hips,
                  absl::Span<const int> foot_joints, double floor_height);

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_KINEMATICS_H_
