// A bundled clip re-expressed on another rig with exactly the same motion,
// for the retargeting tests (issue 16): ground truth by construction.
#ifndef GESTYLE_TESTS_TESTING_RIG_VARIANTS_H_
#define GESTYLE_TESTS_TESTING_RIG_VARIANTS_H_

#include <map>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "gestyle/motion/motion.h"

namespace gestyle::testing {

// The Mixamo name of each Bandai-Namco joint the model reads (Chest is
// Spine2: a Mixamo spine has Spine1 between).
const std::map<std::string, std::string>& MixamoNames();

// `bandai` with its joints given MixamoNames() behind "mixamorig:"
// (joint_Root kept): the dataset's rest pose under another profile's names.
motion::Motion RenamedToMixamo(const motion::Motion& bandai);

// `m` without the joints named in `roots` and everything below them (their
// channels and frames dropped with them): e.g. a real Mixamo take with its
// legs cut off.
motion::Motion WithoutSubtrees(const motion::Motion& m,
                               const std::vector<std::string>& roots);

struct RigVariantOptions {
  // Metres and Z up instead of centimetres and Y up.
  bool metres_z_up = false;
  // Put before every joint name ("mixamorig:" for a Mixamo export).
  std::string prefix = {};
  // Leave the toes out (as Poser rigs do): each foot gets an End Site where
  // its toes were.
  bool drop_toes = false;
};

struct RigVariant {
  motion::Motion motion;
  // Variant joint of each joint of the original (-1: the dropped floor
  // root, joint_Root).
  std::vector<int> joint_of_original;
  // The animated finger joints under the hands.
  std::vector<int> fingers;
  // Variant world = scale * (rotation * original world).
  Eigen::Quaterniond world_rotation = Eigen::Quaterniond::Identity();
  double world_scale = 1;
};

// `bandai` (a Bandai-Namco clip) on a Mixamo-named rig: the Hips as root
// (joint_Root dropped, its motion folded into the Hips), a Spine1 inserted
// halfway along Spine -> Chest (Spine2), rest pose = the clip's first frame
// with identity rotations, 3 rotation channels in X Y Z order on every
// joint but the root, and three animated finger joints under each hand.
RigVariant MakeRigVariant(const motion::Motion& bandai,
                          const RigVariantOptions& options = {});

// Global positions of every variant joint of `motion` (the variant's
// skeleton) in the original's world (cm, Y up): [frame * joints + j].
std::vector<Eigen::Vector3d> PositionsInOriginalWorld(
    const RigVariant& variant, const motion::Motion& motion);

}  // namespace gestyle::testing

#endif  // GESTYLE_TESTS_TESTING_RIG_VARIANTS_H_
