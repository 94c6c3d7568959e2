// A bundled clip re-expressed on the rigs of the common humanoid families
// (issue 31): each family's joint names, extra joints (spine segments,
// twist and roll bones in or beside the limbs, joints between the hips and
// the thighs, roots above the hips, fingers, face and end joints), rest
// pose, units, up axis and Euler order, with exactly the clip's motion.
// Ground truth for the automatic rig mapping by construction.
#ifndef GESTYLE_TESTS_TESTING_RIG_FAMILIES_H_
#define GESTYLE_TESTS_TESTING_RIG_FAMILIES_H_

#include <array>
#include <ostream>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "gestyle/motion/motion.h"
#include "gestyle/motion/skeleton.h"
#include "testing/rig_variants.h"

namespace gestyle::testing {

// The rig's rest pose, made from the clip's first frame: as it is, or with
// the spine and neck straight up, the legs straight down, the feet forward
// and the arms out to the sides (a T-pose) or 45 degrees down (an A-pose).
enum class RestPose { kFirstFrame, kTPose, kAPose };

struct FamilyJoint {
  std::string name;
  std::string parent;  // the family joint above ("" for the root)
  // The model joint it plays (a Bandai-Namco joint name), or "" for an
  // extra joint.
  std::string model;
  // An extra's rest position: from model joint `from` a fraction `t` of the
  // way to model joint `to` (`to` empty: at `from`), plus `offset` in cm in
  // the character's frame (x to its left, y up, z forward).
  std::string from;
  std::string to;
  double t = 0;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  // An extra turns on its own (a finger), rather than with its parent.
  bool animated = false;
  // A root above the hips standing still at the origin (a floor or world
  // joint).
  bool floor = false;
};

struct RigFamily {
  std::string name;
  std::vector<FamilyJoint> joints;  // parents first
  RestPose rest = RestPose::kTPose;
  bool metres = false;
  bool z_up = false;
  std::array<motion::Axis, 3> rotation_order = {
      motion::Axis::kZ, motion::Axis::kX, motion::Axis::kY};
};

// gtest prints a family by its name.
inline void PrintTo(const RigFamily& family, std::ostream* os) {
  *os << family.name;
}

// Classic Biovision/MotionBuilder, CMU, Mixamo, HumanIK, Unreal mannequin,
// Unity humanoid, VRoid (VRM), Daz Genesis, Blender Rigify (DEF- bones),
// SMPL, BEAT, GENEA and Character Creator.
std::vector<RigFamily> RigFamilies();

// `family` with every joint renamed `prefix` and a number from 100 (the
// hierarchy and the rest kept): nothing in the names says what a joint is.
RigFamily Anonymized(RigFamily family, const std::string& prefix = "joint");

// `family` with one more joint in each arm, halfway between the upper arm
// and the forearm: an arm chain of five.
RigFamily WithExtraArmJoints(RigFamily family);

// `family` without legs (issue 30 item 2: an upper-body rig, as many
// speech-gesture generators make): every joint playing a leg joint, and
// every joint below one or placed from one, left out.
RigFamily WithoutLegs(RigFamily family);

// The family named so among RigFamilies() (the first family if none is).
RigFamily FamilyNamed(const std::string& name);

// The family's joint playing each model joint (ModelJointNames order), ""
// where it has none (the toes of a rig without them).
std::vector<std::string> ExpectedMapping(const RigFamily& family);

// `bandai` (a Bandai-Namco clip) on the family's rig. `fingers` holds the
// animated extras; joint_of_original the family joint of each model joint
// (-1 for the other original joints).
RigVariant MakeFamilyRig(const motion::Motion& bandai, const RigFamily& family);

}  // namespace gestyle::testing

#endif  // GESTYLE_TESTS_TESTING_RIG_FAMILIES_H_
