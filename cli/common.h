// Helpers every `gestyle` subcommand shares: error reporting with the exit
// codes the tool documents, the model options, output paths, escaping.
#ifndef GESTYLE_CLI_COMMON_H_
#define GESTYLE_CLI_COMMON_H_

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gestyle/model/model.h"
#include "gestyle/options/options.h"

namespace gestyle::cli {

// Prints "gestyle: <message>" and returns 1 (bad input).
int Fail(const absl::Status& status);
// Prints the message and the synopsis and returns 2 (bad usage).
int UsageError(const absl::Status& status, const options::Command& usage);

// --model FILE | --random-init SEED, for commands that need a model.
extern const options::Option kModelOption;
extern const options::Option kRandomInitOption;

// --random-init SEED, else --model FILE, else the shipped default model
// (the one gestyle-server serves by default). The status is a usage error
// when the options are wrong (both given, a bad seed) and a load error
// (exit 1) otherwise; `usage_error` tells which.
absl::StatusOr<model::Model> LoadModel(const options::Values& args,
                                       bool* usage_error);
// What LoadModel loads, for messages: the file, or "random-init:SEED".
std::string ModelSource(const options::Values& args);

// `options` with --progress and --quiet (gestyle/progress/progress.h)
// appended; `quiet_help` says what --quiet silences.
std::vector<options::Option> WithProgressOptions(
    std::vector<options::Option> options, std::string_view quiet_help);

// -o / --out.
std::optional<std::string> OutputPath(const options::Values& args);

// Text for SVG / HTML element content and attribute values.
std::string XmlEscape(std::string_view s);

}  // namespace gestyle::cli

#endif  // GESTYLE_CLI_COMMON_H_
