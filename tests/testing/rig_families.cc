#include "testing/rig_families.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Geometry"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/rig.h"

namespace gestyle::testing {
namespace {

using Quat = Eigen::Quaterniond;
using Vec3 = Eigen::Vector3d;
using motion::Axis;

// ---- Building families.

FamilyJoint M(std::string name, std::string parent, std::string model) {
  FamilyJoint j;
  j.name = std::move(name);
  j.parent = std::move(parent);
  j.model = std::move(model);
  return j;
}

// An extra joint on the bone from model joint `from` to `to`, a fraction t
// along, turning with its parent.
FamilyJoint X(std::string name, std::string parent, std::string from,
              std::string to = "", double t = 0, Vec3 offset = Vec3::Zero()) {
  FamilyJoint j;
  j.name = std::move(name);
  j.parent = std::move(parent);
  j.from = std::move(from);
  j.to = std::move(to);
  j.t = t;
  j.offset = offset;
  return j;
}

// A finger: an animated extra at model joint `from` plus `offset`.
FamilyJoint F(std::string name, std::string parent, std::string from,
              Vec3 offset) {
  FamilyJoint j =
      X(std::move(name), std::move(parent), std::move(from), "", 0, offset);
  j.animated = true;
  return j;
}

FamilyJoint Floor(std::string name) {
  FamilyJoint j;
  j.name = std::move(name);
  j.floor = true;
  return j;
}

// One side's names, for the families that spell both alike.
struct Side {
  std::string m;  // "_L" / "_R": the model joints' suffix
  double x;       // +1 left, -1 right: the character's x of offsets
};
constexpr std::array<std::pair<const char*, double>, 2> kSides = {
    {{"_L", 1.0}, {"_R", -1.0}}};

void Add(std::vector<FamilyJoint>& to, std::vector<FamilyJoint> joints) {
  for (FamilyJoint& j : joints) to.push_back(std::move(j));
}

RigFamily Biovision() {
  // Classic Biovision / MotionBuilder naming: no toes, "Shoulder" is the
  // upper arm after a "Collar", "Hip" the thigh.
  RigFamily f;
  f.name = "biovision";
  f.rotation_order = {Axis::kZ, Axis::kX, Axis::kY};
  f.joints = {M("Hips", "", "Hips"), M("Chest", "Hips", "Spine"),
              M("Chest2", "Chest", "Chest"), M("Neck", "Chest2", "Neck"),
              M("Head", "Neck", "Head")};
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "Left" : "Right";
    Add(f.joints, {M(s + "Collar", "Chest2", std::string("Shoulder") + m),
                   M(s + "Shoulder", s + "Collar", std::string("UpperArm") + m),
                   M(s + "Elbow", s + "Shoulder", std::string("LowerArm") + m),
                   M(s + "Wrist", s + "Elbow", std::string("Hand") + m),
                   M(s + "Hip", "Hips", std::string("UpperLeg") + m),
                   M(s + "Knee", s + "Hip", std::string("LowerLeg") + m),
                   M(s + "Ankle", s + "Knee", std::string("Foot") + m)});
  }
  return f;
}

RigFamily Cmu() {
  // The CMU conversions with MotionBuilder names (LHipJoint, LowerBack).
  RigFamily f;
  f.name = "cmu";
  f.rotation_order = {Axis::kZ, Axis::kY, Axis::kX};
  f.joints = {M("Hips", "", "Hips")};
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "Left" : "Right";
    const std::string c = x > 0 ? "L" : "R";
    Add(f.joints,
        {X(c + "HipJoint", "Hips", "Hips", std::string("UpperLeg") + m, 0.5),
         M(s + "UpLeg", c + "HipJoint", std::string("UpperLeg") + m),
         M(s + "Leg", s + "UpLeg", std::string("LowerLeg") + m),
         M(s + "Foot", s + "Leg", std::string("Foot") + m),
         M(s + "ToeBase", s + "Foot", std::string("Toes") + m)});
  }
  Add(f.joints,
      {M("LowerBack", "Hips", "Spine"),
       X("Spine", "LowerBack", "Spine", "Chest", 0.5),
       M("Spine1", "Spine", "Chest"), M("Neck", "Spine1", "Neck"),
       X("Neck1", "Neck", "Neck", "Head", 0.5), M("Head", "Neck1", "Head")});
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "Left" : "Right";
    const std::string hand = std::string("Hand") + m;
    Add(f.joints,
        {M(s + "Shoulder", "Spine1", std::string("Shoulder") + m),
         M(s + "Arm", s + "Shoulder", std::string("UpperArm") + m),
         M(s + "ForeArm", s + "Arm", std::string("LowerArm") + m),
         M(s + "Hand", s + "ForeArm", hand),
         F(s + "FingerBase", s + "Hand", hand, Vec3(x * 5, -1, 1)),
         F(s + "HandIndex1", s + "FingerBase", hand, Vec3(x * 8, -2, 2)),
         F(std::string(x > 0 ? "L" : "R") + "Thumb", s + "Hand", hand,
           Vec3(x * 3, -2, 3))});
  }
  return f;
}

