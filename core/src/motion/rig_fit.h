// Posing the model skeleton in a rig's rest pose, for Retargeter::Create
// (rig.cc): each model joint's global rotation there, from which the joint
// alignments A_k follow. Internal to core/src/motion.
#ifndef GESTYLE_MOTION_RIG_FIT_H_
#define GESTYLE_MOTION_RIG_FIT_H_

#include <array>
#include <vector>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/rig.h"
#include "gestyle/motion/skeleton.h"

namespace gestyle::motion::rig_fit {

// What fitting the model skeleton to the rig's rest pose reads.
struct RestFit {
  const Skeleton& rig;
  const RigBinding& binding;
  const Skeleton& model;  // the model skeleton
  const ReferencePose& reference;
  std::array<int, kModelJoints> proxy_joint;  // as Retargeter's
  Eigen::Quaterniond world;                   // W's rotation
  double scale;                               // W's scale: rig units to cm
  std::vector<Eigen::Vector3d> rig_rest;      // the rig's rest positions
  // Where a legless rig's hips take their turn about the spine from
  // (BonesOf): ReferencePositions in rig.cc.
  std::array<Eigen::Vector3d, kModelJoints> reference_position;

  // The rig's rest pose in the model's world (cm, Y up).
  Eigen::Vector3d ModelWorld(int rig_joint) const {
    return scale * (world * rig_rest[rig_joint]);
  }
  // Model joint k's offset in the model skeleton.
  Eigen::Vector3d ModelOffset(int k) const {
    return model.joint(proxy_joint[k]).offset;
  }
};

// Model joint k's rotation in `reference`.
const Eigen::Quaterniond& ReferenceOf(const ReferencePose& reference,
                                      int model_joint);

// The model skeleton posed in the rig's rest pose (global rotations),
// parents first. A joint with two or more child bones (the Hips, the Chest)
// is fixed by them. A joint with one bone (to its child, or a leaf's to its
// End Site) starts from its reference rotation under its posed parent and
// turns the bone onto the rig's; its twist about the bone is then the one
// that best lines up the next bones (the bend at the elbow, knee, wrist or
// ankle... see IsAboveHinge), unless both chains are too nearly straight
// to tell, when the reference's twist stays.
std::array<Eigen::Quaterniond, kModelJoints> PoseAtRest(const RestFit& fit,
                                                        bool model_rest_pose);

}  // namespace gestyle::motion::rig_fit

#endif  // GESTYLE_MOTION_RIG_FIT_H_
