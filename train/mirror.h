// Left/right mirroring of motions (training augmentation).
//
// Bandai's skeleton does not mirror by flipping one local axis: its joint
// frames at zero channels are not a symmetric pose (the Hips' children are
// mirrored across local y, the Chest's across local z, and every right-side
// limb runs along -x). The mirror is therefore derived from the skeleton and
// a nearly symmetric pose P (the data's mean pose):
//   - world reflection M across the vertical plane whose normal is P's
//     lateral direction (mean of _L minus _R joint positions, horizontal);
//   - per joint j with counterpart j' (the _L/_R name swap, else itself) a
//     frame map S_j: an axis reflection (signed permutation, det -1) that
//     carries j's child offsets and End Site onto those of j'. The offsets
//     fix S_j up to a turn about the bone; the parent's map is kept where it
//     qualifies (a rig keeps its left/right convention along a limb: on
//     Bandai's arms and legs S = -I, so mirrored limbs keep their local
//     rotations), and elsewhere (where the convention changes: Hips, Spine,
//     Shoulders, UpperLegs) the one nearest G_{j'}^-1 M G_j of P's global
//     rotations, so that P need only be symmetric to within ~45 degrees at
//     those joints.
// Mirroring a pose then is local: L'_{j'} = S_p L_j S_j^-1 and
// t'_{j'} = S_p t_j with p = parent(j) (S_p = M for the root), which puts
// every mirrored joint j' exactly at M times the position of j, given the
// skeleton's offsets are symmetric (checked when building).
#ifndef GESTYLE_TRAIN_MIRROR_H_
#define GESTYLE_TRAIN_MIRROR_H_

#include <vector>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/motion/motion.h"
#include "gestyle/motion/skeleton.h"

namespace gestyle::train {

// Sign-aligned mean of each joint's local rotation over every frame of
// `motions` (all of which must share the first one's joint count; others
// are skipped). Identity for an empty input.
std::vector<Eigen::Quaterniond> MeanLocalRotations(
    absl::Span<const motion::Motion* const> motions);

class Mirror {
 public:
  // FailedPrecondition, naming the joint, when the skeleton is not left/right
  // symmetric: a joint whose counterpart's parent is not its parent's
  // counterpart, End Sites on one side only, or child offsets that no axis
  // reflection carries onto the counterpart's within 1% + 0.1 units.
  // InvalidArgument when `pose` does not have one rotation per joint.
  static absl::StatusOr<Mirror> Build(
      const motion::Skeleton& skeleton,
      absl::Span<const Eigen::Quaterniond> pose);

  // The mirrored motion (same skeleton, fps and frame count).
  // Precondition: `motion` has the skeleton Build was given.
  motion::Motion Apply(const motion::Motion& motion) const;

  int counterpart(int joint) const { return counterpart_[joint]; }
  const Eigen::Matrix3d& world() const { return world_; }

 private:
  Mirror() = default;
  std::vector<int> counterpart_;
  std::vector<Eigen::Matrix3d> frame_;                   // S_j
  Eigen::Matrix3d world_ = Eigen::Matrix3d::Identity();  // M
};

}  // namespace gestyle::train

#endif  // GESTYLE_TRAIN_MIRROR_H_
