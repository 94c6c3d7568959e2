#include "usage.h"

#include <cstdio>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace gestyle::client {

options::Command SubcommandOf(absl::string_view synopsis,
                              absl::Span<const options::Option> specs,
                              absl::string_view positionals) {
  // "gestyle-client stylize --in ..." -> "gestyle-client stylize".
  const std::vector<absl::string_view> words =
      absl::StrSplit(synopsis, absl::MaxSplits(' ', 2));
  const std::string program = words.size() >= 2
                                  ? absl::StrCat(words[0], " ", words[1])
                                  : std::string(synopsis);
  return options::Command(
      program, std::string(synopsis),
      std::vector<options::Option>(specs.begin(), specs.end()),
      std::string(positionals));
}

std::optional<int> ParseOptionsOnly(absl::Span<char* const> args,
                                    absl::Span<const options::Option> specs,
                                    absl::string_view synopsis,
                                    options::Values* values,
                                    absl::string_view positionals) {
  const options::Command command = SubcommandOf(synopsis, specs, positionals);
  absl::StatusOr<options::Values> parsed = command.Parse(args);
  if (std::optional<int> done = command.ExitEarly(parsed)) return done;
  *values = *std::move(parsed);
  return std::nullopt;
}

int UsageError(absl::string_view problem, absl::string_view synopsis,
               absl::Span<const options::Option> specs) {
  return SubcommandOf(synopsis, specs).UsageError(problem);
}

int Failure(const absl::Status& status) {
  std::fprintf(stderr, "gestyle-client: %s\n",
               std::string(status.message()).c_str());
  return 1;
}

}  // namespace gestyle::client
