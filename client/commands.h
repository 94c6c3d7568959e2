// The gestyle-client subcommands. Each takes the words after its name and
// returns the process exit status: 0 success, 1 failure (message on
// stderr), 2 usage error.
#ifndef GESTYLE_CLIENT_COMMANDS_H_
#define GESTYLE_CLIENT_COMMANDS_H_

#include "absl/types/span.h"

namespace gestyle::client {

int RunStylize(absl::Span<char* const> args);
int RunStyles(absl::Span<char* const> args);
int RunModelInfo(absl::Span<char* const> args);
int RunLoad(absl::Span<char* const> args);

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_COMMANDS_H_
