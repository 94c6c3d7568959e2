// The training loop every gestyle-train run shares (trainer.h): steps until
// the run's length with progress lines and bar, the JSON-lines loss log,
// checkpoints (every --checkpoint-every steps, at the end and on an
// interrupt) and --resume, and the summary of the losses. The interrupt
// request of trainer.h (InstallInterruptHandler, RequestInterrupt) is read
// here, after every step.
#ifndef GESTYLE_TRAIN_LOOP_H_
#define GESTYLE_TRAIN_LOOP_H_

#include <torch/torch.h>

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "train/data.h"
#include "train/modules.h"
#include "train/options.h"
#include "train/trainer.h"

namespace gestyle::train {

// The state a checkpoint carries besides the network and optimiser.
struct LoopState {
  int64_t step = 0;
  uint64_t rng = 0;
  double elapsed = 0.0;
  std::vector<std::vector<double>> history;  // per-step losses
};

struct LoopSpec {
  std::string stage;
  std::vector<std::string> loss_names;
  int64_t total_steps = 0;
  double steps_per_epoch = 1.0;
  // Everything that must match for a checkpoint to continue this run.
  std::string fingerprint;
};

// --checkpoint, or OUT.ckpt.
std::string CheckpointPath(const CommonOptions& c);

// The run's length: --steps, else --epochs passes of `steps_per_epoch` steps
// (at least 1), else kDefaultSteps.
int64_t TotalSteps(const CommonOptions& c, double steps_per_epoch);

// Refuses before any work is done when an output cannot be written where
// asked (a training run should not fail at its end).
absl::Status CheckOutputDirectories(const CommonOptions& c);

// Runs `step` until spec.total_steps with progress, log and checkpoints.
// `state` holds the result (and, with --resume, starts from the checkpoint).
// A step returns its losses, in spec.loss_names' order. Errors:
// InternalError for a loss that is not finite (naming the step and the last
// checkpoint), Cancelled after an interrupt (once the checkpoint is
// written), the checkpoint's and the log's errors naming their file.
absl::Status RunLoop(const CommonOptions& c, const LoopSpec& spec,
                     GestyleNet& net, torch::optim::Adam& optimizer, Rng& rng,
                     const std::function<std::vector<double>()>& step,
                     LoopState* state);

// Steps, time and the mean first and final losses of a finished loop (its
// provenance left empty).
TrainSummary Summarise(const LoopSpec& spec, const LoopState& state);

// "name value name value ...", each value to 5 digits.
std::string LossText(const std::vector<std::string>& names,
                     const std::vector<double>& values);

}  // namespace gestyle::train

#endif  // GESTYLE_TRAIN_LOOP_H_
