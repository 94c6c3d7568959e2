// Command-line options of the four gestyle binaries (gestyle, gestyle-client,
// gestyle-server, gestyle-train), parsed one way: CLI11 underneath, this
// header on top, so every binary and subcommand behaves the same.
//
// For every command:
//   -h, --help     usage with every option, its value and default; exit 0
//   --version      the project version, git describe and build type; exit 0
//   --name VALUE, --name=VALUE, -o VALUE (a declared short name);
//   "--" ends the options.
// Usage errors (exit 2), each naming the option:
//   unknown option (with the closest declared name: "unknown option
//   --stremas; did you mean --streams?"), a missing value, a value given to
//   a switch, an option given twice that is not `repeatable`, a positional
//   argument to a command that takes none, and (from the getters) a
//   malformed or out-of-range value.
#ifndef GESTYLE_OPTIONS_OPTIONS_H_
#define GESTYLE_OPTIONS_OPTIONS_H_

#include <cstdint>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "absl/types/span.h"

namespace gestyle::options {

struct Option {
  std::string name = {};        // long name without "--", with dashes
  std::string value_name = {};  // shown in help ("FILE"); empty: a switch
  std::string help = {};
  // Shown in help as "(default: X)"; empty shows none. Parsing does not
  // use it: the getters take the fallback.
  std::string default_value = {};
  // May be given more than once (GetAll); otherwise a second one is an
  // error.
  bool repeatable = false;
  char short_name = 0;  // e.g. 'o' for -o; 0 for none
  // Other long names accepted and not shown (e.g. "styles_dir", the
  // spelling absl flags used to take).
  std::vector<std::string> aliases = {};
};

// What one command line held.
class Values {
 public:
  // -h/--help or --version was given: the command prints and exits 0.
  bool help() const { return help_; }
  bool version() const { return version_; }

  const std::vector<std::string>& positional() const { return positional_; }
  bool Has(absl::string_view name) const;
  std::optional<std::string> Get(absl::string_view name) const;
  std::string GetOr(absl::string_view name, absl::string_view fallback) const;
  // Every value of a repeatable option, in command-line order.
  std::vector<std::string> GetAll(absl::string_view name) const;

  // The option as a number in [min, max], or `fallback` when absent.
  // InvalidArgument naming the option and the range when malformed or out
  // of range ("option --workers: 0 is outside 1..256").
  absl::StatusOr<int64_t> GetInt(
      absl::string_view name, int64_t fallback,
      int64_t min = std::numeric_limits<int64_t>::min(),
      int64_t max = std::numeric_limits<int64_t>::max()) const;
  absl::StatusOr<uint64_t> GetUint(absl::string_view name,
                                   uint64_t fallback) const;
  absl::StatusOr<double> GetDouble(
      absl::string_view name, double fallback,
      double min = -std::numeric_limits<double>::max(),
      double max = std::numeric_limits<double>::max()) const;
  // "60s", "500ms", "1m30s" (absl::ParseDuration); at least `min`.
  absl::StatusOr<absl::Duration> GetDuration(
      absl::string_view name, absl::Duration fallback,
      absl::Duration min = -absl::InfiniteDuration()) const;

 private:
  friend class Command;
  bool help_ = false;
  bool version_ = false;
  std::vector<std::string> positional_;
  std::map<std::string, std::vector<std::string>, std::less<>> values_;
};

// One command: a binary without subcommands, or one subcommand.
class Command {
 public:
  // `program` as the user types it ("gestyle stylize"); its first word
  // prefixes error messages. `synopsis` follows "usage: " in help and
  // errors. `positionals` names the positional arguments in help ("FILE
  // ..."); empty means the command takes none.
  Command(std::string program, std::string synopsis,
          std::vector<Option> options, std::string positionals = "",
          std::string description = "");

  // Parses the words after the program (or subcommand) name.
  // InvalidArgument with the message a user should see on a usage error.
  absl::StatusOr<Values> Parse(absl::Span<const char* const> args) const;

  // argv[1..argc): the words after argv[0], the program or subcommand name.
  absl::StatusOr<Values> ParseArgv(int argc, const char* const* argv) const;

  // After Parse: --help prints Help() to stdout and --version prints
  // VersionText(), returning 0; a usage error goes to UsageError, returning
  // 2. nullopt when the command goes on with the values.
  std::optional<int> ExitEarly(const absl::StatusOr<Values>& parsed) const;

  // Usage, description and every option with its value name and default.
  std::string Help() const;
  // Prints "<binary>: <problem>", the synopsis and where the help is to
  // stderr; returns 2.
  int UsageError(absl::string_view problem) const;

  const std::string& program() const { return program_; }

 private:
  std::string program_;
  std::string synopsis_;
  std::vector<Option> options_;
  std::string positionals_;
  std::string description_;
};

// A binary with subcommands ("gestyle stylize ..."): each gets argc/argv
// with argv[0] its own name, and returns the exit status.
struct Subcommand {
  const char* name;
  int (*run)(int argc, char** argv);
  const char* summary;
};

// The top level of such a binary: no arguments prints the command list to
// stderr (exit 2); -h, --help and "help" print it to stdout (exit 0),
// "help CMD" is "CMD --help"; --version prints VersionText (exit 0); an
// unknown command or option is a usage error with the closest name.
int Dispatch(absl::string_view binary, absl::string_view description,
             absl::Span<const Subcommand> commands, int argc, char** argv);

// The command list Dispatch prints for -h/--help.
std::string DispatchHelp(absl::string_view binary,
                         absl::string_view description,
                         absl::Span<const Subcommand> commands);

// "gestyle 0.1.0 (git v0.1.0-12-gdb3e902-dirty), Release build".
std::string VersionText(absl::string_view binary);

// The closest of `candidates` to `word` when it is near enough to be a
// typo (optimal string alignment distance), else empty.
std::string ClosestMatch(absl::string_view word,
                         absl::Span<const std::string> candidates);

}  // namespace gestyle::options

#endif  // GESTYLE_OPTIONS_OPTIONS_H_
