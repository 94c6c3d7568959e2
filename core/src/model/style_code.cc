#include "gestyle/model/style_code.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "absl/strings/str_cat.h"

namespace gestyle::model {

absl::StatusOr<UpperStatistics> PoolUpperStatistics(
    absl::Span<const Eigen::MatrixXf* const> clips, double fps) {
  if (!(fps > 0) || !std::isfinite(fps)) {
    return absl::InvalidArgumentError(
        absl::StrCat("upper statistics: fps ", fps, " is not positive"));
  }
  UpperStatistics out;
  std::vector<Eigen::VectorXf> segments;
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
    if (clip.cols() > 0 && clip.cols() <= kPostureSegmentFrames) {
      segments.push_back(clip.rowwise().mean());
    }
    for (Eigen::Index a = 0; a + kPostureSegmentFrames <= clip.cols();
         a += kPostureSegmentFrames / 2) {
      segments.push_back(
          clip.middleCols(a, kPostureSegmentFrames).rowwise().mean());
    }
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
  // Evenly thinned to the cap, so that a long library costs a stream no
  // more than kMaxPostureSegments comparisons a refresh.
  const size_t kept =
      std::min(segments.size(), static_cast<size_t>(kMaxPostureSegments));
  out.segments.resize(motion::kUpperChannels, static_cast<Eigen::Index>(kept));
  for (size_t i = 0; i < kept; ++i) {
    out.segments.col(static_cast<Eigen::Index>(i)) =
        segments[i * segments.size() / kept];
  }
  if (out.transitions > 0) {
    out.speed =
        (speed * (fps / static_cast<double>(out.transitions))).cast<float>();
  }
  return out;
}

StyleCode::StyleCode(const Eigen::VectorXf& neutral_speed,
                     const UpperStatistics& style)
    : mean_(style.mean), gain_(Eigen::VectorXf::Ones(motion::kUpperJoints)) {
  // A library always has a frame, so at least one segment; statistics made
  // by hand without any fall back to the mean posture.
  const Eigen::MatrixXf segments =
      style.segments.cols() > 0 ? style.segments : Eigen::MatrixXf(style.mean);
  for (int j = 0; j < motion::kUpperJoints; ++j) {
    segments_[j] = segments.middleRows<3>(3 * j).transpose();
  }
  for (int j = 0; j < motion::kUpperJoints; ++j) {
    if (neutral_speed[j] > 1e-4f) {
      gain_[j] =
          std::clamp(style.speed[j] / neutral_speed[j], kMinGain, kMaxGain);
    }
  }
}

void StyleCode::Blend(absl::Span<const float> content, float strength,
                      absl::Span<float> decoded) {
  const float keep = 1.0f - strength;
  for (int c = 0; c < motion::kUpperChannels; ++c) {
    decoded[c] = keep * content[c] + strength * decoded[c];
  }
}

void StyleCode::NearestPosture(
    const std::array<float, motion::kUpperChannels>& track,
    std::array<float, motion::kUpperChannels>& posture) const {
  // On the stack (at most kMaxPostureSegments), vectorised over segments:
  // this runs in a stream's per-frame path.
  using PerSegment = Eigen::Array<float, Eigen::Dynamic, 1, Eigen::ColMajor,
                                  kMaxPostureSegments, 1>;
  for (int j = 0; j < motion::kUpperJoints; ++j) {
    const Eigen::Matrix<float, Eigen::Dynamic, 3>& q = segments_[j];
    PerSegment d = (q.col(0).array() - track[3 * j]).square() +
                   (q.col(1).array() - track[3 * j + 1]).square() +
                   (q.col(2).array() - track[3 * j + 2]).square();
    // Weights relative to the nearest, so the nearest weighs 1 and the sum
    // never underflows.
    const PerSegment w =
        ((d.minCoeff() - d) * (1.0f / kPostureTemperature)).exp();
    const float total = w.sum();
    for (int k = 0; k < 3; ++k) {
      posture[3 * j + k] = (q.col(k).array() * w).sum() / total;
    }
  }
}

void StyleCode::Apply(absl::Span<const float> content, float strength,
                      State& state, absl::Span<float> decoded) const {
  std::array<float, motion::kUpperChannels>& track = state.track;
  for (int c = 0; c < motion::kUpperChannels; ++c) {
    track[c] = state.frames == 0
                   ? content[c]
                   : track[c] + kTrackRate * (content[c] - track[c]);
  }
  if (state.frames % kPostureRefreshFrames == 0) {
    NearestPosture(track, state.nearest);
  }
  // Followed over about a refresh, so that a refresh is no step.
  constexpr float kFollow = 1.0f / kPostureRefreshFrames;
  for (int c = 0; c < motion::kUpperChannels; ++c) {
    state.posture[c] =
        state.frames == 0 ? state.nearest[c]
                          : state.posture[c] +
                                kFollow * (state.nearest[c] - state.posture[c]);
  }
  ++state.frames;
  for (int j = 0; j < motion::kUpperJoints; ++j) {
    const int c0 = 3 * j;
    Eigen::Vector3f posture(state.posture[c0] - track[c0],
                            state.posture[c0 + 1] - track[c0 + 1],
                            state.posture[c0 + 2] - track[c0 + 2]);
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
