#include "gestyle/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <numeric>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "gestyle/enum_names.h"
#include "gestyle/eval/dtw.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"

namespace gestyle::eval {
namespace {

constexpr double kMetresPerCm = 0.01;
constexpr int kHandDims = 6;
constexpr int kArmDims = 3 * kArmJoints;
// Index of the first arm joint (Shoulder_L) in the profile's upper list:
// Hips, Spine, Chest, Neck, Head, then the arms.
constexpr int kFirstArmJoint = 5;
static_assert(kFirstArmJoint + kArmJoints == motion::kUpperJoints);

// Whether `fps` is the metric rate as it stands: BVH frame times carry ~6
// digits (1 / 0.0166667 = 59.99988 fps), so a relative 1e-5 is the same rate.
bool IsMetricRate(double fps) {
  return std::abs(fps - kMetricFps) <= 1e-5 * kMetricFps;
}

absl::Status CheckArrays(const motion::Motion& clip) {
  const size_t samples =
      static_cast<size_t>(std::max(clip.num_frames, 0)) * clip.num_joints();
  if (clip.num_frames < 0 || clip.rotations.size() != samples ||
      clip.translations.size() != samples) {
    return absl::InvalidArgumentError(absl::StrCat(
        "frame arrays hold ", clip.rotations.size(), " rotations and ",
        clip.translations.size(), " translations; ", clip.num_frames,
        " frames x ", clip.num_joints(), " joints need ", samples));
  }
  return absl::OkStatus();
}

absl::Status CheckFinite(const Eigen::MatrixXd& m) {
  for (Eigen::Index f = 0; f < m.rows(); ++f) {
    if (!m.row(f).allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("frame ", f, ": joint positions are not finite"));
    }
  }
  return absl::OkStatus();
}

// Rows [begin, end) of `m`, clamped to its extent (empty when the range is).
Eigen::MatrixXd Rows(const Eigen::MatrixXd& m, Eigen::Index begin,
                     Eigen::Index end) {
  begin = std::clamp<Eigen::Index>(begin, 0, m.rows());
  end = std::clamp<Eigen::Index>(end, begin, m.rows());
  return m.middleRows(begin, end - begin);
}

struct WindowStats {
  Eigen::MatrixXd mean;  // windows x dims
  Eigen::MatrixXd std;   // windows x dims, population
};

WindowStats ComputeWindowStats(const Eigen::Ref<const Eigen::MatrixXd>& s,
                               int window, int hop) {
  const std::vector<int> starts =
      WindowStarts(static_cast<int>(s.rows()), window, hop);
  WindowStats out{Eigen::MatrixXd(starts.size(), s.cols()),
                  Eigen::MatrixXd(starts.size(), s.cols())};
  for (size_t k = 0; k < starts.size(); ++k) {
    const auto block = s.middleRows(starts[k], window);
    const Eigen::RowVectorXd mean = block.colwise().mean();
    out.mean.row(k) = mean;
    out.std.row(k) =
        ((block.rowwise() - mean).array().square().colwise().sum() / window)
            .sqrt();
  }
  return out;
}

absl::Status CheckTrim(int trim) {
  if (trim < 0 || trim > kMaxTrim) {
    return absl::InvalidArgumentError(
        absl::StrCat("trim ", trim, " is outside 0..", kMaxTrim));
  }
  return absl::OkStatus();
}

// Result frames the content error scores: under kReference a result longer
// than the content is cut to the content's length before the trims.
int ResultFrames(const Signals& content, const Signals& result,
                 Definition definition) {
  return definition == Definition::kReference
             ? std::min(result.frames(), content.frames())
             : result.frames();
}

// First content frame and frame count the content error reads, for the
// content's and the (cut) result's frame counts.
std::pair<int, int> ContentSpan(int content_frames, int result_frames, int trim,
                                Definition definition) {
  if (definition == Definition::kReference) {
    const int result_scored = std::max(0, result_frames - 2 * trim);
    return {trim, std::min(result_scored, std::max(0, content_frames - trim))};
  }
  return {trim, std::max(0, content_frames - 2 * trim)};
}

}  // namespace

constexpr EnumName<Definition> kDefinitionNames[] = {
    {Definition::kReference, "reference"},
    {Definition::kPaperText, "paper-text"}};

absl::StatusOr<Definition> ParseDefinition(std::string_view name) {
  if (std::optional<Definition> v = ValueOf(kDefinitionNames, name)) return *v;
  return absl::InvalidArgumentError(absl::StrCat("unknown metric definition '",
                                                 std::string(name),
                                                 "' (reference, paper-text)"));
}

