#include "common.h"

#include <cstdio>

#include "absl/strings/str_cat.h"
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
