#include "train/options.h"

#include <cmath>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/string_view.h"
#include "gestyle/options/options.h"
#include "train/data.h"

namespace gestyle::train {
namespace {

using Apply = std::function<absl::Status(absl::string_view)>;

// One option and what its value does to the options struct.
struct Spec {
  options::Option option;
  Apply apply;
};

absl::Status Bad(absl::string_view name, absl::string_view value,
                 absl::string_view what) {
  return absl::InvalidArgumentError(
      absl::StrCat("option --", name, ": '", value, "' is not ", what));
}

template <typename Int>
Apply IntOption(std::string name, Int* out, Int lo, Int hi) {
  return [name, out, lo, hi](absl::string_view v) -> absl::Status {
    int64_t x = 0;
    if (!absl::SimpleAtoi(v, &x) || x < static_cast<int64_t>(lo) ||
        x > static_cast<int64_t>(hi)) {
      return Bad(name, v, absl::StrCat("an integer in [", lo, ", ", hi, "]"));
    }
    *out = static_cast<Int>(x);
    return absl::OkStatus();
  };
}

Apply DoubleOption(std::string name, double* out, double lo, double hi) {
  return [name, out, lo, hi](absl::string_view v) -> absl::Status {
    double x = 0;
    if (!absl::SimpleAtod(v, &x) || !std::isfinite(x) || x < lo || x > hi) {
      return Bad(name, v, absl::StrCat("a number in [", lo, ", ", hi, "]"));
    }
    *out = x;
    return absl::OkStatus();
  };
}

// One word of a fixed list, each naming a value of *out; `what` lists the
// words for the error ("centered or causal"). One home for every option that
// picks among named values.
template <typename T>
Apply ChoiceOption(std::string name,
                   std::vector<std::pair<std::string, T>> choices,
                   std::string what, T* out) {
  return [name = std::move(name), choices = std::move(choices),
          what = std::move(what), out](absl::string_view v) -> absl::Status {
    for (const auto& [word, value] : choices) {
      if (v == word) {
        *out = value;
        return absl::OkStatus();
      }
    }
    return Bad(name, v, what);
  };
}

Apply StringOption(std::string* out) {
  return [out](absl::string_view v) {
    *out = std::string(v);
    return absl::OkStatus();
  };
}

Apply Flag(bool* out, bool value) {
  return [out, value](absl::string_view) {
    *out = value;
    return absl::OkStatus();
  };
}

Spec Valued(std::string name, std::string value_name, std::string help,
            std::string default_value, Apply apply) {
  return {{.name = std::move(name),
           .value_name = std::move(value_name),
           .help = std::move(help),
           .default_value = std::move(default_value)},
          std::move(apply)};
}

Spec Switch(std::string name, std::string help, Apply apply) {
  return {{.name = std::move(name), .help = std::move(help)}, std::move(apply)};
}

void AddCommon(CommonOptions& c, int default_batch,
               const std::string& holdout_default, std::vector<Spec>& specs) {
  specs.push_back(Valued("data", "DIR",
                         "the clips: every *.bvh under DIR named "
                         "dataset-1_{content}_{style}_{id}.bvh (required)",
                         "", StringOption(&c.data_dir)));
  specs.push_back(Valued("out", "FILE", "model file to write (required)", "",
                         StringOption(&c.out)));
  specs.push_back(
      Valued("steps", "N", "training length in steps (or give --epochs)",
             absl::StrCat(kDefaultSteps),
             IntOption<int64_t>("steps", &c.steps, 1, int64_t{1} << 40)));
  specs.push_back(Valued("epochs", "E",
                         "training length in passes over the clips", "",
                         DoubleOption("epochs", &c.epochs, 1e-9, 1e9)));
  specs.push_back(Valued("batch", "B", "batch size",
                         absl::StrCat(default_batch),
                         IntOption<int>("batch", &c.batch, 1, 4096)));
  specs.push_back(Valued("lr", "X", "Adam learning rate", "1e-4",
                         DoubleOption("lr", &c.lr, 1e-12, 10.0)));
  specs.push_back(Valued("seed", "S", "seed of initialisation and sampling",
                         "1", [&c](absl::string_view v) -> absl::Status {
                           if (!absl::SimpleAtoi(v, &c.seed)) {
                             return Bad("seed", v,
                                        "an unsigned 64-bit integer");
                           }
                           return absl::OkStatus();
                         }));
  specs.push_back(Valued("holdout-styles", "A,B", "styles left out of training",
                         holdout_default, [&c](absl::string_view v) {
                           c.holdout_styles = ParseStyleList(
                               std::string_view(v.data(), v.size()));
                           return absl::OkStatus();
                         }));
  specs.push_back(Valued(
      "holdout-contents", "A,B",
      "contents left out of training: content, or prefix:content for one "
      "data set's (dataset-2:walk)",
      "none", [&c](absl::string_view v) {
        c.holdout_contents =
            ParseStyleList(std::string_view(v.data(), v.size()));
        return absl::OkStatus();
      }));
  specs.push_back(Valued("log", "LOG.jsonl", "JSON-lines loss log", "",
                         StringOption(&c.log_path)));
  specs.push_back(Valued("checkpoint", "CK", "checkpoint path", "OUT.ckpt",
                         StringOption(&c.checkpoint_path)));
  specs.push_back(
      Valued("checkpoint-every", "N", "steps between checkpoints", "500",
             IntOption<int64_t>("checkpoint-every", &c.checkpoint_every, 1,
                                int64_t{1} << 40)));
  specs.push_back(
      Switch("resume", "continue from the checkpoint", Flag(&c.resume, true)));
  specs.push_back(Valued(
      "log-every", "N", "steps between progress lines", "50",
      IntOption<int64_t>("log-every", &c.log_every, 1, int64_t{1} << 40)));
  specs.push_back(Valued("threads", "N", "libtorch threads", "2",
                         IntOption<int>("threads", &c.threads, 1, 256)));
  specs.push_back(Switch("progress",
                         "show the progress bar (steps, ETA) on stderr even "
                         "when it is not a terminal (default: only on a "
                         "terminal)",
                         Flag(&c.progress, true)));
  specs.push_back(Switch("quiet", "no progress lines and no progress bar",
                         Flag(&c.quiet, true)));
}

options::Command CommandOf(absl::string_view name, absl::string_view synopsis,
                           const std::vector<Spec>& specs) {
  std::vector<options::Option> list;
  for (const Spec& s : specs) list.push_back(s.option);
  return options::Command(absl::StrCat("gestyle-train ", name),
                          std::string(synopsis), std::move(list));
}

// Parses argv[2..) with the subcommand's options and applies each one
// given. False when the command stops there: --help (out->help holds the
// subcommand's) or --version, with out->command set.
absl::StatusOr<bool> Parse(int argc, const char* const* argv,
                           const std::vector<Spec>& specs,
                           const options::Command& command,
                           ParsedCommandLine* out) {
  absl::StatusOr<options::Values> values =
      command.ParseArgv(argc - 1, argv + 1);
  if (!values.ok()) return values.status();
  if (values->help() || values->version()) {
    out->command = values->help() ? Command::kHelp : Command::kVersion;
    out->help = command.Help();
    return false;
  }
  for (const Spec& s : specs) {
    if (!values->Has(s.option.name)) continue;
    if (absl::Status st = s.apply(values->GetOr(s.option.name, "")); !st.ok()) {
      return st;
    }
  }
  return true;
}

absl::Status CheckCommon(const CommonOptions& c, absl::string_view command) {
  if (c.data_dir.empty() && c.data_files.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(command, ": --data is required"));
  }
  if (c.out.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(command, ": --out is required"));
  }
  if (c.steps > 0 && c.epochs > 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(command, ": give --steps or --epochs, not both"));
  }
  if (c.progress && c.quiet) {
    return absl::InvalidArgumentError(absl::StrCat(
        command, ": options --progress and --quiet exclude each other"));
  }
  return absl::OkStatus();
}

