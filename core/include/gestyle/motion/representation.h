// The model representation of DESIGN.md ("Data and skeleton").
//
// Per frame, the 13 upper joints (Hips first) and 8 lower joints are each
// encoded as the rotation vector r_j = log(q_ref_j^-1 q_j) of the joint's
// local rotation relative to a per-joint reference rotation, with the
// quaternion hemisphere chosen against the previous frame so that r_j is
// continuous in time. For Hips, the yaw about world up is split off first
// (swing-twist of its global rotation relative to its reference) and kept
// aside: r_hips = log(swing). Decoding is the exact inverse.
#ifndef GESTYLE_MOTION_REPRESENTATION_H_
#define GESTYLE_MOTION_REPRESENTATION_H_

#include <array>
#include <string_view>
#include <vector>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/motion/motion.h"
#include "gestyle/motion/skeleton.h"

namespace gestyle::motion {

inline constexpr int kUpperJoints = 13;
inline constexpr int kLowerJoints = 8;
inline constexpr int kUpperChannels = 3 * kUpperJoints;  // 39
inline constexpr int kLowerChannels = 3 * kLowerJoints;  // 24
inline constexpr int kFootJoints = 4;

// Joint names of a skeleton family, in the model's channel order.
struct SkeletonProfile {
  std::string_view name;
  std::array<std::string_view, kUpperJoints> upper;  // upper[0] is the hips
  std::array<std::string_view, kLowerJoints> lower;
  std::array<std::string_view, kFootJoints> feet;  // floor contact joints
  std::string_view hand_left;
  std::string_view hand_right;
};

// Bandai Namco Research Motion Dataset 1: Hips, Spine, Chest, Neck, Head,
// Shoulder/UpperArm/LowerArm/Hand _L then _R; UpperLeg/LowerLeg/Foot/Toes _L
// then _R.
const SkeletonProfile& BandaiProfile();

// The profile's joints located in a concrete skeleton.
struct ProfileBinding {
  std::array<int, kUpperJoints> upper{};
  std::array<int, kLowerJoints> lower{};
  std::array<int, kFootJoints> feet{};
  int hips = -1;
  int hand_left = -1;
  int hand_right = -1;

  // NotFound naming the first missing joint when `skeleton` lacks one.
  static absl::StatusOr<ProfileBinding> Bind(
      const Skeleton& skeleton,
      const SkeletonProfile& profile = BandaiProfile());
};

// Per-joint reference rotations q_ref (stored in the model file).
struct ReferencePose {
  std::array<Eigen::Quaterniond, kUpperJoints> upper;
  std::array<Eigen::Quaterniond, kLowerJoints> lower;
  static ReferencePose Identity();
};

// The mean local rotation of each profile joint over `motions` (sign-aligned
// quaternion average), the reference the trainer stores in the model.
// Every motion must have the skeleton `binding` was made for; motions whose
// arrays are too small for it are skipped. Joints without samples get the
// identity.
ReferencePose MeanReferencePose(absl::Span<const Motion* const> motions,
                                const ProfileBinding& binding);

// The per-frame maths of the encoder and the decoder runs on every profile
// joint at once: quaternions as structure-of-arrays lanes, one per profile
// joint plus one for the Hips twist, padded to a multiple of the SIMD width
// so that the loops over lanes vectorise (the layout is representation.cc's).
struct RepresentationLanes {
  static constexpr int kCount = 24;
  alignas(32) std::array<double, kCount> x;
  alignas(32) std::array<double, kCount> y;
  alignas(32) std::array<double, kCount> z;
  alignas(32) std::array<double, kCount> w;
};

// Frame-by-frame encoder; holds the previous frame's quaternions for
// hemisphere continuity, so it is per clip / per stream. Move-only state.
// `skeleton` must outlive the encoder and `binding` must come from
// ProfileBinding::Bind(skeleton). The first frame (and the first after
// Reset) takes the hemisphere nearest the reference (angles <= pi); later
// frames follow the quaternion path, so |r_j| may exceed pi and the curve
// stays continuous until a joint has turned a full turn away (|r_j| -> 2 pi).
class RepresentationEncoder {
 public:
  RepresentationEncoder(const Skeleton& skeleton, const ProfileBinding& binding,
                        const ReferencePose& reference);
  RepresentationEncoder(const RepresentationEncoder&) = delete;
  RepresentationEncoder& operator=(const RepresentationEncoder&) = delete;
  RepresentationEncoder(RepresentationEncoder&&) = default;
  RepresentationEncoder& operator=(RepresentationEncoder&&) = default;

