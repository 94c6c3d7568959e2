// The style options (client/style_library.h) and the RegisterStyle message
// stream of a library (client/rpc.h), without a server.
#include "style_library.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "rpc.h"

namespace gestyle::client {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;

std::vector<options::Option> Specs() {
  std::vector<options::Option> specs = StyleFlagSpecs();
  specs.push_back({"out", "FILE", ""});
  return specs;
}

absl::StatusOr<options::Values> Parse(std::vector<std::string> words) {
  static std::vector<std::vector<std::string>> keep;
  static std::vector<std::vector<char*>> ptrs;
  static const options::Command command("gestyle-client test", "", Specs(),
                                        "FILE ...");
  keep.push_back(std::move(words));
  ptrs.emplace_back();
  for (std::string& w : keep.back()) ptrs.back().push_back(w.data());
  return command.Parse(ptrs.back());
}

class StyleLibraryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("gestyle_style_library_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Write(const std::string& name, const std::string& text) {
    const fs::path p = dir_ / name;
    fs::create_directories(p.parent_path());
    std::ofstream(p, std::ios::binary) << text;
    return p.string();
  }

  fs::path dir_;
};

TEST_F(StyleLibraryTest, StyleValuesAreFilesOrIds) {
  EXPECT_TRUE(IsStyleFilePath("happy.bvh"));
  EXPECT_TRUE(IsStyleFilePath("HAPPY.BVH"));
  EXPECT_TRUE(IsStyleFilePath("clips/happy"));
  EXPECT_FALSE(IsStyleFilePath("0123456789abcdef0123456789abcdef"));
  // A file that exists is a file whatever its name.
  const std::string plain = Write("plain", "HIERARCHY");
  EXPECT_TRUE(IsStyleFilePath(plain));
}

TEST_F(StyleLibraryTest, OneIdAloneIsUsedAsItIs) {
  absl::StatusOr<options::Values> f = Parse({"--style", "00ab"});
  ASSERT_TRUE(f.ok());
  absl::StatusOr<StyleSelection> s = StyleSelectionFromFlags(*f);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->style_id, "00ab");
  EXPECT_TRUE(s->library.empty());
}

TEST_F(StyleLibraryTest, FilesDirectoriesAndIdsMakeOneLibrary) {
  const std::string a = Write("a.bvh", "clip a");
  const std::string b = Write("lib/b.bvh", "clip b");
  const std::string c = Write("lib/C.BVH", "clip c");
  Write("lib/notes.txt", "not a clip");
  absl::StatusOr<options::Values> f =
      Parse({"--style", a, "--style-dir", (dir_ / "lib").string(), "--style",
             "00ab", "--compose", "00cd"});
  ASSERT_TRUE(f.ok());
  absl::StatusOr<StyleSelection> s = StyleSelectionFromFlags(*f);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_TRUE(s->style_id.empty());
  // --style files first, then the directory sorted by name (upper case
  // sorts first).
  EXPECT_THAT(s->library.clip_paths, ElementsAre(a, c, b));
  EXPECT_THAT(s->library.clips, ElementsAre("clip a", "clip c", "clip b"));
  EXPECT_THAT(s->library.compose_style_ids, ElementsAre("00ab", "00cd"));
  EXPECT_EQ(s->library.total_bytes(), 18u);
  EXPECT_EQ(s->library.name, "a+C+b");
}

TEST_F(StyleLibraryTest, LibraryNames) {
  const std::string a = Write("happy.bvh", "x");
  Write("tired/one.bvh", "y");
  const auto name = [&](std::vector<std::string> words) {
    absl::StatusOr<options::Values> f = Parse(std::move(words));
    EXPECT_TRUE(f.ok());
    absl::StatusOr<StyleSelection> s = StyleSelectionFromFlags(*f);
    EXPECT_TRUE(s.ok()) << s.status();
    return s.ok() ? s->library.name : "";
  };
  EXPECT_EQ(name({"--style", a}), "happy");
  EXPECT_EQ(name({"--style-dir", (dir_ / "tired").string() + "/"}), "tired");
  EXPECT_EQ(name({"--style", a, "--name", "mine"}), "mine");
  EXPECT_EQ(name({"--compose", "00ab"}), "composed");
}

