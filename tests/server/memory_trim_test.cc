// The server's malloc_trim once its streams have ended (issue 29 item 10):
// freed memory that gestyle::KeepFreedMemory keeps resident goes back to
// the kernel, never under open streams, and --malloc-trim-interval reaches
// the trimmer.
#include "memory_trim.h"

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_split.h"
#include "gestyle/memory.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "testing/process.h"

namespace gestyle::server {
namespace {

using ::testing::HasSubstr;

// Resident bytes of this process (/proc/self/statm).
int64_t ResidentBytes() {
  std::ifstream statm("/proc/self/statm");
  int64_t pages = 0, resident = 0;
  statm >> pages >> resident;
  return resident * sysconf(_SC_PAGESIZE);
}

TEST(MemoryTrimmerTest, GivesFreedPagesBackOnceTheStreamsHaveEnded) {
  // As the server runs: freed memory is kept (no trim on free).
  KeepFreedMemory();
  constexpr size_t kBlock = 16 << 10;
  constexpr int kBlocks = 4096;  // 64 MiB
  std::vector<char*> blocks;
  for (int i = 0; i < kBlocks; ++i) {
    char* b = static_cast<char*>(std::malloc(kBlock));
    ASSERT_NE(b, nullptr);
    std::memset(b, i & 0xff, kBlock);  // resident
    blocks.push_back(b);
  }
  // The last block stays, so the freed memory is the heap's middle, not
  // its top: as a long load leaves it, and what glibc's own trim of the
  // top could never give back.
  for (int i = 0; i + 1 < kBlocks; ++i) std::free(blocks[i]);
  const int64_t kept = ResidentBytes();

  std::atomic<int64_t> open_streams{0};
  {
    MemoryTrimmer trimmer(absl::Milliseconds(5),
                          [&open_streams] { return open_streams.load(); });
    // Idle from the start: nothing ran, nothing to trim.
    while (trimmer.checks() < 3) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    EXPECT_EQ(trimmer.trims(), 0);
    // Streams open: never trimmed under them.
    open_streams = 2;
    const int64_t busy_from = trimmer.checks();
    while (trimmer.checks() < busy_from + 5) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    EXPECT_EQ(trimmer.trims(), 0);
    // They end: one trim, and no more until streams run again.
    open_streams = 0;
    while (trimmer.trims() == 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    const int64_t idle_from = trimmer.checks();
    while (trimmer.checks() < idle_from + 5) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    EXPECT_EQ(trimmer.trims(), 1);
  }
  const int64_t trimmed = ResidentBytes();
  std::free(blocks.back());
  std::printf("resident: %.1f MB with 64 MB freed and kept, %.1f MB trimmed\n",
              kept / 1048576.0, trimmed / 1048576.0);
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  // A sanitizer's allocator replaces glibc's: malloc_trim has nothing of it
  // to give back, so only the trimmer's decisions above are checked here.
  std::printf("sanitizer build: the resident-memory drop is not checked\n");
#else
  // Most of the 64 MiB went back (not all need be whole pages).
  EXPECT_LT(trimmed, kept - (48 << 20));
#endif
}

// The log lines of a server's stderr, parsed.
std::vector<nlohmann::json> LogLines(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  std::vector<nlohmann::json> lines;
  for (absl::string_view line :
       absl::StrSplit(text.str(), '\n', absl::SkipEmpty())) {
    nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_object()) lines.push_back(std::move(j));
  }
  return lines;
}

class MemoryTrimFlagTest : public ::testing::Test {
 protected:
  void SetUp() override {
    log_ = (std::filesystem::temp_directory_path() /
            ("gestyle-memory-trim-" + std::to_string(getpid()) + ".log"))
               .string();
  }
  void TearDown() override { std::filesystem::remove(log_); }

  // The memory_trims lines of a server run with `flag` for a second.
  std::vector<nlohmann::json> TrimLines(const std::string& flag) {
    std::vector<std::string> argv = {GESTYLE_SERVER_BIN, "--listen=127.0.0.1:0",
                                     "--random-init=3",
                                     "--styles-dir=", "--metrics-listen="};
    if (!flag.empty()) argv.push_back(flag);
    absl::StatusOr<std::unique_ptr<testing::ServerProcess>> server =
        testing::ServerProcess::Start(argv, std::chrono::seconds(30), log_);
    EXPECT_TRUE(server.ok()) << server.status();
    if (!server.ok()) return {};
    std::this_thread::sleep_for(std::chrono::seconds(1));
    (*server)->Signal(SIGTERM);
    absl::StatusOr<int> code = (*server)->WaitExit(std::chrono::seconds(15));
    EXPECT_TRUE(code.ok()) << code.status();
    EXPECT_EQ(code.value_or(-1), 0);
    std::vector<nlohmann::json> trims;
    for (nlohmann::json& j : LogLines(log_)) {
      if (j.value("event", "") == "memory_trims") trims.push_back(j);
    }
    return trims;
  }

  std::string log_;
};

TEST_F(MemoryTrimFlagTest, TheServerLooksAtTheFlagsInterval) {
  const std::vector<nlohmann::json> trims =
      TrimLines("--malloc-trim-interval=50ms");
  ASSERT_EQ(trims.size(), 1u);
  EXPECT_EQ(trims[0].value("interval_seconds", 0.0), 0.05);
  // No stream ran: nothing to give back.
  EXPECT_EQ(trims[0].value("trims", -1), 0);
}

TEST_F(MemoryTrimFlagTest, OnByDefaultLookingEverySecond) {
  const std::vector<nlohmann::json> trims = TrimLines("");
  ASSERT_EQ(trims.size(), 1u);
  EXPECT_EQ(trims[0].value("interval_seconds", 0.0), 1.0);
}

TEST_F(MemoryTrimFlagTest, ZeroTurnsItOff) {
  EXPECT_THAT(TrimLines("--malloc-trim-interval=0"), ::testing::IsEmpty());
}

TEST_F(MemoryTrimFlagTest, ABadIntervalIsAUsageErrorNamingTheFlag) {
  for (const char* bad :
       {"--malloc-trim-interval=often", "--malloc-trim-interval=-1s"}) {
    SCOPED_TRACE(bad);
    const testing::ProcessResult r = testing::RunProcess(
        {GESTYLE_SERVER_BIN, "--listen=127.0.0.1:0", "--random-init=3",
         "--styles-dir=", "--metrics-listen=", bad},
        std::chrono::seconds(30));
    EXPECT_EQ(r.exit_code, 2) << testing::Describe(r);
    EXPECT_THAT(r.err, HasSubstr("--malloc-trim-interval"));
  }
}

}  // namespace
}  // namespace gestyle::server
