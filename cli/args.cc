#include "args.h"

#include <cmath>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace gestyle::cli {

absl::StatusOr<Args> Args::Parse(int argc, char** argv, int first,
                                 const std::vector<OptionSpec>& specs) {
  Args args;
  for (int i = first; i < argc; ++i) {
    std::string token = argv[i];
    if (token.size() < 2 || token[0] != '-' || token == "--") {
      args.positional_.push_back(token);
      continue;
    }
    std::string name = token.substr(token[1] == '-' ? 2 : 1);
    std::optional<std::string> inline_value;
    if (size_t eq = name.find('='); eq != std::string::npos) {
      inline_value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    const OptionSpec* spec = nullptr;
    for (const OptionSpec& s : specs) {
      if (s.name == name) spec = &s;
    }
    if (spec == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat("unknown option ", token));
    }
    if (!spec->takes_value) {
      if (inline_value) {
        return absl::InvalidArgumentError(
            absl::StrCat("option --", name, " takes no value"));
      }
      args.values_[name] = "";
      continue;
    }
    if (inline_value) {
      args.values_[name] = *inline_value;
    } else if (i + 1 < argc) {
      args.values_[name] = argv[++i];
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("option --", name, " needs a value"));
    }
    args.all_values_[name].push_back(args.values_[name]);
  }
  return args;
}

std::optional<std::string> Args::Get(const std::string& name) const {
  auto it = values_.find(name);
  if (it == values_.end()) return std::nullopt;
  return it->second;
}

std::string Args::GetOr(const std::string& name,
                        const std::string& fallback) const {
  return Get(name).value_or(fallback);
}

std::vector<std::string> Args::GetAll(const std::string& name) const {
  auto it = all_values_.find(name);
  return it == all_values_.end() ? std::vector<std::string>() : it->second;
}

absl::StatusOr<double> Args::GetDouble(const std::string& name,
                                       double fallback) const {
  std::optional<std::string> v = Get(name);
  if (!v) return fallback;
  double out = 0;
  if (!absl::SimpleAtod(*v, &out) || !std::isfinite(out)) {
    return absl::InvalidArgumentError(
        absl::StrCat("option --", name, ": '", *v, "' is not a number"));
  }
  return out;
}

absl::StatusOr<int> Args::GetInt(const std::string& name, int fallback) const {
  std::optional<std::string> v = Get(name);
  if (!v) return fallback;
  int out = 0;
  if (!absl::SimpleAtoi(*v, &out)) {
    return absl::InvalidArgumentError(
        absl::StrCat("option --", name, ": '", *v, "' is not an integer"));
  }
  return out;
}

std::string Usage(const std::string& synopsis,
                  const std::vector<OptionSpec>& specs) {
  std::string out = absl::StrCat("usage: ", synopsis, "\n");
  for (const OptionSpec& s : specs) {
    std::string flag = s.name.size() == 1 ? absl::StrCat("-", s.name)
                                          : absl::StrCat("--", s.name);
    if (s.takes_value) absl::StrAppend(&flag, " VALUE");
    absl::StrAppend(&out, absl::StrFormat("  %-24s %s\n", flag, s.help));
  }
  return out;
}

}  // namespace gestyle::cli
