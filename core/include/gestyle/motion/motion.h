// Motion: a skeleton animated over frames, as local joint rotations
// (unit quaternions) and local translations. This is the type every motion
// step works on; BVH Euler channels exist only at the file boundary.
#ifndef GESTYLE_MOTION_MOTION_H_
#define GESTYLE_MOTION_MOTION_H_

#include <vector>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "gestyle/motion/skeleton.h"

namespace gestyle::motion {

struct Motion {
  Skeleton skeleton;
  double fps = 30.0;
  int num_frames = 0;
  // Local rotation of joint j at frame f: rotations[f * num_joints + j].
  std::vector<Eigen::Quaterniond> rotations;
  // Local translation of joint j at frame f (the BVH position channels where
  // the joint has them, otherwise its constant offset), same indexing.
  std::vector<Eigen::Vector3d> translations;

  int num_joints() const { return skeleton.num_joints(); }
  double duration_seconds() const { return num_frames / fps; }

  Eigen::Quaterniond& rotation(int frame, int joint) {
    return rotations[static_cast<size_t>(frame) * num_joints() + joint];
  }
  const Eigen::Quaterniond& rotation(int frame, int joint) const {
    return rotations[static_cast<size_t>(frame) * num_joints() + joint];
  }
  Eigen::Vector3d& translation(int frame, int joint) {
    return translations[static_cast<size_t>(frame) * num_joints() + joint];
  }
  const Eigen::Vector3d& translation(int frame, int joint) const {
    return translations[static_cast<size_t>(frame) * num_joints() + joint];
  }

  // Sizes the frame arrays (identity rotations, offsets as translations).
  void Resize(int frames);
};

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_MOTION_H_