constexpr options::Subcommand kCommands[] = {
    {"autoencoder", nullptr,
     "train the motion auto-encoder: --data DIR --out AE.safetensors"},
    {"transformer", nullptr,
     "train the style transformer on a trained auto-encoder: --ae "
     "AE.safetensors --data DIR --out MODEL.safetensors"},
    {"style-code", nullptr,
     "add the style code's neutral statistics to a trained model: --model "
     "MODEL.safetensors --data DIR --out MODEL.safetensors"},
};

// A command's parse after its specs: argv against them into `out`, the
// common checks, then the command's own (`check`, may be empty); on success
// the command line and `command` are recorded. Its own step: the one order
// every command keeps (--help and --version stop before any check).
absl::Status ParseCommand(int argc, const char* const* argv,
                          const std::vector<Spec>& specs,
                          absl::string_view synopsis, Command command,
                          CommonOptions& common,
                          const std::function<absl::Status()>& check,
                          ParsedCommandLine* out) {
  const absl::string_view name = argv[1];
  const options::Command usage = CommandOf(name, synopsis, specs);
  absl::StatusOr<bool> go_on = Parse(argc, argv, specs, usage, out);
  if (!go_on.ok()) return go_on.status();
  if (!*go_on) return absl::OkStatus();
  if (absl::Status s = CheckCommon(common, name); !s.ok()) return s;
  if (check) {
    if (absl::Status s = check(); !s.ok()) return s;
  }
  common.command_line = JoinCommandLine(argc, argv);
  out->command = command;
  return absl::OkStatus();
}

