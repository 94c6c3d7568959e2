#include "gestyle/options/options.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string_view>
#include <utility>

#include "CLI/CLI.hpp"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "gestyle_version.inc"  // GESTYLE_VERSION, _GIT_DESCRIBE, _BUILD_TYPE

namespace gestyle::options {
namespace {

absl::Status UsageProblem(absl::string_view message) {
  return absl::InvalidArgumentError(message);
}

std::string Binary(absl::string_view program) {
  return std::string(program.substr(0, program.find(' ')));
}

// Optimal string alignment distance: edits, with a swap of two adjacent
// characters ("stremas" -> "streams") counted as one.
size_t Distance(absl::string_view a, absl::string_view b) {
  std::vector<std::vector<size_t>> d(a.size() + 1,
                                     std::vector<size_t>(b.size() + 1));
  for (size_t i = 0; i <= a.size(); ++i) d[i][0] = i;
  for (size_t j = 0; j <= b.size(); ++j) d[0][j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] =
          std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1]) {
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
      }
    }
  }
  return d[a.size()][b.size()];
}

// "unknown option --stremas; did you mean --streams?"
std::string UnknownOption(absl::string_view word,
                          absl::Span<const Option> options) {
  std::vector<std::string> names = {"help", "version"};
  for (const Option& o : options) names.push_back(o.name);
  absl::string_view bare = word;
  while (absl::ConsumePrefix(&bare, "-")) {
  }
  bare = bare.substr(0, bare.find('='));
  std::string out = absl::StrCat("unknown option ", word);
  if (const std::string near = ClosestMatch(bare, names); !near.empty()) {
    absl::StrAppend(&out, "; did you mean --", near, "?");
  }
  return out;
}

// "--name=" is the empty value (CLI11 would call it missing).
std::vector<std::string> Words(absl::Span<const char* const> args) {
  std::vector<std::string> words;
  bool options_ended = false;
  for (const char* arg : args) {
    std::string word = arg;
    if (!options_ended && word == "--") options_ended = true;
    if (!options_ended && absl::StartsWith(word, "--") && word.size() > 3 &&
        word.back() == '=' && word.find('=') == word.size() - 1) {
      word.pop_back();
      words.push_back(std::move(word));
      words.emplace_back();
      continue;
    }
    words.push_back(std::move(word));
  }
  return words;
}

bool AskedForVersion(const std::vector<std::string>& words) {
  for (const std::string& w : words) {
    if (w == "--") return false;
    if (w == "--version") return true;
  }
  return false;
}

// Appends `text` wrapped to 80 columns, continuation lines at `indent`.
void AppendWrapped(std::string* out, absl::string_view text, size_t column,
                   size_t indent) {
  constexpr size_t kWidth = 80;
  bool first = true;
  for (absl::string_view word : absl::StrSplit(text, ' ', absl::SkipEmpty())) {
    if (!first && column + 1 + word.size() > kWidth) {
      absl::StrAppend(out, "\n", std::string(indent, ' '));
      column = indent;
    } else if (!first) {
      out->push_back(' ');
      ++column;
    }
    absl::StrAppend(out, word);
    column += word.size();
    first = false;
  }
}

}  // namespace

// ------------------------------------------------------------------ Values

bool Values::Has(absl::string_view name) const {
  return values_.find(name) != values_.end();
}

std::optional<std::string> Values::Get(absl::string_view name) const {
  auto it = values_.find(name);
  if (it == values_.end() || it->second.empty()) return std::nullopt;
  return it->second.back();
}

std::string Values::GetOr(absl::string_view name,
                          absl::string_view fallback) const {
  std::optional<std::string> v = Get(name);
  return v ? *v : std::string(fallback);
}

std::vector<std::string> Values::GetAll(absl::string_view name) const {
  auto it = values_.find(name);
  return it == values_.end() ? std::vector<std::string>() : it->second;
}

