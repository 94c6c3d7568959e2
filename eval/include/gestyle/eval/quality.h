// Motion quality of one clip on its own, beside the content's and the real
// performance's (DESIGN.md "Beyond the paper"): a style transfer should not
// add pops or sliding feet the performer did not have.
//
// Both figures are taken at kMetricFps (the clip is resampled first), so
// clips of different rates compare:
// - rotation step: per pair of consecutive frames, the largest geodesic
//   angle over the model's joints (the profile's upper and lower joints,
//   the ones the model rewrites) between the two frames' local rotations;
//   the figure is the p99 of those per-step maxima (nearest rank), degrees;
// - foot skate (ZeroEGGS-style): each profile foot joint (Foot, Toes, left
//   and right) is in contact on the frames where it is within
//   kContactHeightCm of its own kContactPercentile height (an ankle standing
//   flat is higher than its toe); the figure is the mean horizontal (x, z)
//   speed of each joint over its contact steps (both frames in contact),
//   averaged over the joints that have any, cm/s;
// - foot contact share: per foot (left: Foot_L, Toes_L; right: Foot_R,
//   Toes_R), the share of frames on which one of its joints is in contact;
// - floor: the lowest height any foot joint reaches in the clip;
// - against the content (CompareQuality): penetration, how far the lowest
//   foot joint of the worst frame goes below the content's floor (its
//   lowest foot joint), cm, 0 when never below; and the pops ratio, the
//   rotation step p99 over the content's.
#ifndef GESTYLE_EVAL_QUALITY_H_
#define GESTYLE_EVAL_QUALITY_H_

#include <optional>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "gestyle/motion/motion.h"
#include "gestyle/motion/representation.h"

namespace gestyle::eval {

inline constexpr double kRotationStepPercentile = 0.99;
// Contact band above the floor, cm (skeleton units): about the height the
// toes rise while the foot rolls over them.
inline constexpr double kContactHeightCm = 3.0;
inline constexpr double kContactPercentile = 0.05;

struct MotionQuality {
  int frames = 0;  // at kMetricFps
  // Absent for fewer than two frames.
  std::optional<double> rotation_step_p99_deg;
  // Absent when no foot joint is in contact over any step.
  std::optional<double> foot_skate_cm_per_s;
  int contact_steps = 0;  // (foot joint, step) samples in contact
  // The lowest height any foot joint reaches, cm (the clip's floor).
  double floor_cm = 0;
  // Share of frames in contact, in [0, 1], per foot.
  double contact_share_left = 0;
  double contact_share_right = 0;
};

// A result's quality beside its content's.
struct QualityAgainstContent {
  // Depth of the result's lowest foot joint below the content's floor at
  // the worst frame, cm; 0 when it never goes below.
  double penetration_cm = 0;
  // The result's rotation step p99 over the content's; absent when either
  // is absent or the content's is 0.
  std::optional<double> rotation_step_ratio;
};
QualityAgainstContent CompareQuality(const MotionQuality& result,
                                     const MotionQuality& content);

// The p-th quantile (0 < p <= 1) of `values` by nearest rank: the
// ceil(p n)-th smallest; absent for no values.
std::optional<double> NearestRankPercentile(absl::Span<const double> values,
                                            double p);

// A clip as the per-clip measures (MeasureQuality, the style judge's
// features) read it: bound to the model's profile, at `fps`.
struct ClipAtRate {
  const motion::Motion* motion = nullptr;  // the clip, or `resampled`
  motion::ProfileBinding binding;
};
// The clip checked and bound, resampled into `*resampled` unless already at
// `fps` (within 1e-5 relative). Errors, messages starting "<who>: ": the
// skeleton lacks a profile joint (NotFound naming it); an invalid fps, no
// frames or frame arrays that do not match num_frames (InvalidArgument).
absl::StatusOr<ClipAtRate> PrepareClip(const motion::Motion& clip, double fps,
                                       absl::string_view who,
                                       motion::Motion* resampled);

// Errors: PrepareClip's.
absl::StatusOr<MotionQuality> MeasureQuality(const motion::Motion& clip);

}  // namespace gestyle::eval

#endif  // GESTYLE_EVAL_QUALITY_H_
