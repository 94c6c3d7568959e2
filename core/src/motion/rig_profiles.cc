// Rig profiles (rig.h): the built-in name lists, custom JSON profiles, and
// binding a profile to a concrete hierarchy.
#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "gestyle/motion/rig.h"
#include "gestyle/motion/rig_automap.h"

namespace gestyle::motion {
namespace {

using Json = nlohmann::json;
using Names = std::vector<std::string>;

// Debian's Abseil has its own string_view type, which std::string_view does
// not convert to.
absl::string_view Av(std::string_view s) { return {s.data(), s.size()}; }

bool EqualsIgnoreCase(std::string_view a, std::string_view b) {
  return absl::EqualsIgnoreCase(Av(a), Av(b));
}

// The model joint names, for messages.
std::array<absl::string_view, kModelJoints> ModelNames() {
  const std::array<std::string_view, kModelJoints> names = ModelJointNames();
  std::array<absl::string_view, kModelJoints> out;
  for (int k = 0; k < kModelJoints; ++k) out[k] = Av(names[k]);
  return out;
}

// The Bandai-Namco hierarchy among the model joints.
constexpr std::array<int, kModelJoints> kModelParent = {
    -1,         kHips,      kSpine,     kChest,     kNeck,      kChest,
    kShoulderL, kUpperArmL, kLowerArmL, kChest,     kShoulderR, kUpperArmR,
    kLowerArmR, kHips,      kUpperLegL, kLowerLegL, kFootL,     kHips,
    kUpperLegR, kLowerLegR, kFootR};

// Custom profiles (a JSON file or --rig text) are refused above this size.
constexpr std::int64_t kMaxProfileBytes = std::int64_t{1} << 20;

// ---- Built-in profiles.

// One side's limbs, shoulder to hand then hip to toes.
struct Limbs {
  Names shoulder, upper_arm, lower_arm, hand;
  Names upper_leg, lower_leg, foot, toes;
};

RigProfile MakeProfile(std::string name, Names hips, Names spine, Names chest,
                       Names neck, Names head, Limbs left, Limbs right) {
  RigProfile p;
  p.name = std::move(name);
  p.joints[kHips] = std::move(hips);
  p.joints[kSpine] = std::move(spine);
  p.joints[kChest] = std::move(chest);
  p.joints[kNeck] = std::move(neck);
  p.joints[kHead] = std::move(head);
  for (int side = 0; side < 2; ++side) {
    Limbs& l = side == 0 ? left : right;
    const int arm = side == 0 ? kShoulderL : kShoulderR;
    const int leg = side == 0 ? kUpperLegL : kUpperLegR;
    p.joints[arm] = std::move(l.shoulder);
    p.joints[arm + 1] = std::move(l.upper_arm);
    p.joints[arm + 2] = std::move(l.lower_arm);
    p.joints[arm + 3] = std::move(l.hand);
    p.joints[leg] = std::move(l.upper_leg);
    p.joints[leg + 1] = std::move(l.lower_leg);
    p.joints[leg + 2] = std::move(l.foot);
    p.joints[leg + 3] = std::move(l.toes);
  }
  return p;
}

// The Mixamo / MotionBuilder limb names ("Left" or "Right").
Limbs HumanIkLimbs(const std::string& side) {
  return {{side + "Shoulder"}, {side + "Arm"},    {side + "ForeArm"},
          {side + "Hand"},     {side + "UpLeg"},  {side + "Leg"},
          {side + "Foot"},     {side + "ToeBase"}};
}

// One function per built-in profile: each carries the sources of its names,
// and MakeBuiltinProfiles reads as the detection order alone.

// The model's own rig: BandaiProfile's names (Bandai Namco Research Motion
// Dataset 1, github.com/BandaiNamcoResearchInc/Bandai-Namco-Research-
// Motiondataset).
RigProfile ModelRigProfile() {
  RigProfile p;
  p.name = std::string(BandaiProfile().name);
  const std::array<std::string_view, kModelJoints> names = ModelJointNames();
  for (int k = 0; k < kModelJoints; ++k) p.joints[k] = {std::string(names[k])};
  return p;
}

// The BEAT dataset rig (Liu et al., ECCV 2022, pantomatrix.github.io/BEAT;
// also the GENEA 2020 Trinity and ZEGGS rigs): Hips -> Spine -> Spine1 ->
// Spine2 -> Spine3 -> {Neck -> Neck1 -> Head -> HeadEnd, RightShoulder ->
// RightArm -> RightForeArm -> RightHand -> fingers}, Hips -> RightUpLeg ->
// RightLeg -> RightFoot -> RightForeFoot -> RightToeBase -> RightToeBaseEnd
// (names and hierarchy as public BEAT conversion code lists them; the
// dataset's code is github.com/PantoMatrix/PantoMatrix). The toes are the
// ToeBase as in Mixamo (the ForeFoot folds into the foot), else the
// ForeFoot. Its names are HumanIK's; it comes before Mixamo in detection
// because it asks for a Spine3, which Mixamo rigs lack.
RigProfile BeatProfile() {
  auto beat_limbs = [](const std::string& side) {
    Limbs l = HumanIkLimbs(side);
    l.toes.push_back(side + "ForeFoot");
    return l;
  };
  return MakeProfile("beat", {"Hips"}, {"Spine"}, {"Spine3"}, {"Neck"},
                     {"Head"}, beat_limbs("Left"), beat_limbs("Right"));
}

// Adobe Mixamo's auto-rigger ("mixamorig:Hips", ...; the prefix is
// dropped when matching). Its skeletons have exactly three spine joints,
// Spine, Spine1 and Spine2, with the neck and the shoulders on Spine2; the
// names as in the Mixamo skeleton lists of deep-motion-editing
// (github.com/DeepMotionEditing/deep-motion-editing,
// retargeting/datasets/bvh_parser.py). Asking for Spine2 as the chest keeps
// CMU-style rigs (Spine1 the deepest) for the HumanIK profile below; rigs
// with a Spine3 have been taken by BEAT's above.
RigProfile MixamoProfile() {
  return MakeProfile("mixamo", {"Hips"}, {"Spine"}, {"Spine2"}, {"Neck"},
                     {"Head"}, HumanIkLimbs("Left"), HumanIkLimbs("Right"));
}

// Autodesk MotionBuilder / HumanIK names (Spine ... Spine9, Neck ...
// Neck9, roll bones between the limb joints) and the CMU BVH conversions
// that use them (B. Hahne's "MotionBuilder-friendly" release:
// Hips, LHipJoint, LeftUpLeg, ..., LowerBack, Spine, Spine1, Neck, Neck1,
// Head, as listed in deep-motion-editing's bvh_parser.py, corps_name_cmu).
// CMU's LowerBack is the first spine joint above the hips; LHipJoint and
// RHipJoint sit between the Hips and the legs and are passed through.
RigProfile HumanIkProfile() {
  Names chest;
  for (int i = 9; i >= 1; --i) chest.push_back(absl::StrCat("Spine", i));
  return MakeProfile("humanik", {"Hips"}, {"LowerBack", "Spine"},
                     std::move(chest), {"Neck"}, {"Head"}, HumanIkLimbs("Left"),
                     HumanIkLimbs("Right"));
}

// SMPL / SMPL-H / SMPL-X body joints: the lower-case names of the smplx
// package (github.com/vchoutas/smplx, smplx/joint_names.py), then the
// capitalised ones SMPL code often uses (Pelvis, L_Hip, ...; names compare
// case-insensitively). SMPL's "foot" joint is the ball of the foot (the
// model's toes), its "ankle" the model's foot; the collar is the shoulder
// and SMPL's "shoulder" the upper arm. SMPL-X's jaw, eyes and fingers are
// passed through.
RigProfile SmplProfile() {
  auto smpl_limbs = [](const std::string& side, const std::string& s) {
    return Limbs{{side + "_collar", s + "_Collar"},
                 {side + "_shoulder", s + "_Shoulder"},
                 {side + "_elbow", s + "_Elbow"},
                 {side + "_wrist", s + "_Wrist"},
                 {side + "_hip", s + "_Hip"},
                 {side + "_knee", s + "_Knee"},
                 {side + "_ankle", s + "_Ankle"},
                 {side + "_foot", s + "_Foot"}};
  };
  return MakeProfile("smpl", {"pelvis"}, {"spine1"}, {"spine3", "spine2"},
                     {"neck"}, {"head"}, smpl_limbs("left", "L"),
                     smpl_limbs("right", "R"));
}

// Poser / DAZ names: the CMU "Daz-friendly" BVH release and the Poser
// skeleton Second Life and QAvimator animate (hip, abdomen, chest, neck,
// head, lCollar, lShldr, lForeArm, lHand, lThigh, lShin, lFoot; e.g. the
// joint map in the Second Life viewer's llmodel.cpp), and DAZ Genesis 3/8
// (abdomenLower, chestUpper, neckLower, lShldrBend, lForearmBend,
// lThighBend, lToe). CMU's rigs have no toes. Between the hip and the
// thighs sit lButtock (CMU) or pelvis (Genesis): both are passed through.
RigProfile PoserProfile() {
  auto poser_limbs = [](const std::string& s) {
    return Limbs{{s + "Collar"},
                 {s + "ShldrBend", s + "Shldr"},
                 {s + "ForearmBend", s + "ForeArm"},
                 {s + "Hand"},
                 {s + "ThighBend", s + "Thigh"},
                 {s + "Shin"},
                 {s + "Foot"},
                 {s + "Toe"}};
  };
  return MakeProfile("poser", {"hip"}, {"abdomenLower", "abdomen"},
                     {"chestUpper", "chest"}, {"neckLower", "neck"}, {"head"},
                     poser_limbs("l"), poser_limbs("r"));
}

// The GENEA 2022/2023 challenge rig (the Talking With Hands 16.2M
// skeleton): body_world -> b_root -> b_spine0 ... b_spine3 -> b_neck0 ->
// b_head, b_spine3 -> b_l_shoulder -> (p_l_scap) -> b_l_arm ->
// b_l_arm_twist -> b_l_forearm -> b_l_wrist_twist -> b_l_wrist, b_root ->
// b_l_upleg -> b_l_leg -> b_l_foot_twist -> b_l_foot, as listed by the
// GENEA-trained retargeting code of UnifiedGesture
// (github.com/YoungSeng/UnifiedGesture, retargeting/datasets/
// bvh_parser.py, corps_name_GENEA_2022). It has no toes.
RigProfile GeneaProfile() {
  auto genea_limbs = [](const std::string& s) {
    return Limbs{{"b_" + s + "_shoulder"}, {"b_" + s + "_arm"},
                 {"b_" + s + "_forearm"},  {"b_" + s + "_wrist"},
                 {"b_" + s + "_upleg"},    {"b_" + s + "_leg"},
                 {"b_" + s + "_foot"},     {}};
  };
  return MakeProfile("genea", {"b_root"}, {"b_spine0"},
                     {"b_spine3", "b_spine2"}, {"b_neck0"}, {"b_head"},
                     genea_limbs("l"), genea_limbs("r"));
}

// In detection order (BuiltinRigProfiles, rig.h).
std::vector<RigProfile> MakeBuiltinProfiles() {
  std::vector<RigProfile> profiles;
  profiles.push_back(ModelRigProfile());
  profiles.push_back(BeatProfile());
  profiles.push_back(MixamoProfile());
  profiles.push_back(HumanIkProfile());
  profiles.push_back(SmplProfile());
  profiles.push_back(PoserProfile());
  profiles.push_back(GeneaProfile());
  return profiles;
}

const std::vector<RigProfile>& Builtins() {
  static const std::vector<RigProfile>* const profiles =
      new std::vector<RigProfile>(MakeBuiltinProfiles());
  return *profiles;
}

std::string BuiltinNames() {
  return absl::StrJoin(
      Builtins(), ", ",
      [](std::string* out, const RigProfile& p) { out->append(p.name); });
}

// ---- Binding.

// A rig joint name without its namespace prefix ("mixamorig:LeftArm" ->
// "LeftArm"; up to the last ':').
std::string_view Unprefixed(std::string_view name) {
  const size_t colon = name.rfind(':');
  return colon == std::string_view::npos ? name : name.substr(colon + 1);
}

// The first rig joint `wanted` names: compared case-insensitively with the
// joint's name without its prefix, or with its whole name (so that a custom
// profile may spell the prefix out). -1 if none.
int FindRigJoint(const Skeleton& skeleton, std::string_view wanted) {
  for (int j = 0; j < skeleton.num_joints(); ++j) {
    const std::string& name = skeleton.joint(j).name;
    if (EqualsIgnoreCase(Unprefixed(name), wanted) ||
        EqualsIgnoreCase(name, wanted)) {
      return j;
    }
  }
  return -1;
}

// Whether `ancestor` lies strictly above `joint` (on a validated skeleton).
bool IsAncestor(const Skeleton& skeleton, int ancestor, int joint) {
  for (int j = skeleton.parent(joint); j >= 0; j = skeleton.parent(j)) {
    if (j == ancestor) return true;
  }
  return false;
}

// The child of `from` on the path down to `target` (a descendant).
int StepToward(const Skeleton& skeleton, int from, int target) {
  int j = target;
  while (skeleton.parent(j) != from) j = skeleton.parent(j);
  return j;
}

absl::StatusOr<RigBinding> BindJoints(
    const Skeleton& skeleton, std::string_view profile,
    const std::array<int, kModelJoints>& joints);

bool NoLegJoint(const std::array<int, kModelJoints>& joints) {
  for (int k = 0; k < kModelJoints; ++k) {
    if (ModelJointIsLeg(k) && joints[k] >= 0) return false;
  }
  return true;
}

// RigBinding::Bind, also saying how many model joints were missing (for
// DetectRig's closest profile; 0 when they were all found).
absl::StatusOr<RigBinding> BindProfile(const Skeleton& skeleton,
                                       const RigProfile& profile,
                                       int* missing_count) {
  *missing_count = 0;
  if (absl::Status s = skeleton.Validate(); !s.ok()) return s;
  const std::array<absl::string_view, kModelJoints> names = ModelNames();
  RigBinding b;
  b.profile = profile.name;
  b.joint.fill(-1);
  for (int k = 0; k < kModelJoints; ++k) {
    if (k == kChest) continue;
    for (const std::string& candidate : profile.joints[k]) {
      b.joint[k] = FindRigJoint(skeleton, candidate);
      if (b.joint[k] >= 0) break;
    }
  }
  // The chest is the spine joint the neck hangs from: a candidate that is
  // not above the neck (a prop, a stray joint) is passed over.
  const int neck = b.joint[kNeck];
  for (const std::string& candidate : profile.joints[kChest]) {
    const int j = FindRigJoint(skeleton, candidate);
    if (j >= 0 && (neck < 0 || IsAncestor(skeleton, j, neck))) {
      b.joint[kChest] = j;
      break;
    }
  }

  const bool legless =
      NoLegJoint(b.joint) && b.joint[kHips] >= 0 && b.joint[kSpine] >= 0 &&
      IsAncestor(skeleton, b.joint[kHips], b.joint[kSpine]) &&
      RigHipsLookLegless(skeleton, b.joint[kHips], b.joint[kSpine]);
  std::vector<std::string> missing;
  for (int k = 0; k < kModelJoints; ++k) {
    if (b.joint[k] >= 0 || ModelJointIsOptional(k)) continue;
    if (legless && ModelJointIsLeg(k)) continue;
    std::string tried = profile.joints[k].empty()
                            ? "no names given"
                            : absl::StrJoin(profile.joints[k], "|");
    if (k == kChest && neck >= 0) {
      for (const std::string& candidate : profile.joints[kChest]) {
        if (FindRigJoint(skeleton, candidate) >= 0) {
          absl::StrAppend(&tried, "; none above Neck '",
                          skeleton.joint(neck).name, "'");
          break;
        }
      }
    }
    missing.push_back(absl::StrCat(names[k], " (", tried, ")"));
  }
  if (!missing.empty()) {
    *missing_count = static_cast<int>(missing.size());
    return absl::NotFoundError(absl::StrCat(
        "skeleton matches rig profile '", profile.name, "' except for joint",
        missing.size() == 1 ? " " : "s ", absl::StrJoin(missing, ", ")));
  }

  absl::StatusOr<RigBinding> bound =
      BindJoints(skeleton, profile.name, b.joint);
  if (!bound.ok()) return bound;
  // The names of the joints the rig lacks, spelt as its hips is: behind its
  // namespace prefix unless the profile spells one out.
  const std::string& hips_name = skeleton.joint(b.joint[kHips]).name;
  const std::string_view prefix = std::string_view(hips_name).substr(
      0, hips_name.size() - Unprefixed(hips_name).size());
  for (int k = 0; k < kModelJoints; ++k) {
    if (bound->joint[k] >= 0 || profile.joints[k].empty()) continue;
    const std::string& name = profile.joints[k].front();
    bound->absent_names[k] =
        absl::StrContains(name, ':') ? name : absl::StrCat(Av(prefix), name);
  }
  return bound;
}

// Checks a mapping (every required joint found, no rig joint twice, each
// below its model parent's) and folds the chains (RigBinding::chain_end).
absl::StatusOr<RigBinding> BindJoints(
    const Skeleton& skeleton, std::string_view profile,
    const std::array<int, kModelJoints>& joints) {
  const std::array<absl::string_view, kModelJoints> names = ModelNames();
  RigBinding b;
  b.profile = std::string(profile);
  b.joint = joints;
  for (int k = 0; k < kModelJoints; ++k) {
    if (b.joint[k] >= skeleton.num_joints() || b.joint[k] < -1) {
      return absl::InvalidArgumentError(absl::StrCat(
          "rig profile '", Av(profile), "': ", names[k], " names joint ",
          b.joint[k], " of a skeleton of ", skeleton.num_joints()));
    }
  }
  // An upper-body rig lacks every leg joint; one with some legs lacks none
  // but the optional toes.
  const bool legless = NoLegJoint(b.joint);
  for (int k = 0; k < kModelJoints; ++k) {
    if (b.joint[k] < 0 && !ModelJointIsOptional(k) &&
        !(legless && ModelJointIsLeg(k))) {
      return absl::NotFoundError(absl::StrCat(
          "rig profile '", Av(profile), "': no rig joint for ", names[k]));
    }
  }
  auto rig_name = [&](int k) -> const std::string& {
    return skeleton.joint(b.joint[k]).name;
  };
  for (int k = 0; k < kModelJoints; ++k) {
    for (int m = k + 1; m < kModelJoints; ++m) {
      if (b.joint[k] >= 0 && b.joint[k] == b.joint[m]) {
        return absl::InvalidArgumentError(absl::StrCat(
            "rig profile '", Av(profile), "': ", names[k], " and ", names[m],
            " both resolve to rig joint '", rig_name(k), "'"));
      }
    }
  }
  for (int k = 0; k < kModelJoints; ++k) {
    const int parent = ModelJointParent(k);
    if (parent < 0 || b.joint[k] < 0 || b.joint[parent] < 0) continue;
    if (!IsAncestor(skeleton, b.joint[parent], b.joint[k])) {
      return absl::InvalidArgumentError(absl::StrCat(
          "rig profile '", Av(profile), "': ", names[k], " '", rig_name(k),
          "' is not below ", names[parent], " '", rig_name(parent), "'"));
    }
  }

  // Folding: from each mapped joint, step down while every mapped model
  // child's path goes through the same joint and that joint plays no model
  // joint itself.
  std::vector<bool> mapped(skeleton.num_joints(), false);
  for (int k = 0; k < kModelJoints; ++k) {
    if (b.joint[k] >= 0) mapped[b.joint[k]] = true;
  }
  b.model_joint_of.assign(skeleton.num_joints(), -1);
  for (int k = 0; k < kModelJoints; ++k) {
    if (b.joint[k] < 0) {
      b.chain_end[k] = -1;
      continue;
    }
    std::vector<int> targets;
    for (int c = 0; c < kModelJoints; ++c) {
      if (ModelJointParent(c) == k && b.joint[c] >= 0) {
        targets.push_back(b.joint[c]);
      }
    }
    int end = b.joint[k];
    while (!targets.empty()) {
      const int next = StepToward(skeleton, end, targets.front());
      bool common = !mapped[next];
      for (size_t t = 1; common && t < targets.size(); ++t) {
        common = StepToward(skeleton, end, targets[t]) == next;
      }
      if (!common) break;
      end = next;
    }
    b.chain_end[k] = end;
    for (int j = end;; j = skeleton.parent(j)) {
      b.model_joint_of[j] = k;
      if (j == b.joint[k]) break;
    }
  }
  return b;
}

// ---- Custom profiles.

absl::Status ProfileError(std::string_view source, absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat(Av(source), ": ", what));
}

// Finds where JSON text stops parsing (nlohmann's DOM parser, with
// exceptions off, only says that it did).
class ParseErrorLocator : public nlohmann::json_sax<Json> {
 public:
  bool null() override { return true; }
  bool boolean(bool) override { return true; }
  bool number_integer(number_integer_t) override { return true; }
  bool number_unsigned(number_unsigned_t) override { return true; }
  bool number_float(number_float_t, const string_t&) override { return true; }
  bool string(string_t&) override { return true; }
  bool binary(binary_t&) override { return true; }
  bool start_object(std::size_t) override { return true; }
  bool key(string_t&) override { return true; }
  bool end_object() override { return true; }
  bool start_array(std::size_t) override { return true; }
  bool end_array() override { return true; }
  bool parse_error(std::size_t position, const std::string&,
                   const nlohmann::detail::exception&) override {
    position_ = position;
    return false;
  }

