#include "gestyle/motion/motion.h"

namespace gestyle::motion {

void Motion::Resize(int frames) {
  num_frames = frames;
  const size_t n = static_cast<size_t>(frames) * num_joints();
  rotations.assign(n, Eigen::Quaterniond::Identity());
  translations.resize(n);
  for (int f = 0; f < frames; ++f) {
    for (int j = 0; j < num_joints(); ++j) {
      translation(f, j) = skeleton.joint(j).offset;
    }
  }
}

}  // namespace gestyle::motion
