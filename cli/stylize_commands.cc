// `gestyle stylize` and `gestyle model-info`.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"
#include "commands.h"
#include "common.h"
#include "gestyle/model/config.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rig.h"
#include "gestyle/progress/progress.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/stylize/style.h"
#include "gestyle/stylize/transfer.h"
#include "nlohmann/json.hpp"

namespace gestyle::cli {
namespace {

double Seconds(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

// The style library's clips: every --style in order, then each --style-dir's
// *.bvh files sorted by name. InvalidArgument naming the option and the
// directory when a directory cannot be listed or holds no .bvh file.
absl::StatusOr<std::vector<std::string>> StylePaths(
    const options::Values& args) {
  std::vector<std::string> paths = args.GetAll("style");
  for (const std::string& dir : args.GetAll("style-dir")) {
    absl::StatusOr<std::vector<std::string>> found =
        motion::ListBvhFilesIn(dir);
    if (!found.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("option --style-dir: ", found.status().message()));
    }
    paths.insert(paths.end(), found->begin(), found->end());
  }
  return paths;
}

// BuildStyle names a library's bad clip by its index ("style clip K: ...");
// the user knows it by its file.
absl::Status NameStyleClip(const absl::Status& status,
                           const std::vector<std::string>& paths) {
  absl::string_view message = status.message();
  if (paths.size() > 1 && absl::ConsumePrefix(&message, "style clip ")) {
    const size_t colon = message.find(": ");
    size_t index = 0;
    if (colon != absl::string_view::npos &&
        absl::SimpleAtoi(message.substr(0, colon), &index) &&
        index < paths.size()) {
      return absl::Status(status.code(),
                          absl::StrCat(paths[index], ": style clip: ",
                                       message.substr(colon + 2)));
    }
  }
  return absl::Status(
      status.code(),
      absl::StrCat(paths.size() == 1 ? paths[0] : "style library", ": ",
                   status.message()));
}

// One file of a batch run, as the manifest records it.
struct BatchEntry {
  std::string input;
  std::string output;  // empty when nothing was written
  absl::Status status;
  int frames = 0;
  double fps = 0;
  double seconds = 0;  // reading, stylizing and writing
};

nlohmann::json BatchManifest(const std::string& content_dir,
                             const std::string& out_dir,
                             const std::string& model_source,
                             const model::Model& model,
                             const std::vector<std::string>& style_paths,
                             const stylize::Style& style,
                             const stylize::StylizeOptions& options,
                             const std::vector<BatchEntry>& files) {
  nlohmann::json entries = nlohmann::json::array();
  int64_t failed = 0;
  for (const BatchEntry& e : files) {
    failed += e.status.ok() ? 0 : 1;
    entries.push_back({{"input", e.input},
                       {"output", e.output.empty() ? nlohmann::json(nullptr)
                                                   : nlohmann::json(e.output)},
                       {"status", e.status.ok() ? "ok" : "failed"},
                       {"error", e.status.ok() ? nlohmann::json(nullptr)
                                               : nlohmann::json(std::string(
                                                     e.status.message()))},
                       {"frames", e.frames},
                       {"fps", e.fps},
                       {"seconds", e.seconds}});
  }
  return {
      {"command", "gestyle stylize"},
      {"version", options::VersionText("gestyle")},
      {"content_dir", content_dir},
      {"out_dir", out_dir},
      {"naming",
       "OUT_DIR/<input file name without extension>.bvh: the style clips "
       "form one style library, so each input gives one output"},
      {"model", {{"source", model_source}, {"id", model.id()}}},
      {"style",
       {{"clips", style_paths},
        {"num_clips", style.num_clips()},
        {"tokens", style.num_tokens()}}},
      {"options",
       {{"method", std::string(stylize::MethodName(options.method))},
        {"lookahead_tokens", options.lookahead_tokens},
        {"strength", options.strength},
        {"lower_body", std::string(stylize::LowerBodyName(options.lower_body))},
        {"foot_lock", options.foot_lock},
        {"rig",
         {{"profile", options.rig.profile},
          {"units", std::string(motion::UnitsName(options.rig.units))},
          {"up", std::string(motion::UpAxisName(options.rig.up))}}}}},
      {"files", entries},
      {"succeeded", static_cast<int64_t>(files.size()) - failed},
      {"failed", failed},
  };
}

// One file of a batch into `e` (its input set): read, stylized and written
// to OUT/<name>.bvh, or the error why not; an output name already taken by
// another input (in `outputs`) is refused.
void StylizeBatchFile(const model::Model& model, const stylize::Style& style,
                      const stylize::StylizeOptions& options,
                      const std::string& out_dir,
                      std::set<std::string>* outputs, BatchEntry* e) {
  namespace fs = std::filesystem;
  const std::string output =
      (fs::path(out_dir) / fs::path(e->input).stem()).string() + ".bvh";
  if (!outputs->insert(output).second) {
    e->status = absl::AlreadyExistsError(absl::StrCat(
        "its output ", output,
        " is already the output of another input with the same name"));
  } else if (absl::StatusOr<motion::Motion> content =
                 motion::ReadBvhFile(e->input);
             !content.ok()) {
    e->status = content.status();
  } else {
    e->frames = content->num_frames;
    e->fps = content->fps;
    absl::StatusOr<motion::Motion> result =
        stylize::StylizeOffline(model, style, *content, options);
    if (!result.ok()) {
      e->status = result.status();
    } else if (absl::Status s = motion::WriteBvhFile(*result, output);
               !s.ok()) {
      e->status = s;
    } else {
      e->output = output;
    }
  }
}

// `gestyle stylize --content-dir IN --out-dir OUT`: every *.bvh in IN,
// sorted, through the one style; a file that fails is recorded and the
// others still run. 0 when every file was written, else 1.
int RunBatch(const options::Values& args, const options::Command& usage,
             progress::Show show, const model::Model& model,
             const std::vector<std::string>& style_paths,
             const stylize::Style& style,
             const stylize::StylizeOptions& options) {
  namespace fs = std::filesystem;
  const std::string content_dir = *args.Get("content-dir");
  const std::string out_dir = *args.Get("out-dir");
  absl::StatusOr<std::vector<std::string>> inputs =
      motion::ListBvhFilesIn(content_dir);
  if (!inputs.ok()) {
    return Fail(absl::InvalidArgumentError(
        absl::StrCat("option --content-dir: ", inputs.status().message())));
  }
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec || !fs::is_directory(out_dir)) {
    return Fail(absl::InvalidArgumentError(
        absl::StrCat("option --out-dir: cannot create ", out_dir,
                     ec ? absl::StrCat(": ", ec.message())
                        : std::string(": not a directory"))));
  }
  if (fs::equivalent(content_dir, out_dir, ec)) {
    return UsageError(absl::InvalidArgumentError(absl::StrCat(
                          "--out-dir ", out_dir,
                          " is the content directory: the outputs would "
                          "overwrite their inputs")),
                      usage);
  }