RigFamily Mixamo() {
  RigFamily f;
  f.name = "mixamo";
  f.rotation_order = {Axis::kZ, Axis::kY, Axis::kX};
  const std::string p = "mixamorig:";
  f.joints = {M(p + "Hips", "", "Hips"),
              M(p + "Spine", p + "Hips", "Spine"),
              X(p + "Spine1", p + "Spine", "Spine", "Chest", 0.5),
              M(p + "Spine2", p + "Spine1", "Chest"),
              M(p + "Neck", p + "Spine2", "Neck"),
              M(p + "Head", p + "Neck", "Head"),
              X(p + "HeadTop_End", p + "Head", "Head", "", 0, Vec3(0, 18, 2)),
              X(p + "LeftEye", p + "Head", "Head", "", 0, Vec3(3, 8, 9)),
              X(p + "RightEye", p + "Head", "Head", "", 0, Vec3(-3, 8, 9))};
  for (const auto& [m, x] : kSides) {
    const std::string s = p + (x > 0 ? "Left" : "Right");
    const std::string hand = std::string("Hand") + m;
    Add(f.joints,
        {M(s + "Shoulder", p + "Spine2", std::string("Shoulder") + m),
         M(s + "Arm", s + "Shoulder", std::string("UpperArm") + m),
         M(s + "ForeArm", s + "Arm", std::string("LowerArm") + m),
         M(s + "Hand", s + "ForeArm", hand),
         F(s + "HandIndex1", s + "Hand", hand, Vec3(x * 9, -1, 3)),
         F(s + "HandIndex2", s + "HandIndex1", hand, Vec3(x * 12, -1, 3)),
         F(s + "HandThumb1", s + "Hand", hand, Vec3(x * 3, -2, 3))});
  }
  for (const auto& [m, x] : kSides) {
    const std::string s = p + (x > 0 ? "Left" : "Right");
    Add(f.joints, {M(s + "UpLeg", p + "Hips", std::string("UpperLeg") + m),
                   M(s + "Leg", s + "UpLeg", std::string("LowerLeg") + m),
                   M(s + "Foot", s + "Leg", std::string("Foot") + m),
                   M(s + "ToeBase", s + "Foot", std::string("Toes") + m),
                   X(s + "Toe_End", s + "ToeBase", std::string("Toes") + m, "",
                     0, Vec3(0, 0, 8))});
  }
  return f;
}

RigFamily HumanIk() {
  // MotionBuilder's HumanIK: a Reference root, four spine joints, roll
  // bones in the limbs.
  RigFamily f;
  f.name = "humanik";
  f.rotation_order = {Axis::kX, Axis::kY, Axis::kZ};
  f.joints = {Floor("Reference"),
              M("Hips", "Reference", "Hips"),
              M("Spine", "Hips", "Spine"),
              X("Spine1", "Spine", "Spine", "Chest", 0.33),
              X("Spine2", "Spine1", "Spine", "Chest", 0.66),
              M("Spine3", "Spine2", "Chest"),
              M("Neck", "Spine3", "Neck"),
              M("Head", "Neck", "Head")};
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "Left" : "Right";
    const std::string up = std::string("UpperArm") + m;
    const std::string low = std::string("LowerArm") + m;
    const std::string hand = std::string("Hand") + m;
    Add(f.joints, {M(s + "Shoulder", "Spine3", std::string("Shoulder") + m),
                   M(s + "Arm", s + "Shoulder", up),
                   X(s + "ArmRoll", s + "Arm", up, low, 0.5),
                   M(s + "ForeArm", s + "ArmRoll", low),
                   X(s + "ForeArmRoll", s + "ForeArm", low, hand, 0.5),
                   M(s + "Hand", s + "ForeArmRoll", hand)});
  }
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "Left" : "Right";
    const std::string up = std::string("UpperLeg") + m;
    const std::string low = std::string("LowerLeg") + m;
    Add(f.joints,
        {M(s + "UpLeg", "Hips", up),
         X(s + "UpLegRoll", s + "UpLeg", up, low, 0.5),
         M(s + "Leg", s + "UpLegRoll", low),
         X(s + "LegRoll", s + "Leg", low, std::string("Foot") + m, 0.5),
         M(s + "Foot", s + "LegRoll", std::string("Foot") + m),
         M(s + "ToeBase", s + "Foot", std::string("Toes") + m)});
  }
  return f;
}

RigFamily Unreal() {
  // The Unreal Engine mannequin: a root at the floor with IK bones, twist
  // bones beside the limbs' bones, cm and Z up, an A-pose.
  RigFamily f;
  f.name = "unreal";
  f.rest = RestPose::kAPose;
  f.z_up = true;
  f.rotation_order = {Axis::kX, Axis::kY, Axis::kZ};
  f.joints = {Floor("root"),
              M("pelvis", "root", "Hips"),
              M("spine_01", "pelvis", "Spine"),
              X("spine_02", "spine_01", "Spine", "Chest", 0.5),
              M("spine_03", "spine_02", "Chest"),
              M("neck_01", "spine_03", "Neck"),
              M("head", "neck_01", "Head")};
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "_l" : "_r";
    const std::string up = std::string("UpperArm") + m;
    const std::string low = std::string("LowerArm") + m;
    const std::string hand = std::string("Hand") + m;
    Add(f.joints, {M("clavicle" + s, "spine_03", std::string("Shoulder") + m),
                   M("upperarm" + s, "clavicle" + s, up),
                   X("upperarm_twist_01" + s, "upperarm" + s, up, low, 0.5),
                   M("lowerarm" + s, "upperarm" + s, low),
                   X("lowerarm_twist_01" + s, "lowerarm" + s, low, hand, 0.5),
                   M("hand" + s, "lowerarm" + s, hand),
                   F("index_01" + s, "hand" + s, hand, Vec3(x * 9, -1, 3)),
                   F("index_02" + s, "index_01" + s, hand, Vec3(x * 12, -1, 3)),
                   F("thumb_01" + s, "hand" + s, hand, Vec3(x * 3, -2, 3))});
  }
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "_l" : "_r";
    const std::string up = std::string("UpperLeg") + m;
    const std::string low = std::string("LowerLeg") + m;
    Add(f.joints,
        {M("thigh" + s, "pelvis", up),
         X("thigh_twist_01" + s, "thigh" + s, up, low, 0.5),
         M("calf" + s, "thigh" + s, low),
         X("calf_twist_01" + s, "calf" + s, low, std::string("Foot") + m, 0.5),
         M("foot" + s, "calf" + s, std::string("Foot") + m),
         M("ball" + s, "foot" + s, std::string("Toes") + m)});
  }
  Add(f.joints, {X("ik_foot_root", "root", "Hips", "", 0, Vec3(0, -90, 0)),
                 X("ik_foot_l", "ik_foot_root", "Foot_L"),
                 X("ik_foot_r", "ik_foot_root", "Foot_R"),
                 X("ik_hand_root", "root", "Hips", "", 0, Vec3(0, -90, 0)),
                 X("ik_hand_gun", "ik_hand_root", "Hand_R"),
                 X("ik_hand_l", "ik_hand_gun", "Hand_L"),
                 X("ik_hand_r", "ik_hand_gun", "Hand_R")});
  return f;
}

