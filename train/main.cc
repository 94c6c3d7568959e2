// gestyle-train: trains the auto-encoder and the style transformer and
// writes gestyle model files (see train/trainer.h and `gestyle-train help`).
#include <unistd.h>

#include <cstdlib>
#include <iostream>

#include "absl/status/status.h"
#include "gestyle/options/options.h"
#include "train/options.h"
#include "train/trainer.h"

int main(int argc, char** argv) {
  // libtorch's OpenMP runtime (libgomp) busy-waits between parallel
  // regions by default; on a machine shared with other jobs that slows
  // training by an order of magnitude. libgomp reads its wait policy when it
  // loads, so the policy is set by re-executing once (an explicit setting
  // is kept; a failed exec runs on as is).
  if (std::getenv("OMP_WAIT_POLICY") == nullptr) {
    setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    execv("/proc/self/exe", argv);
  }
  using gestyle::train::Command;
  const absl::StatusOr<gestyle::train::ParsedCommandLine> parsed =
      gestyle::train::ParseCommandLine(argc, argv);
  if (!parsed.ok()) {
    std::cerr << "gestyle-train: " << parsed.status().message()
              << "\n(gestyle-train --help lists the commands, gestyle-train "
                 "COMMAND --help their options)\n";
    return 2;
  }
  if (parsed->command == Command::kHelp) {
    (argc < 2 ? std::cerr : std::cout) << parsed->help;
    return argc < 2 ? 2 : 0;
  }
  if (parsed->command == Command::kVersion) {
    std::cout << gestyle::options::VersionText("gestyle-train") << "\n";
    return 0;
  }
  gestyle::train::InstallInterruptHandler();
  const absl::StatusOr<gestyle::train::TrainSummary> summary =
      parsed->command == Command::kAutoencoder
          ? gestyle::train::TrainAutoencoder(parsed->autoencoder)
      : parsed->command == Command::kStyleCode
          ? gestyle::train::AddStyleCode(parsed->style_code)
          : gestyle::train::TrainTransformer(parsed->transformer);
  if (!summary.ok()) {
    std::cerr << "gestyle-train: " << summary.status().message() << "\n";
    return absl::IsCancelled(summary.status()) ? 130 : 1;
  }
  return 0;
}