  std::size_t position() const { return position_; }

 private:
  std::size_t position_ = 0;
};

absl::Status NotJson(std::string_view text, std::string_view source) {
  ParseErrorLocator locator;
  Json::sax_parse(text, &locator);
  // The position counts the characters read, the offending one included.
  const size_t at = std::min(
      text.size(), locator.position() > 0 ? locator.position() - 1 : 0);
  const std::string_view before = text.substr(0, at);
  const size_t line = 1 + std::count(before.begin(), before.end(), '\n');
  const size_t line_start = before.rfind('\n');
  const size_t column =
      line_start == std::string_view::npos ? at + 1 : at - line_start;
  // What follows the error, up to the end of its line, escaped: the file
  // may be anything (a binary, another format), and its bytes must not
  // reach a terminal raw (issue 29 item 9).
  std::string_view raw =
      text.substr(at, std::min<size_t>(16, text.size() - at));
  raw = raw.substr(0, std::min(raw.size(), raw.find_first_of("\r\n")));
  const std::string near =
      absl::CHexEscape(absl::string_view(raw.data(), raw.size()));
  return ProfileError(
      source,
      absl::StrCat("not valid JSON at line ", line, ", column ", column,
                   at >= text.size() ? " (unexpected end of text)"
                                     : absl::StrCat(" (at '", near, "')")));
}

size_t EditDistance(absl::string_view a, absl::string_view b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t above = row[j];
      const bool same =
          absl::ascii_tolower(static_cast<unsigned char>(a[i - 1])) ==
          absl::ascii_tolower(static_cast<unsigned char>(b[j - 1]));
      row[j] =
          std::min({row[j] + 1, row[j - 1] + 1, diagonal + (same ? 0 : 1)});
      diagonal = above;
    }
  }
  return row[b.size()];
}