RigFamily Unity() {
  // Unity's humanoid bone names: UpperChest is where the arms hang.
  RigFamily f;
  f.name = "unity";
  f.metres = true;
  f.rotation_order = {Axis::kZ, Axis::kX, Axis::kY};
  f.joints = {M("Hips", "", "Hips"),
              M("Spine", "Hips", "Spine"),
              X("Chest", "Spine", "Spine", "Chest", 0.5),
              M("UpperChest", "Chest", "Chest"),
              M("Neck", "UpperChest", "Neck"),
              M("Head", "Neck", "Head"),
              X("LeftEye", "Head", "Head", "", 0, Vec3(3, 8, 9)),
              X("RightEye", "Head", "Head", "", 0, Vec3(-3, 8, 9)),
              X("Jaw", "Head", "Head", "", 0, Vec3(0, 2, 5))};
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "Left" : "Right";
    const std::string hand = std::string("Hand") + m;
    Add(f.joints,
        {M(s + "Shoulder", "UpperChest", std::string("Shoulder") + m),
         M(s + "UpperArm", s + "Shoulder", std::string("UpperArm") + m),
         M(s + "LowerArm", s + "UpperArm", std::string("LowerArm") + m),
         M(s + "Hand", s + "LowerArm", hand),
         F(s + "IndexProximal", s + "Hand", hand, Vec3(x * 9, -1, 3)),
         F(s + "IndexIntermediate", s + "IndexProximal", hand,
           Vec3(x * 12, -1, 3)),
         F(s + "ThumbProximal", s + "Hand", hand, Vec3(x * 3, -2, 3)),
         M(s + "UpperLeg", "Hips", std::string("UpperLeg") + m),
         M(s + "LowerLeg", s + "UpperLeg", std::string("LowerLeg") + m),
         M(s + "Foot", s + "LowerLeg", std::string("Foot") + m),
         M(s + "Toes", s + "Foot", std::string("Toes") + m)});
  }
  return f;
}

RigFamily Vroid() {
  // VRoid Studio's VRM rig: J_Bip_ names, hair (J_Sec_) and face bones.
  RigFamily f;
  f.name = "vroid";
  f.metres = true;
  f.rotation_order = {Axis::kY, Axis::kX, Axis::kZ};
  f.joints = {
      Floor("Root"),
      M("J_Bip_C_Hips", "Root", "Hips"),
      M("J_Bip_C_Spine", "J_Bip_C_Hips", "Spine"),
      X("J_Bip_C_Chest", "J_Bip_C_Spine", "Spine", "Chest", 0.5),
      M("J_Bip_C_UpperChest", "J_Bip_C_Chest", "Chest"),
      M("J_Bip_C_Neck", "J_Bip_C_UpperChest", "Neck"),
      M("J_Bip_C_Head", "J_Bip_C_Neck", "Head"),
      X("J_Adj_L_FaceEye", "J_Bip_C_Head", "Head", "", 0, Vec3(3, 8, 9)),
      X("J_Adj_R_FaceEye", "J_Bip_C_Head", "Head", "", 0, Vec3(-3, 8, 9)),
      X("J_Sec_Hair1_01", "J_Bip_C_Head", "Head", "", 0, Vec3(0, 15, -5)),
      X("J_Sec_Hair2_01", "J_Sec_Hair1_01", "Head", "", 0, Vec3(0, 10, -10)),
      X("J_Sec_Hair3_01", "J_Sec_Hair2_01", "Head", "", 0, Vec3(0, 2, -12))};
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "J_Bip_L_" : "J_Bip_R_";
    const std::string hand = std::string("Hand") + m;
    Add(f.joints,
        {M(s + "Shoulder", "J_Bip_C_UpperChest", std::string("Shoulder") + m),
         M(s + "UpperArm", s + "Shoulder", std::string("UpperArm") + m),
         M(s + "LowerArm", s + "UpperArm", std::string("LowerArm") + m),
         M(s + "Hand", s + "LowerArm", hand),
         F(s + "Index1", s + "Hand", hand, Vec3(x * 9, -1, 3)),
         F(s + "Index2", s + "Index1", hand, Vec3(x * 12, -1, 3)),
         F(s + "Thumb1", s + "Hand", hand, Vec3(x * 3, -2, 3)),
         M(s + "UpperLeg", "J_Bip_C_Hips", std::string("UpperLeg") + m),
         M(s + "LowerLeg", s + "UpperLeg", std::string("LowerLeg") + m),
         M(s + "Foot", s + "LowerLeg", std::string("Foot") + m),
         M(s + "ToeBase", s + "Foot", std::string("Toes") + m)});
  }
  return f;
}

