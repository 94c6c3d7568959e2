// Command line of gestyle-train: two subcommands, each with its own option
// set, so that a misspelt or misplaced option is an error.
//
//   gestyle-train autoencoder --data DIR --out AE.safetensors [options]
//   gestyle-train transformer --ae AE.safetensors --data DIR
//                             --out MODEL.safetensors [options]
//   gestyle-train style-code --model MODEL.safetensors --data DIR
//                            --out MODEL.safetensors
#ifndef GESTYLE_TRAIN_OPTIONS_H_
#define GESTYLE_TRAIN_OPTIONS_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "gestyle/model/config.h"

namespace gestyle::train {

struct CommonOptions {
  // Clips: `data_files` when given (tests), else every *.bvh under each of
  // data_dir's comma-separated directories.
  std::string data_dir;
  std::vector<std::string> data_files;
  std::string out;
  int64_t steps = 0;    // 0: from `epochs`, else the stage's default
  double epochs = 0.0;  // 0: unused
  int batch = 0;        // 0: the stage's default
  double lr = 1e-4;
  uint64_t seed = 1;
  // Styles excluded from training (sorted); nullopt = not given (the
  // transformer then inherits the auto-encoder's).
  std::optional<std::vector<std::string>> holdout_styles;
  // Contents excluded from training (sorted), each "content" (every data
  // set's) or "prefix:content" (one data set's, e.g. dataset-2:walk).
  std::vector<std::string> holdout_contents;
  std::string log_path;         // JSON lines; empty = none
  std::string checkpoint_path;  // empty = out + ".ckpt"
  int64_t checkpoint_every = 500;
  bool resume = false;
  int64_t log_every = 50;
  int threads = 2;
  bool quiet = false;  // no progress lines or bar (tests)
  // The progress bar on stderr even when it is not a terminal (else only
  // on one; gestyle/progress/progress.h).
  bool progress = false;
  std::string command_line;  // recorded in the model's provenance
};

struct AutoencoderOptions {
  CommonOptions common;
  int64_t window = 256;  // frames at the model rate
  bool mirror = false;
  // kCausal: the real-time model's auto-encoder (model/config.h); the
  // transformer stage takes the geometry of its --ae file.
  model::Geometry geometry = model::Geometry::kCentered;
};

struct TransformerOptions {
  CommonOptions common;
  std::string ae_path;
  int lookahead = model::kOmega;  // future limit f of the content encoder
  bool identity = true;
  bool cyclic = true;
  bool structure = true;
  bool appearance = true;
  int64_t min_crop = 64;    // frames
  int64_t max_crop = 1280;  // frames (paper: 1280-frame content clips)
  // Content positions start at absolute token index 0 with this
  // probability (offline clips), else uniformly in [0, max_offset]
  // (streams hours in; DESIGN.md "Positions").
  double zero_offset_probability = 0.25;
  int64_t max_offset = 1'000'000;
  // kPaper: eq. 12 on random content/style clip pairs (the paper's recipe).
  // kContent (DESIGN.md "Beyond the paper"): the style side is a library of
  // clips of one style none of which has the content's content, and a
  // supervised term pulls swap(content | library) toward the real
  // performance of the content in that style, aligned by DTW; the style's
  // own identity term (which rewards copying a clip) is dropped.
  // kStyle (issue 28): the content recipe's samples, scored after decoding,
  // in the model representation, on the output the runtime makes with the
  // style code (model/style_code.h) at strength 1: the frames against the
  // real styled take aligned by DTW, and the take's per-joint statistics
  // (mean, spread, speed) that style recognition reads.
  enum class Recipe { kPaper, kContent, kStyle };
  Recipe recipe = Recipe::kPaper;
  double supervised_weight = 1.0;  // kContent
  int library_clips = 8;           // kContent, kStyle: clips per library
  // Styles the auto-encoder's training data did not hold (another data
  // set's): held out of the model when held out here, as its own holdout
  // styles are.
  std::vector<std::string> ae_unseen_styles;
  double frame_weight = 1.0;  // kStyle: the aligned frames' term
  double stats_weight = 1.0;  // kStyle: the statistics' term
  // Learning rate: constant, or cosine decay from --lr to 5% of it over the
  // run (after a 2% linear warm-up).
  bool cosine_lr = false;
};

// The style code's neutral statistics (model/style_code.h): pooled over the
// `normal` takes of the data, written into a copy of a trained model.
struct StyleCodeOptions {
  CommonOptions common;
  std::string model_path;
};

inline constexpr int64_t kDefaultSteps = 2000;
inline constexpr int kDefaultAutoencoderBatch = 32;
inline constexpr int kDefaultTransformerBatch = 8;

enum class Command { kHelp, kVersion, kAutoencoder, kTransformer, kStyleCode };

struct ParsedCommandLine {
  Command command = Command::kHelp;
  std::string help;  // kHelp: the help of the command asked about
  AutoencoderOptions autoencoder;
  TransformerOptions transformer;
  StyleCodeOptions style_code;
};

// Parsed with gestyle_options, as in the other gestyle binaries.
// InvalidArgument naming the option on an unknown option (with the closest
// name), a missing, repeated or malformed value, or a missing required
// option. "-h"/"--help" (or no arguments) give Command::kHelp, "--version"
// Command::kVersion.
absl::StatusOr<ParsedCommandLine> ParseCommandLine(int argc,
                                                   const char* const* argv);

// The command list (`gestyle-train --help`).
std::string Usage();

// argv joined with spaces, arguments holding shell metacharacters quoted.
std::string JoinCommandLine(int argc, const char* const* argv);

}  // namespace gestyle::train

#endif  // GESTYLE_TRAIN_OPTIONS_H_
