// gestyle-train: trains the auto-encoder and the style transformer and
// writes gestyle model files (see train/trainer.h and `gestyle-train help`).
#include <iostream>

#include "absl/status/status.h"
#include "train/options.h"
#include "train/trainer.h"

int main(int argc, char** argv) {
  using gestyle::train::Command;
  const absl::StatusOr<gestyle::train::ParsedCommandLine> parsed =
      gestyle::train::ParseCommandLine(argc, argv);
  if (!parsed.ok()) {
    std::cerr << "gestyle-train: " << parsed.status().message() << "\n\n"
              << gestyle::train::Usage();
    return 2;
  }
  if (parsed->command == Command::kHelp) {
    std::cout << gestyle::train::Usage();
    return 0;
  }
  gestyle::train::InstallInterruptHandler();
  const absl::StatusOr<gestyle::train::TrainSummary> summary =
      parsed->command == Command::kAutoencoder
          ? gestyle::train::TrainAutoencoder(parsed->autoencoder)
          : gestyle::train::TrainTransformer(parsed->transformer);
  if (!summary.ok()) {
    std::cerr << "gestyle-train: " << summary.status().message() << "\n";
    return absl::IsCancelled(summary.status()) ? 130 : 1;
  }
  return 0;
}
