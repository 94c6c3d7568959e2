// The Bandai Namco Research Motion Dataset 1 skeleton as a BVH hierarchy
// (bone offsets of dataset-1_bye_normal_001.bvh, CC BY-NC 4.0): the default
// skeleton of streams that do not send their own.
#include "gestyle/motion/reference_skeleton.h"

#include <cstdio>
#include <cstdlib>
#include <string>

#include "absl/strings/str_cat.h"
#include "gestyle/motion/bvh.h"

namespace gestyle::motion {
namespace {

// One joint of the hierarchy, its offsets spelled as the dataset's file
// spells them so that the text is that file's hierarchy to the digit.
struct JointRow {
  const char* name;
  int parent;            // a row above; -1 for the root
  const char* offset;    // x y z, cm
  const char* end_site;  // the end site's offset, or nullptr
};

// Depth-first, as the file lists them.
constexpr JointRow kBandaiJoints[] = {
    {"joint_Root", -1, "0 0 0", nullptr},
    {"Hips", 0, "0.0408292 93.9915 0.0639531", nullptr},
    {"Spine", 1, "15.7357 0 0", nullptr},
    {"Chest", 2, "8.98455 -0.406207 0", nullptr},
    {"Neck", 3, "16.3773 0 0", nullptr},
    {"Head", 4, "6.45672 0 0", "10 0 0"},
    {"Shoulder_L", 3, "12.9942 -0.242716 4.98039", nullptr},
    {"UpperArm_L", 6, "5.34809 0 0", nullptr},
    {"LowerArm_L", 7, "24.3286 1.87007e-05 0", nullptr},
    {"Hand_L", 8, "22.2916 0 0", "5 0 0"},
    {"Shoulder_R", 3, "12.9945 -0.242716 -4.98039", nullptr},
    {"UpperArm_R", 10, "-5.34813 0 0", nullptr},
    {"LowerArm_R", 11, "-24.3289 0.000322201 0", nullptr},
    {"Hand_R", 12, "-22.2915 -0.000108084 0", "-5 0 0"},
    {"UpperLeg_L", 1, "-2.19248 -6.46944 0", nullptr},
    {"LowerLeg_L", 14, "39.0811 0 -1.23785e-05", nullptr},
    {"Foot_L", 15, "40.9854 0 -1.26872e-05", nullptr},
    {"Toes_L", 16, "11.7543 0 0", "5 0 0"},
    {"UpperLeg_R", 1, "-2.19251 6.46944 0", nullptr},
    {"LowerLeg_R", 18, "-39.0811 0 0", nullptr},
    {"Foot_R", 19, "-40.9854 0 0", nullptr},
    {"Toes_R", 20, "-11.7543 0 0", "-5 0 0"},
};
constexpr int kNumJoints = sizeof(kBandaiJoints) / sizeof(kBandaiJoints[0]);

// `joint` and its subtree at `depth`, two spaces a level, every joint with
// the file's six channels.
void AppendJoint(int joint, int depth, std::string& out) {
  const std::string pad(2 * depth, ' ');
  const JointRow& row = kBandaiJoints[joint];
  absl::StrAppend(&out, pad, row.parent < 0 ? "ROOT " : "JOINT ", row.name,
                  "\n", pad, "{\n", pad, "  OFFSET ", row.offset, "\n", pad,
                  "  CHANNELS 6 Xposition Yposition Zposition Zrotation "
                  "Xrotation Yrotation\n");
  for (int c = joint + 1; c < kNumJoints; ++c) {
    if (kBandaiJoints[c].parent == joint) AppendJoint(c, depth + 1, out);
  }
  if (row.end_site != nullptr) {
    absl::StrAppend(&out, pad, "  End Site\n", pad, "  {\n", pad, "    OFFSET ",
                    row.end_site, "\n", pad, "  }\n");
  }
  absl::StrAppend(&out, pad, "}\n");
}

}  // namespace

std::string_view BandaiHierarchyBvh() {
  static const std::string* const text = [] {
    auto* out = new std::string("HIERARCHY\n");
    AppendJoint(0, 0, *out);
    absl::StrAppend(out, "MOTION\nFrames: 0\nFrame Time: 0.0166667\n");
    return out;
  }();
  return *text;
}

const Skeleton& BandaiReferenceSkeleton() {
  static const Skeleton* const skeleton = [] {
    absl::StatusOr<Motion> m = ParseBvh(BandaiHierarchyBvh(), "<bandai>");
    // A compiled-in constant: failing to parse it is a build defect.
    if (!m.ok()) {
      std::fprintf(stderr, "BandaiReferenceSkeleton: %s\n",
                   std::string(m.status().message()).c_str());
      std::abort();
    }
    return new Skeleton(m->skeleton);
  }();
  return *skeleton;
}

}  // namespace gestyle::motion
