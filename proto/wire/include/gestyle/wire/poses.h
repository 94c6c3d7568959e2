// The pose layout of PoseBlock (gestyle.proto): frame after frame, the local
// rotation of each wire joint as four floats, w, x, y, z or, in a stream
// whose StreamConfig.quaternion_order says so, x, y, z, w; and the Hips
// local translation as three floats x, y, z. `wire_to_joint` (joints.h) takes
// wire joint i to skeleton joint wire_to_joint[i]; rotations on the core side
// are one per skeleton joint, in skeleton order. None of these allocates except
// AppendFrame, which grows the block, and ReserveFrames.
#ifndef GESTYLE_WIRE_POSES_H_
#define GESTYLE_WIRE_POSES_H_

#include <cstdint>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "gestyle/v1/gestyle.pb.h"

namespace gestyle::wire {

inline constexpr int kRotationFloats = 4;     // w, x, y, z (or x, y, z, w)
inline constexpr int kTranslationFloats = 3;  // x, y, z

// OK when `block` holds frame_count frames of `num_joints` rotations and one
// translation each. Else InvalidArgument naming the array:
// "<field>.rotations: R floats for C frames of J joints, expected E", or
// "<field>.hips_translations: T floats for C frames, expected E".
absl::Status CheckPoseBlockSizes(const v1::PoseBlock& block, int num_joints,
                                 absl::string_view field);

// Writes rotations[wire_to_joint[i]] to out[4i..4i+3] in `order`.
// out.size() == kRotationFloats * wire_to_joint.size().
void PackRotations(absl::Span<const Eigen::Quaterniond> rotations,
                   absl::Span<const int> wire_to_joint, absl::Span<float> out,
                   v1::QuaternionOrder order = v1::QUATERNION_ORDER_WXYZ);
// The inverse: in[4i..4i+3] (in `order`) to rotations[wire_to_joint[i]], as
// sent (not normalised); skeleton joints the map does not reach are left
// alone. in.size() == kRotationFloats * wire_to_joint.size().
void UnpackRotations(absl::Span<const float> in,
                     absl::Span<const int> wire_to_joint,
                     absl::Span<Eigen::Quaterniond> rotations,
                     v1::QuaternionOrder order = v1::QUATERNION_ORDER_WXYZ);

// out.size() == kTranslationFloats.
void PackTranslation(const Eigen::Vector3d& translation, absl::Span<float> out);
// in.size() == kTranslationFloats.
Eigen::Vector3d UnpackTranslation(absl::Span<const float> in);

// Appends one frame to `block`, frame_count included (first_frame is the
// caller's), its rotations in `order`.
void AppendFrame(absl::Span<const Eigen::Quaterniond> rotations,
                 const Eigen::Vector3d& hips_translation,
                 absl::Span<const int> wire_to_joint, v1::PoseBlock* block,
                 v1::QuaternionOrder order = v1::QUATERNION_ORDER_WXYZ);

// Room in `block` for `frames` more frames of `num_joints` rotations, their
// Hips translations and time codes, so that appending them grows nothing.
void ReserveFrames(int frames, int num_joints, v1::PoseBlock* block);

// Frame `frame` of a block CheckPoseBlockSizes accepted for
// wire_to_joint.size() joints: its rotations into `rotations` (as
// UnpackRotations), its Hips translation returned.
Eigen::Vector3d ReadFrame(
    const v1::PoseBlock& block, int64_t frame,
    absl::Span<const int> wire_to_joint,
    absl::Span<Eigen::Quaterniond> rotations,
    v1::QuaternionOrder order = v1::QUATERNION_ORDER_WXYZ);

}  // namespace gestyle::wire

#endif  // GESTYLE_WIRE_POSES_H_