std::string_view DefinitionName(Definition definition) {
  return NameOf(kDefinitionNames, definition, "?");
}

Summary Summarize(absl::Span<const double> errors) {
  Summary s;
  s.count = static_cast<int>(errors.size());
  if (errors.empty()) return s;
  s.mean = std::accumulate(errors.begin(), errors.end(), 0.0) / errors.size();
  s.worst = *std::max_element(errors.begin(), errors.end());
  const size_t quarter = errors.size() / 4;
  if (quarter > 0) {
    std::vector<double> sorted(errors.begin(), errors.end());
    std::nth_element(sorted.begin(), sorted.begin() + (quarter - 1),
                     sorted.end(), std::greater<double>());
    s.w25 = std::accumulate(sorted.begin(), sorted.begin() + quarter, 0.0) /
            quarter;
  }
  return s;
}

std::vector<int> WindowStarts(int frames, int window, int hop) {
  std::vector<int> starts;
  if (window <= 0 || hop <= 0) return starts;
  for (int64_t s = 0; s < int64_t{frames} - window; s += hop) {
    starts.push_back(static_cast<int>(s));
  }
  return starts;
}

absl::StatusOr<Eigen::MatrixXd> RootLocalPositions(
    const motion::Motion& clip, absl::Span<const int> joints) {
  if (absl::Status s = CheckArrays(clip); !s.ok()) return s;
  const motion::Skeleton& skeleton = clip.skeleton;
  const int num_joints = skeleton.num_joints();
  for (int j : joints) {
    if (j < 0 || j >= num_joints) {
      return absl::InvalidArgumentError(absl::StrCat(
          "joint index ", j, " is outside the skeleton's 0..", num_joints - 1));
    }
  }
  const std::string_view hips_name = motion::BandaiProfile().upper[0];
  const std::optional<int> hips = skeleton.Find(hips_name);
  if (!hips) {
    return absl::NotFoundError(
        absl::StrCat("skeleton has no joint '", std::string(hips_name), "'"));
  }
  std::vector<int> zeroed;
  for (int j = *hips; j >= 0; j = skeleton.parent(j)) zeroed.push_back(j);

  std::vector<Eigen::Quaterniond> rotations(num_joints);
  std::vector<Eigen::Vector3d> translations(num_joints);
  std::vector<Eigen::Vector3d> positions(num_joints);
  Eigen::MatrixXd out(clip.num_frames, 3 * joints.size());
  for (int f = 0; f < clip.num_frames; ++f) {
    const auto r = motion::FrameRotations(clip, f);
    const auto t = motion::FrameTranslations(clip, f);
    std::copy(r.begin(), r.end(), rotations.begin());
    std::copy(t.begin(), t.end(), translations.begin());
    for (int j : zeroed) {
      rotations[j] = Eigen::Quaterniond::Identity();
      translations[j] = Eigen::Vector3d::Zero();
    }
    motion::ForwardKinematics(skeleton, rotations, translations,
                              absl::MakeSpan(positions));
    for (size_t k = 0; k < joints.size(); ++k) {
      out.block<1, 3>(f, 3 * k) =
          kMetresPerCm * positions[joints[k]].transpose();
    }
  }
  return out;
}

absl::StatusOr<Signals> ExtractSignals(const motion::Motion& clip,
                                       Definition definition) {
  if (!std::isfinite(clip.fps) || clip.fps <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("invalid frame rate ", clip.fps));
  }
  if (clip.num_frames <= 0) {
    return absl::InvalidArgumentError("clip has no frames");
  }
  if (absl::Status s = CheckArrays(clip); !s.ok()) return s;
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(clip.skeleton);
  if (!binding.ok()) return binding.status();

  motion::Motion resampled;
  const motion::Motion* at_rate = &clip;
  if (!IsMetricRate(clip.fps)) {
    absl::StatusOr<motion::Motion> r = motion::Resample(clip, kMetricFps);
    if (!r.ok()) return r.status();
    resampled = *std::move(r);
    at_rate = &resampled;
  }

  Signals out;
  if (definition == Definition::kPaperText) {
    absl::StatusOr<Eigen::Matrix<double, Eigen::Dynamic, 6>> hands =
        motion::HandTrajectories(*at_rate);
    if (!hands.ok()) return hands.status();
    out.hands = *hands;
    if (absl::Status s = CheckFinite(out.hands); !s.ok()) return s;
    return out;
  }
  std::vector<int> joints = {binding->hand_left, binding->hand_right};
  for (int k = 0; k < kArmJoints; ++k) {
    joints.push_back(binding->upper[kFirstArmJoint + k]);
  }
  absl::StatusOr<Eigen::MatrixXd> positions =
      RootLocalPositions(*at_rate, joints);
  if (!positions.ok()) return positions.status();
  if (absl::Status s = CheckFinite(*positions); !s.ok()) return s;
  out.hands = positions->leftCols(kHandDims);
  out.arms = positions->rightCols(kArmDims);
  return out;
}