// gestyle-train autoencoder's options (argv[1] is the command) into `out`.
absl::Status ParseAutoencoder(int argc, const char* const* argv,
                              ParsedCommandLine* out) {
  AutoencoderOptions& o = out->autoencoder;
  std::vector<Spec> specs;
  AddCommon(o.common, kDefaultAutoencoderBatch, "none", specs);
  specs.push_back(Valued(
      "window", "N", "window frames at 60 fps", "256",
      IntOption<int64_t>("window", &o.window, model::kMinFrames, 1 << 20)));
  specs.push_back(Switch("mirror", "left/right mirror augmentation",
                         Flag(&o.mirror, true)));
  specs.push_back(Valued(
      "geometry", "centered|causal",
      "centered: the paper's convolutions and tokens; causal: the real-time "
      "model's, which read no later frame (latency 4 model frames)",
      "centered",
      ChoiceOption<model::Geometry>("geometry",
                                    {{"centered", model::Geometry::kCentered},
                                     {"causal", model::Geometry::kCausal}},
                                    "centered or causal", &o.geometry)));
  return ParseCommand(
      argc, argv, specs,
      "gestyle-train autoencoder --data DIR --out AE.safetensors [options]",
      Command::kAutoencoder, o.common, nullptr, out);
}

// The options of gestyle-train transformer, written into `o` as parsed.
void AddTransformerSpecs(TransformerOptions& o, std::vector<Spec>& specs) {
  AddCommon(o.common, kDefaultTransformerBatch, "the auto-encoder's", specs);
  specs.push_back(Valued("ae", "AE.safetensors",
                         "the trained auto-encoder (required)", "",
                         StringOption(&o.ae_path)));
  specs.push_back(Valued(
      "lookahead", "F",
      absl::StrCat("future limit of the content encoder, 0..", model::kOmega),
      absl::StrCat(model::kOmega),
      IntOption<int>("lookahead", &o.lookahead, 0, model::kOmega)));
  specs.push_back(Switch("no-identity", "switch the identity loss off",
                         Flag(&o.identity, false)));
  specs.push_back(Switch("no-cyclic", "switch the cyclic loss off",
                         Flag(&o.cyclic, false)));
  specs.push_back(Switch("no-structure", "switch the structure loss off",
                         Flag(&o.structure, false)));
  specs.push_back(Switch("no-appearance", "switch the appearance loss off",
                         Flag(&o.appearance, false)));
  specs.push_back(Valued(
      "min-crop", "N", "shortest crop in frames", "64",
      IntOption<int64_t>("min-crop", &o.min_crop, model::kMinFrames, 1 << 20)));
  specs.push_back(Valued(
      "max-crop", "N", "longest crop in frames", "1280",
      IntOption<int64_t>("max-crop", &o.max_crop, model::kMinFrames, 1 << 20)));
  specs.push_back(Valued(
      "max-offset", "N", "largest random token offset", "1000000",
      IntOption<int64_t>("max-offset", &o.max_offset, 0, int64_t{1} << 40)));
  specs.push_back(Valued("zero-offset-probability", "P",
                         "share of samples at offset 0", "0.25",
                         DoubleOption("zero-offset-probability",
                                      &o.zero_offset_probability, 0.0, 1.0)));
  specs.push_back(Valued(
      "recipe", "paper|content|style",
      "paper: eq. 12 on random pairs; content: style libraries without the "
      "content's gesture plus a supervised term toward the real styled "
      "performance; style: the content recipe's samples scored on the "
      "decoded output with the style code (aligned frames and statistics)",
      "paper",
      ChoiceOption<TransformerOptions::Recipe>(
          "recipe",
          {{"paper", TransformerOptions::Recipe::kPaper},
           {"content", TransformerOptions::Recipe::kContent},
           {"style", TransformerOptions::Recipe::kStyle}},
          "paper, content or style", &o.recipe)));
  specs.push_back(Valued(
      "supervised-weight", "W",
      "weight of the supervised term (--recipe content)", "1",
      DoubleOption("supervised-weight", &o.supervised_weight, 0.0, 1e6)));
  specs.push_back(
      Valued("library-clips", "K",
             "clips per style library (--recipe content or style)", "8",
             IntOption<int>("library-clips", &o.library_clips, 1, 256)));
  specs.push_back(
      Valued("ae-unseen-styles", "A,B",
             "styles the auto-encoder's data did not hold (another data set's)",
             "none", [&o](absl::string_view v) {
               o.ae_unseen_styles =
                   ParseStyleList(std::string_view(v.data(), v.size()));
               return absl::OkStatus();
             }));
  specs.push_back(Valued(
      "frame-weight", "W", "weight of the aligned frames (--recipe style)", "1",
      DoubleOption("frame-weight", &o.frame_weight, 0.0, 1e6)));
  specs.push_back(
      Valued("stats-weight", "W", "weight of the statistics (--recipe style)",
             "1", DoubleOption("stats-weight", &o.stats_weight, 0.0, 1e6)));
  specs.push_back(Valued(
      "lr-schedule", "constant|cosine",
      "constant, or cosine decay to 5% after a 2% warm-up", "constant",
      ChoiceOption<bool>("lr-schedule", {{"constant", false}, {"cosine", true}},
                         "constant or cosine", &o.cosine_lr)));
}

