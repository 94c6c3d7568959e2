#include "train/mirror.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace gestyle::train {
namespace {

std::optional<std::string> SwappedSide(const std::string& name) {
  if (absl::EndsWith(name, "_L")) {
    return name.substr(0, name.size() - 2) + "_R";
  }
  if (absl::EndsWith(name, "_R")) {
    return name.substr(0, name.size() - 2) + "_L";
  }
  return std::nullopt;
}

// The 24 signed permutation matrices of determinant -1 (the reflections and
// rotoreflections that map coordinate axes onto coordinate axes).
std::vector<Eigen::Matrix3d> AxisReflections() {
  std::vector<Eigen::Matrix3d> out;
  std::array<int, 3> perm = {0, 1, 2};
  do {
    for (int signs = 0; signs < 8; ++signs) {
      Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
      for (int r = 0; r < 3; ++r) {
        m(r, perm[r]) = (signs >> r) & 1 ? -1.0 : 1.0;
      }
      if (m.determinant() < 0.0) out.push_back(m);
    }
  } while (std::next_permutation(perm.begin(), perm.end()));
  return out;
}

bool CloseOffsets(const Eigen::Vector3d& expected,
                  const Eigen::Vector3d& actual) {
  return (expected - actual).norm() <= 0.01 * expected.norm() + 0.1;
}

}  // namespace

std::vector<Eigen::Quaterniond> MeanLocalRotations(
    absl::Span<const motion::Motion* const> motions) {
  if (motions.empty() || motions[0] == nullptr) return {};
  const int joints = motions[0]->num_joints();
  std::vector<Eigen::Vector4d> sum(joints, Eigen::Vector4d::Zero());
  std::vector<Eigen::Vector4d> first(joints, Eigen::Vector4d::Zero());
  bool have_first = false;
  for (const motion::Motion* m : motions) {
    if (m == nullptr || m->num_joints() != joints ||
        m->rotations.size() !=
            static_cast<size_t>(m->num_frames) * static_cast<size_t>(joints)) {
      continue;
    }
    for (int f = 0; f < m->num_frames; ++f) {
      for (int j = 0; j < joints; ++j) {
        const Eigen::Vector4d q = m->rotation(f, j).coeffs();
        if (!have_first) first[j] = q;
        sum[j] += q.dot(first[j]) < 0.0 ? -q : q;
      }
      have_first = true;
    }
  }
  std::vector<Eigen::Quaterniond> out(joints, Eigen::Quaterniond::Identity());
  for (int j = 0; j < joints; ++j) {
    const double norm = sum[j].norm();
    if (norm > 1e-12) out[j].coeffs() = sum[j] / norm;
  }
  return out;
}

namespace {

// Each joint's counterpart on the other side (itself without a side),
// refused unless every counterpart's parent is the parent's counterpart.
absl::StatusOr<std::vector<int>> Counterparts(
    const motion::Skeleton& skeleton) {
  const int n = skeleton.num_joints();
  std::vector<int> counterpart;
  counterpart.resize(n);
  for (int j = 0; j < n; ++j) {
    const std::string& name = skeleton.joint(j).name;
    const std::optional<std::string> other = SwappedSide(name);
    if (!other.has_value()) {
      counterpart[j] = j;
      continue;
    }
    const std::optional<int> k = skeleton.Find(*other);
    if (!k.has_value()) {
      return absl::FailedPreconditionError(
          absl::StrCat("mirror: joint ", name, " has no counterpart ", *other));
    }
    counterpart[j] = *k;
  }
  for (int j = 0; j < n; ++j) {
    const int c = counterpart[j];
    const int p = skeleton.parent(j);
    const int pc = skeleton.parent(c);
    if ((p < 0) != (pc < 0) || (p >= 0 && counterpart[p] != pc)) {
      return absl::FailedPreconditionError(absl::StrCat(
          "mirror: the parent of ", skeleton.joint(c).name,
          " is not the counterpart of the parent of ", skeleton.joint(j).name));
    }
  }
  return counterpart;
}

// Global rotations and positions of `pose` (offsets as translations).
void PoseGlobals(const motion::Skeleton& skeleton,
                 absl::Span<const Eigen::Quaterniond> pose,
                 std::vector<Eigen::Matrix3d>* global,
                 std::vector<Eigen::Vector3d>* position) {
  const int n = skeleton.num_joints();
  global->resize(n);
  position->resize(n);
  for (int j = 0; j < n; ++j) {
    const int p = skeleton.parent(j);
    const Eigen::Matrix3d local = pose[j].normalized().toRotationMatrix();
    if (p < 0) {
      (*global)[j] = local;
      (*position)[j] = skeleton.joint(j).offset;
    } else {
      (*global)[j] = (*global)[p] * local;
      (*position)[j] = (*position)[p] + (*global)[p] * skeleton.joint(j).offset;
    }
  }
}

// The world reflection across the pose's left/right plane: its lateral
// direction from the _L joints to their counterparts, world up +y.
absl::StatusOr<Eigen::Matrix3d> WorldMirror(
    const motion::Skeleton& skeleton, const std::vector<int>& counterpart,
    const std::vector<Eigen::Vector3d>& position) {
  const int n = skeleton.num_joints();
  Eigen::Vector3d lateral = Eigen::Vector3d::Zero();
  for (int j = 0; j < n; ++j) {
    if (absl::EndsWith(skeleton.joint(j).name, "_L")) {
      lateral += position[j] - position[counterpart[j]];
    }
  }
  lateral.y() = 0.0;  // world up is +y
  if (lateral.norm() < 1e-6) {
    return absl::FailedPreconditionError(
        "mirror: the pose has no lateral direction (no _L/_R joints apart)");
  }
  lateral.normalize();
  return Eigen::Matrix3d(Eigen::Matrix3d::Identity() -
                         2.0 * lateral * lateral.transpose());
}

}  // namespace

