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
#include "absl/strings/string_view.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/rig.h"
#include "gestyle/motion/skeleton.h"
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

// --rig auto|NAME|FILE.json, --units auto|cm|m, --up auto|y|z: a clip's
// rig (motion/rig.h). `whose` says which clips they are for ("the content
// clip's").
std::vector<options::Option> RigOptionSpecs(absl::string_view whose);
// `options` with those appended; `rig_note` ends --rig's help.
std::vector<options::Option> WithRigOptions(
    std::vector<options::Option> options,
    absl::string_view whose = "the content clip's",
    absl::string_view rig_note = "");

// The rig options as core takes them (profile files allowed). A usage error
// (InvalidArgument naming the option, listing the built-in profiles) for a
// value that is none of those; for a --rig file that cannot be read or is
// no valid profile, an error naming the file with `*usage_error` false.
absl::StatusOr<motion::RigOptions> RigOptionsFromArgs(
    const options::Values& args, bool* usage_error);

// Whether any of --rig, --units, --up was given (not just defaulted).
bool HasRigOptions(const options::Values& args);

// Whether --rig named a profile (not auto).
bool RigProfileGiven(const motion::RigOptions& options);
// Where a rig's units or up axis came from: "given", "detected", or "the
// model's rig" (its own clips are cm and Y up by definition).
absl::string_view RigSource(bool given, bool detected);
// "mixamo (detected), cm (detected), y up (given)".
std::string RigSummary(const motion::RigInfo& info,
                       const motion::RigOptions& options);

// -o / --out.
std::optional<std::string> OutputPath(const options::Values& args);

// Text for SVG / HTML element content and attribute values.
std::string XmlEscape(std::string_view s);

}  // namespace gestyle::cli

#endif  // GESTYLE_CLI_COMMON_H_
