// Posing the model skeleton in a rig's rest pose (rig_fit.h).
#include "rig_fit.h"

#include <cmath>
#include <optional>
#include <string>
#include <string_view>

#include "Eigen/SVD"
#include "absl/container/inlined_vector.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/types/span.h"
#include "gestyle/motion/reference_skeleton.h"

namespace gestyle::motion::rig_fit {
namespace {

using Quat = Eigen::Quaterniond;
using Vec3 = Eigen::Vector3d;

// The rotation R minimising sum |R u_i - d_i|^2 (Kabsch), or nullopt when
// the directions do not fix it (all parallel).
std::optional<Quat> BestRotation(absl::Span<const Vec3> from,
                                 absl::Span<const Vec3> to) {
  Eigen::Matrix3d b = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < from.size(); ++i) b += to[i] * from[i].transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      b, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Vec3 s = svd.singularValues();
  if (s(0) <= 0 || s(1) < 1e-3 * s(0)) return std::nullopt;
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0
                                                                          : 1.0;
  return Quat(svd.matrixU() * d * svd.matrixV().transpose()).normalized();
}

// The rest direction (rig world) a leaf rig joint points along: its End
// Site; else a child named like an end ("...End", "...Top", "..._end") or,
// for a hand, the middle finger; else its only child; else the mean of its
// children. Nullopt when it has none.
std::optional<Vec3> LeafDirection(const Skeleton& rig, int joint,
                                  const std::vector<Vec3>& rest) {
  if (const auto& end = rig.joint(joint).end_site;
      end.has_value() && end->norm() > 1e-9) {
    return *end;
  }
  Vec3 sum = Vec3::Zero();
  int children = 0;
  std::optional<Vec3> named;
  for (int c = joint + 1; c < rig.num_joints(); ++c) {
    if (rig.parent(c) != joint) continue;
    const Vec3 d = rest[c] - rest[joint];
    sum += d.normalized();
    ++children;
    const std::string name = absl::AsciiStrToLower(rig.joint(c).name);
    if (!named.has_value() &&
        (absl::StrContains(name, "end") || absl::StrContains(name, "top") ||
         absl::StrContains(name, "middle") || absl::StrContains(name, "mid"))) {
      named = d;
    }
  }
  if (named.has_value()) return named;
  if (children == 0 || sum.norm() < 1e-9) return std::nullopt;
  return sum;
}

// The upper arms and thighs: their child (elbow, knee) bends about one axis.
bool IsAboveHinge(int model_joint) {
  const std::string_view name = ModelJointNames()[model_joint];
  return name == "UpperArm_L" || name == "UpperArm_R" || name == "UpperLeg_L" ||
         name == "UpperLeg_R";
}

// A bone out of a model joint: its direction in the joint's frame and the
// rig's in the model's world.
struct Bone {
  Vec3 local;
  Vec3 target;
};
using Bones = absl::InlinedVector<Bone, 3>;

// Where the rig's bone out of the leaf playing `model_joint` points, in the
// model's world (LeafDirection).
std::optional<Vec3> RigLeaf(const RestFit& fit, int model_joint) {
  std::optional<Vec3> d =
      LeafDirection(fit.rig, fit.binding.joint[model_joint], fit.rig_rest);
  if (!d.has_value()) return std::nullopt;
  return Vec3(fit.world * *d);
}

// Where the model's bone out of a leaf of the rig points: its End Site,
// or the child the rig lacks (a Poser foot has no toes).
std::optional<Vec3> ModelLeaf(const RestFit& fit, int model_joint) {
  for (int c = model_joint + 1; c < kModelJoints; ++c) {
    if (ModelJointParent(c) == model_joint && fit.binding.joint[c] < 0) {
      return fit.ModelOffset(c);
    }
  }
  const auto& end = fit.model.joint(fit.proxy_joint[model_joint]).end_site;
  if (!end.has_value() || end->norm() < 1e-9) return std::nullopt;
  return *end;
}

// The bones out of model joint k.
Bones BonesOf(const RestFit& fit, int k) {
  const RigBinding& binding = fit.binding;
  Bones bones;
  if (k == kHips && binding.legless()) {
    // No legs to fix the hips' turn about the spine: the line across the
    // shoulders (upper arm to upper arm) does, as it lies in the
    // reference pose.
    const Vec3 u = fit.ModelOffset(kSpine);
    const Vec3 d = fit.ModelWorld(binding.joint[kSpine]) -
                   fit.ModelWorld(binding.joint[kHips]);
    const Vec3 across =
        fit.reference_position[kUpperArmR] - fit.reference_position[kUpperArmL];
    const Vec3 rig_across = fit.ModelWorld(binding.joint[kUpperArmR]) -
                            fit.ModelWorld(binding.joint[kUpperArmL]);
    if (u.norm() > 1e-9 && d.norm() > 1e-9) {
      bones.push_back({u.normalized(), d.normalized()});
    }
    if (across.norm() > 1e-9 && rig_across.norm() > 1e-9) {
      bones.push_back({across.normalized(), rig_across.normalized()});
    }
    return bones;
  }
  bool has_child = false;
  for (int c = k + 1; c < kModelJoints; ++c) {
    if (ModelJointParent(c) != k || binding.joint[c] < 0) continue;
    has_child = true;
    const Vec3 u = fit.ModelOffset(c);
    const Vec3 d =
        fit.ModelWorld(binding.joint[c]) - fit.ModelWorld(binding.joint[k]);
    if (u.norm() < 1e-9 || d.norm() < 1e-9) continue;
    bones.push_back({u.normalized(), d.normalized()});
  }
  if (!has_child) {
    const std::optional<Vec3> u = ModelLeaf(fit, k);
    const std::optional<Vec3> d = RigLeaf(fit, k);
    if (u.has_value() && d.has_value() && d->norm() > 1e-9) {
      bones.push_back({u->normalized(), d->normalized()});
    }
  }
  return bones;
}

// Model joint k with one bone: from `start` (its reference rotation under
// its posed parent) turned to lay the bone onto the rig's, then twisted
// about it to line up the next bones.
Quat TurnOntoBone(const RestFit& fit, int k, const Quat& start,
                  const Bones& bones) {
  const Vec3 axis = bones[0].target;
  Quat turned = Quat::FromTwoVectors(start * bones[0].local, axis) * start;
  // The next bones: from the one child (at its reference rotation, in
  // k's frame) to its children or its End Site.
  Bones next;
  int child = -1;
  for (int c = k + 1; c < kModelJoints; ++c) {
    if (ModelJointParent(c) == k && fit.binding.joint[c] >= 0) child = c;
  }
  // Only where the next joint is a hinge (the elbow, the knee) does its
  // bend tell the twist: at a ball joint (shoulder, hip, wrist, ankle)
  // the next bone may point anywhere.
  if (child >= 0 && IsAboveHinge(k)) {
    const Quat& q_child = ReferenceOf(fit.reference, child);
    for (const Bone& b : BonesOf(fit, child)) {
      // BonesOf(child) holds the child's bones in its own frame.
      next.push_back({q_child * b.local, b.target});
    }
  }
  double sin_sum = 0;
  double cos_sum = 0;
  for (const Bone& b : next) {
    Vec3 m = turned * b.local;
    Vec3 t = b.target;
    m -= m.dot(axis) * axis;
    t -= t.dot(axis) * axis;
    sin_sum += axis.dot(m.cross(t));
    cos_sum += m.dot(t);
  }
  // For unit bones the sum's length is the product of the two bends'
  // sines: below 0.05 (bends of about 13 degrees) the twist is noise.
  if (std::hypot(sin_sum, cos_sum) > 0.01) {
    turned =
        Quat(Eigen::AngleAxisd(std::atan2(sin_sum, cos_sum), axis)) * turned;
  }
  return turned.normalized();
}

}  // namespace