// gestyle-train transformer's options (argv[1] is the command) into `out`.
absl::Status ParseTransformer(int argc, const char* const* argv,
                              ParsedCommandLine* out) {
  TransformerOptions& o = out->transformer;
  std::vector<Spec> specs;
  AddTransformerSpecs(o, specs);
  auto check = [&o]() -> absl::Status {
    if (o.ae_path.empty()) {
      return absl::InvalidArgumentError("transformer: --ae is required");
    }
    if (o.max_crop < o.min_crop) {
      return absl::InvalidArgumentError(
          absl::StrCat("transformer: --max-crop ", o.max_crop,
                       " is below --min-crop ", o.min_crop));
    }
    if (!o.identity && !o.cyclic && !o.structure && !o.appearance) {
      return absl::InvalidArgumentError(
          "transformer: every loss is switched off");
    }
    return absl::OkStatus();
  };
  return ParseCommand(argc, argv, specs,
                      "gestyle-train transformer --ae AE.safetensors --data "
                      "DIR --out MODEL.safetensors [options]",
                      Command::kTransformer, o.common, check, out);
}

// gestyle-train style-code's options (argv[1] is the command) into `out`.
absl::Status ParseStyleCode(int argc, const char* const* argv,
                            ParsedCommandLine* out) {
  StyleCodeOptions& o = out->style_code;
  std::vector<Spec> specs;
  AddCommon(o.common, 1, "none", specs);
  specs.push_back(Valued("model", "MODEL.safetensors",
                         "the trained model (required)", "",
                         StringOption(&o.model_path)));
  auto check = [&o]() -> absl::Status {
    if (o.model_path.empty()) {
      return absl::InvalidArgumentError("style-code: --model is required");
    }
    return absl::OkStatus();
  };
  return ParseCommand(argc, argv, specs,
                      "gestyle-train style-code --model MODEL.safetensors "
                      "--data DIR --out MODEL.safetensors",
                      Command::kStyleCode, o.common, check, out);
}

// The refusal of a command that is none of kCommands, with the nearest.
absl::Status UnknownCommand(absl::string_view command) {
  std::vector<std::string> names;
  for (const options::Subcommand& c : kCommands) names.emplace_back(c.name);
  std::string message = absl::StrCat("unknown command '", command, "'");
  if (const std::string near = options::ClosestMatch(command, names);
      !near.empty()) {
    absl::StrAppend(&message, "; did you mean '", near, "'?");
  } else {
    absl::StrAppend(&message, " (autoencoder, transformer, style-code, help)");
  }
  return absl::InvalidArgumentError(message);
}

}  // namespace

absl::StatusOr<ParsedCommandLine> ParseCommandLine(int argc,
                                                   const char* const* argv) {
  ParsedCommandLine out;
  out.help = Usage();
  if (argc < 2) return out;
  const absl::string_view command = argv[1];
  if (command == "--help" || command == "-h" || command == "help") {
    return out;
  }
  if (command == "--version") {
    out.command = Command::kVersion;
    return out;
  }
  absl::Status parsed;
  if (command == "autoencoder") {
    parsed = ParseAutoencoder(argc, argv, &out);
  } else if (command == "transformer") {
    parsed = ParseTransformer(argc, argv, &out);
  } else if (command == "style-code") {
    parsed = ParseStyleCode(argc, argv, &out);
  } else {
    return UnknownCommand(command);
  }
  if (!parsed.ok()) return parsed;
  return out;
}

std::string Usage() {
  return options::DispatchHelp(
      "gestyle-train",
      "Trains the auto-encoder and the style transformer and writes gestyle "
      "model files.",
      kCommands);
}

std::string JoinCommandLine(int argc, const char* const* argv) {
  std::vector<std::string> parts;
  for (int i = 0; i < argc; ++i) {
    absl::string_view a = argv[i];
    const bool plain =
        !a.empty() &&
        a.find_first_not_of(
            "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUV"
            "WXYZ0123456789-_./=,:+@%") == absl::string_view::npos;
    if (plain) {
      parts.emplace_back(a);
    } else {
      std::string quoted = "'";
      for (char c : a) {
        if (c == '\'') {
          quoted += "'\\''";
        } else {
          quoted += c;
        }
      }
      parts.push_back(quoted + "'");
    }
  }
  return absl::StrJoin(parts, " ");
}

}  // namespace gestyle::train