  std::vector<BatchEntry> files;
  std::set<std::string> outputs;
  progress::ProgressBar bar({.label = "stylize",
                             .total = static_cast<double>(inputs->size()),
                             .unit = "files",
                             .show = show});
  for (size_t k = 0; k < inputs->size(); ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    BatchEntry e;
    e.input = (*inputs)[k];
    bar.Update(static_cast<double>(k), fs::path(e.input).filename().string());
    StylizeBatchFile(model, style, options, out_dir, &outputs, &e);
    e.seconds = Seconds(std::chrono::steady_clock::now() - t0);
    if (!e.status.ok()) {
      bar.Clear();
      std::fprintf(stderr, "gestyle: %s: %s\n", e.input.c_str(),
                   std::string(e.status.message()).c_str());
    }
    files.push_back(std::move(e));
  }
  const int64_t failed =
      std::count_if(files.begin(), files.end(),
                    [](const BatchEntry& f) { return !f.status.ok(); });
  bar.Finish(static_cast<double>(files.size()),
             failed > 0 ? absl::StrCat(failed, " failed") : "");

  const std::string manifest_path =
      (fs::path(out_dir) / "manifest.json").string();
  {
    std::ofstream manifest(manifest_path);
    manifest << BatchManifest(content_dir, out_dir, ModelSource(args), model,
                              style_paths, style, options, files)
                    .dump(2)
             << "\n";
    manifest.close();
    if (!manifest) {
      return Fail(absl::PermissionDeniedError(
          absl::StrCat(manifest_path, ": cannot write the manifest")));
    }
  }
  std::printf("wrote %lld of %zu files to %s (manifest %s)\n",
              static_cast<long long>(files.size() - failed), files.size(),
              out_dir.c_str(), manifest_path.c_str());
  std::printf(
      "  method    %s, lookahead %d tokens, strength %g; style %d clip%s, %d "
      "tokens\n",
      std::string(stylize::MethodName(options.method)).c_str(),
      options.lookahead_tokens, options.strength, style.num_clips(),
      style.num_clips() == 1 ? "" : "s", style.num_tokens());
  if (failed > 0) {
    std::fprintf(stderr, "gestyle: %lld of %zu files failed (see %s)\n",
                 static_cast<long long>(failed), files.size(),
                 manifest_path.c_str());
    return 1;
  }
  return 0;
}

// The command line `gestyle stylize` reads.
options::Command StylizeCommand() {
  return options::Command(
      "gestyle stylize",
      "gestyle stylize [--model M | --random-init SEED] (--content C.bvh "
      "-o OUT.bvh | --content-dir IN --out-dir OUT) "
      "(--style S.bvh ... | --style-dir DIR ...) "
      "[--method soft|hard|avatarnet|adain] [--lookahead F] [--strength S] "
      "[--rig auto|NAME|FILE.json] [--units auto|cm|m] [--up auto|y|z] "
      "[--progress | --quiet]",
      WithProgressOptions(
          WithRigOptions(
              {kModelOption,
               kRandomInitOption,
               {.name = "content",
                .value_name = "C.bvh",
                .help = "content BVH (any frame rate)"},
               {.name = "content-dir",
                .value_name = "IN",
                .help = "batch mode: stylize every .bvh file in IN (sorted by "
                        "name) into --out-dir OUT as OUT/<name>.bvh (the "
                        "style clips form one library, so one output per "
                        "input), and write OUT/manifest.json: inputs, "
                        "outputs, style, options and each file's status and "
                        "error. A file that fails is reported and the others "
                        "still run; exit 1 if any failed"},
               {.name = "out-dir",
                .value_name = "OUT",
                .help = "batch mode: where the outputs and manifest.json go "
                        "(created; not IN)"},
               {.name = "style",
                .value_name = "S.bvh",
                .help = "style BVH; repeat to build a style library of several "
                        "clips",
                .repeatable = true},
               {.name = "style-dir",
                .value_name = "DIR",
                .help = "add every .bvh file in this directory to the style "
                        "library",
                .repeatable = true},
               {.name = "out",
                .value_name = "OUT.bvh",
                .help = "output BVH path",
                .short_name = 'o'},
               {.name = "method",
                .value_name = "M",
                .help = "soft, hard, avatarnet or adain",
                .default_value = "soft"},
               {.name = "lookahead",
                .value_name = "F",
                .help = absl::StrCat(
                    "lookahead tokens 0..", model::kMaxLookahead, " (",
                    model::kFramesPerTokenStride, " model frames each; ",
                    model::kMaxLookahead, " gives the full offline result)"),
                .default_value = absl::StrCat(stylize::kDefaultLookahead)},
               {.name = "strength",
                .value_name = "S",
                .help = "style strength 0..1: 0 keeps the content's motion, 1 "
                        "is the full swap",
                .default_value = absl::StrCat(stylize::kDefaultStrength)},
               {.name = "lower-body",
                .value_name = "L",
                .help = "estimated: the model's legs, feet held on the floor; "
                        "content: the content's own Hips and legs, only the "
                        "body above the Hips stylized",
                .default_value = "estimated"},
               {.name = "no-foot-lock",
                .help = "leave the estimated legs as the model decodes them "
                        "(feet may slide): for comparison"}},
              "the content clip's",
              "; the result is written on it. Style clips may be on any "
              "rig: theirs is always detected"),
          "no progress bar in batch mode"));
}

// The usage errors of the mode: one clip (--content and -o) or a batch
// (--content-dir and --out-dir), and the style clips.
absl::Status CheckStylizeMode(const options::Values& args) {
  const bool batch = args.Has("content-dir") || args.Has("out-dir");
  const bool out = OutputPath(args).has_value();
  if (batch && (args.Has("content") || out)) {
    return absl::InvalidArgumentError(
        "give --content and -o for one clip, or --content-dir and --out-dir "
        "for a batch, not both");
  }
  if (batch && !(args.Has("content-dir") && args.Has("out-dir"))) {
    return absl::InvalidArgumentError(
        "batch mode needs both --content-dir and --out-dir");
  }
  if (!args.positional().empty() || !(batch || args.Has("content")) ||
      !(args.Has("style") || args.Has("style-dir")) || !(batch || out)) {
    return absl::InvalidArgumentError(
        "expected --content and -o (or --content-dir and --out-dir), --style "
        "(or --style-dir), and no positional arguments");
  }
  return absl::OkStatus();
}

// What a one-clip run prints after writing `out`: the result, the options,
// the content's rig (and what became of the legs an upper-body rig lacks),
// the style and the times. `strength` as parsed, printed as given.
void PrintStylizeReport(const std::string& out, const motion::Motion& content,
                        const motion::Motion& result,
                        const stylize::Style& style,
                        const stylize::StylizeOptions& options, double strength,
                        double build_s, double stylize_s) {
  // StylizeOffline bound this rig already.
  const absl::StatusOr<motion::RigInfo> content_rig =
      motion::DescribeRig(content.skeleton, options.rig);

  const int model_frames =
      stylize::IsModelRate(content.fps)
          ? content.num_frames
          : motion::ResampledFrameCount(content.num_frames, content.fps,
                                        model::kModelFps);
  std::printf("wrote %s: %d frames at %.6g fps (%.3f s)\n", out.c_str(),
              result.num_frames, result.fps, result.duration_seconds());
  std::printf(
      "  method    %s, lookahead %d tokens (%d model frames), strength %g\n",
      std::string(stylize::MethodName(options.method)).c_str(),
      options.lookahead_tokens,
      options.lookahead_tokens * model::kFramesPerTokenStride, strength);
  if (content_rig.ok()) {
    std::printf("  rig       %s\n",
                RigSummary(*content_rig, options.rig).c_str());
    if (content_rig->binding.legless()) {
      // An upper-body rig: say what became of the legs it lacks.
      std::vector<std::string> added;
      for (const motion::Joint& j : result.skeleton.joints()) {
        if (!content.skeleton.Find(j.name).has_value()) added.push_back(j.name);
      }
      const std::string& hips =
          content.skeleton.joint(content_rig->binding.joint[motion::kHips])
              .name;
      if (added.empty()) {
        std::printf(
            "  legs      none in the rig, none in the result "
            "(--lower-body content)\n");
      } else {
        std::printf(
            "  legs      none in the rig: the model's estimated legs added "
            "under %s: %s (--lower-body content leaves them out)\n",
            hips.c_str(), absl::StrJoin(added, ", ").c_str());
      }
    }
  }
  std::printf("  style     %d clip%s, %d tokens, built in %.3f ms\n",
              style.num_clips(), style.num_clips() == 1 ? "" : "s",
              style.num_tokens(), 1e3 * build_s);
  std::printf(
      "  stylized  in %.3f ms: %.3f us/pose over %d model frames at %d fps "
      "(%.0fx real time)\n",
      1e3 * stylize_s, 1e6 * stylize_s / model_frames, model_frames,
      model::kModelFps,
      stylize_s > 0 ? content.duration_seconds() / stylize_s : 0.0);
}

// `gestyle stylize --content C.bvh -o OUT.bvh`: the one clip stylized,
// written and reported. 0 when it was written, else 1.
int RunOne(const options::Values& args, const model::Model& model,
           const stylize::Style& style, const stylize::StylizeOptions& options,
           double strength, double build_s) {
  const std::string out = *OutputPath(args);
  absl::StatusOr<motion::Motion> content =
      motion::ReadBvhFile(*args.Get("content"));
  if (!content.ok()) return Fail(content.status());
  const auto t1 = std::chrono::steady_clock::now();
  absl::StatusOr<motion::Motion> result =
      stylize::StylizeOffline(model, style, *content, options);
  if (!result.ok()) {
    return Fail(absl::Status(
        result.status().code(),
        absl::StrCat(*args.Get("content"), ": ", result.status().message())));
  }
  const auto t2 = std::chrono::steady_clock::now();
  if (absl::Status s = motion::WriteBvhFile(*result, out); !s.ok()) {
    return Fail(s);
  }
  PrintStylizeReport(out, *content, *result, style, options, strength, build_s,
                     Seconds(t2 - t1));
  return 0;
}

}  // namespace

