#include "common.h"

#include <cstdio>
#include <filesystem>
#include <optional>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "gestyle/progress/progress.h"

namespace gestyle::cli {

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "gestyle: %s\n", std::string(status.message()).c_str());
  return 1;
}

int UsageError(const absl::Status& status, const options::Command& usage) {
  return usage.UsageError(status.message());
}

std::vector<options::Option> WithProgressOptions(
    std::vector<options::Option> options, std::string_view quiet_help) {
  for (options::Option& o : progress::Options(quiet_help)) {
    options.push_back(std::move(o));
  }
  return options;
}

const options::Option kModelOption = {
    .name = "model",
    .value_name = "M",
    .help = "model file (.safetensors)",
    .default_value = "the shipped " GESTYLE_DEFAULT_MODEL};
const options::Option kRandomInitOption = {
    .name = "random-init",
    .value_name = "SEED",
    .help = "use a model with pseudo-random weights from this seed instead"};

absl::StatusOr<model::Model> LoadModel(const options::Values& args,
                                       bool* usage_error) {
  *usage_error = true;
  if (args.Has("model") && args.Has("random-init")) {
    return absl::InvalidArgumentError(
        "give one of --model FILE and --random-init SEED, not both");
  }
  if (args.Has("random-init")) {
    absl::StatusOr<uint64_t> seed = args.GetUint("random-init", 0);
    if (!seed.ok()) return seed.status();
    *usage_error = false;
    return model::Model::RandomInit(*seed);
  }
  *usage_error = false;
  return model::Model::Load(args.GetOr("model", GESTYLE_DEFAULT_MODEL));
}

std::string ModelSource(const options::Values& args) {
  if (args.Has("random-init")) {
    return absl::StrCat("random-init:", *args.Get("random-init"));
  }
  return args.GetOr("model", GESTYLE_DEFAULT_MODEL);
}

std::vector<options::Option> RigOptionSpecs(absl::string_view whose) {
  const std::string names =
      absl::StrJoin(motion::BuiltinRigProfiles(), ", ",
                    [](std::string* out, const motion::RigProfile& p) {
                      out->append(p.name);
                    });
  return {
      {.name = "rig",
       .value_name = "auto|NAME|FILE.json",
       .help = absl::StrCat(whose,
                            " rig profile: detected from the hierarchy, a "
                            "built-in one (",
                            names, "), or a custom profile's JSON file"),
       .default_value = "auto"},
      {.name = "units",
       .value_name = "auto|cm|m",
       .help = absl::StrCat(whose,
                            " length unit (auto: metres when the rest pose "
                            "stands under 5 units tall)"),
       .default_value = "auto"},
      {.name = "up",
       .value_name = "auto|y|z",
       .help = absl::StrCat(whose,
                            " up axis (auto: the one along which the rest "
                            "pose's head is highest above its hips)"),
       .default_value = "auto"},
  };
}

std::vector<options::Option> WithRigOptions(
    std::vector<options::Option> options, absl::string_view whose,
    absl::string_view rig_note) {
  for (options::Option& o : RigOptionSpecs(whose)) {
    if (o.name == "rig") absl::StrAppend(&o.help, rig_note);
    options.push_back(std::move(o));
  }
  return options;
}

absl::StatusOr<motion::RigOptions> RigOptionsFromArgs(
    const options::Values& args, bool* usage_error) {
  absl::StatusOr<motion::RigOptions> rig = motion::ParseRigOptions(
      args.GetOr("rig", "auto"), args.GetOr("units", ""), args.GetOr("up", ""),
      /*allow_profile_files=*/true,
      {.profile = "option --rig",
       .units = "option --units",
       .up = "option --up"});
  // A profile file that exists but is no profile is bad input, not bad
  // usage: its errors start with its path, not with the option.
  *usage_error =
      !rig.ok() && absl::StartsWith(rig.status().message(), "option --");
  return rig;
}

bool HasRigOptions(const options::Values& args) {
  return args.Has("rig") || args.Has("units") || args.Has("up");
}

bool RigProfileGiven(const motion::RigOptions& options) {
  return !options.profile.empty() &&
         !absl::EqualsIgnoreCase(options.profile, "auto");
}

absl::string_view RigSource(bool given, bool detected) {
  return given ? "given" : detected ? "detected" : "the model's rig";
}

std::string RigSummary(const motion::RigInfo& info,
                       const motion::RigOptions& options) {
  return absl::StrCat(
      info.binding.profile, " (",
      RigProfileGiven(options) ? "given" : "detected", "), ",
      std::string(motion::UnitsName(info.units)), " (",
      RigSource(options.units != motion::Units::kAuto, info.units_detected),
      "), ", std::string(motion::UpAxisName(info.up)), " up (",
      RigSource(options.up != motion::UpAxis::kAuto, info.up_detected), ")");
}

std::optional<std::string> OutputPath(const options::Values& args) {
  return args.Get("out");
}

std::string XmlEscape(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

}  // namespace gestyle::cli