RigFamily Daz() {
  // Daz Genesis 8: a pelvis between the hip and both thighs, bend and
  // twist bones, metatarsals and toes, an A-pose.
  RigFamily f;
  f.name = "daz";
  f.rest = RestPose::kAPose;
  f.rotation_order = {Axis::kY, Axis::kZ, Axis::kX};
  f.joints = {M("hip", "", "Hips"), X("pelvis", "hip", "Hips")};
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "l" : "r";
    const std::string up = std::string("UpperLeg") + m;
    const std::string low = std::string("LowerLeg") + m;
    const std::string foot = std::string("Foot") + m;
    const std::string toes = std::string("Toes") + m;
    Add(f.joints,
        {M(s + "ThighBend", "pelvis", up),
         X(s + "ThighTwist", s + "ThighBend", up, low, 0.5),
         M(s + "Shin", s + "ThighTwist", low), M(s + "Foot", s + "Shin", foot),
         X(s + "Metatarsals", s + "Foot", foot, toes, 0.5),
         M(s + "Toe", s + "Metatarsals", toes),
         F(s + "BigToe", s + "Toe", toes, Vec3(x * -1, 0, 3)),
         F(s + "SmallToe1", s + "Toe", toes, Vec3(x * 2, 0, 2))});
  }
  Add(f.joints, {M("abdomenLower", "hip", "Spine"),
                 X("abdomenUpper", "abdomenLower", "Spine", "Chest", 0.33),
                 X("chestLower", "abdomenUpper", "Spine", "Chest", 0.66),
                 M("chestUpper", "chestLower", "Chest"),
                 M("neckLower", "chestUpper", "Neck"),
                 X("neckUpper", "neckLower", "Neck", "Head", 0.5),
                 M("head", "neckUpper", "Head"),
                 X("lEye", "head", "Head", "", 0, Vec3(3, 8, 9)),
                 X("rEye", "head", "Head", "", 0, Vec3(-3, 8, 9))});
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "l" : "r";
    const std::string up = std::string("UpperArm") + m;
    const std::string low = std::string("LowerArm") + m;
    const std::string hand = std::string("Hand") + m;
    Add(f.joints, {M(s + "Collar", "chestUpper", std::string("Shoulder") + m),
                   M(s + "ShldrBend", s + "Collar", up),
                   X(s + "ShldrTwist", s + "ShldrBend", up, low, 0.5),
                   M(s + "ForearmBend", s + "ShldrTwist", low),
                   X(s + "ForearmTwist", s + "ForearmBend", low, hand, 0.5),
                   M(s + "Hand", s + "ForearmTwist", hand),
                   F(s + "Thumb1", s + "Hand", hand, Vec3(x * 3, -2, 3)),
                   F(s + "Index1", s + "Hand", hand, Vec3(x * 9, -1, 3))});
  }
  return f;
}

RigFamily Rigify() {
  // Blender Rigify's deform bones: every spine joint named spine.NNN (the
  // hips spine, the neck spine.004, the head spine.006), .001 segments in
  // the limbs, metres and Z up.
  RigFamily f;
  f.name = "rigify";
  f.rest = RestPose::kAPose;
  f.metres = true;
  f.z_up = true;
  f.rotation_order = {Axis::kX, Axis::kY, Axis::kZ};
  f.joints = {M("DEF-spine", "", "Hips"),
              M("DEF-spine.001", "DEF-spine", "Spine"),
              X("DEF-spine.002", "DEF-spine.001", "Spine", "Chest", 0.5),
              M("DEF-spine.003", "DEF-spine.002", "Chest"),
              M("DEF-spine.004", "DEF-spine.003", "Neck"),
              X("DEF-spine.005", "DEF-spine.004", "Neck", "Head", 0.5),
              M("DEF-spine.006", "DEF-spine.005", "Head")};
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? ".L" : ".R";
    const std::string up = std::string("UpperArm") + m;
    const std::string low = std::string("LowerArm") + m;
    const std::string hand = std::string("Hand") + m;
    Add(f.joints,
        {M("DEF-shoulder" + s, "DEF-spine.003", std::string("Shoulder") + m),
         M("DEF-upper_arm" + s, "DEF-shoulder" + s, up),
         X("DEF-upper_arm" + s + ".001", "DEF-upper_arm" + s, up, low, 0.5),
         M("DEF-forearm" + s, "DEF-upper_arm" + s + ".001", low),
         X("DEF-forearm" + s + ".001", "DEF-forearm" + s, low, hand, 0.5),
         M("DEF-hand" + s, "DEF-forearm" + s + ".001", hand),
         F("DEF-f_index.01" + s, "DEF-hand" + s, hand, Vec3(x * 9, -1, 3)),
         F("DEF-f_index.02" + s, "DEF-f_index.01" + s, hand,
           Vec3(x * 12, -1, 3)),
         F("DEF-thumb.01" + s, "DEF-hand" + s, hand, Vec3(x * 3, -2, 3)),
         X("DEF-breast" + s, "DEF-spine.003", "Chest", "", 0,
           Vec3(x * 9, -12, 10))});
  }
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? ".L" : ".R";
    const std::string up = std::string("UpperLeg") + m;
    const std::string low = std::string("LowerLeg") + m;
    const std::string foot = std::string("Foot") + m;
    Add(f.joints,
        {X("DEF-pelvis" + s, "DEF-spine", "Hips", "", 0, Vec3(x * 10, 0, 6)),
         M("DEF-thigh" + s, "DEF-spine", up),
         X("DEF-thigh" + s + ".001", "DEF-thigh" + s, up, low, 0.5),
         M("DEF-shin" + s, "DEF-thigh" + s + ".001", low),
         X("DEF-shin" + s + ".001", "DEF-shin" + s, low, foot, 0.5),
         M("DEF-foot" + s, "DEF-shin" + s + ".001", foot),
         M("DEF-toe" + s, "DEF-foot" + s, std::string("Toes") + m)});
  }
  return f;
}

