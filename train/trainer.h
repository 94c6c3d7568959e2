// The two training runs of gestyle-train (DESIGN.md "Training").
//
// Both are seeded (initialisation from torch::manual_seed(seed), sampling
// from train::Rng), print progress (step, epoch, losses, steps/s, ETA),
// append the mean losses of every --log-every steps to a JSON-lines log,
// checkpoint every --checkpoint-every steps, at the end and on SIGINT /
// SIGTERM (network, Adam state, step, sampler state, loss history), and
// resume from a checkpoint bit for bit: a run interrupted and resumed gives
// the same model as an uninterrupted one. A checkpoint resumes only the run
// that wrote it (same stage, data, and sampling and optimisation options);
// --steps may grow to continue training.
//
// Auto-encoder run: all recognised clips except held-out styles; reference
// pose = MeanReferencePose of those clips; batches of --batch windows of
// --window frames (60 fps) with frame-uniform probability, optionally
// mirrored; loss = mean squared geodesic angle over the 21 joints of both
// decoders; Adam on the auto-encoder. Writes a complete model file whose
// transformer is at its initialisation (the runtime loads it; the
// transformer run reads its auto-encoder and reference from it).
//
// Transformer run: auto-encoder and reference from --ae, frozen; content =
// `normal` clips of the gesture contents, style = the other gesture clips,
// both without held-out styles; per step --batch random unaligned pairs of
// random crops, each pair's content at a random absolute token offset;
// loss = eq. 12 over the enabled terms; Adam on te and td. --holdout-styles
// defaults to the auto-encoder's; the model's holdout_styles are those held
// out of both runs.
#ifndef GESTYLE_TRAIN_TRAINER_H_
#define GESTYLE_TRAIN_TRAINER_H_

#include <cstdint>
#include <map>
#include <string>

#include "absl/status/statusor.h"
#include "train/options.h"

namespace gestyle::train {

struct TrainSummary {
  int64_t steps = 0;          // steps done in total (across resumes)
  double wall_seconds = 0.0;  // training time in total (across resumes)
  // Mean losses over the first and the last quarter of the steps (at most
  // 100 steps each), by name
  // ("loss", "upper", "lower" / "loss", "identity", "cyclic", "structure",
  // "appearance"; switched-off terms are absent).
  std::map<std::string, double> first_losses;
  std::map<std::string, double> final_losses;
  std::string provenance;  // as written to the model file
};

// Cancelled after SIGINT / SIGTERM (or RequestInterrupt), once the
// checkpoint is written; other errors name the file or option concerned.
// No exception escapes.
absl::StatusOr<TrainSummary> TrainAutoencoder(
    const AutoencoderOptions& options);
absl::StatusOr<TrainSummary> TrainTransformer(
    const TransformerOptions& options);
// No training steps: the statistics of the data's `normal` clips (held-out
// styles play no part: they are not `normal`), written with the model.
absl::StatusOr<TrainSummary> AddStyleCode(const StyleCodeOptions& options);

// Makes the first SIGINT / SIGTERM request a stop at the end of the current
// step (a second one terminates as usual).
void InstallInterruptHandler();
// The same request from code, and its reset (tests).
void RequestInterrupt();
void ClearInterrupt();

}  // namespace gestyle::train

#endif  // GESTYLE_TRAIN_TRAINER_H_
