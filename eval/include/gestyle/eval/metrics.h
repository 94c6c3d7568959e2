// The paper's content and style errors (§4.2, eqs. 13-16) in the two
// definitions of DESIGN.md "Metrics", and their summaries.
//
// kReference (the default; what produced the paper's tables):
// - positions: forward kinematics with the Hips' local rotation set to the
//   identity and its translation (and those of its ancestors) to zero, so
//   the frame is the Hips' own, without its motion; metres;
// - trims: the first and last `trim` frames of the result and of the style
//   are dropped;
// - content error: for it alone, a result longer than its content is first
//   cut to the content's length (as the authors' evaluator does, so the
//   result never pairs frames the content does not have), the content's
//   frames from `trim` on are used, and content and result are cut to the
//   shorter of the two; FastDTW between the 6-D both-hand trajectories of
//   content and result; one error per aligned pair, its L2 distance;
// - style error: on the whole trimmed result, whatever the content's
//   length (eqs. 15-16 compare the result with the style only; cutting it
//   to the content's length put the result's windows of dataset-1's
//   guide_feminine against bye_feminine at 4 instead of 6 and its mean 6 %
//   off the authors' evaluator, issue 28 item 4); velocities
//   60 (p[t+1] - p[t]) of the 8 arm joints (Shoulder, UpperArm, LowerArm,
//   Hand; left then right); windows of kStyleWindow frames at starts 0,
//   kStyleHop, ... < T - kStyleWindow; per window the mean and population
//   std of each joint's xyz; each result window scores min over style
//   windows of sum_j ||mean_x_j - mean_s_j|| + sum_j ||std_x_j - std_s_j||.
//   A clip with no full window has no style error: the paper's statistics
//   are "per half-overlapped fixed interval theta" (its clips are 20-36 s,
//   all longer), so a shorter, partial window is not its definition; the
//   CLI reports the largest trim that gives one instead.
// kPaperText (eqs. 13-16 as written):
// - positions: the 6-D hands in the root's ground frame
//   (motion::HandTrajectories); no trims by default, no cut;
// - content error as above on those positions;
// - style error on the 6-D hand positions themselves in the same windows,
//   with D_mean / D_std the L2 norms of the 6-D mean / std differences.
//
// Every clip is resampled to kMetricFps first. A summary of fewer errors
// than it needs is absent, never a number: mean and worst need one error,
// w25 needs four.
#ifndef GESTYLE_EVAL_METRICS_H_
#define GESTYLE_EVAL_METRICS_H_

#include <optional>
#include <string_view>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/motion/motion.h"

