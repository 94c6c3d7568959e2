#include "gestyle/eval/quality.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "gestyle/eval/metrics.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rotation.h"

namespace gestyle::eval {

std::optional<double> NearestRankPercentile(absl::Span<const double> values,
                                            double p) {
  if (values.empty() || !(p > 0.0) || p > 1.0) return std::nullopt;
  std::vector<double> sorted(values.begin(), values.end());
  const size_t rank = static_cast<size_t>(
      std::ceil(p * static_cast<double>(sorted.size()) - 1e-9));
  const size_t k = std::clamp<size_t>(rank, 1, sorted.size()) - 1;
  std::nth_element(sorted.begin(), sorted.begin() + k, sorted.end());
  return sorted[k];
}

absl::StatusOr<ClipAtRate> PrepareClip(const motion::Motion& clip, double fps,
                                       absl::string_view who,
                                       motion::Motion* resampled) {
  if (!std::isfinite(clip.fps) || clip.fps <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(who, ": invalid frame rate ", clip.fps));
  }
  const size_t samples =
      static_cast<size_t>(std::max(clip.num_frames, 0)) * clip.num_joints();
  if (clip.num_frames <= 0 || clip.rotations.size() != samples ||
      clip.translations.size() != samples) {
    return absl::InvalidArgumentError(absl::StrCat(
        who, ": clip of ", clip.num_frames, " frames holds ",
        clip.rotations.size(), " rotations and ", clip.translations.size(),
        " translations for ", clip.num_joints(), " joints"));
  }
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(clip.skeleton);
  if (!binding.ok()) return binding.status();
  ClipAtRate out{&clip, *std::move(binding)};
  if (std::abs(clip.fps - fps) > 1e-5 * fps) {
    absl::StatusOr<motion::Motion> r = motion::Resample(clip, fps);
    if (!r.ok()) return r.status();
    *resampled = *std::move(r);
    out.motion = resampled;
  }
  return out;
}

absl::StatusOr<MotionQuality> MeasureQuality(const motion::Motion& clip) {
  motion::Motion resampled;
  absl::StatusOr<ClipAtRate> prepared =
      PrepareClip(clip, kMetricFps, "quality", &resampled);
  if (!prepared.ok()) return prepared.status();
  const motion::Motion* m = prepared->motion;
  const motion::ProfileBinding* binding = &prepared->binding;
  const double fps = m->fps;

  MotionQuality out;
  out.frames = m->num_frames;
  std::vector<int> joints(binding->upper.begin(), binding->upper.end());
  joints.insert(joints.end(), binding->lower.begin(), binding->lower.end());
  std::vector<double> steps;
  steps.reserve(std::max(m->num_frames - 1, 0));
  for (int f = 0; f + 1 < m->num_frames; ++f) {
    double largest = 0.0;
    for (int j : joints) {
      largest = std::max(largest, motion::GeodesicAngle(m->rotation(f, j),
                                                        m->rotation(f + 1, j)));
    }
    steps.push_back(largest * 180.0 / std::numbers::pi);
  }
  out.rotation_step_p99_deg =
      NearestRankPercentile(steps, kRotationStepPercentile);

  const std::vector<Eigen::Vector3d> positions = motion::GlobalPositions(*m);
  const int n = m->num_joints();
  auto at = [&](int f, int j) -> const Eigen::Vector3d& {
    return positions[static_cast<size_t>(f) * n + j];
  };
  double floor = std::numeric_limits<double>::infinity();
  for (int f = 0; f < m->num_frames; ++f) {
    for (int j : binding->feet) floor = std::min(floor, at(f, j).y());
  }
  if (!std::isfinite(floor)) {
    return absl::InvalidArgumentError("quality: foot positions are not finite");
  }
  out.floor_cm = floor;
  // Each foot joint's own contact band: its 5th-percentile height plus
  // kContactHeightCm (an ankle standing flat is higher than its toe).
  std::array<double, motion::kFootJoints> contact{};
  std::vector<double> heights(static_cast<size_t>(m->num_frames));
  for (int k = 0; k < motion::kFootJoints; ++k) {
    for (int f = 0; f < m->num_frames; ++f) {
      heights[static_cast<size_t>(f)] = at(f, binding->feet[k]).y();
    }
    contact[static_cast<size_t>(k)] =
        *NearestRankPercentile(heights, kContactPercentile) + kContactHeightCm;
  }
  const auto in_contact = [&](int f, int k) {
    return at(f, binding->feet[k]).y() <= contact[static_cast<size_t>(k)];
  };
  // ProfileBinding::feet holds the left foot's joints, then the right's.
  constexpr int kPerFoot = motion::kFootJoints / 2;
  int frames_in_contact[2] = {0, 0};
  for (int f = 0; f < m->num_frames; ++f) {
    for (int side = 0; side < 2; ++side) {
      for (int k = 0; k < kPerFoot; ++k) {
        if (in_contact(f, side * kPerFoot + k)) {
          ++frames_in_contact[side];
          break;
        }
      }
    }
  }
  out.contact_share_left =
      static_cast<double>(frames_in_contact[0]) / m->num_frames;
  out.contact_share_right =
      static_cast<double>(frames_in_contact[1]) / m->num_frames;
  // The mean speed of each joint over its contact steps, averaged over the
  // joints that have any.
  double joint_sum = 0.0;
  int joints_in_contact = 0;
  for (int k = 0; k < motion::kFootJoints; ++k) {
    double speed_sum = 0.0;
    int steps_in_contact = 0;
    for (int f = 0; f + 1 < m->num_frames; ++f) {
      if (!in_contact(f, k) || !in_contact(f + 1, k)) continue;
      const Eigen::Vector3d& a = at(f, binding->feet[k]);
      const Eigen::Vector3d& b = at(f + 1, binding->feet[k]);
      speed_sum += fps * std::hypot(b.x() - a.x(), b.z() - a.z());
      ++steps_in_contact;
    }
    out.contact_steps += steps_in_contact;
    if (steps_in_contact == 0) continue;
    joint_sum += speed_sum / steps_in_contact;
    ++joints_in_contact;
  }
  if (joints_in_contact > 0) {
    out.foot_skate_cm_per_s = joint_sum / joints_in_contact;
  }
  return out;
}

QualityAgainstContent CompareQuality(const MotionQuality& result,
                                     const MotionQuality& content) {
  QualityAgainstContent out;
  out.penetration_cm = std::max(0.0, content.floor_cm - result.floor_cm);
  if (result.rotation_step_p99_deg && content.rotation_step_p99_deg &&
      *content.rotation_step_p99_deg > 0) {
    out.rotation_step_ratio =
        *result.rotation_step_p99_deg / *content.rotation_step_p99_deg;
  }
  return out;
}

}  // namespace gestyle::eval