RigFamily Smpl() {
  // SMPL's 24 joints (smplx's names): "hip" the thigh, "shoulder" the upper
  // arm, "ankle" the foot, "foot" the toes; metres.
  RigFamily f;
  f.name = "smpl";
  f.metres = true;
  f.rotation_order = {Axis::kX, Axis::kY, Axis::kZ};
  f.joints = {M("pelvis", "", "Hips")};
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "left" : "right";
    Add(f.joints, {M(s + "_hip", "pelvis", std::string("UpperLeg") + m),
                   M(s + "_knee", s + "_hip", std::string("LowerLeg") + m),
                   M(s + "_ankle", s + "_knee", std::string("Foot") + m),
                   M(s + "_foot", s + "_ankle", std::string("Toes") + m)});
  }
  Add(f.joints, {M("spine1", "pelvis", "Spine"),
                 X("spine2", "spine1", "Spine", "Chest", 0.5),
                 M("spine3", "spine2", "Chest"), M("neck", "spine3", "Neck"),
                 M("head", "neck", "Head")});
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "left" : "right";
    const std::string hand = std::string("Hand") + m;
    Add(f.joints,
        {M(s + "_collar", "spine3", std::string("Shoulder") + m),
         M(s + "_shoulder", s + "_collar", std::string("UpperArm") + m),
         M(s + "_elbow", s + "_shoulder", std::string("LowerArm") + m),
         M(s + "_wrist", s + "_elbow", hand),
         X(s + "_hand", s + "_wrist", hand, "", 0, Vec3(x * 8, 0, 0))});
  }
  return f;
}

RigFamily Beat() {
  RigFamily f;
  f.name = "beat";
  f.rest = RestPose::kFirstFrame;
  f.rotation_order = {Axis::kY, Axis::kX, Axis::kZ};
  f.joints = {M("Hips", "", "Hips")};
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "Left" : "Right";
    const std::string foot = std::string("Foot") + m;
    const std::string toes = std::string("Toes") + m;
    Add(f.joints,
        {M(s + "UpLeg", "Hips", std::string("UpperLeg") + m),
         M(s + "Leg", s + "UpLeg", std::string("LowerLeg") + m),
         M(s + "Foot", s + "Leg", foot),
         X(s + "ForeFoot", s + "Foot", foot, toes, 0.5),
         M(s + "ToeBase", s + "ForeFoot", toes),
         X(s + "ToeBaseEnd", s + "ToeBase", toes, "", 0, Vec3(0, 0, 6))});
  }
  Add(f.joints, {M("Spine", "Hips", "Spine"),
                 X("Spine1", "Spine", "Spine", "Chest", 0.33),
                 X("Spine2", "Spine1", "Spine", "Chest", 0.66),
                 M("Spine3", "Spine2", "Chest")});
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "Left" : "Right";
    const std::string hand = std::string("Hand") + m;
    Add(f.joints,
        {M(s + "Shoulder", "Spine3", std::string("Shoulder") + m),
         M(s + "Arm", s + "Shoulder", std::string("UpperArm") + m),
         M(s + "ForeArm", s + "Arm", std::string("LowerArm") + m),
         M(s + "Hand", s + "ForeArm", hand),
         F(s + "HandMiddle1", s + "Hand", hand, Vec3(x * 9, -1, 0)),
         F(s + "HandMiddle2", s + "HandMiddle1", hand, Vec3(x * 12, -1, 0)),
         F(s + "HandThumb1", s + "Hand", hand, Vec3(x * 3, -2, 3))});
  }
  Add(f.joints,
      {M("Neck", "Spine3", "Neck"), X("Neck1", "Neck", "Neck", "Head", 0.5),
       M("Head", "Neck1", "Head"),
       X("HeadEnd", "Head", "Head", "", 0, Vec3(0, 18, 0))});
  return f;
}

