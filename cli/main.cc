// gestyle: command-line front end of the core library.
#include <cstdio>
#include <cstring>
#include <string_view>

#include "commands.h"

namespace {

struct Command {
  const char* name;
  int (*run)(int, char**);
  const char* summary;
};

constexpr Command kCommands[] = {
    {"inspect", gestyle::cli::RunInspect,
     "describe a BVH file and check it against the model skeleton"},
    {"convert", gestyle::cli::RunConvert,
     "read a BVH file, optionally resample it, write it back"},
    {"stylize", gestyle::cli::RunStylize,
     "transfer a style clip's style onto a content clip (offline)"},
    {"model-info", gestyle::cli::RunModelInfo,
     "describe a model file: tensors, parameter counts, metadata"},
    {"view", gestyle::cli::RunView, "page playing BVH clips side by side"},
    {"metrics", gestyle::cli::RunMetrics, "content/style errors of a result"},
    {"eval", gestyle::cli::RunEval, "evaluation tables over a data dir"},
};

void PrintHelp() {
  std::printf(
      "usage: gestyle COMMAND [options]   (gestyle COMMAND --help)\n\n");
  for (const Command& c : kCommands) {
    std::printf("  %-12s %s\n", c.name, c.summary);
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0 ||
      std::strcmp(argv[1], "-h") == 0 || std::strcmp(argv[1], "help") == 0) {
    PrintHelp();
    return argc < 2 ? 2 : 0;
  }
  for (const Command& c : kCommands) {
    if (std::string_view(argv[1]) == c.name) return c.run(argc - 1, argv + 1);
  }
  std::fprintf(stderr, "gestyle: unknown command '%s'\n\n", argv[1]);
  PrintHelp();
  return 2;
}