absl::StatusOr<std::vector<double>> AlignedErrors(
    const Eigen::Ref<const Eigen::MatrixXd>& content,
    const Eigen::Ref<const Eigen::MatrixXd>& result, int radius) {
  std::vector<double> errors;
  if (content.rows() == 0 || result.rows() == 0) return errors;
  absl::StatusOr<DtwResult> dtw = FastDtw(content, result, radius);
  if (!dtw.ok()) return dtw.status();
  errors.reserve(dtw->path.size());
  for (const auto& [i, j] : dtw->path) {
    errors.push_back((content.row(i) - result.row(j)).norm());
  }
  return errors;
}

Eigen::MatrixXd Velocities(const Eigen::Ref<const Eigen::MatrixXd>& positions,
                           double fps) {
  if (positions.rows() < 2) return Eigen::MatrixXd(0, positions.cols());
  const Eigen::Index n = positions.rows() - 1;
  return fps * (positions.bottomRows(n) - positions.topRows(n));
}

absl::StatusOr<StyleErrorResult> StyleErrors(
    const Eigen::Ref<const Eigen::MatrixXd>& result,
    const Eigen::Ref<const Eigen::MatrixXd>& style, int group_dims, int window,
    int hop) {
  if (group_dims <= 0 || result.cols() != style.cols() ||
      result.cols() % group_dims != 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "style error: result has ", result.cols(), " columns and style ",
        style.cols(), "; need equal multiples of ", group_dims));
  }
  if (window <= 0 || hop <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "style error: window ", window, " and hop ", hop, " must be positive"));
  }
  const WindowStats x = ComputeWindowStats(result, window, hop);
  const WindowStats s = ComputeWindowStats(style, window, hop);
  StyleErrorResult out;
  out.result_windows = static_cast<int>(x.mean.rows());
  out.style_windows = static_cast<int>(s.mean.rows());
  if (out.style_windows == 0) return out;
  const int groups = static_cast<int>(result.cols()) / group_dims;
  out.errors.reserve(out.result_windows);
  for (int k = 0; k < out.result_windows; ++k) {
    double best = std::numeric_limits<double>::infinity();
    for (int j = 0; j < out.style_windows; ++j) {
      double cost = 0.0;
      for (int g = 0; g < groups; ++g) {
        const int c = g * group_dims;
        cost += (x.mean.row(k).segment(c, group_dims) -
                 s.mean.row(j).segment(c, group_dims))
                    .norm();
        cost += (x.std.row(k).segment(c, group_dims) -
                 s.std.row(j).segment(c, group_dims))
                    .norm();
      }
      best = std::min(best, cost);
    }
    out.errors.push_back(best);
  }
  return out;
}

int EffectiveTrim(const MetricOptions& options) {
  if (options.trim) return *options.trim;
  return options.definition == Definition::kReference ? kDefaultTrim : 0;
}

absl::StatusOr<Metrics> ScoreSignals(const Signals& content,
                                     const Signals& style,
                                     const Signals& result,
                                     const MetricOptions& options) {
  const int trim = EffectiveTrim(options);
  if (absl::Status s = CheckTrim(trim); !s.ok()) return s;
  const bool reference = options.definition == Definition::kReference;
  const std::pair<const Signals*, const char*> roles[] = {
      {&content, "content"}, {&style, "style"}, {&result, "result"}};
  for (const auto& [signals, role] : roles) {
    const bool arms_ok = reference
                             ? signals->arms.cols() == kArmDims &&
                                   signals->arms.rows() == signals->hands.rows()
                             : signals->arms.size() == 0;
    if (signals->hands.cols() != kHandDims || !arms_ok) {
      return absl::InvalidArgumentError(absl::StrCat(
          role, ": signals were not extracted for the '",
          std::string(DefinitionName(options.definition)), "' definition"));
    }
  }

  Metrics m;
  m.definition = options.definition;
  m.trim = trim;
  const int tc = content.frames(), ts = style.frames();
  // The style error (eqs. 15-16) compares the result with the style alone:
  // the content's length cuts the result for the content error only.
  const int result_end = result.frames() - trim;
  m.result_clip_frames = result.frames();
  m.style_clip_frames = ts;
  m.result_frames = std::max(0, result_end - trim);
  m.style_frames = std::max(0, ts - 2 * trim);
  m.content_frames =
      ContentSpan(tc, ResultFrames(content, result, options.definition), trim,
                  options.definition)
          .second;
  absl::StatusOr<std::vector<double>> content_errors =
      ContentErrors(content, result, options);
  if (!content_errors.ok()) return content_errors.status();
  m.content_errors = *std::move(content_errors);

  absl::StatusOr<StyleErrorResult> style_errors =
      reference ? StyleErrors(Velocities(Rows(result.arms, trim, result_end)),
                              Velocities(Rows(style.arms, trim, ts - trim)), 3)
                : StyleErrors(Rows(result.hands, trim, result_end),
                              Rows(style.hands, trim, ts - trim), kHandDims);
  if (!style_errors.ok()) return style_errors.status();
  m.style_errors = std::move(style_errors->errors);
  m.result_windows = style_errors->result_windows;
  m.style_windows = style_errors->style_windows;
  m.content = Summarize(m.content_errors);
  m.style = Summarize(m.style_errors);
  return m;
}

