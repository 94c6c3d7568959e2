#include "gestyle/model/style_code.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace gestyle::model {

absl::StatusOr<UpperStatistics> PoolUpperStatistics(
    absl::Span<const Eigen::MatrixXf* const> clips, double fps) {
  if (!(fps > 0) || !std::isfinite(fps)) {
    return absl::InvalidArgumentError(
        absl::StrCat("upper statistics: fps ", fps, " is not positive"));
  }
  UpperStatistics out;
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(motion::kUpperChannels);
  Eigen::VectorXd speed = Eigen::VectorXd::Zero(motion::kUpperJoints);
  for (size_t k = 0; k < clips.size(); ++k) {
    const Eigen::MatrixXf& clip = *clips[k];
    if (clip.rows() != motion::kUpperChannels) {
      return absl::InvalidArgumentError(
          absl::StrCat("upper statistics: clip ", k, " has ", clip.rows(),
                       " rows, expected ", motion::kUpperChannels));
    }
    if (!clip.allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "upper statistics: clip ", k, " holds a non-finite value"));
    }
    mean += clip.cast<double>().rowwise().sum();
    out.frames += clip.cols();
    for (Eigen::Index t = 1; t < clip.cols(); ++t) {
      for (int j = 0; j < motion::kUpperJoints; ++j) {
        speed[j] +=
            (clip.col(t).segment<3>(3 * j) - clip.col(t - 1).segment<3>(3 * j))
                .cast<double>()
                .norm();
      }
      ++out.transitions;
    }
  }
  if (out.frames == 0) {
    return absl::InvalidArgumentError("upper statistics: no frames");
  }
  out.mean = (mean / static_cast<double>(out.frames)).cast<float>();
  if (out.transitions > 0) {
    out.speed =
        (speed * (fps / static_cast<double>(out.transitions))).cast<float>();
  }
  return out;
}

StyleCode::StyleCode(const Eigen::VectorXf& neutral_speed,
                     const UpperStatistics& style)
    : mean_(style.mean), gain_(Eigen::VectorXf::Ones(motion::kUpperJoints)) {
  for (int j = 0; j < motion::kUpperJoints; ++j) {
    if (neutral_speed[j] > 1e-4f) {
      gain_[j] =
          std::clamp(style.speed[j] / neutral_speed[j], kMinGain, kMaxGain);
    }
  }
}

void StyleCode::Track(absl::Span<const float> content, bool first,
                      absl::Span<float> track) {
  for (int c = 0; c < motion::kUpperChannels; ++c) {
    track[c] =
        first ? content[c] : track[c] + kTrackRate * (content[c] - track[c]);
  }
}

void StyleCode::Blend(absl::Span<const float> content, float strength,
                      absl::Span<float> decoded) {
  const float keep = 1.0f - strength;
  for (int c = 0; c < motion::kUpperChannels; ++c) {
    decoded[c] = keep * content[c] + strength * decoded[c];
  }
}

void StyleCode::Apply(absl::Span<const float> content,
                      absl::Span<const float> track, float strength,
                      absl::Span<float> decoded) const {
  for (int j = 0; j < motion::kUpperJoints; ++j) {
    const int c0 = 3 * j;
    Eigen::Vector3f posture(mean_[c0] - track[c0],
                            mean_[c0 + 1] - track[c0 + 1],
                            mean_[c0 + 2] - track[c0 + 2]);
    const float norm = posture.norm();
    if (norm > kMaxPostureRadians) posture *= kMaxPostureRadians / norm;
    const float g = gain_[j] - 1.0f;
    for (int k = 0; k < 3; ++k) {
      const int c = c0 + k;
      const float code = posture[k] + g * (content[c] - track[c]) +
                         kSwapWeight * (decoded[c] - content[c]);
      decoded[c] = content[c] + strength * code;
    }
  }
}

}  // namespace gestyle::model
