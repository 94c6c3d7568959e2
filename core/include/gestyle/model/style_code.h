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
//   mean[c]  the mean of channel c over the frames;
//   speed[j] the mean over consecutive frames of |r_j(t+1) - r_j(t)| x fps,
//            joint j's three channels (radians per second).
// From the library's statistics S and the neutral speeds N:
//   gain[j] = S.speed[j] / N.speed[j], clamped to [kMinGain, kMaxGain].
// Per content frame t, in frame order (causal, so a stream computes exactly
// what the offline pipeline does):
//   m(0) = c(0); m(t) = m(t-1) + kTrackRate (c(t) - m(t-1)), the content's
//   slow track (about a second at 60 fps), its posture of the moment;
//   posture(t) = S.mean - m(t), each joint's 3-vector clamped to
//                kMaxPostureRadians: the content's posture moved to the
//                library's;
//   motion(t)  = (gain - 1) (c(t) - m(t)): its motion about its own track
//                scaled to the library's speed;
//   out(t) = c(t) + s (posture(t) + motion(t) + kSwapWeight (d(t) - c(t)))
// with d(t) the decoded soft (or hard) swap and s the strength: s = 0 is
// the content bit for bit, s = 1 the library's posture and speed with the
// swap's residual at kSwapWeight.
//
// The choices (the library's posture against the content's own track rather
// than against a neutral mean posture, the swap's weight, the track's rate)
// were made by the style-recognition judge of `gestyle eval` on dataset 1
// and the dataset-2 locomotion subset (docs/RESULTS.md): measured against
// the neutral mean of the training actor, the posture offset carried that
// actor's own posture to other performers and moved the output away from
// the real styled takes.
#ifndef GESTYLE_MODEL_STYLE_CODE_H_
#define GESTYLE_MODEL_STYLE_CODE_H_

#include <cstdint>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/motion/representation.h"

namespace gestyle::model {

struct UpperStatistics {
  Eigen::VectorXf mean = Eigen::VectorXf::Zero(motion::kUpperChannels);
  Eigen::VectorXf speed = Eigen::VectorXf::Zero(motion::kUpperJoints);
  int64_t frames = 0;       // frames pooled into `mean`
  int64_t transitions = 0;  // consecutive pairs pooled into `speed`
};

// The statistics pooled over `clips` (each kUpperChannels x T at `fps`):
// every frame weighs the same, and speeds are taken within each clip only.
// InvalidArgument for no frames at all, a clip of another row count, a
// non-positive fps or a non-finite value.
absl::StatusOr<UpperStatistics> PoolUpperStatistics(
    absl::Span<const Eigen::MatrixXf* const> clips, double fps);

inline constexpr float kTrackRate = 1.0f / 60.0f;
inline constexpr float kMaxPostureRadians = 0.6f;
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

  // The content's slow track, one frame at a time. `track` holds m(t-1)
  // (anything for t = 0, `first` true) and becomes m(t).
  static void Track(absl::Span<const float> content, bool first,
                    absl::Span<float> track);

  // out(t) above. content, track: this frame's c(t) and m(t); decoded: the
  // decoder's frame d(t), overwritten with the result. All kUpperChannels
  // long.
  void Apply(absl::Span<const float> content, absl::Span<const float> track,
             float strength, absl::Span<float> decoded) const;
  // Without a code (the baselines, models without neutral speeds):
  //   out = (1 - s) c + s decoded,
  // so that s = 0 is the content there too.
  static void Blend(absl::Span<const float> content, float strength,
                    absl::Span<float> decoded);

 private:
  Eigen::VectorXf mean_;
  Eigen::VectorXf gain_;
};

}  // namespace gestyle::model

#endif  // GESTYLE_MODEL_STYLE_CODE_H_
