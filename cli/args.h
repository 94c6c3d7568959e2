// Minimal per-subcommand argument parsing: each subcommand declares the
// options it takes, so a typo is an error instead of being ignored.
#ifndef GESTYLE_CLI_ARGS_H_
#define GESTYLE_CLI_ARGS_H_

#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace gestyle::cli {

struct OptionSpec {
  std::string name;  // without the leading "--"
  bool takes_value;
  std::string help;
};

class Args {
 public:
  // Parses argv[first..argc) against `specs`; "--name value", "--name=value"
  // and "-o value" (alias of --out / --output if declared as "o").
  static absl::StatusOr<Args> Parse(int argc, char** argv, int first,
                                    const std::vector<OptionSpec>& specs);

  const std::vector<std::string>& positional() const { return positional_; }
  bool Has(const std::string& name) const { return values_.count(name) > 0; }
  std::optional<std::string> Get(const std::string& name) const;
  std::string GetOr(const std::string& name, const std::string& fallback) const;
  // Every value the option was given, in command-line order (Get returns
  // the last), for options that may be repeated.
  std::vector<std::string> GetAll(const std::string& name) const;
  // Parses the option as a number; InvalidArgument naming the option if not.
  absl::StatusOr<double> GetDouble(const std::string& name,
                                   double fallback) const;
  absl::StatusOr<int> GetInt(const std::string& name, int fallback) const;

 private:
  std::vector<std::string> positional_;
  std::map<std::string, std::string> values_;
  std::map<std::string, std::vector<std::string>> all_values_;
};

std::string Usage(const std::string& synopsis,
                  const std::vector<OptionSpec>& specs);

}  // namespace gestyle::cli

#endif  // GESTYLE_CLI_ARGS_H_
