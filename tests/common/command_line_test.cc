// The command line of all four binaries, run as a user would: the same
// -h/--help/--version, typo suggestions, repeated-option and range errors
// (exit 2), and the defaults the tools share.
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"
#include "testing/process.h"

namespace gestyle::testing {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::ContainsRegex;
using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::Not;
using ::testing::StartsWith;

ProcessResult RunBinary(const std::string& binary,
                        std::vector<std::string> args) {
  args.insert(args.begin(), binary);
  return RunProcess(args, std::chrono::seconds(60));
}

struct Binary {
  std::string name;
  std::string path;
  std::vector<std::string> subcommand;  // one that takes options
  std::string option_in_help;           // a dashed option of the subcommand
  std::vector<std::string> typo;        // args with a misspelt option
  std::string suggestion;               // what the error must say
  std::vector<std::string> repeated;    // a single-value option twice
  std::string repeated_name;
};

std::vector<Binary> Binaries() {
  std::vector<Binary> out = {
      {"gestyle",
       GESTYLE_CLI,
       {"stylize"},
       "--style-dir DIR",
       {"stylize", "--stlye", "s.bvh"},
       "unknown option --stlye; did you mean --style?",
       {"stylize", "--lookahead", "1", "--lookahead", "2"},
       "--lookahead"},
      {"gestyle-client",
       GESTYLE_CLIENT_BIN,
       {"load"},
       "--streams N",
       {"load", "--stremas", "4"},
       "unknown option --stremas; did you mean --streams?",
       {"load", "--streams", "1", "--streams", "2"},
       "--streams"},
      {"gestyle-server",
       GESTYLE_SERVER_BIN,
       {},
       "--styles-dir DIR",
       {"--workres", "3"},
       "unknown option --workres; did you mean --workers?",
       {"--listen=127.0.0.1:0", "--listen=127.0.0.1:1"},
       "--listen"},
  };
  if (!std::string(GESTYLE_TRAIN_BIN).empty()) {
    out.push_back({"gestyle-train",
                   GESTYLE_TRAIN_BIN,
                   {"transformer"},
                   "--lookahead F",
                   {"autoencoder", "--windwo", "8"},
                   "unknown option --windwo; did you mean --window?",
                   {"autoencoder", "--data", "d", "--data", "e", "--out", "o"},
                   "--data"});
  }
  return out;
}

TEST(CommandLineTest, HelpPrintsUsageWithDashedOptionsAndExitsZero) {
  for (const Binary& b : Binaries()) {
    for (const char* flag : {"-h", "--help"}) {
      std::vector<std::string> args = b.subcommand;
      args.push_back(flag);
      const ProcessResult r = RunBinary(b.path, args);
      EXPECT_EQ(r.exit_code, 0) << b.name << " " << flag << Describe(r);
      EXPECT_THAT(r.out, StartsWith("usage: " + b.name)) << b.name << flag;
      EXPECT_THAT(r.out, AllOf(HasSubstr(b.option_in_help),
                               HasSubstr("-h, --help"), HasSubstr("--version"),
                               Not(ContainsRegex("--[a-z0-9-]*_"))))
          << b.name << " " << flag;
      EXPECT_THAT(r.err, IsEmpty()) << b.name;
      // The top level too, for binaries with subcommands.
      if (!b.subcommand.empty()) {
        const ProcessResult top = RunBinary(b.path, {flag});
        EXPECT_EQ(top.exit_code, 0) << b.name << Describe(top);
        EXPECT_THAT(top.out, HasSubstr(b.subcommand[0])) << b.name;
      }
    }
  }
  // The server's help names defaults and no build path but the shipped
  // files' (no "No flags matched", no --helpfull).
  const ProcessResult server = RunBinary(GESTYLE_SERVER_BIN, {"--help"});
  EXPECT_THAT(server.out,
              AllOf(HasSubstr("--workers N"), HasSubstr("(default: 2)"),
                    HasSubstr("(default: 127.0.0.1:50051)"),
                    Not(HasSubstr("helpfull"))));
  // `gestyle inspect -h` was "unknown option -h".
  const ProcessResult inspect = RunBinary(GESTYLE_CLI, {"inspect", "-h"});
  EXPECT_EQ(inspect.exit_code, 0) << Describe(inspect);
  EXPECT_THAT(inspect.out, HasSubstr("usage: gestyle inspect"));
}

TEST(CommandLineTest, VersionPrintsProjectVersionAndBuildTypeAndExitsZero) {
  for (const Binary& b : Binaries()) {
    std::vector<std::vector<std::string>> forms = {{"--version"}};
    if (!b.subcommand.empty()) forms.push_back({b.subcommand[0], "--version"});
    for (const std::vector<std::string>& args : forms) {
      const ProcessResult r = RunBinary(b.path, args);
      EXPECT_EQ(r.exit_code, 0) << b.name << Describe(r);
      EXPECT_THAT(r.out, StartsWith(absl::StrCat(b.name, " ",
                                                 GESTYLE_EXPECTED_VERSION)))
          << b.name;
      EXPECT_THAT(r.out, HasSubstr(absl::StrCat(
                             ", ", GESTYLE_EXPECTED_BUILD_TYPE, " build")))
          << b.name;
      EXPECT_THAT(r.out, Not(HasSubstr("NDEBUG"))) << b.name;
    }
  }
}

TEST(CommandLineTest, TypoGetsASuggestionAndExitTwo) {
  for (const Binary& b : Binaries()) {
    const ProcessResult r = RunBinary(b.path, b.typo);
    EXPECT_EQ(r.exit_code, 2) << b.name << Describe(r);
    EXPECT_THAT(r.err, HasSubstr(b.name + ": " + b.suggestion)) << b.name;
  }
  const ProcessResult command = RunBinary(GESTYLE_CLI, {"stylze"});
  EXPECT_EQ(command.exit_code, 2);
  EXPECT_THAT(command.err, HasSubstr("did you mean 'stylize'?"));
}

TEST(CommandLineTest, RepeatedSingleValueOptionIsAnError) {
  for (const Binary& b : Binaries()) {
    const ProcessResult r = RunBinary(b.path, b.repeated);
    EXPECT_EQ(r.exit_code, 2) << b.name << Describe(r);
    EXPECT_THAT(r.err, HasSubstr("option " + b.repeated_name +
                                 " given 2 times; it takes one value"))
        << b.name;
  }
}

TEST(CommandLineTest, ServerRefusesWorkersOutsideTheirRange) {
  for (const char* workers : {"0", "257", "-1"}) {
    const ProcessResult r =
        RunBinary(GESTYLE_SERVER_BIN, {"--workers", workers});
    EXPECT_EQ(r.exit_code, 2) << workers << Describe(r);
    EXPECT_THAT(r.err, HasSubstr(absl::StrCat("option --workers: ", workers,
                                              " is outside 1..256")));
  }
}

// --echo-work-us stands in for the model's work, so it needs --echo and a
// sane amount of it.
TEST(CommandLineTest, ServerRefusesEchoWorkWithoutEchoOrOutOfRange) {
  const ProcessResult alone =
      RunBinary(GESTYLE_SERVER_BIN, {"--echo-work-us", "2"});
  EXPECT_EQ(alone.exit_code, 2) << Describe(alone);
  EXPECT_THAT(alone.err, HasSubstr("--echo-work-us: only with --echo"));
  const ProcessResult big =
      RunBinary(GESTYLE_SERVER_BIN, {"--echo", "--echo-work-us", "5000"});
  EXPECT_EQ(big.exit_code, 2) << Describe(big);
  EXPECT_THAT(big.err, HasSubstr("option --echo-work-us"));
}

class CliDefaultsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("gestyle-command-line-" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  static std::string Clip(const std::string& name) {
    return BundledClip(name).string();
  }
  static std::string Style() { return BundledClip("bye_happy_001").string(); }
  // `gestyle stylize` of the bundled clip; the output file's text.
  std::string Stylize(std::vector<std::string> extra, ProcessResult* r) {
    const std::string out =
        (dir_ / ("out" + std::to_string(n_++) + ".bvh")).string();
    std::vector<std::string> args = {
        "stylize", "--content", Clip("bye_normal_001"), "--style", Style(),
        "-o",      out};
    args.insert(args.end(), extra.begin(), extra.end());
    *r = RunBinary(GESTYLE_CLI, args);
    return ReadText(out);
  }
  static std::string ReadText(const std::string& path) {
    std::ifstream in(path);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

  fs::path dir_;
  int n_ = 0;
};

TEST_F(CliDefaultsTest, StylizeWithoutModelUsesTheShippedModel) {
  ProcessResult by_default, explicit_model, random;
  const std::string a = Stylize({}, &by_default);
  ASSERT_EQ(by_default.exit_code, 0) << Describe(by_default);
  const std::string b =
      Stylize({"--model", GESTYLE_DEFAULT_MODEL}, &explicit_model);
  ASSERT_EQ(explicit_model.exit_code, 0) << Describe(explicit_model);
  const std::string c = Stylize({"--random-init", "3"}, &random);
  ASSERT_EQ(random.exit_code, 0) << Describe(random);
  EXPECT_FALSE(a.empty());
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  const ProcessResult info = RunBinary(GESTYLE_CLI, {"model-info"});
  EXPECT_EQ(info.exit_code, 0) << Describe(info);
  EXPECT_THAT(info.out, StartsWith(GESTYLE_DEFAULT_MODEL));
  // Both is still a usage error.
  ProcessResult both;
  Stylize({"--model", GESTYLE_DEFAULT_MODEL, "--random-init", "3"}, &both);
  EXPECT_EQ(both.exit_code, 2);
  EXPECT_THAT(both.err, HasSubstr("not both"));
}

TEST_F(CliDefaultsTest, LookaheadDefaultIsZeroInTheCliAndTheClient) {
  ProcessResult by_default, zero, full;
  const std::string a = Stylize({}, &by_default);
  ASSERT_EQ(by_default.exit_code, 0) << Describe(by_default);
  EXPECT_THAT(by_default.out, HasSubstr("lookahead 0 tokens"));
  const std::string b = Stylize({"--lookahead", "0"}, &zero);
  const std::string c = Stylize({"--lookahead", "20"}, &full);
  ASSERT_EQ(full.exit_code, 0) << Describe(full);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  // Both tools state the same default in their help (the client's stream
  // itself is checked against a live server in client_integration_test).
  const ProcessResult cli = RunBinary(GESTYLE_CLI, {"stylize", "--help"});
  const ProcessResult client =
      RunBinary(GESTYLE_CLIENT_BIN, {"stylize", "--help"});
  for (const ProcessResult* r : {&cli, &client}) {
    const size_t at = r->out.find("--lookahead F", r->out.find("options:"));
    ASSERT_NE(at, std::string::npos) << r->out;
    // The entry runs to the next option's line.
    const size_t next = r->out.find("\n      --", at);
    const std::string entry = r->out.substr(at, next - at);
    EXPECT_THAT(entry, HasSubstr("(default: 0)")) << entry;
  }
}

}  // namespace
}  // namespace gestyle::testing