namespace gestyle::eval {

enum class Definition { kReference, kPaperText };

// "reference", "paper-text".
absl::StatusOr<Definition> ParseDefinition(std::string_view name);
std::string_view DefinitionName(Definition definition);

inline constexpr int kMetricFps = 60;
inline constexpr int kDefaultTrim = 60;  // frames at kMetricFps (reference)
inline constexpr int kMaxTrim = 1 << 24;
inline constexpr int kStyleWindow = 128;  // theta
inline constexpr int kStyleHop = 64;      // theta / 2
inline constexpr int kDefaultDtwRadius = 1;
inline constexpr int kArmJoints = 8;

// Units of the errors: the content error is a distance between hand
// positions; the style error compares arm velocities under kReference and
// hand positions under kPaperText.
inline constexpr std::string_view kContentErrorUnit = "m";
std::string_view StyleErrorUnit(Definition definition);

// Mean, worst (max) and w25 (mean of the largest floor(n / 4)) of `count`
// errors. mean and worst are absent for no errors, w25 under four.
struct Summary {
  int count = 0;
  std::optional<double> mean;
  std::optional<double> worst;
  std::optional<double> w25;
};
Summary Summarize(absl::Span<const double> errors);

// Window starts 0, hop, 2 hop, ... strictly below frames - window (none when
// frames <= window).
std::vector<int> WindowStarts(int frames, int window = kStyleWindow,
                              int hop = kStyleHop);

// Per-frame signals of one clip at kMetricFps, before any trim.
struct Signals {
  // frames x 6: left hand xyz, right hand xyz, metres.
  Eigen::MatrixXd hands;
  // kReference: frames x 24 root-local positions of the 8 arm joints
  // (metres), differentiated after trimming. kPaperText: empty (the style
  // error reads `hands`).
  Eigen::MatrixXd arms;
  int frames() const { return static_cast<int>(hands.rows()); }
};

// Resamples `clip` to kMetricFps when it is at another rate and extracts
// the definition's positions. Errors: the skeleton lacks a joint of the
// Bandai profile (NotFound naming it), frame arrays that do not match
// num_frames, an invalid fps, non-finite values (InvalidArgument).
absl::StatusOr<Signals> ExtractSignals(const motion::Motion& clip,
                                       Definition definition);

// Root-local positions (metres) of `joints` at every frame of `clip` at its
// own rate: frames x 3 * joints.size(), as kReference defines them.
// InvalidArgument on a bad joint index or frame arrays; NotFound when the
// skeleton has no Hips.
absl::StatusOr<Eigen::MatrixXd> RootLocalPositions(
    const motion::Motion& clip, absl::Span<const int> joints);

// One content error per FastDTW-aligned pair of rows: ||content_i -
// result_j||. Empty when either side is empty. Errors as FastDtw.
absl::StatusOr<std::vector<double>> AlignedErrors(
    const Eigen::Ref<const Eigen::MatrixXd>& content,
    const Eigen::Ref<const Eigen::MatrixXd>& result,
    int radius = kDefaultDtwRadius);

// Velocities fps * (p[t + 1] - p[t]): (frames - 1) x dims; empty for fewer
// than two frames.
Eigen::MatrixXd Velocities(const Eigen::Ref<const Eigen::MatrixXd>& positions,
                           double fps = kMetricFps);

struct StyleErrorResult {
  std::vector<double> errors;  // one per result window (none without style
                               // windows)
  int result_windows = 0;
  int style_windows = 0;
};
// Eq. 15 over the windows of WindowStarts: the columns form groups of
// `group_dims` (3: one joint, 6: both hands as one vector); a window pair
// costs sum_g ||mean diff_g|| + sum_g ||std diff_g||. InvalidArgument when
// the column counts differ or are not a multiple of group_dims.
absl::StatusOr<StyleErrorResult> StyleErrors(
    const Eigen::Ref<const Eigen::MatrixXd>& result,
    const Eigen::Ref<const Eigen::MatrixXd>& style, int group_dims,
    int window = kStyleWindow, int hop = kStyleHop);

struct MetricOptions {
  Definition definition = Definition::kReference;
  // Frames dropped at each end (see above); absent = kDefaultTrim under
  // kReference, 0 under kPaperText.
  std::optional<int> trim;
  int dtw_radius = kDefaultDtwRadius;
};
// The trim `options` resolves to.
int EffectiveTrim(const MetricOptions& options);

struct Metrics {
  Definition definition = Definition::kReference;
  int trim = 0;
  // Frames (at kMetricFps) of the result and of the style before the
  // trims (the style error's; the content error cuts the result further).
  int result_clip_frames = 0;
  int style_clip_frames = 0;
  // Frames (at kMetricFps) each error was computed from, after trims: the
  // content error's pairs, and the result and style frames the style error
  // read.
  int content_frames = 0;
  int result_frames = 0;
  int style_frames = 0;
  std::vector<double> content_errors;  // per aligned pair
  std::vector<double> style_errors;    // per result window
  int result_windows = 0;
  int style_windows = 0;
  Summary content;
  Summary style;
};

// The errors of `result` against `content` and `style`, from signals that
// ExtractSignals made with options.definition. InvalidArgument on a trim
// outside 0..kMaxTrim or signals of another definition's shape.
absl::StatusOr<Metrics> ScoreSignals(const Signals& content,
                                     const Signals& style,
                                     const Signals& result,
                                     const MetricOptions& options);

// Frames (at kMetricFps, after the trims) the result and the style each
// need for one style window: WindowStarts needs more than kStyleWindow rows,
// and under kReference the rows are velocities, one fewer than the frames.
int MinStyleFrames(Definition definition);

// The largest trim at which the result and the style of `m` both still give
// a style window (MinStyleFrames after dropping it at each end), or absent
// when not even trim 0 does.
std::optional<int> LargestStyleTrim(const Metrics& m);

// ExtractSignals on each clip (any frame rate), then ScoreSignals. Errors
// name the role ("content: ...", "style: ...", "result: ...").
absl::StatusOr<Metrics> ComputeMetrics(const motion::Motion& content,
                                       const motion::Motion& style,
                                       const motion::Motion& result,
                                       const MetricOptions& options = {});

// The content errors of ScoreSignals alone (cut, trims and FastDTW as the
// definition says). InvalidArgument on a bad trim or hand signals without 6
// columns.
absl::StatusOr<std::vector<double>> ContentErrors(const Signals& content,
                                                  const Signals& result,
                                                  const MetricOptions& options);

// Hand-trajectory errors of `result` against a real performance
// (`reference`): both trimmed at both ends like a result, then
// AlignedErrors.
absl::StatusOr<std::vector<double>> ReferenceErrors(
    const Signals& result, const Signals& reference,
    const MetricOptions& options);

}  // namespace gestyle::eval

#endif  // GESTYLE_EVAL_METRICS_H_