absl::StatusOr<Mirror> Mirror::Build(
    const motion::Skeleton& skeleton,
    absl::Span<const Eigen::Quaterniond> pose) {
  const int n = skeleton.num_joints();
  if (pose.size() != static_cast<size_t>(n) || n == 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "mirror: pose has ", pose.size(), " rotations for ", n, " joints"));
  }
  Mirror out;
  absl::StatusOr<std::vector<int>> counterpart = Counterparts(skeleton);
  if (!counterpart.ok()) return counterpart.status();
  out.counterpart_ = *std::move(counterpart);

  std::vector<Eigen::Matrix3d> global;
  std::vector<Eigen::Vector3d> position;
  PoseGlobals(skeleton, pose, &global, &position);
  absl::StatusOr<Eigen::Matrix3d> world =
      WorldMirror(skeleton, out.counterpart_, position);
  if (!world.ok()) return world.status();
  out.world_ = *world;

  // S_j: among the axis reflections that carry j's child offsets (and End
  // Site) onto its counterpart's, the parent's when it qualifies (a rig
  // keeps its left/right frame convention along a limb), else the nearest
  // to G_{j'}^-1 M G_j of the pose. S_{j'} = S_j^-1, and a joint that is its
  // own counterpart needs an involution (S = S^T), so that mirroring twice
  // is the identity.
  const std::vector<Eigen::Matrix3d> candidates = AxisReflections();
  out.frame_.assign(n, Eigen::Matrix3d::Zero());
  std::vector<bool> done(n, false);
  for (int j = 0; j < n; ++j) {
    if (done[j]) continue;
    const int c = out.counterpart_[j];
    const motion::Joint& joint = skeleton.joint(j);
    const motion::Joint& mirror = skeleton.joint(c);
    const Eigen::Matrix3d estimate =
        global[c].transpose() * out.world_ * global[j];
    if (joint.end_site.has_value() != mirror.end_site.has_value()) {
      return absl::FailedPreconditionError(
          absl::StrCat("mirror: only one of ", joint.name, " and ", mirror.name,
                       " has an End Site"));
    }
    auto fits = [&](const Eigen::Matrix3d& s) {
      if (c == j && !s.isApprox(s.transpose())) return false;
      if (joint.end_site.has_value() &&
          !CloseOffsets(*mirror.end_site, s * *joint.end_site)) {
        return false;
      }
      for (int k = j + 1; k < n; ++k) {
        if (skeleton.parent(k) == j &&
            !CloseOffsets(skeleton.joint(out.counterpart_[k]).offset,
                          s * skeleton.joint(k).offset)) {
          return false;
        }
      }
      return true;
    };
    const int parent = skeleton.parent(j);
    const Eigen::Matrix3d* best = nullptr;
    if (parent >= 0 && fits(out.frame_[parent])) {
      best = &out.frame_[parent];
    } else {
      double best_score = -1e9;
      for (const Eigen::Matrix3d& s : candidates) {
        const double score = (s.array() * estimate.array()).sum();
        if (fits(s) && score > best_score) {
          best = &s;
          best_score = score;
        }
      }
    }
    if (best == nullptr) {
      return absl::FailedPreconditionError(absl::StrCat(
          "mirror: no axis reflection carries the child offsets of ",
          joint.name, " onto those of ", mirror.name));
    }
    const Eigen::Matrix3d chosen = *best;
    out.frame_[j] = chosen;
    out.frame_[c] = chosen.transpose();
    done[j] = done[c] = true;
  }
  return out;
}

motion::Motion Mirror::Apply(const motion::Motion& motion) const {
  motion::Motion out = motion;
  const int n = motion.num_joints();
  for (int f = 0; f < motion.num_frames; ++f) {
    for (int j = 0; j < n; ++j) {
      const int c = counterpart_[j];
      const int p = motion.skeleton.parent(j);
      const Eigen::Matrix3d& s = p < 0 ? world_ : frame_[p];
      const Eigen::Matrix3d local =
          s * motion.rotation(f, j).toRotationMatrix() * frame_[j].transpose();
      out.rotation(f, c) = Eigen::Quaterniond(local).normalized();
      out.translation(f, c) = s * motion.translation(f, j);
    }
  }
  return out;
}

}  // namespace gestyle::train