// " (did you mean \"Chest\"?)" for a near miss of a model joint name, else
// the list of the keys.
std::string KeyHint(absl::string_view key) {
  const std::array<absl::string_view, kModelJoints> names = ModelNames();
  size_t best = std::numeric_limits<size_t>::max();
  int best_k = -1;
  if (key.size() <= 32) {
    for (int k = 0; k < kModelJoints; ++k) {
      const size_t d = EditDistance(key, names[k]);
      if (d < best) {
        best = d;
        best_k = k;
      }
    }
  }
  if (best_k >= 0 && best <= 2) {
    return absl::StrCat(" (did you mean \"", names[best_k], "\"?)");
  }
  return absl::StrCat(
      " (the keys are the model joints: ", absl::StrJoin(names, ", "), ")");
}

// One joints.<key> value: a name or a list of names.
absl::StatusOr<Names> ParseJointNames(const Json& value, std::string_view where,
                                      bool optional) {
  auto bad_name = [&](const Json& v,
                      std::string_view at) -> std::optional<absl::Status> {
    if (!v.is_string()) {
      return absl::InvalidArgumentError(
          absl::StrCat(Av(at), ": expected a joint name (a string)"));
    }
    if (v.get_ref<const std::string&>().empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(Av(at), ": empty joint name"));
    }
    return std::nullopt;
  };
  Names names;
  if (value.is_string()) {
    if (auto s = bad_name(value, where)) return *s;
    names.push_back(value.get<std::string>());
  } else if (value.is_array()) {
    if (value.empty() && !optional) {
      return absl::InvalidArgumentError(absl::StrCat(
          Av(where),
          ": empty list (name at least one rig joint; only the toes "
          "may be left out)"));
    }
    for (size_t i = 0; i < value.size(); ++i) {
      if (auto s = bad_name(value[i], absl::StrCat(Av(where), "[", i, "]"))) {
        return *s;
      }
      names.push_back(value[i].get<std::string>());
    }
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat(Av(where), ": expected a joint name or a list of names"));
  }
  return names;
}

