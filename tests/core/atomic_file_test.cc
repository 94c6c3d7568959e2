#include "gestyle/atomic_file.h"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/files.h"

namespace gestyle {
namespace {

namespace fs = std::filesystem;
using ::gestyle::testing::FileSizeLimit;
using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::StartsWith;

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)),
                     std::istreambuf_iterator<char>());
}

// The names in `dir`, sorted.
std::vector<std::string> Names(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) {
    names.push_back(e.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

class AtomicFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(::testing::TempDir()) /
           absl::StrCat("atomic_file_test_", ::getpid());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(AtomicFileTest, WritesTheBytesAndReplacesAnOldFile) {
  const fs::path path = dir_ / "out.bin";
  ASSERT_TRUE(WriteFileAtomically(path, "old contents").ok());
  EXPECT_EQ(ReadAll(path), "old contents");

  const std::string bytes("new\0bytes\n", 10);
  const absl::Status s = WriteFileAtomically(path, bytes);
  ASSERT_TRUE(s.ok()) << s;
  EXPECT_EQ(ReadAll(path), bytes);
  EXPECT_THAT(Names(dir_), ElementsAre("out.bin"));  // no temporary left
}

TEST_F(AtomicFileTest, WritesAnEmptyFile) {
  const fs::path path = dir_ / "empty";
  ASSERT_TRUE(WriteFileAtomically(path, "").ok());
  EXPECT_TRUE(fs::is_regular_file(path));
  EXPECT_EQ(fs::file_size(path), 0u);
  EXPECT_THAT(Names(dir_), ElementsAre("empty"));
}

TEST_F(AtomicFileTest, ProducerWritesPieceByPiece) {
  const fs::path path = dir_ / "pieces.txt";
  const absl::Status s = WriteFileAtomically(path, [](AtomicFileSink& sink) {
    for (const char* piece : {"one ", "two ", "three"}) {
      if (absl::Status w = sink.Write(piece); !w.ok()) return w;
    }
    return absl::OkStatus();
  });
  ASSERT_TRUE(s.ok()) << s;
  EXPECT_EQ(ReadAll(path), "one two three");
  EXPECT_THAT(Names(dir_), ElementsAre("pieces.txt"));
}

TEST_F(AtomicFileTest, MissingDirectoryFailsNamingThePathAndTheReason) {
  const fs::path path = dir_ / "no" / "such" / "out.bin";
  const absl::Status s = WriteFileAtomically(path, "bytes");
  EXPECT_EQ(s.code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(std::string(s.message()),
              AllOf(StartsWith(path.string() + ": "),
                    HasSubstr(std::strerror(ENOENT))));
  EXPECT_THAT(Names(dir_), IsEmpty());
}

TEST_F(AtomicFileTest, FailedProducerLeavesTheOldFileAndNoTemporary) {
  const fs::path path = dir_ / "kept.txt";
  ASSERT_TRUE(WriteFileAtomically(path, "old").ok());
  const absl::Status s = WriteFileAtomically(path, [](AtomicFileSink& sink) {
    if (absl::Status w = sink.Write("half of it"); !w.ok()) return w;
    return absl::InternalError("serializer broke");
  });
  EXPECT_EQ(s.code(), absl::StatusCode::kInternal);
  EXPECT_EQ(s.message(), path.string() + ": serializer broke");
  EXPECT_EQ(ReadAll(path), "old");
  EXPECT_THAT(Names(dir_), ElementsAre("kept.txt"));
}

TEST_F(AtomicFileTest, WriteFailingMidwayIsResourceExhaustedAndCleansUp) {
  const fs::path path = dir_ / "big.bin";
  ASSERT_TRUE(WriteFileAtomically(path, "old").ok());
  absl::Status s;
  {
    const FileSizeLimit limit(1000);
    s = WriteFileAtomically(path, std::string(5000, 'x'));
  }
  EXPECT_EQ(s.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(s.message()), AllOf(StartsWith(path.string() + ": "),
                                              HasSubstr(std::strerror(EFBIG))));
  EXPECT_EQ(ReadAll(path), "old");
  EXPECT_THAT(Names(dir_), ElementsAre("big.bin"));
}

TEST_F(AtomicFileTest, SinkFailureIgnoredByTheProducerStillFails) {
  const fs::path path = dir_ / "ignored.bin";
  absl::Status s;
  {
    const FileSizeLimit limit(1000);
    s = WriteFileAtomically(path, [](AtomicFileSink& sink) {
      (void)sink.Write(std::string(5000, 'x'));
      return absl::OkStatus();
    });
  }
  EXPECT_EQ(s.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(s.message()), StartsWith(path.string() + ": "));
  EXPECT_THAT(Names(dir_), IsEmpty());
}

TEST_F(AtomicFileTest, PathInTheWorkingDirectory) {
  const fs::path previous = fs::current_path();
  fs::current_path(dir_);
  const absl::Status s = WriteFileAtomically("relative.txt", "here");
  fs::current_path(previous);
  ASSERT_TRUE(s.ok()) << s;
  EXPECT_EQ(ReadAll(dir_ / "relative.txt"), "here");
  EXPECT_THAT(Names(dir_), ElementsAre("relative.txt"));
}

}  // namespace
}  // namespace gestyle
