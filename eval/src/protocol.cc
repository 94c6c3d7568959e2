#include "gestyle/eval/protocol.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "gestyle/model/config.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rotation.h"
#include "gestyle/stylize/pipeline.h"

namespace gestyle::eval {
namespace {

absl::Status CheckArrays(const motion::Motion& m) {
  const size_t samples =
      static_cast<size_t>(std::max(m.num_frames, 0)) * m.num_joints();
  if (m.num_frames <= 0 || m.rotations.size() != samples ||
      m.translations.size() != samples) {
    return absl::InvalidArgumentError(absl::StrCat(
        "clip of ", m.num_frames, " frames holds ", m.rotations.size(),
        " rotations and ", m.translations.size(), " translations for ",
        m.num_joints(), " joints"));
  }
  return absl::OkStatus();
}

bool SameRate(double a, double b) {
  return std::abs(a - b) <= 1e-5 * std::max(std::abs(a), std::abs(b));
}

// Hips yaw about world up and Hips position of frame `f`.
std::pair<double, Eigen::Vector3d> HipsPlacement(const motion::Motion& m, int f,
                                                 int hips) {
  const auto r = motion::FrameRotations(m, f);
  const auto t = motion::FrameTranslations(m, f);
  const double yaw =
      motion::SplitSwingTwist(motion::GlobalRotation(m.skeleton, r, hips))
          .twist_angle;
  return {yaw, motion::GlobalPosition(m.skeleton, r, t, hips)};
}

std::string PairName(const ClipGroup& content, const ClipGroup& style) {
  return absl::StrCat(content.Name(), " x ", style.Name());
}

}  // namespace

absl::StatusOr<motion::Motion> JoinClips(absl::Span<const motion::Motion> clips,
                                         int transition_frames) {
  if (clips.empty()) return absl::InvalidArgumentError("join: no clips");
  if (transition_frames < 0 || transition_frames > 10000) {
    return absl::InvalidArgumentError(
        absl::StrCat("join: transition of ", transition_frames,
                     " frames is outside 0..10000"));
  }
  const motion::Motion& first = clips.front();
  int64_t frames = 0;
  for (size_t c = 0; c < clips.size(); ++c) {
    if (absl::Status s = CheckArrays(clips[c]); !s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("join: clip ", c, ": ", s.message()));
    }
    if (!clips[c].skeleton.SameStructure(first.skeleton)) {
      return absl::InvalidArgumentError(
          absl::StrCat("join: clip ", c, " has another skeleton than clip 0"));
    }
    if (!SameRate(clips[c].fps, first.fps)) {
      return absl::InvalidArgumentError(
          absl::StrCat("join: clip ", c, " is at ", clips[c].fps,
                       " fps, clip 0 at ", first.fps));
    }
    frames += clips[c].num_frames + (c > 0 ? transition_frames : 0);
  }
  const int joints = first.num_joints();
  if (frames * joints > (int64_t{1} << 26)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "join: ", frames, " frames x ", joints, " joints exceed 2^26 samples"));
  }
  const std::string_view hips_name = motion::BandaiProfile().upper[0];
  const std::optional<int> hips = first.skeleton.Find(hips_name);
  if (!hips) {
    return absl::NotFoundError(absl::StrCat("join: skeleton has no joint '",
                                            std::string(hips_name), "'"));
  }

  motion::Motion out = first;
  out.rotations.reserve(frames * joints);
  out.translations.reserve(frames * joints);
  for (size_t c = 1; c < clips.size(); ++c) {
    motion::Motion next = clips[c];
    const int last = out.num_frames - 1;
    const auto [yaw_a, hips_a] = HipsPlacement(out, last, *hips);
    const auto [yaw_b, hips_b] = HipsPlacement(next, 0, *hips);
    // Joint 0 is the root (depth-first order), so turning and shifting it
    // moves every joint: P' = R P + d.
    const Eigen::Quaterniond turn(
        Eigen::AngleAxisd(yaw_a - yaw_b, Eigen::Vector3d::UnitY()));
    Eigen::Vector3d shift = hips_a - turn * hips_b;
    shift.y() = 0.0;
    for (int f = 0; f < next.num_frames; ++f) {
      next.rotation(f, 0) = (turn * next.rotation(f, 0)).normalized();
      next.translation(f, 0) = turn * next.translation(f, 0) + shift;
    }
    for (int k = 1; k <= transition_frames; ++k) {
      const double alpha = static_cast<double>(k) / (transition_frames + 1);
      for (int j = 0; j < joints; ++j) {
        out.rotations.push_back(motion::ResampleSlerp(
            out.rotation(last, j), next.rotation(0, j), alpha));
        out.translations.push_back(motion::ResampleLerp(
            out.translation(last, j), next.translation(0, j), alpha));
      }
    }
    out.rotations.insert(out.rotations.end(), next.rotations.begin(),
                         next.rotations.end());
    out.translations.insert(out.translations.end(), next.translations.begin(),
                            next.translations.end());
    out.num_frames += transition_frames + next.num_frames;
  }
  return out;
}

