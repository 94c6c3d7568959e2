// `gestyle metrics`: the paper's content and style errors of one result,
// its motion quality beside the content's, and the style judge's verdicts.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "commands.h"
#include "common.h"
#include "eval_common.h"
#include "gestyle/eval/metrics.h"
#include "gestyle/eval/protocol.h"
#include "gestyle/eval/quality.h"
#include "gestyle/eval/style_judge.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/dataset_names.h"

namespace gestyle::cli {
namespace {

void PrintSummaryLine(const char* name, const eval::Summary& s,
                      std::string_view unit, const std::string& counts) {
  std::printf("  %-14s mean %-12s worst %-12s w25 %-12s (%s)\n", name,
              Figure(s.mean, unit).c_str(), Figure(s.worst, unit).c_str(),
              Figure(s.w25, unit).c_str(), counts.c_str());
}

// Frames at the metric rate, with their duration: "221 frames (3.68 s)".
std::string Frames(int frames) {
  return absl::StrFormat("%d frames (%.2f s)", frames,
                         static_cast<double>(frames) / eval::kMetricFps);
}

// Why a style error is missing and what would give one.
void PrintNoStyleError(const eval::Metrics& m) {
  const int need = eval::MinStyleFrames(m.definition);
  std::printf(
      "  no style error: the result and the style clip each need at least "
      "%s at %d fps,\n"
      "    %s for one style window plus the trim of %d frames at each end;\n"
      "    the result has %s, the style clip %s;\n",
      Frames(need + 2 * m.trim).c_str(), eval::kMetricFps, Frames(need).c_str(),
      m.trim, Frames(m.result_clip_frames).c_str(),
      Frames(m.style_clip_frames).c_str());
  if (std::optional<int> trim = eval::LargestStyleTrim(m)) {
    std::printf("    --trim %d or less gives one\n", *trim);
  } else {
    std::printf("    not even --trim 0 gives one: use longer clips\n");
  }
}

// The result's motion quality beside the content's (quality.h).
void PrintQuality(const eval::MotionQuality& result,
                  const eval::MotionQuality& content,
                  const eval::QualityAgainstContent& against) {
  std::printf("  motion quality, result (content):\n");
  std::printf("    rotation step p99 %s (%s), pops %s the content's\n",
              Figure(result.rotation_step_p99_deg, "deg").c_str(),
              Figure(content.rotation_step_p99_deg, "deg").c_str(),
              Figure(against.rotation_step_ratio, "x").c_str());
  std::printf("    foot skate %s (%s)\n",
              Figure(result.foot_skate_cm_per_s, "cm/s").c_str(),
              Figure(content.foot_skate_cm_per_s, "cm/s").c_str());
  std::printf("    foot contact share left %s (%s), right %s (%s)\n",
              Figure(result.contact_share_left).c_str(),
              Figure(content.contact_share_left).c_str(),
              Figure(result.contact_share_right).c_str(),
              Figure(content.contact_share_right).c_str());
  std::printf(
      "    penetration %s below the content's lowest foot joint (worst "
      "frame)\n",
      Figure(against.penetration_cm, "cm").c_str());
}

// The style judge's verdicts on one result (`gestyle metrics --data`).
struct ResultJudgement {
  std::string content;       // held out of the judge's training
  std::string target_style;  // empty: none given
  int training_takes = 0;
  eval::StyleJudgement judgement;
};

absl::StatusOr<ResultJudgement> JudgeResult(const motion::Motion& result,
                                            const std::string& data_dir,
                                            const std::string& content,
                                            const std::string& target_style) {
  absl::StatusOr<eval::DataSet> data = eval::ScanDataDir(data_dir);
  if (!data.ok()) return data.status();
  absl::StatusOr<std::vector<eval::JudgeSample>> samples =
      eval::LoadJudgeSamples(eval::GroupClips(data->clips, /*join=*/false));
  if (!samples.ok()) return samples.status();
  eval::StyleJudge judge(*std::move(samples));
  absl::StatusOr<const eval::HeldOutClassifiers*> fitted =
      judge.ForContent(content);
  if (!fitted.ok()) {
    return absl::Status(
        fitted.status().code(),
        absl::StrCat(data_dir, ": ", fitted.status().message()));
  }
  absl::StatusOr<Eigen::VectorXd> features = eval::ComputeStyleFeatures(result);
  if (!features.ok()) return features.status();
  absl::StatusOr<eval::StyleJudgement> judgement =
      judge.Judge(content, *features);
  if (!judgement.ok()) return judgement.status();
  return ResultJudgement{content, target_style,
                         (*fitted)->full.training_samples(),
                         *std::move(judgement)};
}

json ResultJudgementJson(const ResultJudgement& r) {
  json j;
  j["definition"] =
      "leave-one-content-out shrinkage LDA on upper-body joint rotations in "
      "the body frame (eval/include/gestyle/eval/style_judge.h)";
  j["content"] = r.content;
  j["target_style"] =
      r.target_style.empty() ? json(nullptr) : json(r.target_style);
  j["training_takes"] = r.training_takes;
  j["classes"] = r.judgement.full.classes;
  j["chance"] = 1.0 / static_cast<double>(r.judgement.full.classes.size());
  for (eval::FeatureSet set :
       {eval::FeatureSet::kFull, eval::FeatureSet::kDynamics}) {
    const eval::JudgeVerdict& v = r.judgement.verdict(set);
    json scores = json::object();
    for (size_t k = 0; k < v.classes.size(); ++k) {
      scores[v.classes[k]] = v.scores[k];
    }
    json one = {{"predicted", v.predicted_style()}, {"scores", scores}};
    if (!r.target_style.empty()) {
      one["recognised"] = v.Recognises(r.target_style);
      one["target_score"] = Optional(v.ScoreOf(r.target_style));
    }
    j[Str(eval::FeatureSetName(set))] = one;
  }
  return j;
}

void PrintResultJudgement(const ResultJudgement& r) {
  const eval::StyleJudgement& j = r.judgement;
  std::printf(
      "style judge: shrinkage LDA fitted on %d real takes of contents other "
      "than '%s', %zu styles (chance %.0f %%)\n",
      r.training_takes, r.content.c_str(), j.full.classes.size(),
      100.0 / j.full.classes.size());
  if (!r.target_style.empty() && !j.full.ScoreOf(r.target_style)) {
    std::printf("  target style '%s' is not among them\n",
                r.target_style.c_str());
  }
  for (eval::FeatureSet set :
       {eval::FeatureSet::kFull, eval::FeatureSet::kDynamics}) {
    const eval::JudgeVerdict& v = j.verdict(set);
    std::string target;
    if (!r.target_style.empty()) {
      target = absl::StrFormat(
          "; target %s %s (score %s)", r.target_style,
          v.Recognises(r.target_style) ? "recognised" : "not recognised",
          v.ScoreOf(r.target_style)
              ? absl::StrFormat("%.3f", *v.ScoreOf(r.target_style))
              : std::string("n/a"));
    }
    std::printf("  %-9s predicted %s (score %.3f)%s\n",
                Str(eval::FeatureSetName(set)).c_str(),
                v.predicted_style().c_str(), v.scores[v.predicted],
                target.c_str());
  }
  std::printf("  scores (posterior)  %8s %8s\n", "full", "dynamics");
  for (size_t k = 0; k < j.full.classes.size(); ++k) {
    const std::string& style = j.full.classes[k];
    std::printf("    %-16s  %8.3f %8.3f%s\n", style.c_str(), j.full.scores[k],
                j.dynamics.ScoreOf(style).value_or(0.0),
                style == r.target_style ? "  <- target" : "");
  }
}

}  // namespace

namespace {

// The options and their help.
options::Command MetricsUsage() {
  return options::Command(
      "gestyle metrics",
      "gestyle metrics --result R.bvh [--content C.bvh --style S.bvh] "
      "[--definition reference|paper-text] [--trim N] [--data DIR "
      "[--content-name X] [--target-style S]] [--json]",
      {{.name = "content",
        .value_name = "C.bvh",
        .help = "content BVH (any frame rate)"},
       {.name = "style", .value_name = "S.bvh", .help = "style BVH"},
       {.name = "result", .value_name = "R.bvh", .help = "stylized result BVH"},
       kDefinitionOption,
       kTrimOption,
       {.name = "data",
        .value_name = "DIR",
        .help = "real takes (*_{content}_{style}_{id}.bvh) for the style "
                "judge: its prediction and per-style scores of the result"},
       {.name = "content-name",
        .value_name = "X",
        .help = "the result's content, left out of the judge's training",
        .default_value = "the content of --content's file name"},
       {.name = "target-style",
        .value_name = "S",
        .help = "the style the result should show",
        .default_value = "the style of --style's file name"},
       {.name = "json", .help = "print a JSON object instead of text"}});
}

// The judge's names for the result: its content (left out of the judge's
// training) and target style, from the options or the clips' file names.
absl::Status JudgeNames(const options::Values& args, std::string& content_name,
                        std::string& target_style) {
  auto named = [&](const char* role) -> std::optional<motion::ClipName> {
    return args.Has(role) ? motion::ParseClipName(*args.Get(role))
                          : std::nullopt;
  };
  if (args.Has("content-name")) {
    content_name = *args.Get("content-name");
  } else if (std::optional<motion::ClipName> c = named("content")) {
    content_name = c->content;
  } else {
    return absl::InvalidArgumentError(
        "option --data: the judge leaves the result's content out of "
        "its training; give --content-name (or a --content file named "
        "*_{content}_{style}_{id}.bvh)");
  }
  if (args.Has("target-style")) {
    target_style = *args.Get("target-style");
  } else if (std::optional<motion::ClipName> st = named("style")) {
    target_style = st->style;
  }
  return absl::OkStatus();
}

// The paper's errors of a result and its motion quality beside the
// content's.
struct PaperFigures {
  eval::Metrics metrics;
  // Clips too short for a style window at the default trim still get a
  // style error, at the largest trim that gives one, reported as such.
  std::optional<eval::Metrics> at_largest_trim;
  eval::MotionQuality content_quality;
  eval::MotionQuality result_quality;
  eval::QualityAgainstContent against;
};

absl::StatusOr<PaperFigures> ScorePaper(const motion::Motion& content,
                                        const motion::Motion& style,
                                        const motion::Motion& result,
                                        const eval::MetricOptions& options) {
  PaperFigures f;
  absl::StatusOr<eval::Metrics> metrics =
      eval::ComputeMetrics(content, style, result, options);
  if (!metrics.ok()) return metrics.status();
  f.metrics = *std::move(metrics);
  if (!f.metrics.style.mean && !options.trim) {
    if (std::optional<int> trim = eval::LargestStyleTrim(f.metrics)) {
      eval::MetricOptions retry = options;
      retry.trim = *trim;
      absl::StatusOr<eval::Metrics> m =
          eval::ComputeMetrics(content, style, result, retry);
      if (!m.ok()) return m.status();
      f.at_largest_trim = *std::move(m);
    }
  }
  absl::StatusOr<eval::MotionQuality> content_quality =
      eval::MeasureQuality(content);
  if (!content_quality.ok()) return content_quality.status();
  f.content_quality = *content_quality;
  absl::StatusOr<eval::MotionQuality> result_quality =
      eval::MeasureQuality(result);
  if (!result_quality.ok()) return result_quality.status();
  f.result_quality = *result_quality;
  f.against = eval::CompareQuality(f.result_quality, f.content_quality);
  return f;
}

json PaperFiguresJson(const PaperFigures& f, const options::Values& args,
                      const std::optional<ResultJudgement>& judgement) {
  const std::string_view style_unit =
      eval::StyleErrorUnit(f.metrics.definition);
  json j;
  j["definition"] = Str(eval::DefinitionName(f.metrics.definition));
  j["trim"] = f.metrics.trim;
  j["fps"] = eval::kMetricFps;
  j["files"] = {{"content", *args.Get("content")},
                {"style", *args.Get("style")},
                {"result", *args.Get("result")}};
  if (judgement) {
    j["files"]["data"] = *args.Get("data");
    j["judge"] = ResultJudgementJson(*judgement);
  }
  j["units"] = {
      {"content", Str(eval::kContentErrorUnit)},
      {"style", Str(style_unit)},
      {"trim", "frames"},
      {"frames", absl::StrCat("frames at ", eval::kMetricFps, " fps")}};
  j["content"] = SummaryJson(f.metrics.content);
  j["content"]["frames"] = f.metrics.content_frames;
  j["style"] = SummaryJson(f.metrics.style);
  j["style"]["result_windows"] = f.metrics.result_windows;
  j["style"]["style_windows"] = f.metrics.style_windows;
  j["style"]["result_frames"] = f.metrics.result_frames;
  j["style"]["style_frames"] = f.metrics.style_frames;
  j["style"]["min_frames"] = eval::MinStyleFrames(f.metrics.definition);
  const std::optional<int> largest = eval::LargestStyleTrim(f.metrics);
  j["style"]["largest_trim"] = largest ? json(*largest) : json(nullptr);
  if (f.at_largest_trim) {
    j["style"]["at_largest_trim"] = SummaryJson(f.at_largest_trim->style);
    j["style"]["at_largest_trim"]["trim"] = f.at_largest_trim->trim;
    j["style"]["at_largest_trim"]["result_windows"] =
        f.at_largest_trim->result_windows;
    j["style"]["at_largest_trim"]["style_windows"] =
        f.at_largest_trim->style_windows;
  }
  j["quality"] = {{"content", QualityJson(f.content_quality)},
                  {"result", QualityJson(f.result_quality, f.against)}};
  return j;
}

void PrintPaperFigures(const PaperFigures& f) {
  const std::string_view style_unit =
      eval::StyleErrorUnit(f.metrics.definition);
  std::printf(
      "definition %s, trim %d frames (%.2f s) at each end, clips at %d fps\n",
      Str(eval::DefinitionName(f.metrics.definition)).c_str(), f.metrics.trim,
      static_cast<double>(f.metrics.trim) / eval::kMetricFps, eval::kMetricFps);
  std::printf(
      "  content error: hand position distance (m); style error: %s (%s)\n",
      f.metrics.definition == eval::Definition::kReference
          ? "arm velocity statistics"
          : "hand position statistics",
      std::string(style_unit).c_str());
  PrintSummaryLine(
      "content error", f.metrics.content, eval::kContentErrorUnit,
      absl::StrCat(f.metrics.content.count, " aligned pairs over ",
                   Frames(f.metrics.content_frames), " of content"));
  PrintSummaryLine(
      "style error", f.metrics.style, style_unit,
      absl::StrCat(f.metrics.result_windows, " result windows against ",
                   f.metrics.style_windows, " style windows of ",
                   Frames(eval::kStyleWindow)));
  if (!f.metrics.style.mean) PrintNoStyleError(f.metrics);
  if (f.at_largest_trim) {
    PrintSummaryLine(
        absl::StrCat("  at --trim ", f.at_largest_trim->trim).c_str(),
        f.at_largest_trim->style, style_unit,
        absl::StrCat(f.at_largest_trim->result_windows,
                     " result windows against ",
                     f.at_largest_trim->style_windows,
                     " style windows; a smaller trim than the tables' ",
                     f.metrics.trim, ", not comparable with them"));
  }
  PrintQuality(f.result_quality, f.content_quality, f.against);
}

}  // namespace

int RunMetrics(int argc, char** argv) {
  const options::Command usage = MetricsUsage();
  const absl::StatusOr<options::Values> args = usage.ParseArgv(argc, argv);
  if (std::optional<int> done = usage.ExitEarly(args)) return *done;
  const bool paper = args->Has("content") || args->Has("style");
  const bool judged = args->Has("data");
  if (!args->positional().empty() || !args->Has("result") ||
      (paper && !(args->Has("content") && args->Has("style"))) ||
      (!paper && !judged)) {
    return UsageError(
        absl::InvalidArgumentError(
            "expected --result with --content and --style (the paper's "
            "errors), --data (the style judge) or both, and no positional "
            "arguments"),
        usage);
  }
  if (!judged && (args->Has("content-name") || args->Has("target-style"))) {
    return UsageError(absl::InvalidArgumentError(
                          "options --content-name and --target-style are for "
                          "the style judge: give --data"),
                      usage);
  }
  absl::StatusOr<eval::MetricOptions> options = MetricOptionsFrom(*args);
  if (!options.ok()) return UsageError(options.status(), usage);
  std::string content_name, target_style;
  if (judged) {
    if (absl::Status s = JudgeNames(*args, content_name, target_style);
        !s.ok()) {
      return UsageError(s, usage);
    }
  }

  absl::StatusOr<motion::Motion> result =
      motion::ReadBvhFile(*args->Get("result"));
  if (!result.ok()) return Fail(result.status());
  std::optional<ResultJudgement> judgement;
  if (judged) {
    absl::StatusOr<ResultJudgement> j =
        JudgeResult(*result, *args->Get("data"), content_name, target_style);
    if (!j.ok()) return Fail(j.status());
    judgement = *std::move(j);
  }
  if (!paper) {
    if (args->Has("json")) {
      json j;
      j["files"] = {{"result", *args->Get("result")},
                    {"data", *args->Get("data")}};
      j["judge"] = ResultJudgementJson(*judgement);
      std::cout << j.dump(2) << "\n";
    } else {
      PrintResultJudgement(*judgement);
    }
    return 0;
  }

  absl::StatusOr<motion::Motion> content =
      motion::ReadBvhFile(*args->Get("content"));
  if (!content.ok()) return Fail(content.status());
  absl::StatusOr<motion::Motion> style =
      motion::ReadBvhFile(*args->Get("style"));
  if (!style.ok()) return Fail(style.status());
  absl::StatusOr<PaperFigures> figures =
      ScorePaper(*content, *style, *result, *options);
  if (!figures.ok()) return Fail(figures.status());
  if (args->Has("json")) {
    std::cout << PaperFiguresJson(*figures, *args, judgement).dump(2) << "\n";
    return 0;
  }
  PrintPaperFigures(*figures);
  if (judgement) PrintResultJudgement(*judgement);
  return 0;
}

}  // namespace gestyle::cli
