// How a gestyle-client subcommand starts and stops: its options are parsed
// with gestyle_options (the library every gestyle binary shares, so -h,
// --help, --version, typo suggestions and repeated-option errors behave as
// in the other tools), and these are its exit paths.
#ifndef GESTYLE_CLIENT_USAGE_H_
#define GESTYLE_CLIENT_USAGE_H_

#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "gestyle/options/options.h"

namespace gestyle::client {

// The subcommand `synopsis` ("gestyle-client NAME ...") describes, with its
// options; `positionals` names its positional arguments (empty: none).
options::Command SubcommandOf(absl::string_view synopsis,
                              absl::Span<const options::Option> specs,
                              absl::string_view positionals = "");

// The start of a subcommand: parses `args` (the words after its name) into
// `values`; returns the exit code when the command should stop there
// (--help or --version printed: 0; a usage error: 2). Positional words are
// a usage error unless `positionals` names them.
std::optional<int> ParseOptionsOnly(absl::Span<char* const> args,
                                    absl::Span<const options::Option> specs,
                                    absl::string_view synopsis,
                                    options::Values* values,
                                    absl::string_view positionals = "");

// Writes the problem and the synopsis to stderr; returns 2.
int UsageError(absl::string_view problem, absl::string_view synopsis,
               absl::Span<const options::Option> specs);
// Writes "gestyle-client: <message>" to stderr; returns 1.
int Failure(const absl::Status& status);

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_USAGE_H_
