#include "train/options.h"

#include <cmath>
#include <functional>
#include <map>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/string_view.h"
#include "train/data.h"

namespace gestyle::train {
namespace {

// One option: a flag (no value) or a valued option with its parser.
struct Spec {
  bool takes_value;
  std::function<absl::Status(absl::string_view)> apply;
};

absl::Status Bad(absl::string_view name, absl::string_view value,
                 absl::string_view what) {
  return absl::InvalidArgumentError(
      absl::StrCat("--", name, ": '", value, "' is not ", what));
}

template <typename Int>
std::function<absl::Status(absl::string_view)> IntOption(std::string name,
                                                         Int* out, Int lo,
                                                         Int hi) {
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

std::function<absl::Status(absl::string_view)> DoubleOption(std::string name,
                                                            double* out,
                                                            double lo,
                                                            double hi) {
  return [name, out, lo, hi](absl::string_view v) -> absl::Status {
    double x = 0;
    if (!absl::SimpleAtod(v, &x) || !std::isfinite(x) || x < lo || x > hi) {
      return Bad(name, v, absl::StrCat("a number in [", lo, ", ", hi, "]"));
    }
    *out = x;
    return absl::OkStatus();
  };
}

std::function<absl::Status(absl::string_view)> StringOption(std::string* out) {
  return [out](absl::string_view v) {
    *out = std::string(v);
    return absl::OkStatus();
  };
}

std::function<absl::Status(absl::string_view)> Flag(bool* out, bool value) {
  return [out, value](absl::string_view) {
    *out = value;
    return absl::OkStatus();
  };
}

void AddCommon(CommonOptions& c, std::map<std::string, Spec>& specs) {
  specs["data"] = {true, StringOption(&c.data_dir)};
  specs["out"] = {true, StringOption(&c.out)};
  specs["steps"] = {true,
                    IntOption<int64_t>("steps", &c.steps, 1, int64_t{1} << 40)};
  specs["epochs"] = {true, DoubleOption("epochs", &c.epochs, 1e-9, 1e9)};
  specs["batch"] = {true, IntOption<int>("batch", &c.batch, 1, 4096)};
  specs["lr"] = {true, DoubleOption("lr", &c.lr, 1e-12, 10.0)};
  specs["seed"] = {true, [&c](absl::string_view v) -> absl::Status {
                     if (!absl::SimpleAtoi(v, &c.seed)) {
                       return Bad("seed", v, "an unsigned 64-bit integer");
                     }
                     return absl::OkStatus();
                   }};
  specs["holdout-styles"] = {
      true, [&c](absl::string_view v) {
        c.holdout_styles = ParseStyleList(std::string_view(v.data(), v.size()));
        return absl::OkStatus();
      }};
  specs["log"] = {true, StringOption(&c.log_path)};
  specs["checkpoint"] = {true, StringOption(&c.checkpoint_path)};
  specs["checkpoint-every"] = {
      true, IntOption<int64_t>("checkpoint-every", &c.checkpoint_every, 1,
                               int64_t{1} << 40)};
  specs["resume"] = {false, Flag(&c.resume, true)};
  specs["log-every"] = {
      true, IntOption<int64_t>("log-every", &c.log_every, 1, int64_t{1} << 40)};
  specs["threads"] = {true, IntOption<int>("threads", &c.threads, 1, 256)};
  specs["quiet"] = {false, Flag(&c.quiet, true)};
}

absl::Status Parse(int argc, const char* const* argv,
                   const std::map<std::string, Spec>& specs,
                   absl::string_view command) {
  for (int i = 2; i < argc; ++i) {
    absl::string_view arg = argv[i];
    if (arg.size() < 3 || arg.substr(0, 2) != "--") {
      return absl::InvalidArgumentError(
          absl::StrCat(command, ": unexpected argument '", arg, "'"));
    }
    arg.remove_prefix(2);
    absl::string_view name = arg;
    std::optional<absl::string_view> value;
    if (const size_t eq = arg.find('='); eq != absl::string_view::npos) {
      name = arg.substr(0, eq);
      value = arg.substr(eq + 1);
    }
    const auto it = specs.find(std::string(name));
    if (it == specs.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(command, ": unknown option --", name));
    }
    if (!it->second.takes_value) {
      if (value.has_value()) {
        return absl::InvalidArgumentError(
            absl::StrCat("--", name, " takes no value"));
      }
    } else if (!value.has_value()) {
      if (i + 1 >= argc) {
        return absl::InvalidArgumentError(
            absl::StrCat("--", name, " needs a value"));
      }
      value = argv[++i];
    }
    if (absl::Status s = it->second.apply(value.value_or("")); !s.ok()) {
      return s;
    }
  }
  return absl::OkStatus();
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
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<ParsedCommandLine> ParseCommandLine(int argc,
                                                   const char* const* argv) {
  ParsedCommandLine out;
  if (argc < 2) return out;
  const absl::string_view command = argv[1];
  for (int i = 1; i < argc; ++i) {
    const absl::string_view a = argv[i];
    if (a == "--help" || a == "-h" || a == "help") return out;
  }
  std::map<std::string, Spec> specs;
  if (command == "autoencoder") {
    AutoencoderOptions& o = out.autoencoder;
    AddCommon(o.common, specs);
    specs["window"] = {true, IntOption<int64_t>("window", &o.window,
                                                model::kMinFrames, 1 << 20)};
    specs["mirror"] = {false, Flag(&o.mirror, true)};
    if (absl::Status s = Parse(argc, argv, specs, command); !s.ok()) return s;
    if (absl::Status s = CheckCommon(o.common, command); !s.ok()) return s;
    o.common.command_line = JoinCommandLine(argc, argv);
    out.command = Command::kAutoencoder;
    return out;
  }
  if (command == "transformer") {
    TransformerOptions& o = out.transformer;
    AddCommon(o.common, specs);
    specs["ae"] = {true, StringOption(&o.ae_path)};
    specs["lookahead"] = {
        true, IntOption<int>("lookahead", &o.lookahead, 0, model::kOmega)};
    specs["no-identity"] = {false, Flag(&o.identity, false)};
    specs["no-cyclic"] = {false, Flag(&o.cyclic, false)};
    specs["no-structure"] = {false, Flag(&o.structure, false)};
    specs["no-appearance"] = {false, Flag(&o.appearance, false)};
    specs["min-crop"] = {true, IntOption<int64_t>("min-crop", &o.min_crop,
                                                  model::kMinFrames, 1 << 20)};
    specs["max-crop"] = {true, IntOption<int64_t>("max-crop", &o.max_crop,
                                                  model::kMinFrames, 1 << 20)};
    specs["max-offset"] = {true, IntOption<int64_t>("max-offset", &o.max_offset,
                                                    0, int64_t{1} << 40)};
    specs["zero-offset-probability"] = {
        true, DoubleOption("zero-offset-probability",
                           &o.zero_offset_probability, 0.0, 1.0)};
    specs["recipe"] = {true, [&o](absl::string_view v) -> absl::Status {
                         if (v == "paper") {
                           o.recipe = TransformerOptions::Recipe::kPaper;
                         } else if (v == "content") {
                           o.recipe = TransformerOptions::Recipe::kContent;
                         } else {
                           return Bad("recipe", v, "paper or content");
                         }
                         return absl::OkStatus();
                       }};
    specs["supervised-weight"] = {
        true,
        DoubleOption("supervised-weight", &o.supervised_weight, 0.0, 1e6)};
    specs["library-clips"] = {
        true, IntOption<int>("library-clips", &o.library_clips, 1, 256)};
    specs["lr-schedule"] = {true, [&o](absl::string_view v) -> absl::Status {
                              if (v != "constant" && v != "cosine") {
                                return Bad("lr-schedule", v,
                                           "constant or cosine");
                              }
                              o.cosine_lr = v == "cosine";
                              return absl::OkStatus();
                            }};
    if (absl::Status s = Parse(argc, argv, specs, command); !s.ok()) return s;
    if (absl::Status s = CheckCommon(o.common, command); !s.ok()) return s;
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
    o.common.command_line = JoinCommandLine(argc, argv);
    out.command = Command::kTransformer;
    return out;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown command '", command, "' (autoencoder, transformer, help)"));
}

std::string Usage() {
  return absl::StrCat(
      "usage:\n"
      "  gestyle-train autoencoder --data DIR --out AE.safetensors [options]\n"
      "  gestyle-train transformer --ae AE.safetensors --data DIR "
      "--out MODEL.safetensors [options]\n"
      "\n"
      "Clips are the *.bvh files under DIR named "
      "dataset-1_{content}_{style}_{id}.bvh.\n"
      "\n"
      "common options:\n"
      "  --steps N | --epochs E    training length (default ",
      kDefaultSteps,
      " steps)\n"
      "  --batch B                 batch size (autoencoder ",
      kDefaultAutoencoderBatch, ", transformer ", kDefaultTransformerBatch,
      ")\n"
      "  --lr X                    Adam learning rate (1e-4)\n"
      "  --seed S                  seed of initialisation and sampling (1)\n"
      "  --holdout-styles A,B      styles left out of training (transformer: "
      "default = the auto-encoder's)\n"
      "  --log LOG.jsonl           JSON-lines loss log\n"
      "  --checkpoint CK           checkpoint path (default OUT.ckpt)\n"
      "  --checkpoint-every N      steps between checkpoints (500)\n"
      "  --resume                  continue from the checkpoint\n"
      "  --log-every N             steps between progress lines (50)\n"
      "  --threads N               libtorch threads (2)\n"
      "  --quiet                   no progress lines\n"
      "\n"
      "autoencoder options:\n"
      "  --window N                window frames at 60 fps (256)\n"
      "  --mirror                  left/right mirror augmentation\n"
      "\n"
      "transformer options:\n"
      "  --lookahead F             future limit of the content encoder, 0..",
      model::kOmega, " (", model::kOmega,
      ")\n"
      "  --no-identity --no-cyclic --no-structure --no-appearance\n"
      "                            switch a loss off\n"
      "  --min-crop N --max-crop N crop lengths in frames (64, 1280)\n"
      "  --max-offset N            largest random token offset (1000000)\n"
      "  --zero-offset-probability P  share of samples at offset 0 (0.25)\n"
      "  --recipe paper|content    paper: eq. 12 on random pairs (default);\n"
      "                            content: style libraries without the\n"
      "                            content's gesture plus a supervised term\n"
      "                            toward the real styled performance\n"
      "  --supervised-weight W     weight of that term (1)\n"
      "  --library-clips K         clips per style library (8)\n"
      "  --lr-schedule constant|cosine  (constant)\n");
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