std::string_view StyleErrorUnit(Definition definition) {
  return definition == Definition::kReference ? "m/s" : "m";
}

int MinStyleFrames(Definition definition) {
  return kStyleWindow + (definition == Definition::kReference ? 2 : 1);
}

std::optional<int> LargestStyleTrim(const Metrics& m) {
  const int spare = std::min(m.result_clip_frames, m.style_clip_frames) -
                    MinStyleFrames(m.definition);
  if (spare < 0) return std::nullopt;
  return std::min(spare / 2, kMaxTrim);
}

absl::StatusOr<Metrics> ComputeMetrics(const motion::Motion& content,
                                       const motion::Motion& style,
                                       const motion::Motion& result,
                                       const MetricOptions& options) {
  const std::pair<const motion::Motion*, const char*> roles[] = {
      {&content, "content"}, {&style, "style"}, {&result, "result"}};
  Signals signals[3];
  for (int k = 0; k < 3; ++k) {
    absl::StatusOr<Signals> s =
        ExtractSignals(*roles[k].first, options.definition);
    if (!s.ok()) {
      return absl::Status(
          s.status().code(),
          absl::StrCat(roles[k].second, ": ", s.status().message()));
    }
    signals[k] = *std::move(s);
  }
  return ScoreSignals(signals[0], signals[1], signals[2], options);
}

namespace {

// The trim of a per-frame error between two hand signals (`a`, `b`), once
// the trim and both signals' columns are checked; `what` names the errors in
// the message. One check for ContentErrors and ReferenceErrors.
absl::StatusOr<int> ErrorsTrim(const Signals& a, const Signals& b,
                               const MetricOptions& options,
                               std::string_view what) {
  const int trim = EffectiveTrim(options);
  if (absl::Status s = CheckTrim(trim); !s.ok()) return s;
  if (a.hands.cols() != kHandDims || b.hands.cols() != kHandDims) {
    return absl::InvalidArgumentError(
        absl::StrCat(std::string(what), ": hand signals must have 6 columns"));
  }
  return trim;
}

}  // namespace

absl::StatusOr<std::vector<double>> ContentErrors(
    const Signals& content, const Signals& result,
    const MetricOptions& options) {
  const absl::StatusOr<int> checked =
      ErrorsTrim(content, result, options, "content errors");
  if (!checked.ok()) return checked.status();
  const int trim = *checked;
  const int tr = ResultFrames(content, result, options.definition);
  const auto [first, count] =
      ContentSpan(content.frames(), tr, trim, options.definition);
  const Eigen::MatrixXd content_hands =
      Rows(content.hands, first, first + count);
  const Eigen::MatrixXd result_hands =
      options.definition == Definition::kReference
          ? Rows(result.hands, trim, trim + count)
          : Rows(result.hands, trim, tr - trim);
  return AlignedErrors(content_hands, result_hands, options.dtw_radius);
}

absl::StatusOr<std::vector<double>> ReferenceErrors(
    const Signals& result, const Signals& reference,
    const MetricOptions& options) {
  const absl::StatusOr<int> checked =
      ErrorsTrim(result, reference, options, "reference errors");
  if (!checked.ok()) return checked.status();
  const int trim = *checked;
  return AlignedErrors(Rows(result.hands, trim, result.frames() - trim),
                       Rows(reference.hands, trim, reference.frames() - trim),
                       options.dtw_radius);
}

}  // namespace gestyle::eval