absl::StatusOr<RigProfile> ReadProfileFile(const std::string& path) {
  const std::filesystem::path p(path);
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(p, ec);
  if (!std::filesystem::exists(status)) {
    return absl::NotFoundError(absl::StrCat(
        "rig profile \"", absl::CHexEscape(path), "\" is no built-in profile (",
        BuiltinNames(), "), no JSON text and no file"));
  }
  if (std::filesystem::is_directory(status)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": a directory, not a rig profile file"));
  }
  // A FIFO, socket or device would block the read (a FIFO until a writer
  // comes) or never end; a profile is a file (issue 29 item 9).
  if (!std::filesystem::is_regular_file(status)) {
    return absl::InvalidArgumentError(absl::StrCat(
        path,
        ": not a regular file (a FIFO, socket or device); give a rig "
        "profile file"));
  }
  std::ifstream in(p, std::ios::binary);
  if (!in) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot open the rig profile file"));
  }
  std::string text(static_cast<size_t>(kMaxProfileBytes) + 1, '\0');
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  if (in.bad()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot read the rig profile file"));
  }
  text.resize(static_cast<size_t>(in.gcount()));
  return ParseRigProfileJson(text, path);
}

}  // namespace

std::array<std::string_view, kModelJoints> ModelJointNames() {
  const SkeletonProfile& bandai = BandaiProfile();
  std::array<std::string_view, kModelJoints> names;
  std::copy(bandai.upper.begin(), bandai.upper.end(), names.begin());
  std::copy(bandai.lower.begin(), bandai.lower.end(),
            names.begin() + kUpperJoints);
  return names;
}