namespace {

// A group loaded once: the motion at the model rate (joined when it has
// several clips), its metric signals and, once used as a style, its style;
// once measured, its quality.
struct LoadedGroup {
  motion::Motion motion;
  Signals signals;
  std::shared_ptr<const stylize::Style> style;
  std::optional<MotionQuality> quality;
  std::optional<Eigen::VectorXd> features;  // the style judge's
};

absl::StatusOr<motion::Motion> LoadAtModelRate(const std::string& path) {
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(path);
  if (!m.ok()) return m.status();
  if (stylize::IsModelRate(m->fps)) return m;
  absl::StatusOr<motion::Motion> r = motion::Resample(*m, model::kModelFps);
  if (!r.ok()) {
    return absl::Status(r.status().code(),
                        absl::StrCat(path, ": ", r.status().message()));
  }
  return r;
}

absl::Status Prefixed(const absl::Status& s, const std::string& prefix) {
  return absl::Status(s.code(), absl::StrCat(prefix, ": ", s.message()));
}

// A group's clips at the model rate, joined when there are several.
absl::StatusOr<motion::Motion> LoadGroupMotion(const ClipGroup& group) {
  std::vector<motion::Motion> motions;
  for (const ClipEntry& c : group.clips) {
    absl::StatusOr<motion::Motion> m = LoadAtModelRate(c.path);
    if (!m.ok()) return m.status();
    motions.push_back(*std::move(m));
  }
  if (motions.size() == 1) return std::move(motions.front());
  absl::StatusOr<motion::Motion> joined = JoinClips(motions);
  if (!joined.ok()) return Prefixed(joined.status(), group.Name());
  return joined;
}

class GroupCache {
 public:
  GroupCache(const std::vector<ClipGroup>& groups, Definition definition)
      : groups_(groups), definition_(definition) {}

  absl::StatusOr<LoadedGroup*> Get(int g) {
    if (auto it = loaded_.find(g); it != loaded_.end()) return it->second.get();
    const ClipGroup& group = groups_[g];
    absl::StatusOr<motion::Motion> motion = LoadGroupMotion(group);
    if (!motion.ok()) return motion.status();
    auto loaded = std::make_unique<LoadedGroup>();
    loaded->motion = *std::move(motion);
    absl::StatusOr<Signals> signals =
        ExtractSignals(loaded->motion, definition_);
    if (!signals.ok()) {
      return Prefixed(signals.status(), group.clips.front().path);
    }
    loaded->signals = *std::move(signals);
    LoadedGroup* raw = loaded.get();
    loaded_.emplace(g, std::move(loaded));
    return raw;
  }

  absl::StatusOr<std::shared_ptr<const stylize::Style>> Style(
      const model::Model& model, int g) {
    absl::StatusOr<LoadedGroup*> loaded = Get(g);
    if (!loaded.ok()) return loaded.status();
    if (!(*loaded)->style) {
      absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
          stylize::BuildStyle(model, (*loaded)->motion);
      if (!style.ok()) return Prefixed(style.status(), groups_[g].Name());
      (*loaded)->style = *std::move(style);
    }
    return (*loaded)->style;
  }

