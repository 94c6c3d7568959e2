#include "gestyle/stylize/anchor.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <optional>
#include <string>

#include "absl/strings/str_cat.h"
#include "gestyle/enum_names.h"

namespace gestyle::stylize {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

// Twist about world up of G_hips q_ref_hips^-1, whose angle is the Hips yaw
// of the representation: the twist quaternion of motion::SplitSwingTwist
// about Y without its angle, which turning the Hips does not need (its atan2
// cost as much as the rest of the yaw step).
Quaterniond HipsTwist(const Quaterniond& g_hips,
                      const Quaterniond& hips_reference) {
  const Quaterniond h = g_hips * hips_reference.conjugate();
  const double norm = std::sqrt(h.w() * h.w() + h.y() * h.y());
  if (norm < 1e-12) return Quaterniond::Identity();
  const double sign = h.w() < 0.0 ? -1.0 : 1.0;  // SplitSwingTwist's hemisphere
  return Quaterniond(sign * h.w() / norm, 0.0, sign * h.y() / norm, 0.0);
}

// The world height (y) of G t: the second row of G's rotation matrix
// applied to t, without the rest of the rotated vector.
inline double RotatedHeight(const Quaterniond& g, const Vector3d& t) {
  const double x = g.x(), y = g.y(), z = g.z(), w = g.w();
  return 2.0 * (x * y + w * z) * t.x() + (1.0 - 2.0 * (x * x + z * z)) * t.y() +
         2.0 * (y * z - w * x) * t.z();
}

}  // namespace

constexpr EnumName<LowerBody> kLowerBodyNames[] = {
    {LowerBody::kEstimated, "estimated"}, {LowerBody::kContent, "content"}};

absl::StatusOr<LowerBody> ParseLowerBody(std::string_view name) {
  if (std::optional<LowerBody> v = ValueOf(kLowerBodyNames, name)) return *v;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown lower body '", std::string(name),
                   "'; expected estimated or content"));
}

std::string_view LowerBodyName(LowerBody lower_body) {
  return NameOf(kLowerBodyNames, lower_body, "estimated");
}

absl::Status ContentAnchor::CheckSkeleton(
    const motion::Skeleton& skeleton, const motion::ProfileBinding& binding) {
  for (int foot : binding.feet) {
    int k = foot;
    while (k >= 0 && k != binding.hips) k = skeleton.parent(k);
    if (k < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("foot joint \"", skeleton.joint(foot).name,
                       "\" does not descend from \"",
                       skeleton.joint(binding.hips).name, "\""));
    }
  }
  return absl::OkStatus();
}

ContentAnchor::ContentAnchor(const motion::Skeleton& skeleton,
                             const motion::ProfileBinding& binding,
                             const Quaterniond& hips_reference,
                             LowerBody lower_body)
    : skeleton_(&skeleton),
      hips_(binding.hips),
      hips_parent_(skeleton.parent(binding.hips)),
      hips_reference_(hips_reference),
      lower_body_(lower_body),
      legs_(binding.lower),
      profile_(static_cast<size_t>(skeleton.num_joints()), 0) {
  for (int j : binding.upper) profile_[static_cast<size_t>(j)] = 1;
  for (int j : binding.lower) profile_[static_cast<size_t>(j)] = 1;
  const size_t n = static_cast<size_t>(skeleton.num_joints());
  // The feet, the Hips and their ancestors (the Hips' parent rotation comes
  // from the chain).
  std::vector<char> on(n, 0);
  for (int k = hips_; k >= 0; k = skeleton.parent(k)) {
    on[static_cast<size_t>(k)] = 1;
  }
  for (int foot : binding.feet) {
    for (int k = foot; k >= 0 && !on[static_cast<size_t>(k)];
         k = skeleton.parent(k)) {
      on[static_cast<size_t>(k)] = 1;
    }
  }
  std::vector<int> slot(n, -1);
  for (int j = 0; j < skeleton.num_joints(); ++j) {
    if (!on[static_cast<size_t>(j)]) continue;
    slot[static_cast<size_t>(j)] = static_cast<int>(chain_.size());
    chain_.push_back(j);
    const int p = skeleton.parent(j);
    chain_parent_.push_back(p < 0 ? -1 : slot[static_cast<size_t>(p)]);
  }
  for (int i = 0; i < motion::kFootJoints; ++i) {
    foot_slots_[i] = slot[static_cast<size_t>(binding.feet[i])];
  }
  hips_slot_ = slot[static_cast<size_t>(hips_)];
  if (hips_parent_ >= 0) {
    hips_parent_slot_ = slot[static_cast<size_t>(hips_parent_)];
  }
  // Global rotations are needed for the joints with a child on the chain and
  // for the Hips (its yaw is read from it); the other leaves need heights
  // only.
  chain_rotated_.assign(chain_.size(), 0);
  chain_rotated_[static_cast<size_t>(hips_slot_)] = 1;
  for (int p : chain_parent_) {
    if (p >= 0) chain_rotated_[static_cast<size_t>(p)] = 1;
  }
  chain_rotations_.resize(chain_.size());
  chain_heights_.resize(chain_.size());
}

