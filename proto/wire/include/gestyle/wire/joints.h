// Wire joint order: a stream names its joints once (StreamConfig.joint_names
// from the client, StreamReady.joint_names back from the server) and then
// sends rotations in that order. A joint map holds, for each wire joint i,
// the index of that joint in the skeleton both sides animate.
#ifndef GESTYLE_WIRE_JOINTS_H_
#define GESTYLE_WIRE_JOINTS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "gestyle/motion/skeleton.h"
#include "google/protobuf/repeated_ptr_field.h"

namespace gestyle::wire {

// The map of `names` (wire order) onto `skeleton`: a permutation of its
// joints. InvalidArgument naming `field` when
// - the count differs: "<field>: N names given, the skeleton has M: A,B,..."
//   (the skeleton's names, in its order);
// - a name is not a joint: "<field>[i]: 'X' is not in the skeleton";
// - a name comes twice: "<field>[i]: 'X' is repeated".
absl::StatusOr<std::vector<int>> MapJoints(
    const google::protobuf::RepeatedPtrField<std::string>& names,
    const motion::Skeleton& skeleton, absl::string_view field);

// The map of a stream in the skeleton's own order: i -> i.
std::vector<int> IdentityJointMap(int num_joints);

// The names of the joints of `wire_to_joint`, in wire order, appended to
// `names`: what MapJoints maps back to `wire_to_joint`.
void AppendJointNames(const motion::Skeleton& skeleton,
                      absl::Span<const int> wire_to_joint,
                      google::protobuf::RepeatedPtrField<std::string>* names);

}  // namespace gestyle::wire

#endif  // GESTYLE_WIRE_JOINTS_H_