  // The style library of these groups, built once per set of groups.
  absl::StatusOr<std::shared_ptr<const stylize::Style>> Library(
      const model::Model& model, const std::vector<int>& members) {
    if (auto it = libraries_.find(members); it != libraries_.end()) {
      return it->second;
    }
    std::vector<motion::Motion> motions;
    std::vector<std::string> names;
    for (int g : members) {
      absl::StatusOr<LoadedGroup*> loaded = Get(g);
      if (!loaded.ok()) return loaded.status();
      motions.push_back((*loaded)->motion);
      names.push_back(groups_[g].Name());
    }
    absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
        stylize::BuildStyle(model, motions);
    if (!style.ok()) {
      return Prefixed(
          style.status(),
          absl::StrCat("style library [", absl::StrJoin(names, ", "), "]"));
    }
    libraries_.emplace(members, *style);
    return *style;
  }

  // The style judge's features of the group, computed once.
  absl::StatusOr<Eigen::VectorXd> Features(int g) {
    absl::StatusOr<LoadedGroup*> loaded = Get(g);
    if (!loaded.ok()) return loaded.status();
    if (!(*loaded)->features) {
      absl::StatusOr<Eigen::VectorXd> f =
          ComputeStyleFeatures((*loaded)->motion);
      if (!f.ok()) return Prefixed(f.status(), groups_[g].Name());
      (*loaded)->features = *std::move(f);
    }
    return *(*loaded)->features;
  }

  absl::StatusOr<MotionQuality> Quality(int g) {
    absl::StatusOr<LoadedGroup*> loaded = Get(g);
    if (!loaded.ok()) return loaded.status();
    if (!(*loaded)->quality) {
      absl::StatusOr<MotionQuality> q = MeasureQuality((*loaded)->motion);
      if (!q.ok()) return Prefixed(q.status(), groups_[g].Name());
      (*loaded)->quality = *q;
    }
    return *(*loaded)->quality;
  }

