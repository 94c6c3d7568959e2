#include "gestyle/motion/skeleton.h"

#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_format.h"

namespace gestyle::motion {

Skeleton::Skeleton(std::vector<Joint> joints) : joints_(std::move(joints)) {
  channel_offsets_.reserve(joints_.size());
  for (const Joint& j : joints_) {
    channel_offsets_.push_back(num_channels_);
    num_channels_ += j.channels.count();
  }
}

std::optional<int> Skeleton::Find(std::string_view name) const {
  for (int i = 0; i < num_joints(); ++i) {
    if (joints_[i].name == name) return i;
  }
  return std::nullopt;
}

absl::Status Skeleton::Validate() const {
  if (joints_.empty())
    return absl::InvalidArgumentError("skeleton has no joints");
  absl::flat_hash_set<std::string_view> names;
  for (int i = 0; i < num_joints(); ++i) {
    const Joint& j = joints_[i];
    if (i == 0 && j.parent != -1) {
      return absl::InvalidArgumentError(
          absl::StrFormat("joint 0 '%s' must be the root (parent -1)", j.name));
    }
    if (i > 0 && (j.parent < 0 || j.parent >= i)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "joint %d '%s' has parent %d; parents must precede children", i,
          j.name, j.parent));
    }
    if (!names.insert(j.name).second) {
      return absl::InvalidArgumentError(
          absl::StrFormat("joint %d: duplicate joint name '%s'", i, j.name));
    }
  }
  return absl::OkStatus();
}

bool Skeleton::SameStructure(const Skeleton& other, double tolerance) const {
  if (num_joints() != other.num_joints()) return false;
  for (int i = 0; i < num_joints(); ++i) {
    const Joint& a = joints_[i];
    const Joint& b = other.joints_[i];
    if (a.name != b.name || a.parent != b.parent) return false;
    if ((a.offset - b.offset).cwiseAbs().maxCoeff() > tolerance) return false;
  }
  return true;
}

}  // namespace gestyle::motion