RigFamily Genea() {
  // The GENEA 2022/2023 rig (Talking With Hands): body_world above the
  // root, scapulae, twist bones inside the chains, no toes.
  RigFamily f;
  f.name = "genea";
  f.rest = RestPose::kFirstFrame;
  f.rotation_order = {Axis::kZ, Axis::kX, Axis::kY};
  f.joints = {Floor("body_world"), M("b_root", "body_world", "Hips")};
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "l" : "r";
    const std::string low = std::string("LowerLeg") + m;
    const std::string foot = std::string("Foot") + m;
    Add(f.joints,
        {M("b_" + s + "_upleg", "b_root", std::string("UpperLeg") + m),
         M("b_" + s + "_leg", "b_" + s + "_upleg", low),
         X("b_" + s + "_foot_twist", "b_" + s + "_leg", low, foot, 0.5),
         M("b_" + s + "_foot", "b_" + s + "_foot_twist", foot)});
  }
  Add(f.joints,
      {M("b_spine0", "b_root", "Spine"),
       X("b_spine1", "b_spine0", "Spine", "Chest", 0.33),
       X("b_spine2", "b_spine1", "Spine", "Chest", 0.66),
       M("b_spine3", "b_spine2", "Chest"), M("b_neck0", "b_spine3", "Neck"),
       M("b_head", "b_neck0", "Head"),
       X("b_head_null", "b_head", "Head", "", 0, Vec3(0, 15, 0))});
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "l" : "r";
    const std::string sh = std::string("Shoulder") + m;
    const std::string up = std::string("UpperArm") + m;
    const std::string low = std::string("LowerArm") + m;
    const std::string hand = std::string("Hand") + m;
    const std::string b = "b_" + s + "_";
    Add(f.joints, {M(b + "shoulder", "b_spine3", sh),
                   X("p_" + s + "_scap", b + "shoulder", sh, up, 0.5),
                   M(b + "arm", "p_" + s + "_scap", up),
                   X(b + "arm_twist", b + "arm", up, low, 0.5),
                   M(b + "forearm", b + "arm_twist", low),
                   X(b + "wrist_twist", b + "forearm", low, hand, 0.5),
                   M(b + "wrist", b + "wrist_twist", hand),
                   F(b + "index1", b + "wrist", hand, Vec3(x * 9, -1, 3)),
                   F(b + "index2", b + "index1", hand, Vec3(x * 12, -1, 3)),
                   F(b + "thumb0", b + "wrist", hand, Vec3(x * 3, -2, 3))});
  }
  return f;
}

RigFamily CharacterCreator() {
  // Reallusion Character Creator 3/4: CC_Base_ prefix, a pelvis between the
  // hip and the thighs, the neck as NeckTwist01/02, twist bones beside the
  // limbs.
  RigFamily f;
  f.name = "character_creator";
  f.rest = RestPose::kAPose;
  f.rotation_order = {Axis::kZ, Axis::kX, Axis::kY};
  f.joints = {
      Floor("CC_Base_BoneRoot"),
      M("CC_Base_Hip", "CC_Base_BoneRoot", "Hips"),
      X("CC_Base_Pelvis", "CC_Base_Hip", "Hips"),
      M("CC_Base_Waist", "CC_Base_Hip", "Spine"),
      X("CC_Base_Spine01", "CC_Base_Waist", "Spine", "Chest", 0.5),
      M("CC_Base_Spine02", "CC_Base_Spine01", "Chest"),
      M("CC_Base_NeckTwist01", "CC_Base_Spine02", "Neck"),
      X("CC_Base_NeckTwist02", "CC_Base_NeckTwist01", "Neck", "Head", 0.5),
      M("CC_Base_Head", "CC_Base_NeckTwist02", "Head"),
      X("CC_Base_JawRoot", "CC_Base_Head", "Head", "", 0, Vec3(0, 2, 5))};
  for (const auto& [m, x] : kSides) {
    const std::string s = x > 0 ? "CC_Base_L_" : "CC_Base_R_";
    const std::string up = std::string("UpperArm") + m;
    const std::string low = std::string("LowerArm") + m;
    const std::string hand = std::string("Hand") + m;
    const std::string thigh = std::string("UpperLeg") + m;
    const std::string calf = std::string("LowerLeg") + m;
    Add(f.joints,
        {M(s + "Clavicle", "CC_Base_Spine02", std::string("Shoulder") + m),
         M(s + "Upperarm", s + "Clavicle", up),
         X(s + "UpperarmTwist01", s + "Upperarm", up, low, 0.3),
         M(s + "Forearm", s + "Upperarm", low),
         X(s + "ForearmTwist01", s + "Forearm", low, hand, 0.5),
         M(s + "Hand", s + "Forearm", hand),
         F(s + "Index1", s + "Hand", hand, Vec3(x * 9, -1, 3)),
         F(s + "Thumb1", s + "Hand", hand, Vec3(x * 3, -2, 3)),
         M(s + "Thigh", "CC_Base_Pelvis", thigh),
         X(s + "ThighTwist01", s + "Thigh", thigh, calf, 0.3),
         M(s + "Calf", s + "Thigh", calf),
         X(s + "CalfTwist01", s + "Calf", calf, std::string("Foot") + m, 0.3),
         M(s + "Foot", s + "Calf", std::string("Foot") + m),
         M(s + "ToeBase", s + "Foot", std::string("Toes") + m)});
  }
  return f;
}

Quat FingerRotation(size_t finger, int frame) {
  const double angle =
      0.4 * std::sin(0.05 * frame + static_cast<double>(finger));
  return Quat(Eigen::AngleAxisd(angle, Vec3(0.2, 0.3, 1.0).normalized()));
}

}  // namespace

std::vector<RigFamily> RigFamilies() {
  return {Biovision(),       Cmu(), Mixamo(), HumanIk(), Unreal(), Unity(),
          Vroid(),           Daz(), Rigify(), Smpl(),    Beat(),   Genea(),
          CharacterCreator()};
}

RigFamily Anonymized(RigFamily family, const std::string& prefix) {
  for (size_t i = 0; i < family.joints.size(); ++i) {
    const std::string old = family.joints[i].name;
    const std::string renamed = prefix + std::to_string(100 + i);
    for (FamilyJoint& j : family.joints) {
      if (j.name == old) j.name = renamed;
      if (j.parent == old) j.parent = renamed;
    }
  }
  return family;
}