bool ContentAnchor::SizesOk(size_t a, size_t b, size_t c, size_t d) const {
  const size_t n = static_cast<size_t>(skeleton_->num_joints());
  return a == n && b == n && c == n && d == n;
}

void ContentAnchor::CopyContent(absl::Span<const Quaterniond> content_rotations,
                                absl::Span<const Vector3d> content_translations,
                                absl::Span<Quaterniond> rotations,
                                absl::Span<Vector3d> translations) const {
  const bool sizes_ok =
      SizesOk(content_rotations.size(), content_translations.size(),
              rotations.size(), translations.size());
  assert(sizes_ok && "ContentAnchor::CopyContent: span sizes do not match");
  if (!sizes_ok) return;
  std::copy(content_translations.begin(), content_translations.end(),
            translations.begin());
  for (size_t j = 0; j < rotations.size(); ++j) {
    if (!profile_[j]) rotations[j] = content_rotations[j];
  }
}

double ContentAnchor::LowestFoot(absl::Span<const Quaterniond> rotations,
                                 absl::Span<const Vector3d> translations) {
  for (size_t i = 0; i < chain_.size(); ++i) {
    const size_t j = static_cast<size_t>(chain_[i]);
    const int p = chain_parent_[i];
    if (p < 0) {
      chain_rotations_[i] = rotations[j];
      chain_heights_[i] = translations[j].y();
      continue;
    }
    const size_t s = static_cast<size_t>(p);
    chain_heights_[i] =
        chain_heights_[s] + RotatedHeight(chain_rotations_[s], translations[j]);
    if (chain_rotated_[i]) {
      chain_rotations_[i] = chain_rotations_[s] * rotations[j];
    }
  }
  double lowest = std::numeric_limits<double>::infinity();
  for (int s : foot_slots_) {
    lowest = std::min(lowest, chain_heights_[static_cast<size_t>(s)]);
  }
  return lowest;
}

Quaterniond ContentAnchor::HipsParentRotation() const {
  return hips_parent_slot_ < 0
             ? Quaterniond::Identity()
             : chain_rotations_[static_cast<size_t>(hips_parent_slot_)];
}

const Quaterniond& ContentAnchor::HipsRotation() const {
  return chain_rotations_[static_cast<size_t>(hips_slot_)];
}

void ContentAnchor::Anchor(absl::Span<const Quaterniond> content_rotations,
                           absl::Span<const Vector3d> content_translations,
                           absl::Span<Quaterniond> rotations,
                           absl::Span<Vector3d> translations) {
  const bool sizes_ok =
      SizesOk(content_rotations.size(), content_translations.size(),
              rotations.size(), translations.size());
  assert(sizes_ok && "ContentAnchor::Anchor: span sizes do not match");
  if (!sizes_ok) return;
  const size_t hips = static_cast<size_t>(hips_);
  if (lower_body_ == LowerBody::kContent) {
    rotations[hips] = content_rotations[hips];
    translations[hips] = content_translations[hips];
    for (int j : legs_) {
      rotations[static_cast<size_t>(j)] =
          content_rotations[static_cast<size_t>(j)];
    }
    return;
  }

  const double floor = LowestFoot(content_rotations, content_translations);
  const Quaterniond content_twist = HipsTwist(HipsRotation(), hips_reference_);
  // Turning the Hips about world up moves the feet about the vertical line
  // through the Hips, which keeps their heights: the pose's lowest foot can
  // be measured before the turn.
  const double lowest = LowestFoot(absl::MakeConstSpan(rotations),
                                   absl::MakeConstSpan(translations));
  const Quaterniond g_parent = HipsParentRotation();
  const Quaterniond g_hips = HipsRotation();
  // Left-multiplying the Hips' global rotation by a rotation about world up
  // adds to its twist and keeps its swing.
  const Quaterniond turn =
      content_twist * HipsTwist(g_hips, hips_reference_).conjugate();
  rotations[hips] = (g_parent.conjugate() * (turn * g_hips)).normalized();
  const Vector3d world_shift(0.0, floor - lowest, 0.0);
  translations[hips] +=
      hips_parent_ < 0 ? world_shift : g_parent.conjugate() * world_shift;
}

}  // namespace gestyle::stylize