TEST_F(StyleLibraryTest, BadSourcesNameTheOptionAndPath) {
  Write("empty/readme.txt", "no clips");
  Write("zero.bvh", "");
  const std::string empty_dir = (dir_ / "empty").string();
  const std::string missing_dir = (dir_ / "missing").string();
  const std::string missing_file = (dir_ / "missing.bvh").string();
  const std::string zero = (dir_ / "zero.bvh").string();
  struct Case {
    std::vector<std::string> words;
    std::vector<std::string> expected;
  };
  const Case cases[] = {
      {{"--style-dir", empty_dir}, {"--style-dir", empty_dir, "no .bvh"}},
      {{"--style-dir", missing_dir}, {"--style-dir", missing_dir}},
      {{"--style", missing_file}, {missing_file, "cannot open"}},
      {{"--style-bvh", zero}, {zero, "empty"}},
      {{"--out", "x"}, {"give a style"}},
  };
  for (const Case& c : cases) {
    absl::StatusOr<options::Values> f = Parse(c.words);
    ASSERT_TRUE(f.ok());
    absl::StatusOr<StyleSelection> s = StyleSelectionFromFlags(*f);
    ASSERT_FALSE(s.ok()) << c.words[1];
    for (const std::string& e : c.expected) {
      EXPECT_THAT(s.status().message(), HasSubstr(e)) << c.words[1];
    }
  }
  // Not required: no style at all is an empty selection.
  absl::StatusOr<StyleSelection> none =
      StyleSelectionFromFlags(*Parse({}), {}, /*required=*/false);
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->style_id.empty());
  EXPECT_TRUE(none->library.empty());
}

TEST_F(StyleLibraryTest, StrengthIsOptionalAndWithinZeroToOne) {
  EXPECT_FALSE(StrengthFromFlags(*Parse({}))->has_value());
  EXPECT_EQ(**StrengthFromFlags(*Parse({"--strength", "0.25"})), 0.25f);
  EXPECT_EQ(**StrengthFromFlags(*Parse({"--strength=0"})), 0.f);
  EXPECT_EQ(**StrengthFromFlags(*Parse({"--strength", "1"})), 1.f);
  for (const char* bad : {"1.01", "-0.5", "nan", "inf", "high"}) {
    absl::StatusOr<std::optional<float>> s =
        StrengthFromFlags(*Parse({"--strength", bad}));
    EXPECT_FALSE(s.ok()) << bad;
    EXPECT_THAT(s.status().message(), HasSubstr("--strength")) << bad;
  }
}

std::vector<v1::RegisterStyleRequest> Requests(const StyleLibrary& library) {
  std::vector<v1::RegisterStyleRequest> out;
  ForEachRegisterStyleRequest(library, [&](const v1::RegisterStyleRequest& r) {
    out.push_back(r);
    return true;
  });
  return out;
}

TEST(RegisterStyleRequestsTest, EveryClipAfterTheFirstStartsWithAMark) {
  StyleLibrary library;
  library.name = "lib";
  library.clips = {std::string(kStyleChunkBytes + 10, 'a'), "bb",
                   std::string(kStyleChunkBytes, 'c')};
  library.compose_style_ids = {"00ab"};
  const std::vector<v1::RegisterStyleRequest> r = Requests(library);
  ASSERT_EQ(r.size(), 4u);  // 2 chunks, 1, 1
  ASSERT_TRUE(r[0].has_header());
  EXPECT_EQ(r[0].header().name(), "lib");
  EXPECT_EQ(r[0].header().total_bytes(), 2 * kStyleChunkBytes + 12);
  EXPECT_THAT(r[0].header().compose_style_ids(), ElementsAre("00ab"));
  for (size_t i = 1; i < r.size(); ++i) EXPECT_FALSE(r[i].has_header()) << i;
  EXPECT_FALSE(r[0].clip_start());  // the first clip needs no mark
  EXPECT_FALSE(r[1].clip_start());  // the first clip's second chunk
  EXPECT_TRUE(r[2].clip_start());
  EXPECT_TRUE(r[3].clip_start());
  // The chunks put back together per clip are the clips.
  std::vector<std::string> clips;
  for (const v1::RegisterStyleRequest& m : r) {
    if (clips.empty() || m.clip_start()) clips.emplace_back();
    clips.back() += m.bvh_chunk();
  }
  EXPECT_EQ(clips, library.clips);
}

TEST(RegisterStyleRequestsTest, OneClipIsTheSingleClipCallAndComposeAlone) {
  StyleLibrary one;
  one.clips = {"abc"};
  const std::vector<v1::RegisterStyleRequest> r = Requests(one);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_FALSE(r[0].clip_start());
  EXPECT_THAT(r[0].header().compose_style_ids(), IsEmpty());

  StyleLibrary composed;
  composed.compose_style_ids = {"00ab", "00cd"};
  const std::vector<v1::RegisterStyleRequest> c = Requests(composed);
  ASSERT_EQ(c.size(), 1u);  // the header alone
  EXPECT_TRUE(c[0].bvh_chunk().empty());
  EXPECT_THAT(c[0].header().compose_style_ids(), ElementsAre("00ab", "00cd"));

  // A refused write stops the stream.
  int sent = 0;
  StyleLibrary big;
  big.clips = {std::string(3 * kStyleChunkBytes, 'x')};
  ForEachRegisterStyleRequest(
      big, [&](const v1::RegisterStyleRequest&) { return ++sent < 2; });
  EXPECT_EQ(sent, 2);
}

}  // namespace
}  // namespace gestyle::client