int ModelJointParent(int model_joint) {
  if (model_joint < 0 || model_joint >= kModelJoints) return -1;
  return kModelParent[model_joint];
}

bool ModelJointIsOptional(int model_joint) {
  return model_joint == kToesL || model_joint == kToesR;
}

bool ModelJointIsLeg(int model_joint) {
  return model_joint >= kUpperLegL && model_joint < kModelJoints;
}

absl::Span<const RigProfile> BuiltinRigProfiles() { return Builtins(); }

const RigProfile* FindBuiltinRigProfile(std::string_view name) {
  for (const RigProfile& p : Builtins()) {
    if (EqualsIgnoreCase(p.name, name)) return &p;
  }
  return nullptr;
}

absl::StatusOr<RigProfile> ParseRigProfileJson(std::string_view text,
                                               std::string_view source) {
  if (static_cast<std::int64_t>(text.size()) > kMaxProfileBytes) {
    return ProfileError(source, absl::StrCat("rig profile is more than ",
                                             kMaxProfileBytes, " bytes"));
  }
  const Json doc = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) return NotJson(text, source);
  if (!doc.is_object()) {
    return ProfileError(source,
                        "expected a JSON object {\"name\": ..., \"joints\": "
                        "{...}}");
  }

  const std::array<absl::string_view, kModelJoints> names = ModelNames();
  RigProfile profile;
  profile.name = "custom";
  const Json* joints = nullptr;
  for (const auto& [key, value] : doc.items()) {
    if (key == "name") {
      if (!value.is_string()) {
        return ProfileError(source, "name: expected a string");
      }
      profile.name = value.get<std::string>();
      if (profile.name.empty()) return ProfileError(source, "name: empty");
      if (FindBuiltinRigProfile(profile.name) != nullptr) {
        return ProfileError(
            source, absl::StrCat("name: \"", absl::CHexEscape(profile.name),
                                 "\" is a built-in profile's name; give the "
                                 "custom profile another"));
      }
    } else if (key == "joints") {
      joints = &value;
    } else {
      return ProfileError(
          source, absl::StrCat("unknown key \"", absl::CHexEscape(key),
                               "\" (expected \"name\" and \"joints\")"));
    }
  }
  if (joints == nullptr) return ProfileError(source, "missing key \"joints\"");
  if (!joints->is_object()) {
    return ProfileError(source,
                        "joints: expected an object from model joint names to "
                        "rig joint names");
  }

  std::array<bool, kModelJoints> given{};
  for (const auto& [key, value] : joints->items()) {
    const auto it = std::find(names.begin(), names.end(), key);
    if (it == names.end()) {
      return ProfileError(
          source, absl::StrCat("joints: unknown key \"", absl::CHexEscape(key),
                               "\"", KeyHint(key)));
    }
    const int k = static_cast<int>(it - names.begin());
    absl::StatusOr<Names> list = ParseJointNames(
        value, absl::StrCat("joints.", key), ModelJointIsOptional(k));
    if (!list.ok()) return ProfileError(source, list.status().message());
    profile.joints[k] = *std::move(list);
    given[k] = true;
  }
  std::vector<std::string> missing;
  for (int k = 0; k < kModelJoints; ++k) {
    if (!given[k] && !ModelJointIsOptional(k)) {
      missing.push_back(absl::StrCat("\"", names[k], "\""));
    }
  }
  if (!missing.empty()) {
    return ProfileError(source, absl::StrCat("joints: missing key",
                                             missing.size() == 1 ? " " : "s ",
                                             absl::StrJoin(missing, ", ")));
  }

  // One rig name for two model joints cannot bind (names compare
  // case-insensitively, as Bind does).
  absl::flat_hash_map<std::string, int> owner;
  for (int k = 0; k < kModelJoints; ++k) {
    for (const std::string& name : profile.joints[k]) {
      const auto [it, inserted] = owner.emplace(absl::AsciiStrToLower(name), k);
      if (!inserted && it->second != k) {
        return ProfileError(
            source,
            absl::StrCat("joints.", names[it->second], " and joints.", names[k],
                         " both name \"", absl::CHexEscape(name), "\""));
      }
    }
  }
  return profile;
}

