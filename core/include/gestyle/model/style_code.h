// The style code: a style's posture and dynamics, pooled over its whole
// library, applied to the content in the model representation (DESIGN.md
// "Decisions after the second evaluation": a style code pooled over the
// library, next to the soft swap).
//
// Why: the soft swap replaces each content token by a blend of style tokens.
// On performers it never saw, that blend came out as one look of its own,
// whatever the style (issue 28): a blend of many library tokens averages
// their gestures away. What does tell styles apart is measured over a whole
// take: each joint's mean posture and how fast it moves. Both can be read
// from the library alone (zero-shot). Speed is compared with the speed of
// neutral performances, which the model file carries
// (`style_code.neutral_speed`, computed by `gestyle-train style-code` from
// the training data's `normal` takes).
//
// Statistics of upper-body frames (model representation, kUpperChannels
// rows, one column per frame at the model rate):
//   mean[c]     the mean of channel c over the frames;
//   speed[j]    the mean over consecutive frames of |r_j(t+1) - r_j(t)| x fps,
//               joint j's three channels (radians per second);
//   segments    the means of the library's one-second windows
//               (kPostureSegmentFrames, hop half a window, a shorter clip one
//               window of its own), at most kMaxPostureSegments of them
//               (evenly thinned beyond): the postures the library holds.
// From the library's statistics S and the neutral speeds N:
//   gain[j] = S.speed[j] / N.speed[j], clamped to [kMinGain, kMaxGain].
// Per content frame t, in frame order (causal, so a stream computes exactly
// what the offline pipeline does):
//   m(0) = c(0); m(t) = m(t-1) + kTrackRate (c(t) - m(t-1)), the content's
//   slow track (about a second at 60 fps), its posture of the moment;
//   p_j(t)     the library's posture for joint j nearest the content's: a
//              softmax over the segments' joint-j means q_ij, weights
//              exp(-|q_ij - m_j(t)|^2 / kPostureTemperature), taken every
//              kPostureRefreshFrames frames (the track moves little in
//              between; it keeps the cost per frame low) and followed by a
//              one-pole at rate 1 / kPostureRefreshFrames, so that a new
//              nearest posture is no step (a held one doubled the
//              per-frame rotation change, pops, on dataset 1);
//   posture(t) = p(t) - m(t), each joint's 3-vector clamped to
//                kMaxPostureRadians: the content's posture moved to the
//                library's nearest posture;
//   motion(t)  = (gain - 1) (c(t) - m(t)): its motion about its own track
//                scaled to the library's speed;
//   out(t) = c(t) + s (posture(t) + motion(t) + kSwapWeight (d(t) - c(t)))
// with d(t) the decoded soft (or hard) swap and s the strength: s = 0 is
// the content bit for bit, s = 1 the library's posture and speed with the
// swap's residual at kSwapWeight.
//
// The choices were made by the style-recognition judge of `gestyle eval` and
// the error against the real styled take, on dataset 1 and the dataset-2
// locomotion subset (docs/RESULTS.md):
// - the library's posture against the content's own track rather than
//   against a neutral mean posture: measured against the neutral mean of the
//   training actor, the posture offset carried that actor's own posture to
//   other performers and moved the output away from the real styled takes;
// - the nearest posture per joint rather than the library's one mean
//   posture: a library holds other gestures than the content's, and their
//   mean carried those gestures' arms into the content (dataset 1 at
//   strength 0.7: error 1.09x the unchanged content's with the mean, 1.00x
//   with the nearest posture; dataset 2: 0.83x and 0.78x, the same share
//   recognised). Given the real styled take's own mean posture instead of
//   the library's (an oracle no service has), dataset 1 comes to 0.66x: the
//   posture is the lever, and the library's estimate of it the limit.
#ifndef GESTYLE_MODEL_STYLE_CODE_H_
#define GESTYLE_MODEL_STYLE_CODE_H_

#include <array>
#include <cstdint>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/motion/representation.h"

namespace gestyle::model {

struct UpperStatistics {
  Eigen::VectorXf mean = Eigen::VectorXf::Zero(motion::kUpperChannels);
  Eigen::VectorXf speed = Eigen::VectorXf::Zero(motion::kUpperJoints);
  int64_t frames = 0;        // frames pooled into `mean`
  int64_t transitions = 0;   // consecutive pairs pooled into `speed`
  Eigen::MatrixXf segments;  // kUpperChannels x (1..kMaxPostureSegments)
};

// The statistics pooled over `clips` (each kUpperChannels x T at `fps`):
// every frame weighs the same, and speeds are taken within each clip only.
// InvalidArgument for no frames at all, a clip of another row count, a
// non-positive fps or a non-finite value.
absl::StatusOr<UpperStatistics> PoolUpperStatistics(
    absl::Span<const Eigen::MatrixXf* const> clips, double fps);

inline constexpr float kTrackRate = 1.0f / 60.0f;
inline constexpr float kMaxPostureRadians = 1.0f;
inline constexpr int kPostureSegmentFrames = 60;
inline constexpr int kMaxPostureSegments = 128;
inline constexpr float kPostureTemperature = 0.03f;  // rad^2
inline constexpr int kPostureRefreshFrames = 8;
inline constexpr float kMinGain = 0.25f;
inline constexpr float kMaxGain = 4.0f;
inline constexpr float kSwapWeight = 0.5f;

class StyleCode {
 public:
  // The code of a library with statistics `style` against the neutral
  // speeds (kUpperJoints; a neutral speed at or below 1e-4 rad/s gives
  // gain 1).
  StyleCode(const Eigen::VectorXf& neutral_speed, const UpperStatistics& style);

  const Eigen::VectorXf& mean() const { return mean_; }  // S.mean per channel
  const Eigen::VectorXf& gain() const { return gain_; }  // per joint

  // What a stream or offline run carries from frame to frame: the
  // content's slow track m(t), the library's posture nearest it at the last
  // refresh, p(t) following it, and the frames seen.
  struct State {
    std::array<float, motion::kUpperChannels> track{};
    std::array<float, motion::kUpperChannels> nearest{};
    std::array<float, motion::kUpperChannels> posture{};
    int64_t frames = 0;
  };

  // out(t) above for the next content frame: content is c(t), decoded the
  // decoder's frame d(t), overwritten with the result (both kUpperChannels
  // long); `state` advances by the frame.
  void Apply(absl::Span<const float> content, float strength, State& state,
             absl::Span<float> decoded) const;
  // Without a code (the baselines, models without neutral speeds):
  //   out = (1 - s) c + s decoded,
  // so that s = 0 is the content there too.
  static void Blend(absl::Span<const float> content, float strength,
                    absl::Span<float> decoded);

 private:
  // p(t) for the track m(t).
  void NearestPosture(const std::array<float, motion::kUpperChannels>& track,
                      std::array<float, motion::kUpperChannels>& posture) const;

  Eigen::VectorXf mean_;
  Eigen::VectorXf gain_;
  // Per joint, its three channels of every segment: S x 3, a column per
  // channel so that the comparisons run over segments in SIMD.
  std::array<Eigen::Matrix<float, Eigen::Dynamic, 3>, motion::kUpperJoints>
      segments_;
};

}  // namespace gestyle::model

#endif  // GESTYLE_MODEL_STYLE_CODE_H_
