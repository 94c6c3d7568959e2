// Skeleton: joints in depth-first order with parent indices, so that any
// per-joint pass (forward kinematics, validation) is a single forward loop.
#ifndef GESTYLE_MOTION_SKELETON_H_
#define GESTYLE_MOTION_SKELETON_H_

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"

namespace gestyle::motion {

enum class Axis : int { kX = 0, kY = 1, kZ = 2 };

// The channels a BVH joint carries, in file order. BVH allows 3 (rotation
// only) or 6 (position + rotation); the rotation order is any permutation
// of X, Y, Z, applied intrinsically in file order (R = R_a0 * R_a1 * R_a2).
struct JointChannels {
  bool has_position = false;
  // File order of the three position channels (usually X Y Z).
  std::array<Axis, 3> position_order = {Axis::kX, Axis::kY, Axis::kZ};
  // File order of the three rotation channels, e.g. {Z, X, Y} for
  // "Zrotation Xrotation Yrotation".
  std::array<Axis, 3> rotation_order = {Axis::kZ, Axis::kX, Axis::kY};
  // Whether the position channels precede the rotation channels in the file.
  bool position_first = true;

  int count() const { return has_position ? 6 : 3; }
};

struct Joint {
  std::string name;
  int parent = -1;  // -1 for the root; always < own index (depth-first).
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  JointChannels channels;
  // BVH "End Site" below this joint, if any (kept for faithful writing).
  std::optional<Eigen::Vector3d> end_site;
};

class Skeleton {
 public:
  Skeleton() = default;
  explicit Skeleton(std::vector<Joint> joints);

  int num_joints() const { return static_cast<int>(joints_.size()); }
  const Joint& joint(int i) const { return joints_[i]; }
  const std::vector<Joint>& joints() const { return joints_; }
  int parent(int i) const { return joints_[i].parent; }

  // Index of the joint called `name`, or nullopt.
  std::optional<int> Find(std::string_view name) const;

  // Total number of BVH channels per frame and each joint's first channel.
  int num_channels() const { return num_channels_; }
  int channel_offset(int joint) const { return channel_offsets_[joint]; }

  // Checks the depth-first invariant (parent < index, one root) and unique
  // names. Returns InvalidArgument naming the offending joint.
  absl::Status Validate() const;

  // Same names, parents and offsets (within `tolerance`), in the same order.
  bool SameStructure(const Skeleton& other, double tolerance = 1e-4) const;

 private:
  std::vector<Joint> joints_;
  std::vector<int> channel_offsets_;
  int num_channels_ = 0;
};

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_SKELETON_H_
