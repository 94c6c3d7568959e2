#include "train/data.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "gestyle/model/config.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::train {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Pair;

TEST(StyleListTest, TrimsSortsAndDeduplicates) {
  EXPECT_THAT(ParseStyleList(" old,angry,, musical ,angry"),
              ElementsAre("angry", "musical", "old"));
  EXPECT_TRUE(ParseStyleList("").empty());
  EXPECT_TRUE(ParseStyleList(" , ").empty());
}

class DataSetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("gestyle_data_test_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir_ / "sub");
    for (const char* name :
         {"bye_normal_001", "bye_happy_001", "bye_old_001"}) {
      std::filesystem::copy_file(
          gestyle::testing::BundledClip(name),
          dir_ / ("dataset-1_" + std::string(name) + ".bvh"));
    }
    std::filesystem::copy_file(gestyle::testing::BundledClip("guide_tired_001"),
                               dir_ / "sub" / "unnamed.bvh");
    std::ofstream(dir_ / "notes.txt") << "not a clip";
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::filesystem::path dir_;
};

TEST_F(DataSetTest, ListsRecursivelyAndSkipsByNameAndHoldout) {
  absl::StatusOr<std::vector<std::string>> files = ListBvhFiles(dir_.string());
  ASSERT_TRUE(files.ok()) << files.status();
  EXPECT_EQ(files->size(), 4u);
  absl::StatusOr<DataSet> data = LoadDataSet(*files, {{"old"}, false, {}});
  ASSERT_TRUE(data.ok()) << data.status();
  ASSERT_EQ(data->clips.size(), 2u);
  EXPECT_EQ(data->clips[0].name.style, "happy");  // file-name order
  EXPECT_EQ(data->clips[1].name.style, "normal");
  EXPECT_EQ(data->clips[0].motion.fps, model::kModelFps);
  ASSERT_EQ(data->skipped.size(), 2u);
  std::map<std::string, std::string> skipped;
  for (const SkippedFile& s : data->skipped) skipped[s.name] = s.reason;
  EXPECT_EQ(skipped["dataset-1_bye_old_001.bvh"], kSkipHeldOut);
  EXPECT_EQ(skipped["unnamed.bvh"], kSkipUnnamed);
}

TEST_F(DataSetTest, HashDependsOnTheUsedClipsNotOnTheirOrder) {
  std::vector<std::string> files = *ListBvhFiles(dir_.string());
  const std::string all = LoadDataSet(files, {})->hash;
  std::reverse(files.begin(), files.end());
  EXPECT_EQ(LoadDataSet(files, {})->hash, all);
  EXPECT_NE(LoadDataSet(files, {{"happy"}, false, {}})->hash, all);
  // A changed byte of a used clip changes the hash.
  const std::filesystem::path normal = dir_ / "dataset-1_bye_normal_001.bvh";
  std::string text;
  {
    std::ifstream in(normal);
    text.assign(std::istreambuf_iterator<char>(in), {});
  }
  const size_t pos = text.rfind('1');
  ASSERT_NE(pos, std::string::npos);
  text[pos] = '2';
  std::ofstream(normal, std::ios::trunc) << text;
  EXPECT_NE(LoadDataSet(files, {})->hash, all);
}