 private:
  const std::vector<ClipGroup>& groups_;
  Definition definition_;
  std::map<int, std::unique_ptr<LoadedGroup>> loaded_;
  std::map<std::vector<int>, std::shared_ptr<const stylize::Style>> libraries_;
};

absl::StatusOr<PairReport> EvaluatePair(const model::Model& model,
                                        const std::vector<ClipGroup>& groups,
                                        const EvalPair& pair,
                                        const EvalOptions& options,
                                        GroupCache& cache) {
  PairReport report;
  report.pair = pair;
  report.content = groups[pair.content].Name();
  report.style = groups[pair.style].Name();
  report.target_style = groups[pair.style].style;
  absl::StatusOr<LoadedGroup*> content = cache.Get(pair.content);
  if (!content.ok()) return content.status();
  absl::StatusOr<MotionQuality> content_quality = cache.Quality(pair.content);
  if (!content_quality.ok()) return content_quality.status();
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      cache.Style(model, pair.style);
  if (!style.ok()) return style.status();
  report.style_tokens = (*style)->num_tokens();
  absl::StatusOr<LoadedGroup*> style_group = cache.Get(pair.style);
  if (!style_group.ok()) return style_group.status();
  const Signals* reference = nullptr;
  if (pair.reference >= 0) {
    absl::StatusOr<LoadedGroup*> r = cache.Get(pair.reference);
    if (!r.ok()) return r.status();
    reference = &(*r)->signals;
    report.reference = groups[pair.reference].Name();
  }
  const std::string name = PairName(groups[pair.content], groups[pair.style]);
  auto fail = [&](const absl::Status& s) { return Prefixed(s, name); };

  for (stylize::Method method : options.methods) {
    absl::StatusOr<motion::Motion> result = stylize::StylizeOffline(
        model, **style, (*content)->motion,
        stylize::StylizeOptions{.method = method,
                                .lookahead_tokens = options.lookahead_tokens,
                                .strength = options.strengths.front(),
                                .foot_lock = options.foot_lock});
    if (!result.ok()) return fail(result.status());
    absl::StatusOr<Signals> signals =
        ExtractSignals(*result, options.metrics.definition);
    if (!signals.ok()) return fail(signals.status());
    absl::StatusOr<Metrics> metrics =
        ScoreSignals((*content)->signals, (*style_group)->signals, *signals,
                     options.metrics);
    if (!metrics.ok()) return fail(metrics.status());
    absl::StatusOr<MotionQuality> quality = MeasureQuality(*result);
    if (!quality.ok()) return fail(quality.status());
    MethodPairScore score{
        method,       ToScores(*metrics),
        std::nullopt, std::nullopt,
        *quality,     CompareQuality(*quality, *content_quality)};
    if (reference != nullptr) {
      absl::StatusOr<std::vector<double>> errors =
          ReferenceErrors(*signals, *reference, options.metrics);
      if (!errors.ok()) return fail(errors.status());
      score.reference = Summarize(*errors);
    }
    if (HasSwapWeights(method)) {
      absl::StatusOr<SwapDiagnostics> copying =
          DiagnoseCopying(model, **style, (*content)->motion, method);
      if (!copying.ok()) return fail(copying.status());
      score.copying = *copying;
    }
    report.methods.push_back(std::move(score));
  }
  if (reference != nullptr) {
    absl::StatusOr<Metrics> c = ScoreSignals(
        (*content)->signals, (*content)->signals, *reference, options.metrics);
    if (!c.ok()) return fail(c.status());
    absl::StatusOr<Metrics> s =
        ScoreSignals((*style_group)->signals, (*style_group)->signals,
                     *reference, options.metrics);
    if (!s.ok()) return fail(s.status());
    report.table1_content = ToScores(*c);
    report.table1_style = ToScores(*s);
  }
  return report;
}

// The groups a library pair reads, loaded.
struct LibraryInputs {
  LoadedGroup* content = nullptr;
  MotionQuality content_quality;
  std::vector<LoadedGroup*> references;
  std::vector<LoadedGroup*> library;
  std::vector<std::string> library_names;
};

absl::StatusOr<GroundTruthScore> ScoreAgainstTruth(
    const RowId& row, const motion::Motion& motion, const LibraryInputs& inputs,
    const MetricOptions& options) {
  GroundTruthScore score;
  score.row = row;
  absl::StatusOr<Signals> signals = ExtractSignals(motion, options.definition);
  if (!signals.ok()) return signals.status();
  for (const LoadedGroup* reference : inputs.references) {
    absl::StatusOr<std::vector<double>> errors =
        ReferenceErrors(*signals, reference->signals, options);
    if (!errors.ok()) return errors.status();
    score.reference.push_back(Summarize(*errors));
    absl::StatusOr<Metrics> metrics = ScoreSignals(
        inputs.content->signals, reference->signals, *signals, options);
    if (!metrics.ok()) return metrics.status();
    score.style.push_back(metrics->style);
  }
  absl::StatusOr<std::vector<double>> content =
      ContentErrors(inputs.content->signals, *signals, options);
  if (!content.ok()) return content.status();
  score.content = Summarize(*content);
  for (size_t k = 0; k < inputs.library.size(); ++k) {
    absl::StatusOr<std::vector<double>> errors =
        ContentErrors(inputs.library[k]->signals, *signals, options);
    if (!errors.ok()) return errors.status();
    const std::optional<double> mean = Summarize(*errors).mean;
    if (mean && (!score.nearest_library || *mean < *score.nearest_library)) {
      score.nearest_library = mean;
      score.nearest_library_clip = inputs.library_names[k];
    }
  }
  absl::StatusOr<MotionQuality> quality = MeasureQuality(motion);
  if (!quality.ok()) return quality.status();
  score.quality = *quality;
  score.against_content = CompareQuality(*quality, inputs.content_quality);
  return score;
}

// The judge's verdicts on features of a motion of `content`; absent when
// the judge has no classifiers for it (JudgedContent::error).
absl::StatusOr<std::optional<StyleJudgement>> JudgeFeatures(
    StyleJudge& judge, const std::string& content,
    const Eigen::VectorXd& features) {
  if (!judge.ForContent(content).ok()) return std::nullopt;
  absl::StatusOr<StyleJudgement> judgement = judge.Judge(content, features);
  if (!judgement.ok()) return judgement.status();
  return std::optional<StyleJudgement>(*std::move(judgement));
}

// The groups a library pair reads, loaded, with the report's names and the
// references' quality and verdicts. Its own step: every load and its error
// come before any stylizing.
absl::Status LoadLibraryInputs(const std::vector<ClipGroup>& groups,
                               const LibraryPair& pair,
                               const std::string& content_name,
                               GroupCache& cache, StyleJudge& judge,
                               LibraryInputs& inputs,
                               LibraryPairReport& report) {
  absl::StatusOr<LoadedGroup*> content = cache.Get(pair.content);
  if (!content.ok()) return content.status();
  inputs.content = *content;
  absl::StatusOr<MotionQuality> content_quality = cache.Quality(pair.content);
  if (!content_quality.ok()) return content_quality.status();
  inputs.content_quality = *content_quality;
  for (int r : pair.references) {
    absl::StatusOr<LoadedGroup*> loaded = cache.Get(r);
    if (!loaded.ok()) return loaded.status();
    inputs.references.push_back(*loaded);
    report.references.push_back(groups[r].Name());
    absl::StatusOr<MotionQuality> quality = cache.Quality(r);
    if (!quality.ok()) return quality.status();
    report.reference_quality.push_back(*quality);
    absl::StatusOr<Eigen::VectorXd> features = cache.Features(r);
    if (!features.ok()) return features.status();
    absl::StatusOr<std::optional<StyleJudgement>> judgement =
        JudgeFeatures(judge, content_name, *features);
    if (!judgement.ok()) {
      return Prefixed(judgement.status(), groups[r].Name());
    }
    report.reference_judgements.push_back(*std::move(judgement));
  }
  for (int l : pair.library) {
    absl::StatusOr<LoadedGroup*> loaded = cache.Get(l);
    if (!loaded.ok()) return loaded.status();
    inputs.library.push_back(*loaded);
    inputs.library_names.push_back(groups[l].Name());
  }
  report.library = inputs.library_names;
  return absl::OkStatus();
}

// One library pair's rows: each motion scored against the truth and judged,
// appended to the report. Its own unit: the content, the reconstruction and
// every method's rows go through the same scoring.
struct PairRows {
  const model::Model& model;
  const stylize::Style& style;
  const LibraryInputs& inputs;
  const EvalOptions& options;
  GroupCache& cache;
  StyleJudge& judge;
  int content_group;
  const std::string& content_name;
  std::string name;  // for messages: "<content> in <style>"
  LibraryPairReport& report;