int RunStylize(int argc, char** argv) {
  const options::Command usage = StylizeCommand();
  const absl::StatusOr<options::Values> args = usage.ParseArgv(argc, argv);
  if (std::optional<int> done = usage.ExitEarly(args)) return *done;
  const absl::StatusOr<progress::Show> show = progress::ShowFromValues(*args);
  if (!show.ok()) return UsageError(show.status(), usage);
  if (absl::Status s = CheckStylizeMode(*args); !s.ok()) {
    return UsageError(s, usage);
  }
  const bool batch = args->Has("content-dir") || args->Has("out-dir");
  absl::StatusOr<stylize::Method> method =
      stylize::ParseMethod(args->GetOr("method", "soft"));
  if (!method.ok()) return UsageError(method.status(), usage);
  const absl::StatusOr<int64_t> lookahead = args->GetInt(
      "lookahead", stylize::kDefaultLookahead, 0, model::kMaxLookahead);
  if (!lookahead.ok()) return UsageError(lookahead.status(), usage);
  absl::StatusOr<double> strength =
      args->GetDouble("strength", stylize::kDefaultStrength);
  if (!strength.ok()) return UsageError(strength.status(), usage);
  if (absl::Status s = stylize::CheckStrength(static_cast<float>(*strength),
                                              "option --strength");
      !s.ok()) {
    return UsageError(s, usage);
  }
  bool rig_usage_error = false;
  absl::StatusOr<motion::RigOptions> rig =
      RigOptionsFromArgs(*args, &rig_usage_error);
  if (!rig.ok()) {
    return rig_usage_error ? UsageError(rig.status(), usage)
                           : Fail(rig.status());
  }
  const absl::StatusOr<stylize::LowerBody> lower_body =
      stylize::ParseLowerBody(args->GetOr("lower-body", "estimated"));
  if (!lower_body.ok()) {
    return UsageError(
        absl::InvalidArgumentError(absl::StrCat("option --lower-body: ",
                                                lower_body.status().message())),
        usage);
  }
  absl::StatusOr<std::vector<std::string>> style_paths = StylePaths(*args);
  if (!style_paths.ok()) return Fail(style_paths.status());
  if (style_paths->size() > static_cast<size_t>(stylize::kMaxStyleClips)) {
    return Fail(absl::InvalidArgumentError(
        absl::StrCat(style_paths->size(),
                     " style clips, more than the limit "
                     "of ",
                     stylize::kMaxStyleClips, " in one library")));
  }

  bool usage_error = false;
  absl::StatusOr<model::Model> model = LoadModel(*args, &usage_error);
  if (!model.ok()) {
    return usage_error ? UsageError(model.status(), usage)
                       : Fail(model.status());
  }
  std::vector<motion::Motion> style_clips;
  style_clips.reserve(style_paths->size());
  for (const std::string& path : *style_paths) {
    absl::StatusOr<motion::Motion> clip = motion::ReadBvhFile(path);
    if (!clip.ok()) return Fail(clip.status());
    style_clips.push_back(*std::move(clip));
  }

  const auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      stylize::BuildStyle(*model, style_clips);
  if (!style.ok()) return Fail(NameStyleClip(style.status(), *style_paths));
  const double build_s = Seconds(std::chrono::steady_clock::now() - t0);
  const stylize::StylizeOptions stylize_options{
      .method = *method,
      .lookahead_tokens = static_cast<int>(*lookahead),
      .strength = static_cast<float>(*strength),
      .rig = *rig,
      .lower_body = *lower_body,
      .foot_lock = !args->Has("no-foot-lock")};
  if (batch) {
    return RunBatch(*args, usage, *show, *model, *style_paths, **style,
                    stylize_options);
  }
  return RunOne(*args, *model, **style, stylize_options, *strength, build_s);
}