TEST_F(DataSetTest, GesturesOnlyAndEmptySetAndErrors) {
  const std::vector<std::string> files = *ListBvhFiles(dir_.string());
  absl::StatusOr<DataSet> none =
      LoadDataSet(files, {{"happy", "normal", "old"}, false, {}});
  EXPECT_EQ(none.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(ListBvhFiles((dir_ / "missing").string()).status().code(),
            absl::StatusCode::kNotFound);
  std::ofstream(dir_ / "dataset-1_bye_broken_001.bvh") << "HIERARCHY\nROOT";
  absl::StatusOr<DataSet> broken =
      LoadDataSet(*ListBvhFiles(dir_.string()), {});
  EXPECT_FALSE(broken.ok());
  EXPECT_THAT(broken.status().message(), HasSubstr("bye_broken_001.bvh"));
}

TEST_F(DataSetTest, TakesTheDatasetsNamesAndItsGestures) {
  // Names as motion::ParseClipName reads them; dataset-1's and dataset-2's
  // are used, other data sets' and unprefixed ones skipped.
  for (const char* name :
       {"dataset-1_call_normal_001.bvh", "dataset-1_walk_normal_001.bvh",
        "dataset-2_bye_normal_001.bvh", "dataset-3_bye_normal_001.bvh",
        "bye_sad_001.bvh"}) {
    std::filesystem::copy_file(gestyle::testing::BundledClip("bye_normal_001"),
                               dir_ / name);
  }
  const std::vector<std::string> files = *ListBvhFiles(dir_.string());
  absl::StatusOr<DataSet> gestures = LoadDataSet(files, {{}, true, {}});
  ASSERT_TRUE(gestures.ok()) << gestures.status();
  std::vector<std::string> used;
  for (const Clip& c : gestures->clips) used.push_back(ContentKey(c.name));
  EXPECT_THAT(used, ElementsAre("bye", "bye", "bye", "call", "dataset-2:bye"));
  std::map<std::string, std::string> skipped;
  for (const SkippedFile& s : gestures->skipped) skipped[s.name] = s.reason;
  EXPECT_THAT(
      skipped,
      ElementsAre(Pair("bye_sad_001.bvh", kSkipUnnamed),
                  Pair("dataset-1_walk_normal_001.bvh", kSkipNotGesture),
                  Pair("dataset-3_bye_normal_001.bvh", kSkipUnnamed),
                  Pair("unnamed.bvh", kSkipUnnamed)));
  // Without the filter the locomotion clip is used too.
  absl::StatusOr<DataSet> all = LoadDataSet(files, {});
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(all->clips.size(), 6u);
  // Held-out contents: one data set's ("dataset-2:bye"), or every one's.
  absl::StatusOr<DataSet> no_d2_bye =
      LoadDataSet(files, {{}, false, {"dataset-2:bye"}});
  ASSERT_TRUE(no_d2_bye.ok()) << no_d2_bye.status();
  EXPECT_EQ(no_d2_bye->clips.size(), 5u);
  absl::StatusOr<DataSet> no_bye = LoadDataSet(files, {{}, false, {"bye"}});
  ASSERT_TRUE(no_bye.ok()) << no_bye.status();
  ASSERT_EQ(no_bye->clips.size(), 2u);  // call and walk
  for (const SkippedFile& s : no_bye->skipped) {
    if (s.name.find("_bye_") != std::string::npos &&
        s.name.rfind("dataset-", 0) == 0 && s.name[8] != '3') {
      EXPECT_EQ(s.reason, kSkipHeldOutContent) << s.name;
    }
  }
}

TEST(RngTest, SeededAndReproducibleFromItsState) {
  Rng a(42), b(42), c(43);
  EXPECT_EQ(a.Next(), b.Next());
  EXPECT_NE(a.Next(), c.Next());
  Rng d(0);
  d.set_state(a.state());
  EXPECT_EQ(a.Next(), d.Next());
}

TEST(RngTest, UniformIntCoversItsRangeEvenly) {
  Rng rng(1);
  std::map<int64_t, int> counts;
  for (int i = 0; i < 7000; ++i) ++counts[rng.UniformInt(-3, 3)];
  ASSERT_EQ(counts.size(), 7u);
  for (const auto& [v, n] : counts) {
    EXPECT_GE(v, -3);
    EXPECT_LE(v, 3);
    EXPECT_NEAR(n, 1000, 150) << v;
  }
  EXPECT_EQ(rng.UniformInt(5, 5), 5);
  EXPECT_EQ(rng.UniformInt(5, 2), 5);
  for (int i = 0; i < 100; ++i) {
    const double u = rng.Uniform();
    EXPECT_GE(u, 0.0);
    EXPECT_LT(u, 1.0);
  }
}

TEST(WindowSamplerTest, ClipsByFrameShareAndShortClipsWhole) {
  // Clip 1 has three times the frames of clip 0; clip 2 is shorter than the
  // window.
  const WindowSampler sampler({1000, 3000, 100}, 256);
  EXPECT_EQ(sampler.total_frames(), 4100);
  Rng rng(9);
  std::vector<int> counts(3, 0);
  for (int i = 0; i < 8200; ++i) {
    const Window w = sampler.Sample(rng);
    ++counts[w.clip];
    const int64_t frames = w.clip == 0 ? 1000 : w.clip == 1 ? 3000 : 100;
    EXPECT_EQ(w.length, std::min<int64_t>(256, frames));
    EXPECT_GE(w.start, 0);
    EXPECT_LE(w.start + w.length, frames);
  }
  EXPECT_NEAR(counts[0], 2000, 200);
  EXPECT_NEAR(counts[1], 6000, 300);
  EXPECT_NEAR(counts[2], 200, 60);
}

TEST(SampleCropTest, StaysInsideTheChosenClips) {
  const std::vector<int64_t> frames = {500, 80, 2000};
  Rng rng(3);
  bool saw_short = false, saw_long = false;
  for (int i = 0; i < 2000; ++i) {
    const Window w = SampleCrop(frames, {1, 2}, 64, 1280, rng);
    ASSERT_TRUE(w.clip == 1 || w.clip == 2);
    EXPECT_LE(w.start + w.length, frames[w.clip]);
    EXPECT_GE(w.length, std::min<int64_t>(64, frames[w.clip]));
    EXPECT_LE(w.length, 1280);
    saw_short |= w.clip == 1 && w.length == 80;
    saw_long |= w.length > 1000;
  }
  EXPECT_TRUE(saw_short);
  EXPECT_TRUE(saw_long);
}

}  // namespace
}  // namespace gestyle::train
