#include "rig_names.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <initializer_list>
#include <string>
#include <string_view>
#include <vector>

namespace gestyle::motion {
namespace {

bool IsDigit(char c) { return std::isdigit(static_cast<unsigned char>(c)); }
bool IsUpper(char c) { return std::isupper(static_cast<unsigned char>(c)); }
bool IsLower(char c) { return std::islower(static_cast<unsigned char>(c)); }

// A name's words: after the last namespace separator (':' or '|'), split
// at non-alphanumerics, camel case ("LeftUpLeg", "lShldrBend", "LHipJoint")
// and letter/digit changes ("Spine1", "spine_01"); lower case.
std::vector<std::string> Words(std::string_view name) {
  const size_t cut = name.find_last_of(":|");
  if (cut != std::string_view::npos) name = name.substr(cut + 1);
  std::vector<std::string> out;
  std::string cur;
  auto flush = [&] {
    if (cur.empty()) return;
    for (char& c : cur) c = static_cast<char>(std::tolower(c));
    out.push_back(std::move(cur));
    cur.clear();
  };
  for (size_t i = 0; i < name.size(); ++i) {
    const char c = name[i];
    if (!std::isalnum(static_cast<unsigned char>(c))) {
      flush();
      continue;
    }
    if (!cur.empty()) {
      const char p = cur.back();
      const bool digits = IsDigit(p) != IsDigit(c);
      const bool camel = IsLower(p) && IsUpper(c);
      const bool acronym_end = IsUpper(p) && IsUpper(c) &&
                               i + 1 < name.size() && IsLower(name[i + 1]);
      if (digits || camel || acronym_end) flush();
    }
    cur.push_back(c);
  }
  flush();
  return out;
}

struct StemRole {
  std::string_view stem;
  int role;
  double score;
};

// Whole-stem synonyms. "shoulder" is both the collar (Mixamo, Unity, VRM,
// HumanIK) and the upper arm (Biovision, SMPL); "hip" is the hips when it
// has no side, else the thigh (Biovision, SMPL); "foot" after an "ankle" is
// SMPL's toe.
constexpr StemRole kStems[] = {
    {"hips", kRHips, 1},
    {"pelvis", kRHips, 1},
    {"root", kRHips, 0.3},
    {"cog", kRHips, 0.5},
    {"spine", kRTorso, 1},
    {"abdomen", kRTorso, 1},
    {"abdomenlower", kRTorso, 1},
    {"abdomenupper", kRTorso, 1},
    {"lowerback", kRTorso, 1},
    {"back", kRTorso, 0.8},
    {"torso", kRTorso, 0.8},
    {"waist", kRTorso, 1},
    {"chest", kRTorso, 1},
    {"chestlower", kRTorso, 1},
    {"chestupper", kRTorso, 1},
    {"upperchest", kRTorso, 1},
    {"thorax", kRTorso, 1},
    {"upperspine", kRTorso, 1},
    {"lowerspine", kRTorso, 1},
    {"spineupper", kRTorso, 1},
    {"spinelower", kRTorso, 1},
    {"neck", kRNeck, 1},
    {"necklower", kRNeck, 1},
    {"neckupper", kRNeck, 1},
    {"necktwist", kRNeck, 1},  // Character Creator's neck joints
    {"head", kRHead, 1},
    {"collar", kRCollar, 1},
    {"clavicle", kRCollar, 1},
    {"clav", kRCollar, 1},
    {"collarbone", kRCollar, 1},
    {"shoulder", kRCollar, 0.8},
    {"shoulder", kRUpperArm, 0.6},
    {"scap", kRCollar, 0.6},
    {"scapula", kRCollar, 0.6},
    {"upperarm", kRUpperArm, 1},
    {"arm", kRUpperArm, 1},
    {"uparm", kRUpperArm, 1},
    {"armupper", kRUpperArm, 1},
    {"shldr", kRUpperArm, 1},
    {"shldrbend", kRUpperArm, 1},
    {"humerus", kRUpperArm, 1},
    {"forearm", kRForeArm, 1},
    {"forearmbend", kRForeArm, 1},
    {"lowerarm", kRForeArm, 1},
    {"armlower", kRForeArm, 1},
    {"loarm", kRForeArm, 1},
    {"lowarm", kRForeArm, 1},
    {"elbow", kRForeArm, 1},
    {"hand", kRHand, 1},
    {"wrist", kRHand, 1},
    {"thigh", kRThigh, 1},
    {"thighbend", kRThigh, 1},
    {"upleg", kRThigh, 1},
    {"upperleg", kRThigh, 1},
    {"legupper", kRThigh, 1},
    {"femur", kRThigh, 1},
    {"hipjoint", kRThigh, 0.5},
    {"shin", kRShin, 1},
    {"shinbend", kRShin, 1},
    {"calf", kRShin, 1},
    {"knee", kRShin, 1},
    {"leg", kRShin, 1},
    {"lowerleg", kRShin, 1},
    {"leglower", kRShin, 1},
    {"loleg", kRShin, 1},
    {"lowleg", kRShin, 1},
    {"tibia", kRShin, 1},
    {"foot", kRFoot, 1},
    {"foot", kRToe, 0.3},
    {"ankle", kRFoot, 1},
    {"metatarsals", kRFoot, 0.4},
    {"metatarsals", kRToe, 0.4},
    {"forefoot", kRFoot, 0.5},
    {"forefoot", kRToe, 0.6},
    {"toe", kRToe, 1},
    {"toes", kRToe, 1},
    {"toebase", kRToe, 1},
    {"ball", kRToe, 1},
};

// Keywords inside a longer stem ("leftupperarmjnt"), at 0.8; the first that
// matches counts (longer keywords first).
constexpr StemRole kKeywords[] = {
    {"clavicle", kRCollar, 0.8},   {"collar", kRCollar, 0.8},
    {"forearm", kRForeArm, 0.8},   {"lowerarm", kRForeArm, 0.8},
    {"upperarm", kRUpperArm, 0.8}, {"elbow", kRForeArm, 0.8},
    {"wrist", kRHand, 0.8},        {"hand", kRHand, 0.8},
    {"thigh", kRThigh, 0.8},       {"upperleg", kRThigh, 0.8},
    {"upleg", kRThigh, 0.8},       {"lowerleg", kRShin, 0.8},
    {"calf", kRShin, 0.8},         {"shin", kRShin, 0.8},
    {"knee", kRShin, 0.8},         {"ankle", kRFoot, 0.8},
    {"toe", kRToe, 0.8},           {"foot", kRFoot, 0.8},
    {"spine", kRTorso, 0.8},       {"chest", kRTorso, 0.8},
    {"abdomen", kRTorso, 0.8},     {"pelvis", kRHips, 0.8},
    {"hips", kRHips, 0.8},         {"neck", kRNeck, 0.8},
    {"head", kRHead, 0.8},         {"shoulder", kRCollar, 0.6},
};

bool KnownStem(std::string_view stem) {
  for (const StemRole& s : kStems) {
    if (s.stem == stem) return true;
  }
  return false;
}

bool In(std::string_view word, std::initializer_list<std::string_view> set) {
  return std::find(set.begin(), set.end(), word) != set.end();
}

// The words of a joint name without the prefixes and suffixes rigs add
// around the name proper.
std::vector<std::string> NameWords(std::string_view name) {
  std::vector<std::string> words = Words(name);
  // Prefixes: Rigify's DEF-, GENEA's b_ and p_, VRoid's J_Bip_C_, 3ds Max's
  // Bip01, Character Creator's CC_Base_, a Mixamo prefix that lost its ':'.
  size_t first = 0;
  while (first < words.size() &&
         (In(words[first],
             {"def",    "org",   "b",    "p",         "j",    "bip",
              "biped",  "valve", "c",    "cc",        "base", "mixamorig",
              "mixamo", "sk",    "skel", "jnt",       "jt",   "bn",
              "bone",   "bones", "rig",  "character", "char", "armature"}) ||
          (first > 0 && IsDigit(words[first][0])))) {
    ++first;
  }
  words.erase(words.begin(), words.begin() + static_cast<long>(first));
  while (!words.empty() && In(words.back(), {"jnt", "jt", "bn", "bind"})) {
    words.pop_back();
  }
  return words;
}

// The side of `words` into `info` (and the stem, of the words without it
// that are not numbers); the words without the side words, glued side
// words cut off.
std::vector<std::string> ReadSide(const std::vector<std::string>& words,
                                  NameInfo* info) {
  // The side: a word of its own, else glued to the first or last word.
  std::vector<std::string> rest;
  for (const std::string& w : words) {
    const int side = In(w, {"l", "left", "lf", "lft"})    ? 1
                     : In(w, {"r", "right", "rt", "rgt"}) ? -1
                                                          : 0;
    if (side != 0) {
      if (info->side == 0) info->side = side;
      continue;
    }
    rest.push_back(w);
  }
  if (info->side == 0 && !rest.empty()) {
    std::string& front = rest.front();
    std::string& back = rest.back();
    for (const auto& [word, side] :
         {std::pair<std::string_view, int>{"left", 1}, {"right", -1}}) {
      if (info->side != 0) break;
      if (front.size() > word.size() &&
          front.compare(0, word.size(), word) == 0) {
        front = front.substr(word.size());
        info->side = side;
      } else if (back.size() > word.size() &&
                 back.compare(back.size() - word.size(), word.size(), word) ==
                     0) {
        back = back.substr(0, back.size() - word.size());
        info->side = side;
      }
    }
    if (info->side == 0 && front.size() >= 3 &&
        (front[0] == 'l' || front[0] == 'r') && KnownStem(front.substr(1))) {
      info->side = front[0] == 'l' ? 1 : -1;
      front = front.substr(1);
    }
  }
  for (const std::string& w : rest) {
    if (!IsDigit(w[0])) info->stem += w;
  }
  return rest;
}

// What kind of joint `rest` (the name's words without the side) names: the
// body, an end, a twist, a helper, a finger, the face or other.
void ReadKind(const std::vector<std::string>& rest, NameInfo* info) {
  // The kind, by any word.
  auto set_kind = [&](NameKind kind, const std::string& word) {
    if (info->kind == NameKind::kBody) {
      info->kind = kind;
      info->kind_word = word;
    }
  };
  bool toe_word = false;
  for (const std::string& w : rest) toe_word |= w == "toe" || w == "toes";
  for (const std::string& w : rest) {
    if (In(w, {"end", "nub", "tip", "top", "site", "effector", "endsite"})) {
      set_kind(NameKind::kEnd, w);
    } else if (In(w, {"twist", "roll"})) {
      set_kind(NameKind::kTwist, w);
    } else if (In(w, {"helper", "hlp",    "aux",     "corrective", "corr",
                      "fix",    "ik",     "pole",    "target",     "tgt",
                      "ctrl",   "ctl",    "control", "mch",        "null",
                      "dummy",  "socket", "attach",  "attachment", "prop",
                      "weapon", "gun",    "camera",  "cam",        "locator",
                      "driver", "jiggle", "physics", "phys",       "dyn",
                      "sim",    "aim"})) {
      set_kind(NameKind::kHelper, w);
    } else if (In(w, {"thumb", "index", "middle", "ring", "pinky", "pinkie",
                      "little", "finger", "fingers", "digit", "metacarpal",
                      "carpal", "carpals"})) {
      set_kind(NameKind::kFinger, w);
    } else if (In(w, {"eye",   "eyes",     "eyeball", "jaw", "tongue", "teeth",
                      "tooth", "brow",     "eyebrow", "lid", "eyelid", "lip",
                      "lips",  "cheek",    "nose",    "ear", "mouth",  "face",
                      "chin",  "forehead", "temple"})) {
      set_kind(NameKind::kFace, w);
    } else if (In(w, {"breast", "belly", "butt", "buttock", "glute", "hair",
                      "tail", "skirt", "cloth", "cape", "heel", "pectoral"}) ||
               (toe_word && In(w, {"big", "small", "second", "third", "fourth",
                                   "fifth"}))) {
      set_kind(NameKind::kOther, w);
    }
  }
  // "headend", "toe_baseend": an end glued on (not Daz's "...Bend").
  if (info->kind == NameKind::kBody && !rest.empty()) {
    const std::string& last = rest.back();
    auto ends_with = [&](std::string_view tail) {
      return last.size() >= tail.size() &&
             last.compare(last.size() - tail.size(), tail.size(), tail) == 0;
    };
    if (last.size() > 3 && ends_with("end") && !ends_with("bend")) {
      set_kind(NameKind::kEnd, "end");
    }
  }
  // Character Creator's NeckTwist01 and 02 are its neck.
  if (info->kind == NameKind::kTwist && info->stem.rfind("neck", 0) == 0) {
    info->kind = NameKind::kBody;
    info->kind_word.clear();
  }
}

// The roles `info`'s stem can play with their scores, and the best of them.
void ReadRoles(NameInfo* info) {
  // What the stem says.
  for (const StemRole& s : kStems) {
    if (s.stem != info->stem) continue;
    if (info->stem == "pelvis") continue;  // below: only without a side
    info->role[s.role] = std::max(info->role[s.role], s.score);
  }
  if (info->stem == "hip") {
    info->role[info->side == 0 ? kRHips : kRThigh] = info->side == 0 ? 1 : 0.8;
  } else if (info->stem == "pelvis" && info->side == 0) {
    info->role[kRHips] = 1;
  }
  bool any = false;
  for (double r : info->role) any |= r > 0;
  if (!any && info->stem.size() > 3) {
    for (const StemRole& s : kKeywords) {
      if (info->stem.find(s.stem) != std::string::npos) {
        info->role[s.role] = s.score;
        break;
      }
    }
  }
  for (int r = 0; r < kRoles; ++r) {
    if (info->role[r] > info->best) {
      info->best = info->role[r];
      info->best_role = r;
    }
  }
}

}  // namespace

const char* RoleWord(int role) {
  static constexpr const char* kWords[kRoles] = {
      "hips",    "spine", "neck",  "head", "collar", "upper arm",
      "forearm", "hand",  "thigh", "shin", "foot",   "toe"};
  return role >= 0 && role < kRoles ? kWords[role] : "?";
}

NameInfo ReadName(std::string_view name) {
  NameInfo info;
  const std::vector<std::string> rest = ReadSide(NameWords(name), &info);
  ReadKind(rest, &info);
  ReadRoles(&info);
  return info;
}

}  // namespace gestyle::motion