absl::StatusOr<int64_t> Values::GetInt(absl::string_view name, int64_t fallback,
                                       int64_t min, int64_t max) const {
  std::optional<std::string> v = Get(name);
  if (!v) return fallback;
  int64_t out = 0;
  if (!absl::SimpleAtoi(*v, &out)) {
    return UsageProblem(
        absl::StrCat("option --", name, ": '", *v, "' is not an integer"));
  }
  if (out < min || out > max) {
    return UsageProblem(absl::StrCat("option --", name, ": ", out,
                                     " is outside ", min, "..", max));
  }
  return out;
}

absl::StatusOr<uint64_t> Values::GetUint(absl::string_view name,
                                         uint64_t fallback) const {
  std::optional<std::string> v = Get(name);
  if (!v) return fallback;
  uint64_t out = 0;
  if (absl::StartsWith(*v, "-") || !absl::SimpleAtoi(*v, &out)) {
    return UsageProblem(absl::StrCat("option --", name, ": '", *v,
                                     "' is not a non-negative integer"));
  }
  return out;
}

absl::StatusOr<double> Values::GetDouble(absl::string_view name,
                                         double fallback, double min,
                                         double max) const {
  std::optional<std::string> v = Get(name);
  if (!v) return fallback;
  double out = 0;
  if (!absl::SimpleAtod(*v, &out) || !std::isfinite(out)) {
    return UsageProblem(
        absl::StrCat("option --", name, ": '", *v, "' is not a number"));
  }
  if (out < min || out > max) {
    return UsageProblem(absl::StrFormat("option --%s: %g is outside %g..%g",
                                        name, out, min, max));
  }
  return out;
}

absl::StatusOr<absl::Duration> Values::GetDuration(absl::string_view name,
                                                   absl::Duration fallback,
                                                   absl::Duration min) const {
  std::optional<std::string> v = Get(name);
  if (!v) return fallback;
  absl::Duration out;
  if (!absl::ParseDuration(*v, &out)) {
    return UsageProblem(absl::StrCat("option --", name, ": '", *v,
                                     "' is not a duration (e.g. 60s, 500ms)"));
  }
  if (out < min) {
    return UsageProblem(absl::StrCat("option --", name, ": ", *v, " is below ",
                                     absl::FormatDuration(min)));
  }
  return out;
}

// ----------------------------------------------------------------- Command

Command::Command(std::string program, std::string synopsis,
                 std::vector<Option> options, std::string positionals,
                 std::string description)
    : program_(std::move(program)),
      synopsis_(std::move(synopsis)),
      options_(std::move(options)),
      positionals_(std::move(positionals)),
      description_(std::move(description)) {}

