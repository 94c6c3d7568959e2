// gestyle-client: command-line client of the gestyle gRPC service.
#include <cstdio>

#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "commands.h"

namespace {

struct Command {
  const char* name;
  int (*run)(absl::Span<char* const>);
  const char* summary;
};

constexpr Command kCommands[] = {
    {"stylize", gestyle::client::RunStylize,
     "stream a BVH clip through the server and write the stylized clip"},
    {"styles", gestyle::client::RunStyles,
     "register, list, describe or delete style clips"},
    {"model-info", gestyle::client::RunModelInfo,
     "describe the served model and its latency per lookahead"},
    {"load", gestyle::client::RunLoad,
     "load-test the server with many concurrent paced streams"},
};

void PrintHelp(std::FILE* out) {
  std::fprintf(out,
               "usage: gestyle-client COMMAND [options]   "
               "(gestyle-client COMMAND --help)\n\n");
  for (const Command& c : kCommands) {
    std::fprintf(out, "  %-12s %s\n", c.name, c.summary);
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    PrintHelp(stderr);
    return 2;
  }
  const absl::string_view name = argv[1];
  if (name == "--help" || name == "-h" || name == "help") {
    PrintHelp(stdout);
    return 0;
  }
  for (const Command& c : kCommands) {
    if (name == c.name) {
      return c.run(absl::MakeConstSpan(argv + 2, argc - 2));
    }
  }
  std::fprintf(stderr, "gestyle-client: unknown command '%s'\n\n", argv[1]);
  PrintHelp(stderr);
  return 2;
}