RigFamily WithExtraArmJoints(RigFamily family) {
  std::vector<FamilyJoint> joints;
  for (FamilyJoint j : family.joints) {
    if (j.model == "LowerArm_L" || j.model == "LowerArm_R") {
      const std::string side = j.model.substr(j.model.size() - 2);
      FamilyJoint extra = X(j.name + "Extra", j.parent, "UpperArm" + side,
                            "LowerArm" + side, 0.5);
      j.parent = extra.name;
      joints.push_back(extra);
    }
    joints.push_back(j);
  }
  family.joints = std::move(joints);
  return family;
}

RigFamily WithoutLegs(RigFamily family) {
  auto is_leg = [](const std::string& model) {
    for (const char* leg : {"UpperLeg", "LowerLeg", "Foot", "Toes"}) {
      if (model.rfind(leg, 0) == 0) return true;
    }
    return false;
  };
  std::vector<std::string> dropped;
  std::vector<FamilyJoint> joints;
  for (const FamilyJoint& j : family.joints) {  // parents first
    const bool below_dropped =
        std::find(dropped.begin(), dropped.end(), j.parent) != dropped.end();
    if (is_leg(j.model) || is_leg(j.from) || below_dropped) {
      dropped.push_back(j.name);
      continue;
    }
    joints.push_back(j);
  }
  family.joints = std::move(joints);
  family.name += "-legless";
  return family;
}

RigFamily FamilyNamed(const std::string& name) {
  std::vector<RigFamily> families = RigFamilies();
  for (RigFamily& f : families) {
    if (f.name == name) return f;
  }
  return families.front();
}

std::vector<std::string> ExpectedMapping(const RigFamily& family) {
  std::vector<std::string> out;
  for (std::string_view model : motion::ModelJointNames()) {
    std::string name;
    for (const FamilyJoint& j : family.joints) {
      if (j.model == model) name = j.name;
    }
    out.push_back(name);
  }
  return out;
}