absl::StatusOr<Values> Command::Parse(
    absl::Span<const char* const> args) const {
  Values values;
  std::vector<std::string> words = Words(args);
  if (AskedForVersion(words)) {
    values.version_ = true;
    return values;
  }
  CLI::App app(description_, program_);
  app.allow_extras();  // reported below, with a suggestion
  app.set_help_flag("-h,--help");
  // Every occurrence is kept, so that a repeated single-value option can be
  // refused by name rather than silently taking the last.
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  std::vector<std::pair<const Option*, CLI::Option*>> added;
  try {
    for (const Option& o : options_) {
      std::string names = absl::StrCat("--", o.name);
      for (const std::string& alias : o.aliases) {
        absl::StrAppend(&names, ",--", alias);
      }
      if (o.short_name != 0)
        absl::StrAppend(&names, ",-", std::string(1, o.short_name));
      CLI::Option* added_option =
          o.value_name.empty()
              ? app.add_flag(names)
              : app.add_option(names)->expected(1)->allow_extra_args(false);
      added.emplace_back(&o, added_option);
    }
    if (!positionals_.empty()) {
      app.add_option("positional", values.positional_);
    }
  } catch (const CLI::Error& e) {
    // A declaration error (two options of one name): a bug, not bad usage.
    return absl::InternalError(
        absl::StrCat(program_, ": bad option table: ", e.what()));
  }
  std::reverse(words.begin(), words.end());  // CLI11 parses from the back
  try {
    app.parse(words);
  } catch (const CLI::CallForHelp&) {
    values.help_ = true;
    return values;
  } catch (const CLI::ArgumentMismatch& e) {
    // "--out: 1 required FILE missing": the only mismatch with one value
    // per occurrence.
    const std::string what = e.what();
    const std::string name = what.substr(0, what.find(':'));
    for (const auto& [option, cli] : added) {
      if (cli->check_name(name)) {
        return UsageProblem(absl::StrCat("option --", option->name,
                                         " needs a value (", option->value_name,
                                         ")"));
      }
    }
    return UsageProblem(what);
  } catch (const CLI::ParseError& e) {
    return UsageProblem(e.what());
  }
  for (const std::string& word : app.remaining()) {
    if (word == "--") continue;
    if (word.size() > 1 && word[0] == '-') {
      return UsageProblem(UnknownOption(word, options_));
    }
    return UsageProblem(absl::StrCat("unexpected argument '", word, "'"));
  }
  for (const auto& [option, cli] : added) {
    if (cli->count() == 0) continue;
    std::vector<std::string> results = cli->results();
    if (option->value_name.empty()) {
      for (const std::string& r : results) {
        if (r != "true") {
          return UsageProblem(
              absl::StrCat("option --", option->name, " takes no value"));
        }
      }
    }
    if (results.size() > 1 && !option->repeatable) {
      return UsageProblem(absl::StrCat(
          "option --", option->name, " given ", results.size(), " times",
          option->value_name.empty() ? "" : "; it takes one value"));
    }
    values.values_[option->name] = std::move(results);
  }
  return values;
}

absl::StatusOr<Values> Command::ParseArgv(int argc,
                                          const char* const* argv) const {
  return Parse(absl::MakeConstSpan(argv + 1, argc > 0 ? argc - 1 : 0));
}

std::optional<int> Command::ExitEarly(
    const absl::StatusOr<Values>& parsed) const {
  if (!parsed.ok()) return UsageError(parsed.status().message());
  if (parsed->help()) {
    std::fputs(Help().c_str(), stdout);
    return 0;
  }
  if (parsed->version()) {
    std::printf("%s\n", VersionText(Binary(program_)).c_str());
    return 0;
  }
  return std::nullopt;
}

std::string Command::Help() const {
  std::string out = absl::StrCat("usage: ", synopsis_, "\n");
  if (!description_.empty()) {
    out.push_back('\n');
    AppendWrapped(&out, description_, 0, 0);
    out.push_back('\n');
  }
  std::vector<std::pair<std::string, std::string>> rows;
  for (const Option& o : options_) {
    std::string left =
        o.short_name != 0
            ? absl::StrCat("-", std::string(1, o.short_name), ", --", o.name)
            : absl::StrCat("    --", o.name);
    if (!o.value_name.empty()) absl::StrAppend(&left, " ", o.value_name);
    std::string right = o.help;
    if (!o.default_value.empty()) {
      absl::StrAppend(&right, " (default: ", o.default_value, ")");
    }
    if (o.repeatable) absl::StrAppend(&right, " (repeatable)");
    rows.emplace_back(std::move(left), std::move(right));
  }
  rows.emplace_back("-h, --help", "show this help and exit");
  rows.emplace_back("    --version", "show the version and exit");
  constexpr size_t kMaxLeft = 28;
  size_t width = 0;
  for (const auto& [left, right] : rows) {
    if (left.size() <= kMaxLeft) width = std::max(width, left.size());
  }
  absl::StrAppend(&out, "\noptions:\n");
  for (const auto& [left, right] : rows) {
    const size_t indent = 2 + width + 2;
    absl::StrAppend(&out, "  ", left);
    if (left.size() > width) {
      absl::StrAppend(&out, "\n", std::string(indent, ' '));
    } else {
      absl::StrAppend(&out, std::string(width - left.size() + 2, ' '));
    }
    AppendWrapped(&out, right, indent, indent);
    out.push_back('\n');
  }
  return out;
}

