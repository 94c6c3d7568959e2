#include "flags.h"

#include <cmath>
#include <cstdio>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace gestyle::client {

absl::StatusOr<Flags> Flags::Parse(absl::Span<char* const> args,
                                   absl::Span<const FlagSpec> specs) {
  Flags flags;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string word = args[i];
    if (word.size() < 2 || word[0] != '-') {
      flags.positional_.push_back(word);
      continue;
    }
    std::string name = word.substr(word[1] == '-' ? 2 : 1);
    if (word[1] != '-') {
      if (name != "o" && name != "h") {
        return absl::InvalidArgumentError(
            absl::StrCat("unknown option ", word));
      }
      name = name == "o" ? "out" : "help";
    }
    std::optional<std::string> inline_value;
    if (const size_t eq = name.find('='); eq != std::string::npos) {
      inline_value = name.substr(eq + 1);
      name.resize(eq);
    }
    const FlagSpec* spec = nullptr;
    for (const FlagSpec& s : specs) {
      if (s.name == name) spec = &s;
    }
    if (spec == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat("unknown option ", word));
    }
    if (spec->value_name.empty()) {
      if (inline_value) {
        return absl::InvalidArgumentError(
            absl::StrCat("option --", name, " takes no value"));
      }
      flags.values_[name] = "";
    } else if (inline_value) {
      flags.values_[name] = *inline_value;
    } else if (i + 1 < args.size()) {
      flags.values_[name] = args[++i];
    } else {
      return absl::InvalidArgumentError(absl::StrCat(
          "option --", name, " needs a value (", spec->value_name, ")"));
    }
    flags.all_values_[name].push_back(flags.values_[name]);
  }
  return flags;
}

bool Flags::Has(absl::string_view name) const {
  return values_.find(name) != values_.end();
}

std::optional<std::string> Flags::Get(absl::string_view name) const {
  auto it = values_.find(name);
  if (it == values_.end()) return std::nullopt;
  return it->second;
}

std::string Flags::GetOr(absl::string_view name,
                         absl::string_view fallback) const {
  std::optional<std::string> v = Get(name);
  return v ? *v : std::string(fallback);
}

std::vector<std::string> Flags::GetAll(absl::string_view name) const {
  auto it = all_values_.find(name);
  return it == all_values_.end() ? std::vector<std::string>() : it->second;
}

absl::StatusOr<double> Flags::GetDouble(absl::string_view name, double fallback,
                                        double min, double max) const {
  std::optional<std::string> v = Get(name);
  if (!v) return fallback;
  double out = 0;
  if (!absl::SimpleAtod(*v, &out) || !std::isfinite(out)) {
    return absl::InvalidArgumentError(
        absl::StrCat("option --", name, ": '", *v, "' is not a number"));
  }
  if (out < min || out > max) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "option --%s: %g is outside %g..%g", name, out, min, max));
  }
  return out;
}

absl::StatusOr<int64_t> Flags::GetInt(absl::string_view name, int64_t fallback,
                                      int64_t min, int64_t max) const {
  std::optional<std::string> v = Get(name);
  if (!v) return fallback;
  int64_t out = 0;
  if (!absl::SimpleAtoi(*v, &out)) {
    return absl::InvalidArgumentError(
        absl::StrCat("option --", name, ": '", *v, "' is not an integer"));
  }
  if (out < min || out > max) {
    return absl::InvalidArgumentError(absl::StrCat(
        "option --", name, ": ", out, " is outside ", min, "..", max));
  }
  return out;
}

std::string FlagsHelp(absl::Span<const FlagSpec> specs) {
  std::string out;
  for (const FlagSpec& s : specs) {
    const std::string left =
        s.value_name.empty() ? absl::StrCat("--", s.name)
                             : absl::StrCat("--", s.name, " ", s.value_name);
    absl::StrAppendFormat(&out, "  %-24s %s\n", left, s.help);
  }
  return out;
}

int PrintUsage(absl::string_view synopsis, absl::Span<const FlagSpec> specs) {
  std::printf("usage: %.*s\n\n%s", static_cast<int>(synopsis.size()),
              synopsis.data(), FlagsHelp(specs).c_str());
  return 0;
}

std::optional<int> ParseOptionsOnly(absl::Span<char* const> args,
                                    absl::Span<const FlagSpec> specs,
                                    absl::string_view synopsis, Flags* flags) {
  absl::StatusOr<Flags> parsed = Flags::Parse(args, specs);
  if (!parsed.ok())
    return UsageError(parsed.status().message(), synopsis, specs);
  if (parsed->Has("help")) return PrintUsage(synopsis, specs);
  if (!parsed->positional().empty()) {
    return UsageError(
        absl::StrCat("unexpected argument '", parsed->positional()[0], "'"),
        synopsis, specs);
  }
  *flags = *std::move(parsed);
  return std::nullopt;
}

int UsageError(absl::string_view problem, absl::string_view synopsis,
               absl::Span<const FlagSpec> specs) {
  std::fprintf(stderr, "gestyle-client: %.*s\nusage: %.*s\n\n%s",
               static_cast<int>(problem.size()), problem.data(),
               static_cast<int>(synopsis.size()), synopsis.data(),
               FlagsHelp(specs).c_str());
  return 2;
}

int Failure(const absl::Status& status) {
  std::fprintf(stderr, "gestyle-client: %s\n",
               std::string(status.message()).c_str());
  return 1;
}

}  // namespace gestyle::client
