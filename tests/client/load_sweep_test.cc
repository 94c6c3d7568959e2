// bench/load_sweep.sh on a tiny search: the script runs the server and the
// load client it was built with, repeats each point, and reports the
// largest compliant count; bad arguments are refused with exit status 2.
#include <chrono>
#include <filesystem>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"
#include "testing/process.h"

namespace gestyle::testing {
namespace {

using ::testing::HasSubstr;
using namespace std::chrono_literals;

std::string Describe(const ProcessResult& r) {
  return "exit " + std::to_string(r.exit_code) +
         (r.timed_out ? " (timed out)" : "") + "\nstdout:\n" + r.out +
         "\nstderr:\n" + r.err;
}

ProcessResult Sweep(const std::vector<std::string>& flags) {
  // The build tree holding gestyle-server (BUILD/server/gestyle-server).
  const std::string build =
      std::filesystem::path(GESTYLE_SERVER_BIN).parent_path().parent_path();
  std::vector<std::string> argv = {
      "/bin/bash", std::string(GESTYLE_SOURCE_DIR) + "/bench/load_sweep.sh",
      "--build", build};
  argv.insert(argv.end(), flags.begin(), flags.end());
  return RunProcess(argv, 120s);
}

TEST(LoadSweepTest, RepeatsEachPointAndReportsTheLargestCompliantCount) {
  const std::filesystem::path out =
      std::filesystem::path(::testing::TempDir()) / "load_sweep_repeat";
  std::filesystem::remove_all(out);
  // Two streams of echo, far inside a generous target: every run complies.
  const ProcessResult r =
      Sweep({"--modes", "echo", "--chunks", "8", "--duration", "1", "--start",
             "2", "--max", "2", "--warmup", "2", "--p99-ms", "2000", "--repeat",
             "3", "--out", out.string()});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.out, HasSubstr("3 x 1s per point"));
  EXPECT_THAT(r.out, HasSubstr("-> 3 of 3 runs complied"));
  EXPECT_THAT(r.out, HasSubstr("chunk 8: echo 2"));
  for (int run = 1; run <= 3; ++run) {
    const std::filesystem::path report =
        out / ("echo-chunk8-2-run" + std::to_string(run) + ".json");
    EXPECT_TRUE(std::filesystem::exists(report)) << report;
  }
}

TEST(LoadSweepTest, RefusesARepeatCountThatIsNotPositive) {
  for (const char* repeat : {"0", "-1", "two"}) {
    const ProcessResult r = Sweep({"--repeat", repeat});
    EXPECT_EQ(r.exit_code, 2) << Describe(r);
    EXPECT_THAT(r.err, HasSubstr("--repeat: '" + std::string(repeat) +
                                 "' is not a positive whole number"));
  }
}

}  // namespace
}  // namespace gestyle::testing
