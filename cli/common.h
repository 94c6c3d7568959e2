// Helpers every `gestyle` subcommand shares: error reporting with the exit
// codes the tool documents, the model options, output paths, escaping.
#ifndef GESTYLE_CLI_COMMON_H_
#define GESTYLE_CLI_COMMON_H_

#include <optional>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "args.h"
#include "gestyle/model/model.h"

namespace gestyle::cli {

// Prints "gestyle: <message>" and returns 1 (bad input).
int Fail(const absl::Status& status);
// Prints the message and the usage text and returns 2 (bad usage).
int UsageError(const absl::Status& status, const std::string& usage);

// --model FILE | --random-init SEED, for commands that need a model.
extern const OptionSpec kModelOption;
extern const OptionSpec kRandomInitOption;

// Exactly one of --model / --random-init. The status is a usage error when
// the options are wrong and a load error (exit 1) otherwise; `usage_error`
// tells which.
absl::StatusOr<model::Model> LoadModel(const Args& args, bool* usage_error);

// -o or --out.
std::optional<std::string> OutputPath(const Args& args);

// Text for SVG / HTML element content and attribute values.
std::string XmlEscape(std::string_view s);

}  // namespace gestyle::cli

#endif  // GESTYLE_CLI_COMMON_H_
