// The automatic rig mapping: the humanoid found in any hierarchy by its
// shape and its names together, as game engines' humanoid auto-mappers do
// (DetectRig in rig.h uses it when no built-in profile fits).
//
// The shape: the hips are where two leg chains and the spine meet; the
// chest is where the two arm chains and the neck meet; the spine runs from
// the hips up to the chest, the neck and head on from the chest. An arm
// chain is collar, upper arm, forearm, hand; a leg chain thigh, shin, foot
// and (if the rig has one) toe. Twist, roll, helper, IK and end joints,
// fingers, face joints and the like are left out of the chains before they
// are read (a twist bone inside a chain is folded into the joint above it,
// as RigBinding folds any joint between two mapped ones).
//
// The names, compared loosely: case, separators and camel case, namespaces
// ("mixamorig:", "Chr01|"), and prefixes ("DEF-", "b_", "Bip01", "J_Bip_",
// "CC_Base_") do not matter; the side is "left"/"right"/"l"/"r" as a word
// ("LeftArm", "upperarm_l", "DEF-hand.L", "lShldrBend", "L_Hip",
// "LHipJoint"); and each model joint has its synonyms (collar / clavicle /
// shoulder, upper arm / arm / shoulder / shldr, forearm / lower arm /
// elbow, hand / wrist, thigh / up leg / hip, shin / calf / knee / leg,
// foot / ankle, toe / ball / toe base). The order along a chain settles
// what a name alone does not: a "Shoulder" after a "Collar" is the upper
// arm (Biovision, SMPL), one straight under the chest is the collar
// (Mixamo, Unity); SMPL's "foot" after its "ankle" is the toe. Left and
// right come from the names, else from the rest pose's geometry (the
// character's left is up x forward, forward read off the feet).
#ifndef GESTYLE_MOTION_RIG_AUTOMAP_H_
#define GESTYLE_MOTION_RIG_AUTOMAP_H_

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "gestyle/motion/rig.h"
#include "gestyle/motion/skeleton.h"

namespace gestyle::motion {

// A mapping with a joint below this confidence is refused.
inline constexpr double kMinRigMapConfidence = 0.5;

// Per model joint, how sure a joint's placement is:
//   1.0  its name says so ("LeftForeArm" as LowerArm_L);
//   0.9  its name is one of the model joint's synonyms and the chain's
//        order picks it ("LeftShoulder" after "LeftCollar" as UpperArm_L);
//   0.8  the structure fixes it and its name does not say otherwise (the
//        hips where the legs and the spine meet, the chest where the arms
//        and the neck meet, the first joint above the hips as the Spine);
//   0.7  its place in a chain of exactly as many joints as the model's;
//   0.6  its place in a longer chain, the others clearly not it (the last
//        of three joints above the chest as the Head);
//   0.4  its place alone, with another joint as likely (ambiguous);
//   0.3  its place, against its name.
// Left and right told by geometry only cap a limb's joints at 0.9 (forward
// read off the feet) or 0.6 (forward assumed: +Z for Y up, -Y for Z up).
struct RigAutoMap {
  // Rig joint per model joint; -1 where none was found (an absent toe, or
  // a required joint the rig lacks).
  std::array<int, kModelJoints> joint;
  std::array<double, kModelJoints> confidence{};
  // What placed each joint ("name", "structure: where the arms and the
  // neck meet", ...), or why none was found.
  std::array<std::string, kModelJoints> evidence;
  // The least of the found joints' confidences; 0 when a required joint
  // is missing.
  double confidence_overall = 0;
  // How left and right were told ("names", "geometry: ...").
  std::string sides;
  // Why the mapping is refused, one entry per joint or chain ("UpperArm_L
  // 'Bone_07': its place in a chain of 6 joints; 'Bone_08' as likely"); empty
  // when it is not.
  std::vector<std::string> problems;

  RigAutoMap() { joint.fill(-1); }
  bool ok() const {
    return problems.empty() && confidence_overall >= kMinRigMapConfidence;
  }
};

// The automatic mapping of `skeleton` (which must be valid: Skeleton::
// Validate). Never fails: a rig it cannot map comes back with problems and
// its best guess in `joint`.
RigAutoMap AutoMapRig(const Skeleton& skeleton);

// Whether `hips` (a joint of a valid skeleton) looks like an upper-body
// rig's: beside the child on the way to `toward_spine` (the spine joint, or
// a joint below it), no chain of three joints (thigh, shin, foot) hangs
// from it that could be legs under names not read as such. The profiles'
// binding and the automatic mapping take a rig as legless only then.
bool RigHipsLookLegless(const Skeleton& skeleton, int hips, int toward_spine);

// A ready-to-edit custom profile (ParseRigProfileJson's format) mapping
// each model joint to `joint`'s rig joint: "?" where there is none (an
// absent toe: []). Keys in ModelJointNames order; `pretty` puts one key a
// line.
std::string RigProfileJson(const Skeleton& skeleton,
                           const std::array<int, kModelJoints>& joint,
                           std::string_view name, bool pretty);

// Why rig joint `joint` plays no model joint under `binding`: "" for a
// joint that plays one; else e.g. "folded into UpperArm_L (twist bone)",
// "above the hips", "finger", "end joint", "between Hips 'hip' and
// UpperLeg_L 'lThighBend'".
std::string UnmappedJointReason(const Skeleton& skeleton,
                                const RigBinding& binding, int joint);

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_RIG_AUTOMAP_H_