absl::StatusOr<std::optional<RigProfile>> ResolveRigProfile(
    std::string_view spec, bool allow_files) {
  const absl::string_view stripped = absl::StripAsciiWhitespace(Av(spec));
  const std::string_view trimmed(stripped.data(), stripped.size());
  if (trimmed.empty() || EqualsIgnoreCase(trimmed, "auto")) {
    return std::nullopt;
  }
  if (const RigProfile* builtin = FindBuiltinRigProfile(trimmed)) {
    return std::optional<RigProfile>(*builtin);
  }
  if (trimmed.front() == '{') {
    absl::StatusOr<RigProfile> profile = ParseRigProfileJson(trimmed, "--rig");
    if (!profile.ok()) return profile.status();
    return std::optional<RigProfile>(*std::move(profile));
  }
  if (allow_files) {
    absl::StatusOr<RigProfile> profile = ReadProfileFile(std::string(trimmed));
    if (!profile.ok()) return profile.status();
    return std::optional<RigProfile>(*std::move(profile));
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown rig profile \"", absl::CHexEscape(Av(trimmed)),
                   "\" (built in: ", BuiltinNames(), "; or JSON text)"));
}

absl::StatusOr<RigBinding> RigBinding::Bind(const Skeleton& skeleton,
                                            const RigProfile& profile) {
  int missing = 0;
  return BindProfile(skeleton, profile, &missing);
}

