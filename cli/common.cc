#include "common.h"

#include <cstdio>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace gestyle::cli {

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "gestyle: %s\n", std::string(status.message()).c_str());
  return 1;
}

int UsageError(const absl::Status& status, const std::string& usage) {
  std::fprintf(stderr, "gestyle: %s\n%s", std::string(status.message()).c_str(),
               usage.c_str());
  return 2;
}

const OptionSpec kModelOption = {"model", true, "model file (.safetensors)"};
const OptionSpec kRandomInitOption = {
    "random-init", true,
    "use a model with pseudo-random weights from this seed instead"};

absl::StatusOr<model::Model> LoadModel(const Args& args, bool* usage_error) {
  *usage_error = true;
  if (args.Has("model") == args.Has("random-init")) {
    return absl::InvalidArgumentError(
        "give exactly one of --model FILE and --random-init SEED");
  }
  if (args.Has("random-init")) {
    const std::string seed = *args.Get("random-init");
    uint64_t value = 0;
    if (!absl::SimpleAtoi(seed, &value)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "option --random-init: '", seed, "' is not a non-negative integer"));
    }
    *usage_error = false;
    return model::Model::RandomInit(value);
  }
  *usage_error = false;
  return model::Model::Load(*args.Get("model"));
}

std::optional<std::string> OutputPath(const Args& args) {
  std::optional<std::string> out = args.Get("o");
  return out ? out : args.Get("out");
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