int RunModelInfo(int argc, char** argv) {
  const options::Command usage(
      "gestyle model-info",
      "gestyle model-info [--model M | --random-init SEED] [--json]",
      {kModelOption,
       kRandomInitOption,
       {.name = "json", .help = "print a JSON object instead of text"}});
  const absl::StatusOr<options::Values> args = usage.ParseArgv(argc, argv);
  if (std::optional<int> done = usage.ExitEarly(args)) return *done;
  if (!args->positional().empty()) {
    return UsageError(
        absl::InvalidArgumentError("model-info takes no positional arguments"),
        usage);
  }
  bool usage_error = false;
  absl::StatusOr<model::Model> model = LoadModel(*args, &usage_error);
  if (!model.ok()) {
    return usage_error ? UsageError(model.status(), usage)
                       : Fail(model.status());
  }
  const model::TensorFile file = model->ToTensorFile();
  const model::ModelMetadata& meta = model->metadata();
  const int64_t te = model->transformer().encoder().ParameterCount();
  const int64_t td = model->transformer().decoder().ParameterCount();
  const std::string source = ModelSource(*args);

  if (args->Has("json")) {
    nlohmann::json j;
    j["source"] = source;
    j["id"] = model->id();
    j["fps"] = meta.fps;
    j["omega"] = meta.omega;
    j["skeleton"] = meta.skeleton;
    j["geometry"] = model::GeometryName(model->geometry());
    j["latency_frames_at_lookahead_0"] =
        stylize::ModelLatencyFrames(0, model->geometry());
    j["joints"] = {{"upper", meta.joints_upper}, {"lower", meta.joints_lower}};
    j["parameters"] = {
        {"autoencoder", model->AutoencoderParameterCount()},
        {"encoder", model->encoder().ParameterCount()},
        {"upper_decoder", model->upper_decoder().ParameterCount()},
        {"lower_decoder", model->lower_decoder().ParameterCount()},
        {"transformer_encoder", te},
        {"transformer_decoder", td},
        {"total", model->ParameterCount()},
    };
    nlohmann::json tensors = nlohmann::json::array();
    for (const auto& [name, tensor] : file.tensors) {
      tensors.push_back({{"name", name}, {"shape", tensor.shape}});
    }
    j["tensors"] = tensors;
    j["metadata"] = file.metadata;
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("%s\n", source.c_str());
  std::printf("  id          %s\n", model->id().c_str());
  std::printf("  skeleton    %s at %d fps, omega %d tokens\n",
              meta.skeleton.c_str(), meta.fps, meta.omega);
  std::printf("  geometry    %s: %d model frames of latency at lookahead 0\n",
              model::GeometryName(model->geometry()),
              stylize::ModelLatencyFrames(0, model->geometry()));
  std::printf("  upper       %s\n",
              absl::StrJoin(meta.joints_upper, " ").c_str());
  std::printf("  lower       %s\n",
              absl::StrJoin(meta.joints_lower, " ").c_str());
  std::printf("  parameters  %lld total\n",
              static_cast<long long>(model->ParameterCount()));
  std::printf("    auto-encoder  %lld (encoder %lld, upper %lld, lower %lld)\n",
              static_cast<long long>(model->AutoencoderParameterCount()),
              static_cast<long long>(model->encoder().ParameterCount()),
              static_cast<long long>(model->upper_decoder().ParameterCount()),
              static_cast<long long>(model->lower_decoder().ParameterCount()));
  std::printf("    TE            %lld\n", static_cast<long long>(te));
  std::printf("    TD            %lld\n", static_cast<long long>(td));
  std::printf("  tensors     %zu\n", file.tensors.size());
  for (const auto& [name, tensor] : file.tensors) {
    std::printf("    %-24s [%s]\n", name.c_str(),
                absl::StrJoin(tensor.shape, ", ").c_str());
  }
  std::printf("  metadata\n");
  for (const auto& [key, value] : file.metadata) {
    std::printf("    %-16s %s\n", key.c_str(), value.c_str());
  }
  return 0;
}

}  // namespace gestyle::cli
