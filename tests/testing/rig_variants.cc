#include "testing/rig_variants.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <utility>

#include "gestyle/motion/kinematics.h"

namespace gestyle::testing {
namespace {

using Quat = Eigen::Quaterniond;
using Vec3 = Eigen::Vector3d;

// What each variant joint is made from.
struct Source {
  int original = -1;      // a joint of the original
  int finger = -1;        // else finger index (0..2) under hand `hand`
  int hand = -1;          // original hand joint, for fingers
  bool midpoint = false;  // else the Spine1 between Spine and Chest
};

// A finger's rest offset in its hand's frame at frame 0 (the hand's bone
// runs along +-X in the dataset), and its animated local rotation.
Vec3 FingerOffset(int finger, double side) {
  switch (finger) {
    case 0:
      return Vec3(side * 8.0, 0.0, 1.5);  // index 1, from the hand
    case 1:
      return Vec3(side * 3.0, 0.0, 0.0);  // index 2, from index 1
    case 2:
      return Vec3(side * 8.5, 0.0, 0.0);  // middle 1, along the hand
    default:
      return Vec3(side * 3.0, -1.0, 3.0);  // thumb, from the hand
  }
}
Quat FingerRotation(int finger, int frame) {
  const double angle = 0.4 * std::sin(0.05 * frame + finger);
  return Quat(Eigen::AngleAxisd(angle, Vec3(0.2, 0.3, 1.0).normalized()));
}

}  // namespace

const std::map<std::string, std::string>& MixamoNames() {
  static const auto* names = new std::map<std::string, std::string>{
      {"Hips", "Hips"},           {"Spine", "Spine"},
      {"Chest", "Spine2"},        {"Neck", "Neck"},
      {"Head", "Head"},           {"Shoulder_L", "LeftShoulder"},
      {"UpperArm_L", "LeftArm"},  {"LowerArm_L", "LeftForeArm"},
      {"Hand_L", "LeftHand"},     {"Shoulder_R", "RightShoulder"},
      {"UpperArm_R", "RightArm"}, {"LowerArm_R", "RightForeArm"},
      {"Hand_R", "RightHand"},    {"UpperLeg_L", "LeftUpLeg"},
      {"LowerLeg_L", "LeftLeg"},  {"Foot_L", "LeftFoot"},
      {"Toes_L", "LeftToeBase"},  {"UpperLeg_R", "RightUpLeg"},
      {"LowerLeg_R", "RightLeg"}, {"Foot_R", "RightFoot"},
      {"Toes_R", "RightToeBase"},
  };
  return *names;
}

motion::Motion WithoutSubtrees(const motion::Motion& m,
                               const std::vector<std::string>& roots) {
  const int n = m.num_joints();
  std::vector<int> new_index(n, -1);
  std::vector<motion::Joint> joints;
  for (int j = 0; j < n; ++j) {
    const motion::Joint& joint = m.skeleton.joint(j);
    const bool root =
        std::find(roots.begin(), roots.end(), joint.name) != roots.end();
    if (root || (joint.parent >= 0 && new_index[joint.parent] < 0)) continue;
    new_index[j] = static_cast<int>(joints.size());
    motion::Joint kept = joint;
    if (kept.parent >= 0) kept.parent = new_index[kept.parent];
    joints.push_back(std::move(kept));
  }
  motion::Motion out;
  out.skeleton = motion::Skeleton(std::move(joints));
  out.fps = m.fps;
  out.Resize(m.num_frames);
  for (int f = 0; f < m.num_frames; ++f) {
    for (int j = 0; j < n; ++j) {
      if (new_index[j] < 0) continue;
      out.rotation(f, new_index[j]) = m.rotation(f, j);
      out.translation(f, new_index[j]) = m.translation(f, j);
    }
  }
  return out;
}

motion::Motion RenamedToMixamo(const motion::Motion& bandai) {
  std::vector<motion::Joint> joints = bandai.skeleton.joints();
  for (motion::Joint& j : joints) {
    auto it = MixamoNames().find(j.name);
    if (it != MixamoNames().end()) j.name = "mixamorig:" + it->second;
  }
  motion::Motion renamed = bandai;
  renamed.skeleton = motion::Skeleton(std::move(joints));
  return renamed;
}

RigVariant MakeRigVariant(const motion::Motion& bandai,
                          const RigVariantOptions& options) {
  const motion::Skeleton& s = bandai.skeleton;
  const int n = s.num_joints();
  const int frames = bandai.num_frames;
  RigVariant v;
  if (options.metres_z_up) {
    // Y up -> Z up: +90 degrees about X.
    v.world_rotation = Quat(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitX()));
    v.world_scale = 0.01;
  }
  const Quat& w = v.world_rotation;

  // Original globals and positions at every frame.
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