  absl::Status Score(const RowId& row, const motion::Motion& motion) {
    const std::string where = absl::StrCat(name, ", ", RowName(row));
    absl::StatusOr<GroundTruthScore> s =
        ScoreAgainstTruth(row, motion, inputs, options.metrics);
    if (!s.ok()) return Prefixed(s.status(), where);
    absl::StatusOr<Eigen::VectorXd> features =
        row.kind == RowKind::kContent ? cache.Features(content_group)
                                      : ComputeStyleFeatures(motion);
    if (!features.ok()) return Prefixed(features.status(), where);
    absl::StatusOr<std::optional<StyleJudgement>> judgement =
        JudgeFeatures(judge, content_name, *features);
    if (!judgement.ok()) return Prefixed(judgement.status(), where);
    s->judgement = *std::move(judgement);
    report.rows.push_back(*std::move(s));
    return absl::OkStatus();
  }

  absl::StatusOr<motion::Motion> Stylize(stylize::Method method,
                                         float strength) const {
    absl::StatusOr<motion::Motion> result = stylize::StylizeOffline(
        model, style, inputs.content->motion,
        stylize::StylizeOptions{.method = method,
                                .lookahead_tokens = options.lookahead_tokens,
                                .strength = strength,
                                .foot_lock = options.foot_lock});
    if (!result.ok()) return Prefixed(result.status(), name);
    return result;
  }