absl::StatusOr<RigBinding> RigBinding::FromJoints(
    const Skeleton& skeleton, std::string_view profile,
    const std::array<int, kModelJoints>& joints) {
  if (absl::Status s = skeleton.Validate(); !s.ok()) return s;
  return BindJoints(skeleton, profile, joints);
}

absl::StatusOr<RigBinding> DetectRig(const Skeleton& skeleton) {
  if (absl::Status s = skeleton.Validate(); !s.ok()) return s;
  absl::Status closest;
  int closest_missing = std::numeric_limits<int>::max();
  for (const RigProfile& profile : Builtins()) {
    int missing = 0;
    absl::StatusOr<RigBinding> binding =
        BindProfile(skeleton, profile, &missing);
    // The model's own rig is run as it is only whole (the representation
    // reads every joint by name): the dataset's rig with a toe missing or
    // renamed is left to the automatic mapping.
    if (binding.ok() && profile.name == BandaiProfile().name) {
      for (int k = 0; k < kModelJoints; ++k) {
        // Without legs at all it is retargeted as an upper-body rig.
        if (binding->joint[k] < 0 &&
            !(binding->legless() && ModelJointIsLeg(k))) {
          binding = absl::NotFoundError(
              absl::StrCat("skeleton matches rig profile '", profile.name,
                           "' except for joint ", ModelNames()[k]));
          missing = 1;
          break;
        }
      }
    }
    if (binding.ok()) return binding;
    if (missing < closest_missing) {
      closest = binding.status();
      closest_missing = missing;
    }
  }
  // None fits by its names: the humanoid found by its shape and names.
  const RigAutoMap automatic = AutoMapRig(skeleton);
  if (automatic.ok()) {
    absl::StatusOr<RigBinding> binding =
        RigBinding::FromJoints(skeleton, kAutoRigProfile, automatic.joint);
    if (binding.ok()) {
      binding->confidence = automatic.confidence_overall;
      return binding;
    }
  }
  // NotFound, or the closest profile's InvalidArgument when its names all
  // matched but the hierarchy did not (a limb that is not below its parent).
  return absl::Status(
      closest.code(),
      absl::StrCat(
          "no built-in rig profile fits the skeleton (tried ", BuiltinNames(),
          "; the closest: ", closest.message(),
          ") and the automatic mapping is not sure enough (confidence ",
          absl::StrFormat("%.1f", automatic.confidence_overall), ", at least ",
          absl::StrFormat("%.1f", kMinRigMapConfidence),
          " needed): ", absl::StrJoin(automatic.problems, "; "),
          ". Map the rig with a profile of your own: save this, fix the joints "
          "named above, and pass it as --rig FILE.json (or the JSON text "
          "itself): ",
          RigProfileJson(skeleton, automatic.joint, "my-rig",
                         /*pretty=*/false)));
}

}  // namespace gestyle::motion