const Quat& ReferenceOf(const ReferencePose& reference, int model_joint) {
  return model_joint < kUpperJoints
             ? reference.upper[model_joint]
             : reference.lower[model_joint - kUpperJoints];
}

std::array<Quat, kModelJoints> PoseAtRest(const RestFit& fit,
                                          bool model_rest_pose) {
  std::array<Quat, kModelJoints> posed;
  for (int k = 0; k < kModelJoints; ++k) {
    const int parent = ModelJointParent(k);
    const Quat start = (parent < 0 ? Quat::Identity() : posed[parent]) *
                       ReferenceOf(fit.reference, k);
    posed[k] = start;
    if (fit.binding.joint[k] < 0) continue;
    if (model_rest_pose) {
      // The rig's rest pose is the model's zero pose (turned into the rig's
      // world): every joint's global rotation in it is the identity, and
      // A = W^-1 takes the rig's joint frames to the model's.
      posed[k] = Quat::Identity();
      continue;
    }
    const Bones bones = BonesOf(fit, k);
    if (bones.size() >= 2) {
      absl::InlinedVector<Vec3, 3> from;
      absl::InlinedVector<Vec3, 3> to;
      for (const Bone& b : bones) {
        from.push_back(b.local);
        to.push_back(b.target);
      }
      if (std::optional<Quat> best = BestRotation(from, to)) {
        posed[k] = *best;
        continue;
      }
    }
    if (bones.empty()) continue;
    posed[k] = TurnOntoBone(fit, k, start, bones);
  }
  return posed;
}

}  // namespace gestyle::motion::rig_fit