  // The copying diagnostics, then the rows in the report's order: the
  // content, the reconstruction, each method at each strength.
  absl::Status Run() {
    for (stylize::Method method : options.methods) {
      if (!HasSwapWeights(method)) continue;
      absl::StatusOr<SwapDiagnostics> copying =
          DiagnoseCopying(model, style, inputs.content->motion, method);
      if (!copying.ok()) return Prefixed(copying.status(), name);
      report.copying.push_back(MethodCopying{method, *copying});
    }
    if (absl::Status s = Score({RowKind::kContent}, inputs.content->motion);
        !s.ok()) {
      return s;
    }
    // Strength 0 is the content itself; the reconstruction row shows what
    // the auto-encoder alone makes of it (its loss of speed, its wobble).
    absl::StatusOr<motion::Motion> reconstruction = stylize::StylizeOffline(
        model, style, inputs.content->motion,
        stylize::StylizeOptions{.method = stylize::Method::kSoft,
                                .lookahead_tokens = options.lookahead_tokens,
                                .strength = 0.0f,
                                .foot_lock = options.foot_lock,
                                .raw_decoder_output = true});
    if (!reconstruction.ok()) return Prefixed(reconstruction.status(), name);
    if (absl::Status s = Score({RowKind::kReconstruction}, *reconstruction);
        !s.ok()) {
      return s;
    }
    for (stylize::Method method : options.methods) {
      for (float strength : options.strengths) {
        absl::StatusOr<motion::Motion> result = Stylize(method, strength);
        if (!result.ok()) return result.status();
        if (absl::Status s =
                Score({RowKind::kMethod, method, strength}, *result);
            !s.ok()) {
          return s;
        }
      }
    }
    return absl::OkStatus();
  }
};

absl::StatusOr<LibraryPairReport> EvaluateLibraryPair(
    const model::Model& model, const std::vector<ClipGroup>& groups,
    const LibraryPair& pair, const EvalOptions& options, GroupCache& cache,
    StyleJudge& judge) {
  LibraryPairReport report;
  report.pair = pair;
  report.content = groups[pair.content].Name();
  report.target_style = pair.target_style;
  const std::string& content_name = groups[pair.content].content;
  LibraryInputs inputs;
  if (absl::Status s = LoadLibraryInputs(groups, pair, content_name, cache,
                                         judge, inputs, report);
      !s.ok()) {
    return s;
  }
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      cache.Library(model, pair.library);
  if (!style.ok()) return style.status();
  report.library_tokens = (*style)->num_tokens();
  PairRows rows{model,
                **style,
                inputs,
                options,
                cache,
                judge,
                pair.content,
                content_name,
                absl::StrCat(report.content, " in ", pair.target_style),
                report};
  if (absl::Status s = rows.Run(); !s.ok()) return s;
  return report;
}

absl::Status CheckOptions(const EvalOptions& options) {
  if (options.methods.empty()) {
    return absl::InvalidArgumentError("evaluation: no methods");
  }
  if (options.protocols.empty()) {
    return absl::InvalidArgumentError("evaluation: no protocols");
  }
  if (options.lookahead_tokens < 0 ||
      options.lookahead_tokens > model::kMaxLookahead) {
    return absl::InvalidArgumentError(
        absl::StrCat("evaluation: lookahead ", options.lookahead_tokens,
                     " is outside 0..", model::kMaxLookahead));
  }
  if (options.limit < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("evaluation: limit ", options.limit, " is negative"));
  }
  const int trim = EffectiveTrim(options.metrics);
  if (trim < 0 || trim > kMaxTrim) {
    return absl::InvalidArgumentError(
        absl::StrCat("evaluation: trim ", trim, " is outside 0..", kMaxTrim));
  }
  if (options.strengths.empty()) {
    return absl::InvalidArgumentError("evaluation: no strengths");
  }
  for (float s : options.strengths) {
    if (absl::Status st = stylize::CheckStrength(s, "evaluation"); !st.ok()) {
      return st;
    }
  }
  if (options.style_library == StyleLibrary::kSingle) {
    if (options.strengths.size() != 1) {
      return absl::InvalidArgumentError(absl::StrCat(
          "evaluation: the single-clip protocol takes one strength, got ",
          options.strengths.size(),
          " (sweeps are for the leave-one-content-out library)"));
    }
  } else if (options.protocols.size() != 1 ||
             options.protocols.front() != Protocol::kInter) {
    return absl::InvalidArgumentError(
        "evaluation: the leave-one-content-out library is an inter protocol "
        "(the library holds other contents); give the inter protocol only");
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::vector<JudgeSample>> LoadJudgeSamples(
    absl::Span<const ClipGroup> groups) {
  std::vector<JudgeSample> samples;
  for (const ClipGroup& group : groups) {
    if (group.style == kNeutralStyle) continue;
    absl::StatusOr<motion::Motion> motion = LoadGroupMotion(group);
    if (!motion.ok()) return Prefixed(motion.status(), "style judge");
    absl::StatusOr<Eigen::VectorXd> features = ComputeStyleFeatures(*motion);
    if (!features.ok()) {
      return Prefixed(features.status(),
                      absl::StrCat("style judge: ", group.Name()));
    }
    samples.push_back(JudgeSample{group.Name(), group.content, group.style,
                                  *std::move(features)});
  }
  return samples;
}

namespace {

// The first `limit` pairs (every pair for 0).
template <typename Pair>
void LimitPairs(int limit, std::vector<Pair>& pairs) {
  if (limit > 0 && pairs.size() > static_cast<size_t>(limit)) {
    pairs.resize(limit);
  }
}

// `evaluate` on each pair in order, telling `progress` as each starts (by
// `name`) and once when the phase is done; the first error stops it.
template <typename Pair, typename Name, typename Evaluate>
auto EvaluateAll(std::string_view phase, const std::vector<Pair>& pairs,
                 const ProgressFn& progress, Name name, Evaluate evaluate)
    -> absl::StatusOr<std::vector<
        typename std::invoke_result_t<Evaluate, const Pair&>::value_type>> {
  std::vector<typename std::invoke_result_t<Evaluate, const Pair&>::value_type>
      reports;
  const int64_t total = static_cast<int64_t>(pairs.size());
  for (size_t k = 0; k < pairs.size(); ++k) {
    if (progress) {
      const std::string pair = name(pairs[k]);
      progress({phase, static_cast<int64_t>(k), total, pair});
    }
    auto report = evaluate(pairs[k]);
    if (!report.ok()) return report.status();
    reports.push_back(*std::move(report));
  }
  if (progress) progress({phase, total, total, {}});
  return reports;
}

// The judge's classifiers for each content of the pairs (sorted), or why
// there are none.
std::vector<JudgedContent> DescribeJudgedContents(
    StyleJudge& judge, const std::vector<ClipGroup>& groups,
    const std::vector<LibraryPair>& pairs) {
  std::set<std::string> contents;
  for (const LibraryPair& p : pairs) contents.insert(groups[p.content].content);
  std::vector<JudgedContent> out;
  for (const std::string& content : contents) {
    JudgedContent jc;
    jc.content = content;
    absl::StatusOr<const HeldOutClassifiers*> fitted =
        judge.ForContent(content);
    if (fitted.ok()) {
      jc.training_takes = (*fitted)->full.training_samples();
      jc.classes = (*fitted)->full.classes();
      jc.shrinkage_full = (*fitted)->full.shrinkage();
      jc.shrinkage_dynamics = (*fitted)->dynamics.shrinkage();
    } else {
      jc.error = std::string(fitted.status().message());
    }
    out.push_back(std::move(jc));
  }
  return out;
}

absl::StatusOr<LibraryReport> EvaluateLibrary(
    const model::Model& model, const std::vector<ClipGroup>& groups,
    const std::vector<std::string>& contents, const EvalOptions& options,
    GroupCache& cache, const ProgressFn& progress) {
  std::vector<LibraryPair> pairs =
      BuildLibraryPairs(groups, contents, options.styles);
  if (pairs.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "evaluation: no leave-one-content-out pairs (each needs a content "
        "clip, a real performance of its content in the target style and "
        "a clip of that style of another content): ",
        NoPairsReason(groups, contents, options.styles)));
  }
  LimitPairs(options.limit, pairs);
  absl::StatusOr<std::vector<JudgeSample>> samples = LoadJudgeSamples(groups);
  if (!samples.ok()) return samples.status();
  StyleJudge judge(*std::move(samples));
  LibraryReport library;
  library.judge.styles = judge.styles();
  library.judge.takes = judge.samples();
  for (absl::string_view style : absl::StrSplit(model.metadata().holdout_styles,
                                                ',', absl::SkipWhitespace())) {
    library.judge.held_out_styles.emplace_back(
        absl::StripAsciiWhitespace(style));
  }
  library.judge.contents = DescribeJudgedContents(judge, groups, pairs);
  absl::StatusOr<std::vector<LibraryPairReport>> reports = EvaluateAll(
      "library", pairs, progress,
      [&](const LibraryPair& p) {
        return absl::StrCat(groups[p.content].Name(), " in ", p.target_style);
      },
      [&](const LibraryPair& p) {
        return EvaluateLibraryPair(model, groups, p, options, cache, judge);
      });
  if (!reports.ok()) return reports.status();
  library.pairs = *std::move(reports);
  library.rows = AggregateRows(library.pairs);
  library.real = AggregateReferenceQuality(library.pairs);
  library.judge.rows =
      AggregateJudgements(library.pairs, library.judge.held_out_styles);
  std::vector<MethodCopying> copying;
  for (const LibraryPairReport& p : library.pairs) {
    copying.insert(copying.end(), p.copying.begin(), p.copying.end());
  }
  library.copying = AggregateCopying(copying, options.methods);
  return library;
}

absl::StatusOr<ProtocolReport> EvaluateProtocol(
    const model::Model& model, const std::vector<ClipGroup>& groups,
    Protocol protocol, const std::vector<std::string>& contents,
    const EvalOptions& options, GroupCache& cache, const ProgressFn& progress) {
  ProtocolReport pr;
  pr.protocol = protocol;
  std::vector<EvalPair> pairs =
      BuildPairs(groups, protocol, contents, options.styles);
  if (pairs.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("evaluation: the ", std::string(ProtocolName(protocol)),
                     " protocol has no pairs: ",
                     NoPairsReason(groups, contents, options.styles)));
  }
  LimitPairs(options.limit, pairs);
  absl::StatusOr<std::vector<PairReport>> reports = EvaluateAll(
      ProtocolName(protocol), pairs, progress,
      [&](const EvalPair& p) {
        return PairName(groups[p.content], groups[p.style]);
      },
      [&](const EvalPair& p) {
        return EvaluatePair(model, groups, p, options, cache);
      });
  if (!reports.ok()) return reports.status();
  pr.pairs = *std::move(reports);
  pr.methods = AggregateMethods(pr.pairs, options.methods);
  pr.table1 = AggregateTable1(pr.pairs);
  std::vector<MethodCopying> copying;
  for (const PairReport& p : pr.pairs) {
    for (const MethodPairScore& m : p.methods) {
      if (m.copying) copying.push_back(MethodCopying{m.method, *m.copying});
    }
  }
  pr.copying = AggregateCopying(copying, options.methods);
  return pr;
}

}  // namespace