  // The variant hierarchy, depth-first.
  std::vector<motion::Joint> joints;
  std::vector<Source> sources;
  v.joint_of_original.assign(n, -1);
  const int spine = s.Find("Spine").value_or(-1);
  const int chest = s.Find("Chest").value_or(-1);
  int spine1 = -1;
  for (int j = 0; j < n; ++j) {
    const std::string& name = s.joint(j).name;
    auto it = MixamoNames().find(name);
    if (it == MixamoNames().end()) continue;  // joint_Root
    if (options.drop_toes && (name == "Toes_L" || name == "Toes_R")) continue;
    motion::Joint joint;
    joint.name = options.prefix + it->second;
    const int p = s.parent(j);
    joint.parent = j == chest ? spine1 : (p >= 0 ? v.joint_of_original[p] : -1);
    joint.channels.has_position = joint.parent < 0;
    joint.channels.rotation_order = {motion::Axis::kX, motion::Axis::kY,
                                     motion::Axis::kZ};
    if (s.joint(j).end_site.has_value()) {
      joint.end_site =
          v.world_scale * (w * (glob(0, j) * *s.joint(j).end_site));
    }
    if (options.drop_toes && (name == "Foot_L" || name == "Foot_R")) {
      const int toes = *s.Find(name == "Foot_L" ? "Toes_L" : "Toes_R");
      joint.end_site = v.world_scale * (w * (pos(0, toes) - pos(0, j)));
    }
    v.joint_of_original[j] = static_cast<int>(joints.size());
    joints.push_back(joint);
    sources.push_back({.original = j});
    if (j == spine) {
      motion::Joint mid;
      mid.name = options.prefix + "Spine1";
      mid.parent = v.joint_of_original[j];
      mid.channels = joint.channels;
      spine1 = static_cast<int>(joints.size());
      joints.push_back(mid);
      sources.push_back({.midpoint = true});
    }
    if (name == "Hand_L" || name == "Hand_R") {
      const std::string side = name == "Hand_L" ? "Left" : "Right";
      const int hand = v.joint_of_original[j];
      const char* finger_names[] = {"HandIndex1", "HandIndex2", "HandMiddle1",
                                    "HandThumb1"};
      for (int finger = 0; finger < 4; ++finger) {
        motion::Joint fj;
        fj.name = options.prefix + side + finger_names[finger];
        fj.parent = finger == 1 ? static_cast<int>(joints.size()) - 1 : hand;
        fj.channels = joint.channels;
        v.fingers.push_back(static_cast<int>(joints.size()));
        joints.push_back(fj);
        sources.push_back({.finger = finger, .hand = j});
      }
    }
  }
  const int m = static_cast<int>(joints.size());

  // Frame 0's positions are the rest pose; globals relative to frame 0.
  auto side_of = [&](int hand) {
    return s.joint(hand).name == "Hand_L" ? 1.0 : -1.0;
  };
  std::vector<Vec3> rest(m);
  for (int i = 0; i < m; ++i) {
    const Source& src = sources[i];
    if (src.original >= 0) {
      rest[i] = pos(0, src.original);
    } else if (src.midpoint) {
      rest[i] = 0.5 * (pos(0, spine) + pos(0, chest));
    } else {
      rest[i] = rest[joints[i].parent] +
                glob(0, src.hand) * FingerOffset(src.finger, side_of(src.hand));
    }
  }
  for (int i = 0; i < m; ++i) {
    const int p = joints[i].parent;
    joints[i].offset =
        v.world_scale * (w * (p < 0 ? Vec3::Zero() : Vec3(rest[i] - rest[p])));
    if (sources[i].finger == 1) {
      joints[i].end_site =
          v.world_scale *
          (w * (glob(0, sources[i].hand) * FingerOffset(1, 1.0)));
    }
  }
  v.motion.skeleton = motion::Skeleton(std::move(joints));
  v.motion.fps = bandai.fps;
  v.motion.Resize(frames);

  std::vector<Quat> variant_global(m);
  for (int f = 0; f < frames; ++f) {
    for (int i = 0; i < m; ++i) {
      const Source& src = sources[i];
      const int p = v.motion.skeleton.parent(i);
      if (src.original >= 0) {
        variant_global[i] = w * glob(f, src.original) *
                            glob(0, src.original).conjugate() * w.conjugate();
      } else if (src.midpoint) {
        variant_global[i] = variant_global[p];
      } else {
        // The same turn in the variant's world as in the original's.
        variant_global[i] = variant_global[p] * w *
                            FingerRotation(src.finger, f) * w.conjugate();
      }
      v.motion.rotation(f, i) =
          (p < 0 ? variant_global[i]
                 : variant_global[p].conjugate() * variant_global[i])
              .normalized();
    }
    v.motion.translation(f, 0) =
        v.world_scale * (w * pos(f, sources[0].original));
  }
  return v;
}

std::vector<Vec3> PositionsInOriginalWorld(const RigVariant& variant,
                                           const motion::Motion& motion) {
  std::vector<Vec3> out = motion::GlobalPositions(motion);
  const Quat back = variant.world_rotation.conjugate();
  for (Vec3& p : out) p = back * p / variant.world_scale;
  return out;
}

}  // namespace gestyle::testing
