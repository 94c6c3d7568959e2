// The option library every binary parses with (common/options).
#include "gestyle/options/options.h"

#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::options {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Not;

const Command& TestCommand() {
  static const Command* const command =
      new Command("prog sub", "prog sub [options] FILE ...",
                  {{.name = "streams",
                    .value_name = "N",
                    .help = "streams",
                    .default_value = "1"},
                   {.name = "out",
                    .value_name = "FILE",
                    .help = "output",
                    .short_name = 'o'},
                   {.name = "style",
                    .value_name = "S",
                    .help = "style",
                    .repeatable = true},
                   {.name = "styles-dir",
                    .value_name = "DIR",
                    .help = "styles",
                    .aliases = {"styles_dir"}},
                   {.name = "json", .help = "as JSON"}},
                  "FILE ...");
  return *command;
}

absl::StatusOr<Values> Parse(std::vector<const char*> words) {
  return TestCommand().Parse(words);
}

TEST(OptionsTest, ParsesValuesSwitchesShortNamesAliasesAndPositionals) {
  absl::StatusOr<Values> v =
      Parse({"a.bvh", "--streams", "4", "-o", "x.bvh", "--json", "--style=s1",
             "--style", "s2", "--styles_dir", "d", "b.bvh"});
  ASSERT_TRUE(v.ok()) << v.status();
  EXPECT_THAT(v->positional(), ElementsAre("a.bvh", "b.bvh"));
  EXPECT_EQ(*v->GetInt("streams", 1, 1, 10), 4);
  EXPECT_EQ(v->GetOr("out", ""), "x.bvh");
  EXPECT_TRUE(v->Has("json"));
  EXPECT_THAT(v->GetAll("style"), ElementsAre("s1", "s2"));
  EXPECT_EQ(v->GetOr("styles-dir", ""), "d");
  EXPECT_FALSE(v->help());
  EXPECT_FALSE(v->version());
  // Absent options fall back; "--name=" is the empty value.
  absl::StatusOr<Values> w = Parse({"--out="});
  ASSERT_TRUE(w.ok()) << w.status();
  EXPECT_EQ(*w->GetInt("streams", 7, 1, 10), 7);
  EXPECT_TRUE(w->Has("out"));
  EXPECT_EQ(w->GetOr("out", "unset"), "");
  // "--" ends the options.
  absl::StatusOr<Values> x = Parse({"--", "--json"});
  ASSERT_TRUE(x.ok()) << x.status();
  EXPECT_FALSE(x->Has("json"));
  EXPECT_THAT(x->positional(), ElementsAre("--json"));
}

TEST(OptionsTest, HelpAndVersionAreFlagsOfEveryCommand) {
  for (const char* word : {"-h", "--help"}) {
    absl::StatusOr<Values> v = Parse({"--streams", "2", word});
    ASSERT_TRUE(v.ok()) << word;
    EXPECT_TRUE(v->help()) << word;
  }
  absl::StatusOr<Values> v = Parse({"--version"});
  ASSERT_TRUE(v.ok());
  EXPECT_TRUE(v->version());
  const std::string help = TestCommand().Help();
  EXPECT_THAT(help, HasSubstr("usage: prog sub [options] FILE ..."));
  EXPECT_THAT(help, HasSubstr("--streams N"));
  EXPECT_THAT(help, HasSubstr("(default: 1)"));
  EXPECT_THAT(help, HasSubstr("-o, --out FILE"));
  EXPECT_THAT(help, HasSubstr("(repeatable)"));
  EXPECT_THAT(help, HasSubstr("-h, --help"));
  EXPECT_THAT(help, HasSubstr("--version"));
  EXPECT_THAT(help, Not(HasSubstr("styles_dir")));  // aliases are not shown
}

TEST(OptionsTest, UsageErrorsNameTheOption) {
  const struct {
    std::vector<const char*> words;
    std::string message;
  } cases[] = {
      {{"--stremas", "4"}, "unknown option --stremas; did you mean --streams?"},
      {{"--stremas=4"}, "unknown option --stremas=4; did you mean --streams?"},
      {{"--jsno"}, "unknown option --jsno; did you mean --json?"},
      {{"--zzzzzz"}, "unknown option --zzzzzz"},
      {{"-x"}, "unknown option -x"},
      {{"--out"}, "option --out needs a value (FILE)"},
      {{"--json=1"}, "option --json takes no value"},
      {{"--streams", "1", "--streams", "2"},
       "option --streams given 2 times; it takes one value"},
      {{"-o", "a", "--out", "b"},
       "option --out given 2 times; it takes one value"},
      {{"--json", "--json"}, "option --json given 2 times"},
  };
  for (const auto& c : cases) {
    absl::StatusOr<Values> v = Parse(c.words);
    ASSERT_FALSE(v.ok()) << c.words[0];
    EXPECT_EQ(v.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(v.status().message(), HasSubstr(c.message)) << c.words[0];
  }
  // A near miss far from every name gets no suggestion.
  EXPECT_THAT(Parse({"--zzzzzz"}).status().message(),
              Not(HasSubstr("did you mean")));
  // Positionals are refused by a command that takes none.
  const Command none("prog", "prog", {});
  EXPECT_EQ(none.Parse(std::vector<const char*>{"stray"}).status().message(),
            "unexpected argument 'stray'");
}

TEST(OptionsTest, GettersCheckValuesAndRanges) {
  absl::StatusOr<Values> v = Parse({"--streams", "0", "--out", "2.5x"});
  ASSERT_TRUE(v.ok());
  EXPECT_EQ(v->GetInt("streams", 1, 1, 256).status().message(),
            "option --streams: 0 is outside 1..256");
  EXPECT_EQ(v->GetDouble("out", 0).status().message(),
            "option --out: '2.5x' is not a number");
  EXPECT_EQ(v->GetInt("out", 0).status().message(),
            "option --out: '2.5x' is not an integer");
  absl::StatusOr<Values> d = Parse({"--out", "90s", "--streams", "-3"});
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(*d->GetDuration("out", absl::ZeroDuration()), absl::Seconds(90));
  EXPECT_THAT(d->GetUint("streams", 0).status().message(),
              HasSubstr("is not a non-negative integer"));
  EXPECT_THAT(
      d->GetDuration("streams", absl::ZeroDuration(), absl::ZeroDuration())
          .status()
          .message(),
      HasSubstr("option --streams: '-3' is not a duration"));
}

TEST(OptionsTest, ClosestMatchOnlySuggestsNearNames) {
  const std::vector<std::string> names = {"streams", "style", "stylize"};
  EXPECT_EQ(ClosestMatch("stremas", names), "streams");  // a swap is one edit
  EXPECT_EQ(ClosestMatch("stylze", {"inspect", "stylize", "view"}), "stylize");
  EXPECT_EQ(ClosestMatch("model", names), "");
  EXPECT_EQ(ClosestMatch("st", names), "");  // too short to guess
}

TEST(OptionsTest, VersionTextHasTheProjectVersionAndBuildType) {
  const std::string v = VersionText("prog");
  EXPECT_THAT(v, HasSubstr(std::string("prog ") + GESTYLE_EXPECTED_VERSION));
  EXPECT_THAT(v, HasSubstr(" build"));
}

}  // namespace
}  // namespace gestyle::options