absl::StatusOr<EvalReport> RunEvaluation(const model::Model& model,
                                         absl::Span<const ClipEntry> clips,
                                         const EvalOptions& options,
                                         const ProgressFn& progress) {
  if (absl::Status s = CheckOptions(options); !s.ok()) return s;
  EvalReport report;
  report.definition = options.metrics.definition;
  report.trim = EffectiveTrim(options.metrics);
  report.lookahead_tokens = options.lookahead_tokens;
  report.foot_lock = options.foot_lock;
  report.dtw_radius = options.metrics.dtw_radius;
  report.join = options.join;
  report.style_library = options.style_library;
  report.contents =
      options.contents.empty() ? GestureContents(clips) : options.contents;
  report.strengths = options.strengths;
  report.model_id = model.id();
  report.clips = static_cast<int>(clips.size());
  const std::vector<ClipGroup> groups = GroupClips(clips, options.join);
  report.groups = static_cast<int>(groups.size());
  GroupCache cache(groups, options.metrics.definition);

  if (options.style_library == StyleLibrary::kLeaveOneContentOut) {
    absl::StatusOr<LibraryReport> library = EvaluateLibrary(
        model, groups, report.contents, options, cache, progress);
    if (!library.ok()) return library.status();
    report.library = *std::move(library);
    return report;
  }
  for (Protocol protocol : options.protocols) {
    absl::StatusOr<ProtocolReport> pr = EvaluateProtocol(
        model, groups, protocol, report.contents, options, cache, progress);
    if (!pr.ok()) return pr.status();
    report.protocols.push_back(*std::move(pr));
  }
  return report;
}

}  // namespace gestyle::eval