  // local_rotations: one per skeleton joint. Writes kUpperChannels floats to
  // `upper`, kLowerChannels to `lower` (joint i of each list in channels
  // 3i..3i+2 = x, y, z of its rotation vector); returns the Hips yaw
  // (radians, in (-pi, pi]): the twist about world up of
  // G_parent q_hips q_ref_hips^-1. No allocation. Spans of the wrong size
  // are refused: nothing is written and NaN is returned.
  double EncodeFrame(absl::Span<const Eigen::Quaterniond> local_rotations,
                     absl::Span<float> upper, absl::Span<float> lower);
  // EncodeFrame without the lower joints, which the model's encoder does not
  // read (a third less work). It leaves the lower joints' hemisphere state
  // behind, so an encoder should serve one of the two calls per Reset.
  double EncodeUpperFrame(absl::Span<const Eigen::Quaterniond> local_rotations,
                          absl::Span<float> upper);
  void Reset();

 private:
  // The Hips split, then the relative quaternions, hemisphere continuity and
  // log maps of the first N lanes into `r`; returns the yaw.
  template <int N>
  double EncodeLanes(absl::Span<const Eigen::Quaterniond> local_rotations,
                     RepresentationLanes& r);

  const Skeleton* skeleton_;
  ProfileBinding binding_;
  std::array<int, RepresentationLanes::kCount> lane_joints_;  // -1: none
  Eigen::Quaterniond hips_reference_inverse_;
  // q_ref^-1 per lane; identity in the Hips lane (its swing is taken
  // relative to the reference before the lanes), the twist lane and padding.
  RepresentationLanes reference_inverse_;
  // Previous frame's relative quaternions (swing for the Hips), identity
  // before the first frame and always in the twist lane and padding.
  RepresentationLanes previous_;
};

// Inverse of RepresentationEncoder::EncodeFrame: writes the local rotations
// of the 21 profile joints into `local_rotations` (one per skeleton joint;
// other joints untouched). The Hips' parent chain must already be set in
// `local_rotations`: q_hips = G_parent^-1 twist(yaw) exp(r_hips) q_ref_hips
// and q_j = q_ref_j exp(r_j). No allocation; spans of the wrong size are
// refused (nothing is written). Holds the references in the layout of the
// per-frame maths; `skeleton` must outlive it and `binding` must come from
// ProfileBinding::Bind(skeleton).
class RepresentationDecoder {
 public:
  RepresentationDecoder(const Skeleton& skeleton, const ProfileBinding& binding,
                        const ReferencePose& reference);

  void DecodeFrame(absl::Span<const float> upper, absl::Span<const float> lower,
                   double hips_yaw,
                   absl::Span<Eigen::Quaterniond> local_rotations) const;

 private:
  const Skeleton* skeleton_;
  ProfileBinding binding_;
  std::array<int, RepresentationLanes::kCount> lane_joints_;  // -1: none
  Eigen::Quaterniond hips_reference_;
  // q_ref per lane; identity in the Hips lane, the twist lane and padding.
  RepresentationLanes reference_;
};

// RepresentationDecoder(skeleton, binding, reference).DecodeFrame(...), for
// a single frame; a loop over frames should hold a RepresentationDecoder.
void DecodeFrame(const Skeleton& skeleton, const ProfileBinding& binding,
                 const ReferencePose& reference, absl::Span<const float> upper,
                 absl::Span<const float> lower, double hips_yaw,
                 absl::Span<Eigen::Quaterniond> local_rotations);

// A whole clip in the representation: column t is frame t.
struct ModelClip {
  Eigen::MatrixXf upper;         // kUpperChannels x frames
  Eigen::MatrixXf lower;         // kLowerChannels x frames
  std::vector<double> hips_yaw;  // per frame, radians
  int num_frames() const { return static_cast<int>(upper.cols()); }
};

// Encodes every frame of `motion` (at its own rate; resample first).
// NotFound naming the joint when the skeleton lacks a profile joint;
// InvalidArgument when the frame arrays do not match num_frames.
absl::StatusOr<ModelClip> EncodeClip(const Motion& motion,
                                     const ReferencePose& reference);

// Decodes `clip` onto a copy of `base` (same skeleton, same frame count):
// profile joint rotations come from the clip, everything else (root
// translation, non-profile joints) from `base`. NotFound naming the joint
// when `base` lacks a profile joint; InvalidArgument when the channel counts
// or frame counts (upper, lower, hips_yaw, base) disagree.
absl::StatusOr<Motion> DecodeClip(const ModelClip& clip, const Motion& base,
                                  const ReferencePose& reference);

// Both hands' positions per frame, in metres, in the root's ground frame:
// global positions minus the Hips' ground projection, rotated by the
// inverse Hips yaw (the twist about world up of the Hips' global rotation).
// Row t = (left xyz, right xyz). Invariant to any rotation about world up
// and horizontal translation applied to the whole motion. Errors as
// EncodeClip.
absl::StatusOr<Eigen::Matrix<double, Eigen::Dynamic, 6>> HandTrajectories(
    const Motion& motion);

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_REPRESENTATION_H_
