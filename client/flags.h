// Per-subcommand option parsing: each subcommand declares the options it
// takes, so a misspelt option is an error rather than silently ignored.
#ifndef GESTYLE_CLIENT_FLAGS_H_
#define GESTYLE_CLIENT_FLAGS_H_

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace gestyle::client {

struct FlagSpec {
  std::string name;        // without the leading "--"
  std::string value_name;  // empty: a switch that takes no value
  std::string help;
};

class Flags {
 public:
  // Parses `args` (the words after the subcommand): "--name value",
  // "--name=value", "-o value" (alias of --out); other words are positional.
  // InvalidArgument for an unknown option, a missing value or a value given
  // to a switch.
  static absl::StatusOr<Flags> Parse(absl::Span<char* const> args,
                                     absl::Span<const FlagSpec> specs);

  const std::vector<std::string>& positional() const { return positional_; }
  bool Has(absl::string_view name) const;
  std::optional<std::string> Get(absl::string_view name) const;
  std::string GetOr(absl::string_view name, absl::string_view fallback) const;
  // Every value the option was given, in order (Get returns the last), for
  // options that may be repeated; empty when absent.
  std::vector<std::string> GetAll(absl::string_view name) const;
  // The option as a number within [min, max], or `fallback` when absent;
  // InvalidArgument naming the option when malformed or out of range.
  absl::StatusOr<double> GetDouble(absl::string_view name, double fallback,
                                   double min, double max) const;
  absl::StatusOr<int64_t> GetInt(absl::string_view name, int64_t fallback,
                                 int64_t min, int64_t max) const;

 private:
  std::vector<std::string> positional_;
  std::map<std::string, std::string, std::less<>> values_;
  std::map<std::string, std::vector<std::string>, std::less<>> all_values_;
};

// One line per option, for --help and usage errors.
std::string FlagsHelp(absl::Span<const FlagSpec> specs);

// Exit paths shared by the subcommands. PrintUsage writes the synopsis and
// options to stdout (for --help) and returns 0; UsageError writes the
// problem, synopsis and options to stderr and returns 2; Failure writes
// "gestyle-client: <message>" to stderr and returns 1.
int PrintUsage(absl::string_view synopsis, absl::Span<const FlagSpec> specs);
int UsageError(absl::string_view problem, absl::string_view synopsis,
               absl::Span<const FlagSpec> specs);
int Failure(const absl::Status& status);

// The start of a subcommand that takes options only: parses `args` into
// `flags`; returns the exit code when the command should stop there (--help
// printed, or a usage error for a bad option or a positional argument).
std::optional<int> ParseOptionsOnly(absl::Span<char* const> args,
                                    absl::Span<const FlagSpec> specs,
                                    absl::string_view synopsis, Flags* flags);

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_FLAGS_H_