RigVariant MakeFamilyRig(const motion::Motion& bandai,
                         const RigFamily& family) {
  const motion::Skeleton& s = bandai.skeleton;
  const int n = s.num_joints();
  const int frames = bandai.num_frames;
  RigVariant v;
  if (family.z_up) {
    v.world_rotation = Quat(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitX()));
  }
  if (family.metres) v.world_scale = 0.01;
  const Quat& w = v.world_rotation;
  const double scale = v.world_scale;

  std::vector<Vec3> positions(static_cast<size_t>(frames) * n);
  std::vector<Quat> globals(static_cast<size_t>(frames) * n);
  for (int f = 0; f < frames; ++f) {
    motion::ForwardKinematics(
        s, motion::FrameRotations(bandai, f),
        motion::FrameTranslations(bandai, f),
        absl::MakeSpan(positions).subspan(static_cast<size_t>(f) * n, n),
        absl::MakeSpan(globals).subspan(static_cast<size_t>(f) * n, n));
  }
  auto pos = [&](int f, int j) -> const Vec3& {
    return positions[static_cast<size_t>(f) * n + j];
  };
  auto glob = [&](int f, int j) -> const Quat& {
    return globals[static_cast<size_t>(f) * n + j];
  };
  auto index = [&](const std::string& name) { return *s.Find(name); };

  // The character's frame at frame 0.
  const Vec3 up = Vec3::UnitY();
  Vec3 left = pos(0, index("UpperLeg_L")) - pos(0, index("UpperLeg_R"));
  left = (left - left.dot(up) * up).normalized();
  const Vec3 forward = left.cross(up);
  auto character = [&](const Vec3& o) {
    return Vec3(o.x() * left + o.y() * up + o.z() * forward);
  };

  // The rest pose: each original joint's global rotation.
  std::vector<Quat> rest_global(n);
  for (int j = 0; j < n; ++j) rest_global[j] = glob(0, j);
  if (family.rest != RestPose::kFirstFrame) {
    const Vec3 arm_left =
        family.rest == RestPose::kTPose ? left : Vec3((left - up).normalized());
    const Vec3 arm_right = family.rest == RestPose::kTPose
                               ? Vec3(-left)
                               : Vec3((-left - up).normalized());
    const std::map<std::string, std::pair<std::string, Vec3>> bones = {
        {"Hips", {"Spine", up}},
        {"Spine", {"Chest", up}},
        {"Chest", {"Neck", up}},
        {"Neck", {"Head", up}},
        {"Head", {"", up}},
        {"Shoulder_L", {"UpperArm_L", left}},
        {"UpperArm_L", {"LowerArm_L", arm_left}},
        {"LowerArm_L", {"Hand_L", arm_left}},
        {"Hand_L", {"", arm_left}},
        {"Shoulder_R", {"UpperArm_R", -left}},
        {"UpperArm_R", {"LowerArm_R", arm_right}},
        {"LowerArm_R", {"Hand_R", arm_right}},
        {"Hand_R", {"", arm_right}},
        {"UpperLeg_L", {"LowerLeg_L", -up}},
        {"LowerLeg_L", {"Foot_L", -up}},
        {"Foot_L", {"Toes_L", (forward - 0.6 * up).normalized()}},
        {"Toes_L", {"", forward}},
        {"UpperLeg_R", {"LowerLeg_R", -up}},
        {"LowerLeg_R", {"Foot_R", -up}},
        {"Foot_R", {"Toes_R", (forward - 0.6 * up).normalized()}},
        {"Toes_R", {"", forward}},
    };
    for (int j = 0; j < n; ++j) {
      auto it = bones.find(s.joint(j).name);
      if (it == bones.end()) continue;
      const auto& [child, direction] = it->second;
      const Vec3 bone = child.empty()
                            ? s.joint(j).end_site.value_or(Vec3(1, 0, 0))
                            : s.joint(index(child)).offset;
      rest_global[j] =
          (Quat::FromTwoVectors(glob(0, j) * bone, direction) * glob(0, j))
              .normalized();
    }
  }
  // Rest positions of the original joints, posed so.
  std::vector<Vec3> rest_pos(n);
  for (int j = 0; j < n; ++j) {
    const int p = s.parent(j);
    rest_pos[j] = p < 0
                      ? pos(0, j)
                      : Vec3(rest_pos[p] + rest_global[p] * s.joint(j).offset);
  }

  // The family's joints in depth-first order.
  std::map<std::string, std::vector<size_t>> children;
  size_t root = 0;
  for (size_t i = 0; i < family.joints.size(); ++i) {
    if (family.joints[i].parent.empty()) {
      root = i;
    } else {
      children[family.joints[i].parent].push_back(i);
    }
  }
  std::vector<size_t> order;
  std::function<void(size_t)> visit = [&](size_t i) {
    order.push_back(i);
    for (size_t c : children[family.joints[i].name]) visit(c);
  };
  visit(root);
  const int m = static_cast<int>(order.size());
  std::map<std::string, int> variant_index;
  for (int i = 0; i < m; ++i) variant_index[family.joints[order[i]].name] = i;

  std::vector<Vec3> rest(m);
  std::vector<int> original(m, -1);
  v.joint_of_original.assign(n, -1);
  int hips = -1;
  for (int i = 0; i < m; ++i) {
    const FamilyJoint& fj = family.joints[order[i]];
    if (!fj.model.empty()) {
      original[i] = index(fj.model);
      v.joint_of_original[original[i]] = i;
      rest[i] = rest_pos[original[i]];
      if (fj.model == "Hips") hips = i;
    } else if (fj.floor) {
      rest[i] = Vec3::Zero();
    } else {
      const Vec3 a = rest_pos[index(fj.from)];
      const Vec3 b = fj.to.empty() ? a : rest_pos[index(fj.to)];
      rest[i] = a + fj.t * (b - a) + character(fj.offset);
    }
    if (fj.animated) v.fingers.push_back(i);
  }

  std::vector<motion::Joint> joints(m);
  for (int i = 0; i < m; ++i) {
    const FamilyJoint& fj = family.joints[order[i]];
    motion::Joint& j = joints[i];
    j.name = fj.name;
    j.parent = fj.parent.empty() ? -1 : variant_index.at(fj.parent);
    j.offset = j.parent < 0 ? Vec3::Zero()
                            : Vec3(scale * (w * (rest[i] - rest[j.parent])));
    j.channels.has_position = j.parent < 0 || i == hips;
    j.channels.rotation_order = family.rotation_order;
  }
  // End Sites on the leaves.
  for (int i = 0; i < m; ++i) {
    bool leaf = true;
    for (int c = 0; c < m; ++c) leaf &= joints[c].parent != i;
    if (!leaf) continue;
    const FamilyJoint& fj = family.joints[order[i]];
    Vec3 end = Vec3(0, 2, 0);
    if (original[i] >= 0 && s.joint(original[i]).end_site.has_value()) {
      end = rest_global[original[i]] * *s.joint(original[i]).end_site;
    } else if (fj.model == "Foot_L" || fj.model == "Foot_R") {
      // No toes: the End Site where they were.
      const int toes = index(fj.model == "Foot_L" ? "Toes_L" : "Toes_R");
      end = rest_pos[toes] - rest_pos[original[i]];
    } else if (joints[i].parent >= 0 &&
               (rest[i] - rest[joints[i].parent]).norm() > 1e-6) {
      end = 2.0 * (rest[i] - rest[joints[i].parent]).normalized();
    }
    joints[i].end_site = Vec3(scale * (w * end));
  }
  v.motion.skeleton = motion::Skeleton(std::move(joints));
  v.motion.fps = bandai.fps;
  v.motion.Resize(frames);

  std::vector<Quat> g(m);
  for (int f = 0; f < frames; ++f) {
    size_t finger = 0;
    for (int i = 0; i < m; ++i) {
      const FamilyJoint& fj = family.joints[order[i]];
      const int p = v.motion.skeleton.parent(i);
      if (original[i] >= 0) {
        g[i] = w * glob(f, original[i]) * rest_global[original[i]].conjugate() *
               w.conjugate();
      } else if (fj.floor || p < 0) {
        g[i] = Quat::Identity();
      } else if (fj.animated) {
        g[i] = g[p] * w * FingerRotation(finger++, f) * w.conjugate();
      } else {
        g[i] = g[p];
      }
      v.motion.rotation(f, i) =
          (p < 0 ? g[i] : g[p].conjugate() * g[i]).normalized();
    }
    // The hips where the clip has them; a floor root stays at the origin.
    const Vec3 hips_world = scale * (w * pos(f, original[hips]));
    if (hips == 0) {
      v.motion.translation(f, 0) = hips_world;
    } else {
      v.motion.translation(f, 0) = Vec3::Zero();
      v.motion.translation(f, hips) = hips_world;  // the root is the origin
    }
  }
  return v;
}

}  // namespace gestyle::testing
