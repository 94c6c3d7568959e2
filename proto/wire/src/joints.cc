#include "gestyle/wire/joints.h"

#include <optional>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace gestyle::wire {

absl::StatusOr<std::vector<int>> MapJoints(
    const google::protobuf::RepeatedPtrField<std::string>& names,
    const motion::Skeleton& skeleton, absl::string_view field) {
  const int num_joints = skeleton.num_joints();
  if (names.size() != num_joints) {
    std::vector<std::string> skeleton_names;
    skeleton_names.reserve(num_joints);
    for (const motion::Joint& j : skeleton.joints()) {
      skeleton_names.push_back(j.name);
    }
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": ", names.size(), " names given, the skeleton has ",
        num_joints, ": ", absl::StrJoin(skeleton_names, ",")));
  }
  std::vector<int> wire_to_joint(num_joints);
  std::vector<bool> seen(num_joints, false);
  for (int i = 0; i < num_joints; ++i) {
    const std::optional<int> j = skeleton.Find(names[i]);
    if (!j || seen[*j]) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, "[", i, "]: '", names[i],
                       j ? "' is repeated" : "' is not in the skeleton"));
    }
    seen[*j] = true;
    wire_to_joint[i] = *j;
  }
  return wire_to_joint;
}

std::vector<int> IdentityJointMap(int num_joints) {
  std::vector<int> wire_to_joint(num_joints);
  for (int j = 0; j < num_joints; ++j) wire_to_joint[j] = j;
  return wire_to_joint;
}

void AppendJointNames(const motion::Skeleton& skeleton,
                      absl::Span<const int> wire_to_joint,
                      google::protobuf::RepeatedPtrField<std::string>* names) {
  for (int j : wire_to_joint) *names->Add() = skeleton.joint(j).name;
}

}  // namespace gestyle::wire
