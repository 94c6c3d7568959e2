// The skeleton the bundled model was trained on, for clients that stream
// poses without sending a skeleton of their own.
#ifndef GESTYLE_MOTION_REFERENCE_SKELETON_H_
#define GESTYLE_MOTION_REFERENCE_SKELETON_H_

#include <string_view>

#include "gestyle/motion/skeleton.h"

namespace gestyle::motion {

// BVH text: the hierarchy and an empty MOTION section (0 frames, 60 fps).
std::string_view BandaiHierarchyBvh();

// 22 joints, joint_Root > Hips > ..., depth-first; parsed once.
const Skeleton& BandaiReferenceSkeleton();

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_REFERENCE_SKELETON_H_
