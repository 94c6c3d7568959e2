#include "gestyle/motion/dataset_names.h"

#include <filesystem>
#include <fstream>
#include <optional>
#include <set>
#include <string>
#include <string_view>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::motion {
namespace {

using ::testing::ElementsAre;
using ::testing::IsSubsetOf;

TEST(ParseClipNameTest, ReadsPrefixContentStyleAndId) {
  struct Case {
    const char* path;
    const char* prefix;
    const char* content;
    const char* style;
    const char* id;
  };
  const Case good[] = {
      {"dataset-1_bye_happy_001.bvh", "dataset-1", "bye", "happy", "001"},
      {"/a/b/dataset-1_walk-back_not-confident_002.bvh", "dataset-1",
       "walk-back", "not-confident", "002"},
      {"data/dataset-1_call_normal_002.BVH", "dataset-1", "call", "normal",
       "002"},
      // Other data sets named the same way.
      {"x_wave-both-hands_happy_001.bvh", "x", "wave-both-hands", "happy",
       "001"},
      {"my_take_guide_old_010.bvh", "my_take", "guide", "old", "010"},
      {"dataset-2_bye_normal_001.bvh", "dataset-2", "bye", "normal", "001"},
      {"bow_normal_7.bvh", "", "bow", "normal", "7"},
      // Not the dataset's own, whatever the words: the prefix says so.
      {"dataset-1_a_b_c_001.bvh", "dataset-1_a", "b", "c", "001"},
      {"dataset-1_bye_001.bvh", "", "dataset-1", "bye", "001"},
  };
  for (const Case& c : good) {
    const std::optional<ClipName> name = ParseClipName(c.path);
    ASSERT_TRUE(name.has_value()) << c.path;
    EXPECT_EQ(name->prefix, c.prefix) << c.path;
    EXPECT_EQ(name->content, c.content) << c.path;
    EXPECT_EQ(name->style, c.style) << c.path;
    EXPECT_EQ(name->id, c.id) << c.path;
  }
}

TEST(ParseClipNameTest, RefusesOtherNames) {
  for (const char* bad :
       {"dataset-1_bye_normal_001.json",   // not a BVH file
        "dataset-1_bye_normal_001",        // no extension
        "dataset-1_bye_normal_001.bvh/",   // a directory
        ".bvh",                            // no name
        "bye_happy.bvh",                   // no id
        "dataset-1_bye_happy_01a.bvh",     // id not digits
        "dataset-1_bye_happy_.bvh",        // empty id
        "dataset-1__happy_001.bvh",        // empty content
        "dataset-1_bye__001.bvh",          // empty style
        "_bye_001.bvh",                    // empty content
        "_bye_happy_001.bvh",              // empty prefix part
        "x__bye_happy_001.bvh",            // empty prefix part
        "dataset-1_bye_nor mal_001.bvh",   // a space in the style
        "dataset-1_bye!_normal_001.bvh",   // punctuation in the content
        "dataset-1_bye_normal_ 001.bvh"})  // a space in the id
  {
    EXPECT_EQ(ParseClipName(bad), std::nullopt) << bad;
  }
}

TEST(ContentsTest, TheGestureContents) {
  EXPECT_THAT(kGestureContents,
              ElementsAre("bow", "bye", "byebye", "call", "guide", "respond"));
  for (std::string_view c : kGestureContents) {
    EXPECT_TRUE(IsGestureContent(c)) << c;
    EXPECT_FALSE(IsLocomotionContent(c)) << c;
    EXPECT_TRUE(IsDatasetContent(c)) << c;
  }
  for (std::string_view c : kLocomotionContents) {
    EXPECT_FALSE(IsGestureContent(c)) << c;
    EXPECT_TRUE(IsLocomotionContent(c)) << c;
    EXPECT_TRUE(IsDatasetContent(c)) << c;
  }
  for (std::string_view c : kActionContents) {
    EXPECT_FALSE(IsGestureContent(c)) << c;
    EXPECT_FALSE(IsLocomotionContent(c)) << c;
    EXPECT_TRUE(IsDatasetContent(c)) << c;
  }
  for (std::string_view c : {"by", "Bye", "", "wave-both-hands", "normal"}) {
    EXPECT_FALSE(IsGestureContent(c)) << c;
    EXPECT_FALSE(IsDatasetContent(c)) << c;
  }
}

TEST(ContentsTest, BundledClipsAreTheDatasetsGestures) {
  for (const std::filesystem::path& path : testing::BundledClips()) {
    const std::optional<ClipName> name = ParseClipName(path.string());
    ASSERT_TRUE(name.has_value()) << path;
    EXPECT_EQ(name->prefix, kDatasetPrefix) << path;
    EXPECT_TRUE(IsGestureContent(name->content)) << path;
  }
}

// The lists against the data itself: its label file names exactly the
// contents the lists hold, each in one list, and every clip is named by it.
TEST(ContentsTest, ListsMatchTheFullDataSet) {
  GESTYLE_REQUIRE_FULL_DATA();
  std::set<std::string> listed;
  auto add = [&](const auto& list) {
    for (std::string_view c : list) listed.insert(std::string(c));
  };
  add(kGestureContents);
  add(kLocomotionContents);
  add(kActionContents);
  EXPECT_EQ(listed.size(), kGestureContents.size() +
                               kLocomotionContents.size() +
                               kActionContents.size());

  const std::filesystem::path labels =
      testing::FullDataDir().parent_path() / "cfg" / "content_label.txt";
  std::ifstream in(labels);
  ASSERT_TRUE(in) << labels;
  std::set<std::string> labelled;
  const std::string label_prefix = std::string(kDatasetPrefix) + "_";
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    ASSERT_EQ(line.rfind(label_prefix, 0), 0u) << line;
    labelled.insert(line.substr(label_prefix.size()));
  }
  EXPECT_EQ(labelled, listed);

  std::set<std::string> gestures_with_clips, neutral;
  for (const std::filesystem::path& path : testing::FullDataClips()) {
    const std::optional<ClipName> name =
        ParseClipName(path.filename().string());
    ASSERT_TRUE(name.has_value()) << path;
    EXPECT_EQ(name->prefix, kDatasetPrefix) << path;
    EXPECT_TRUE(IsDatasetContent(name->content)) << path;
    if (IsGestureContent(name->content)) {
      gestures_with_clips.insert(name->content);
    }
    if (name->style == kNeutralStyle) neutral.insert(name->content);
  }
  EXPECT_THAT(gestures_with_clips,
              ElementsAre("bow", "bye", "byebye", "call", "guide", "respond"));
  // Each gesture has its neutral clip: an evaluation's content.
  EXPECT_THAT(gestures_with_clips, IsSubsetOf(neutral));
}

}  // namespace
}  // namespace gestyle::motion
