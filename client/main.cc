// gestyle-client: command-line client of the gestyle gRPC service.
#include "absl/types/span.h"
#include "commands.h"
#include "gestyle/options/options.h"

namespace {

// Subcommands take the words after their name.
template <int (*Run)(absl::Span<char* const>)>
int After(int argc, char** argv) {
  return Run(absl::MakeConstSpan(argv + 1, argc - 1));
}

constexpr gestyle::options::Subcommand kCommands[] = {
    {"stylize", After<gestyle::client::RunStylize>,
     "stream a BVH clip through the server and write the stylized clip"},
    {"styles", After<gestyle::client::RunStyles>,
     "register, list, describe or delete style clips"},
    {"model-info", After<gestyle::client::RunModelInfo>,
     "describe the served model and its latency per lookahead"},
    {"load", After<gestyle::client::RunLoad>,
     "load-test the server with many concurrent paced streams"},
};

}  // namespace

int main(int argc, char** argv) {
  return gestyle::options::Dispatch("gestyle-client",
                                    "Client of the gestyle.v1 gRPC service.",
                                    kCommands, argc, argv);
}