int Command::UsageError(absl::string_view problem) const {
  std::fprintf(stderr, "%s: %.*s\nusage: %s\n(%s --help lists the options)\n",
               Binary(program_).c_str(), static_cast<int>(problem.size()),
               problem.data(), synopsis_.c_str(), program_.c_str());
  return 2;
}

// -------------------------------------------------------------- Dispatch

std::string DispatchHelp(absl::string_view binary,
                         absl::string_view description,
                         absl::Span<const Subcommand> commands) {
  std::string text = absl::StrCat("usage: ", binary, " COMMAND [options]   (",
                                  binary, " COMMAND --help)\n");
  if (!description.empty()) {
    text.push_back('\n');
    AppendWrapped(&text, description, 0, 0);
    text.push_back('\n');
  }
  absl::StrAppend(&text, "\ncommands:\n");
  for (const Subcommand& c : commands) {
    absl::StrAppendFormat(&text, "  %-12s %s\n", c.name, c.summary);
  }
  absl::StrAppend(&text,
                  "\noptions:\n"
                  "  -h, --help   show this help and exit\n"
                  "  --version    show the version and exit\n");
  return text;
}

int Dispatch(absl::string_view binary, absl::string_view description,
             absl::Span<const Subcommand> commands, int argc, char** argv) {
  const auto list = [&](std::FILE* out) {
    std::fputs(DispatchHelp(binary, description, commands).c_str(), out);
  };
  const auto find = [&](absl::string_view name) -> const Subcommand* {
    for (const Subcommand& c : commands) {
      if (name == c.name) return &c;
    }
    return nullptr;
  };
  if (argc < 2) {
    list(stderr);
    return 2;
  }
  const absl::string_view first = argv[1];
  if (first == "-h" || first == "--help" || first == "help") {
    if (first == "help" && argc > 2) {
      if (const Subcommand* c = find(argv[2])) {
        std::string help = "--help";
        char* help_argv[] = {argv[2], help.data(), nullptr};
        return c->run(2, help_argv);
      }
    } else {
      list(stdout);
      return 0;
    }
  }
  if (first == "--version") {
    std::printf("%s\n", VersionText(binary).c_str());
    return 0;
  }
  if (const Subcommand* c = find(first)) return c->run(argc - 1, argv + 1);
  std::vector<std::string> names;
  for (const Subcommand& c : commands) names.emplace_back(c.name);
  const absl::string_view word =
      first == "help" ? absl::string_view(argv[2]) : first;
  std::string problem;
  if (absl::StartsWith(word, "-")) {
    problem = UnknownOption(word, {});
  } else {
    problem = absl::StrCat("unknown command '", word, "'");
    if (const std::string near = ClosestMatch(word, names); !near.empty()) {
      absl::StrAppend(&problem, "; did you mean '", near, "'?");
    }
  }
  std::fprintf(stderr, "%.*s: %s\n\n", static_cast<int>(binary.size()),
               binary.data(), problem.c_str());
  list(stderr);
  return 2;
}

std::string VersionText(absl::string_view binary) {
  const std::string git = GESTYLE_GIT_DESCRIBE;
  const std::string build_type = GESTYLE_BUILD_TYPE;
  return absl::StrCat(binary, " ", GESTYLE_VERSION,
                      git.empty() ? "" : absl::StrCat(" (git ", git, ")"), ", ",
                      build_type.empty() ? "no CMAKE_BUILD_TYPE" : build_type,
                      " build");
}

std::string ClosestMatch(absl::string_view word,
                         absl::Span<const std::string> candidates) {
  // Short words are too close to everything to suggest anything.
  if (word.size() < 3) return "";
  const size_t limit = std::max<size_t>(1, word.size() / 3);
  std::string best;
  size_t best_distance = limit + 1;
  for (const std::string& c : candidates) {
    const size_t d = Distance(word, c);
    if (d < best_distance) {
      best_distance = d;
      best = c;
    }
  }
  return best;
}

}  // namespace gestyle::options
