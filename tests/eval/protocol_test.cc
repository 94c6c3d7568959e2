#include "gestyle/eval/protocol.h"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "gestyle/eval/quality.h"
#include "gestyle/eval/style_judge.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/reference_skeleton.h"
#include "gestyle/motion/rotation.h"
#include "gestyle/stylize/style.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "testing/data.h"
#include "testing/files.h"

namespace gestyle::eval {
namespace {

namespace fs = std::filesystem;
using ::gestyle::testing::ReadAll;
using ::gestyle::testing::ShellQuote;
using ::testing::AllOf;
using ::testing::DoubleNear;
using ::testing::ElementsAre;
using ::testing::Field;
using ::testing::HasSubstr;
using ::testing::Optional;
using ::testing::SizeIs;
using ::testing::StartsWith;

ClipEntry Entry(const std::string& content, const std::string& style,
                const std::string& id = "001") {
  return ClipEntry{absl::StrCat("/d/x_", content, "_", style, "_", id, ".bvh"),
                   content, style, id};
}

TEST(ScanDataDirTest, FindsTheBundledClipsRecursively) {
  absl::StatusOr<DataSet> data = ScanDataDir(testing::BundledDir().string());
  ASSERT_TRUE(data.ok()) << data.status();
  std::vector<std::string> names;
  for (const ClipEntry& c : data->clips) {
    names.push_back(absl::StrCat(c.content, "_", c.style, "_", c.id));
  }
  // Sorted by path: content/ before styles/.
  EXPECT_THAT(names,
              ElementsAre("bye_normal_001", "guide_normal_001", "bye_happy_001",
                          "bye_old_001", "guide_tired_001"));
  EXPECT_TRUE(data->unrecognised.empty());
  EXPECT_EQ(ScanDataDir("/nonexistent/gestyle").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(ManifestTest, ParsesRowsHeaderCommentsAndQuotes) {
  const std::string text =
      "\xEF\xBB\xBFpath,content,style\r\n"
      "# a comment\n"
      "\n"
      "clips/dataset-1_bye_normal_001.bvh, bye , normal\r\n"
      "\"/abs/with, comma.bvh\",guide,\"old \"\"one\"\"\"\n";
  absl::StatusOr<std::vector<ClipEntry>> rows =
      ParseManifest(text, "m.csv", "/base");
  ASSERT_TRUE(rows.ok()) << rows.status();
  ASSERT_THAT(*rows, SizeIs(2));
  EXPECT_EQ((*rows)[0].path, "/base/clips/dataset-1_bye_normal_001.bvh");
  EXPECT_EQ((*rows)[0].content, "bye");
  EXPECT_EQ((*rows)[0].style, "normal");
  EXPECT_EQ((*rows)[0].id, "001");  // from the file name
  EXPECT_EQ((*rows)[1].path, "/abs/with, comma.bvh");
  EXPECT_EQ((*rows)[1].content, "guide");
  EXPECT_EQ((*rows)[1].style, "old \"one\"");
  EXPECT_EQ((*rows)[1].id, "line 5");
}

TEST(ManifestTest, BadRowsNameTheLine) {
  struct Case {
    const char* text;
    const char* message;
  };
  const Case cases[] = {
      {"path,content,style\na.bvh,bye\n", "m.csv:2: expected 3 fields"},
      {"a.bvh,bye,normal\nb.bvh,bye,happy,extra\n",
       "m.csv:2: expected 3 fields (path,content,style), got 4"},
      {"a.bvh,bye,normal\n\n# c\nb.bvh,,happy\n", "m.csv:4: empty content"},
      {",bye,happy\n", "m.csv:1: empty path"},
      {"a.bvh,bye, \n", "m.csv:1: empty style"},
      {"\"a.bvh,bye,happy\n", "m.csv:1: unterminated quote"},
      {"\"a.bvh\"x,bye,happy\n", "m.csv:1: text after a closing quote"},
  };
  for (const Case& c : cases) {
    absl::StatusOr<std::vector<ClipEntry>> rows =
        ParseManifest(c.text, "m.csv", "");
    ASSERT_FALSE(rows.ok()) << c.text;
    EXPECT_EQ(rows.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(rows.status().message()), StartsWith(c.message))
        << c.text;
  }
  EXPECT_EQ(ReadManifest("/nonexistent/m.csv", "").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(GroupClipsTest, JoinsClipsOfOneContentAndStyleInOrder) {
  const std::vector<ClipEntry> clips = {Entry("call", "normal", "001"),
                                        Entry("bye", "happy"),
                                        Entry("call", "normal", "002")};
  const std::vector<ClipGroup> separate = GroupClips(clips, false);
  ASSERT_THAT(separate, SizeIs(3));
  EXPECT_EQ(separate[0].Name(), "call_normal_001");
  EXPECT_EQ(separate[2].Name(), "call_normal_002");
  const std::vector<ClipGroup> joined = GroupClips(clips, true);
  ASSERT_THAT(joined, SizeIs(2));
  EXPECT_EQ(joined[0].Name(), "call_normal");
  EXPECT_THAT(joined[0].clips, ElementsAre(Field(&ClipEntry::id, "001"),
                                           Field(&ClipEntry::id, "002")));
  EXPECT_EQ(joined[1].Name(), "bye_happy_001");
}

TEST(GestureContentsTest, ContentsWithANeutralAndAnotherStyleThatAreGestures) {
  const std::vector<ClipEntry> clips = {
      Entry("wave-both-hands", "normal"),  // another data set's: a gesture
      Entry("wave-both-hands", "happy"),
      Entry("bye", "happy"),       // no normal clip
      Entry("respond", "normal"),  // no other style
      Entry("call", "normal", "001"),
      Entry("call", "normal", "002"),  // no other style either
      Entry("walk", "normal"),
      Entry("walk", "old"),  // dataset-1's locomotion
      Entry("kick", "normal"),
      Entry("kick", "angry"),  // dataset-1's fighting
      Entry("guide", "normal"),
      Entry("guide", "tired"),
      Entry("clap", "old"),
      Entry("clap", "normal")};
  EXPECT_THAT(GestureContents(clips),
              ElementsAre("clap", "guide", "wave-both-hands"));
  EXPECT_THAT(GestureContents({}), SizeIs(0));
}

TEST(BuildPairsTest, IntraAndInterPairsWithReferences) {
  const std::vector<ClipEntry> clips = {
      Entry("bye", "normal"),    Entry("guide", "normal"),
      Entry("walk", "normal"),  // not a gesture content
      Entry("bye", "happy"),     Entry("bye", "old"),
      Entry("guide", "old"),     Entry("walk", "old"),
      Entry("respond", "normal")};
  const std::vector<ClipGroup> groups = GroupClips(clips, false);
  const std::vector<std::string> contents = GestureContents(clips);
  ASSERT_THAT(contents, ElementsAre("bye", "guide"));
  auto names = [&](const std::vector<EvalPair>& pairs) {
    std::vector<std::string> out;
    for (const EvalPair& p : pairs) {
      out.push_back(
          absl::StrCat(groups[p.content].content, ">", groups[p.style].content,
                       "_", groups[p.style].style, "=",
                       p.reference < 0 ? "none" : groups[p.reference].Name()));
    }
    return out;
  };
  EXPECT_THAT(
      names(BuildPairs(groups, Protocol::kIntra, contents)),
      ElementsAre("bye>bye_happy=bye_happy_001", "bye>bye_old=bye_old_001",
                  "guide>guide_old=guide_old_001"));
  EXPECT_THAT(names(BuildPairs(groups, Protocol::kInter, contents)),
              ElementsAre("bye>guide_old=bye_old_001", "guide>bye_happy=none",
                          "guide>bye_old=guide_old_001"));
  const std::vector<std::string> old = {"old"};
  EXPECT_THAT(
      names(BuildPairs(groups, Protocol::kIntra, contents, old)),
      ElementsAre("bye>bye_old=bye_old_001", "guide>guide_old=guide_old_001"));
  // Named contents override the data's: walking joins, respond (no styled
  // clip) adds content groups but no intra pair.
  const std::vector<std::string> named = {"walk", "respond"};
  EXPECT_THAT(names(BuildPairs(groups, Protocol::kIntra, named)),
              ElementsAre("walk>walk_old=walk_old_001"));
}

TEST(BuildLibraryPairsTest, TheLibraryLeavesTheContentOut) {
  const std::vector<ClipEntry> clips = {
      Entry("bye", "normal"),     Entry("guide", "normal"),
      Entry("bow", "normal"),     Entry("bye", "old", "001"),
      Entry("bye", "old", "002"), Entry("guide", "old"),
      Entry("bow", "happy"),      Entry("guide", "happy"),
      Entry("walk", "old"),  // locomotion: never in a gesture library
      Entry("bye", "sad")};  // no other content in sad: no library
  for (const bool join : {false, true}) {
    SCOPED_TRACE(join ? "joined" : "separate");
    const std::vector<ClipGroup> groups = GroupClips(clips, join);
    const std::vector<std::string> contents = GestureContents(clips);
    const std::vector<LibraryPair> pairs = BuildLibraryPairs(groups, contents);
    std::vector<std::string> names;
    for (const LibraryPair& p : pairs) {
      const ClipGroup& content = groups[p.content];
      EXPECT_EQ(content.style, kNeutralStyle);
      std::vector<std::string> library, references;
      for (int l : p.library) {
        EXPECT_NE(groups[l].content, content.content);
        EXPECT_EQ(groups[l].style, p.target_style);
        library.push_back(groups[l].Name());
      }
      for (int r : p.references) {
        EXPECT_EQ(groups[r].content, content.content);
        EXPECT_EQ(groups[r].style, p.target_style);
        references.push_back(groups[r].Name());
      }
      names.push_back(absl::StrCat(content.content, ">", p.target_style, " [",
                                   absl::StrJoin(library, " "), "] = [",
                                   absl::StrJoin(references, " "), "]"));
    }
    if (join) {
      EXPECT_THAT(names,
                  ElementsAre("bye>old [guide_old_001] = [bye_old]",
                              "guide>happy [bow_happy_001] = [guide_happy_001]",
                              "guide>old [bye_old] = [guide_old_001]",
                              "bow>happy [guide_happy_001] = [bow_happy_001]"));
    } else {
      EXPECT_THAT(
          names,
          ElementsAre("bye>old [guide_old_001] = [bye_old_001 bye_old_002]",
                      "guide>happy [bow_happy_001] = [guide_happy_001]",
                      "guide>old [bye_old_001 bye_old_002] = [guide_old_001]",
                      "bow>happy [guide_happy_001] = [bow_happy_001]"));
    }
  }
  const std::vector<ClipGroup> groups = GroupClips(clips, false);
  const std::vector<std::string> happy = {"happy"};
  EXPECT_THAT(BuildLibraryPairs(groups, GestureContents(clips), happy),
              SizeIs(2));
}

motion::Motion Walk(int frames, double yaw, const Eigen::Vector3d& start) {
  motion::Motion m;
  m.skeleton = motion::BandaiReferenceSkeleton();
  m.fps = 60;
  m.Resize(frames);
  const int elbow = *m.skeleton.Find("LowerArm_L");
  for (int f = 0; f < frames; ++f) {
    m.rotation(f, 0) = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY());
    m.translation(f, 0) =
        start + Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) *
                    Eigen::Vector3d(0, 0, 2.0 * f);
    m.rotation(f, elbow) =
        Eigen::AngleAxisd(0.02 * f, Eigen::Vector3d::UnitZ());
  }
  return m;
}

TEST(JoinClipsTest, RealignsEachClipOntoThePreviousOne) {
  const motion::Motion a = Walk(30, 0.3, Eigen::Vector3d(10, 0, 5));
  const motion::Motion b = Walk(20, -1.2, Eigen::Vector3d(-300, 0, 80));
  const std::vector<motion::Motion> clips = {a, b};
  absl::StatusOr<motion::Motion> joined = JoinClips(clips, 4);
  ASSERT_TRUE(joined.ok()) << joined.status();
  EXPECT_EQ(joined->num_frames, 30 + 4 + 20);
  ASSERT_EQ(joined->rotations.size(),
            static_cast<size_t>(joined->num_frames * joined->num_joints()));
  const int hips = *joined->skeleton.Find("Hips");
  auto yaw = [&](const motion::Motion& m, int f) {
    return motion::SplitSwingTwist(
               motion::GlobalRotation(m.skeleton, motion::FrameRotations(m, f),
                                      hips))
        .twist_angle;
  };
  auto hips_at = [&](const motion::Motion& m, int f) {
    return motion::GlobalPosition(m.skeleton, motion::FrameRotations(m, f),
                                  motion::FrameTranslations(m, f), hips);
  };
  // b's first frame lands on a's last frame (ground position and yaw); the
  // transition holds that pose apart from the local joint slerp.
  EXPECT_NEAR(yaw(*joined, 34), yaw(a, 29), 1e-9);
  EXPECT_TRUE(hips_at(*joined, 34).isApprox(hips_at(a, 29), 1e-9));
  // b's own motion is kept, turned by the yaw difference: its Hips advance
  // by 2 cm per frame along the new heading.
  const Eigen::Vector3d step = hips_at(*joined, 35) - hips_at(*joined, 34);
  EXPECT_NEAR(step.norm(), 2.0, 1e-9);
  EXPECT_TRUE(step.isApprox(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()) *
                                Eigen::Vector3d(0, 0, 2.0),
                            1e-9));
  // Local joint rotations below the root are untouched.
  const int elbow = *joined->skeleton.Find("LowerArm_L");
  EXPECT_TRUE(
      joined->rotation(40, elbow).isApprox(b.rotation(6, elbow), 1e-12));
  // The transition slerps halfway between a's last and b's first pose.
  const Eigen::Quaterniond mid =
      a.rotation(29, elbow).slerp(0.6, b.rotation(0, elbow));
  EXPECT_NEAR(motion::GeodesicAngle(joined->rotation(32, elbow), mid), 0.0,
              1e-9);

  EXPECT_FALSE(JoinClips({}, 4).ok());
  motion::Motion other = b;
  other.fps = 30;
  const std::vector<motion::Motion> rates = {a, other};
  EXPECT_THAT(std::string(JoinClips(rates).status().message()),
              HasSubstr("fps"));
}

TEST(AggregateTest, AveragesPerPairFiguresOverThePairsThatDefineThem) {
  const std::vector<double> a = {1, 2, 3, 4}, b = {5}, c = {};
  const Aggregate agg =
      AggregateSummaries({Summarize(a), Summarize(b), Summarize(c)});
  EXPECT_EQ(agg.pairs, 2);
  EXPECT_EQ(agg.pairs_w25, 1);
  EXPECT_EQ(agg.errors, 5);
  EXPECT_THAT(agg.mean, Optional((2.5 + 5) / 2));
  EXPECT_THAT(agg.worst, Optional((4.0 + 5) / 2));
  EXPECT_THAT(agg.w25, Optional(4.0));
  const Aggregate none = AggregateSummaries({Summarize(c)});
  EXPECT_EQ(none.mean, std::nullopt);
  EXPECT_EQ(none.w25, std::nullopt);
}

TEST(RunEvaluationTest, ScoresTheBundledPairs) {
  absl::StatusOr<DataSet> data = ScanDataDir(testing::BundledDir().string());
  ASSERT_TRUE(data.ok()) << data.status();
  const model::Model model = model::Model::RandomInit(3);
  EvalOptions options;
  options.methods = {stylize::Method::kSoft, stylize::Method::kAdaIN};
  options.metrics.definition = Definition::kPaperText;
  absl::StatusOr<EvalReport> report =
      RunEvaluation(model, data->clips, options);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->model_id, model.id());
  ASSERT_THAT(report->protocols, SizeIs(2));
  const ProtocolReport& intra = report->protocols[0];
  EXPECT_EQ(intra.protocol, Protocol::kIntra);
  ASSERT_THAT(intra.pairs, SizeIs(3));
  ASSERT_THAT(intra.methods, SizeIs(2));
  for (const PairReport& p : intra.pairs) {
    ASSERT_THAT(p.methods, SizeIs(2));
    EXPECT_EQ(p.reference, p.style);  // intra: the style clip is the reference
    ASSERT_TRUE(p.table1_style.has_value());
    // The reference scored against itself.
    EXPECT_THAT(p.table1_style->content.mean, Optional(0.0));
    for (const MethodPairScore& m : p.methods) {
      EXPECT_GT(m.scores.content.count, 0);
      ASSERT_TRUE(m.reference.has_value());
      EXPECT_GT(m.reference->count, 0);
    }
  }
  EXPECT_EQ(intra.methods[0].pairs, 3);
  EXPECT_EQ(intra.methods[0].content.pairs, 3);
  EXPECT_EQ(intra.table1.pairs, 3);
  // Each result's motion quality beside its content clip's, and the
  // method's means and worst penetration over the pairs.
  for (size_t k = 0; k < intra.methods.size(); ++k) {
    double rotation = 0, penetration = 0, worst = 0;
    for (const PairReport& p : intra.pairs) {
      const MethodPairScore& m = p.methods[k];
      absl::StatusOr<motion::Motion> content =
          motion::ReadBvhFile(testing::BundledClip(p.content).string());
      ASSERT_TRUE(content.ok()) << p.content;
      absl::StatusOr<MotionQuality> cq = MeasureQuality(*content);
      ASSERT_TRUE(cq.ok());
      const QualityAgainstContent expected = CompareQuality(m.quality, *cq);
      EXPECT_GT(m.quality.frames, 0);
      EXPECT_EQ(m.against_content.penetration_cm, expected.penetration_cm);
      EXPECT_EQ(m.against_content.rotation_step_ratio,
                expected.rotation_step_ratio);
      rotation += m.quality.rotation_step_p99_deg.value_or(0) / 3;
      penetration += m.against_content.penetration_cm / 3;
      worst = std::max(worst, m.against_content.penetration_cm);
    }
    const QualityTotals& q = intra.methods[k].quality;
    EXPECT_THAT(q.rotation_step_p99_deg, Optional(DoubleNear(rotation, 1e-9)));
    EXPECT_THAT(q.penetration_cm, Optional(DoubleNear(penetration, 1e-9)));
    EXPECT_THAT(q.penetration_max_cm, Optional(worst));
  }
  const ProtocolReport& inter = report->protocols[1];
  ASSERT_THAT(inter.pairs, SizeIs(3));
  EXPECT_EQ(inter.table1.pairs, 0);  // no bundled clip is its own reference
  EXPECT_EQ(inter.methods[0].reference.pairs, 0);
  EXPECT_EQ(inter.methods[0].reference.mean, std::nullopt);

  options.limit = 1;
  options.protocols = {Protocol::kInter};
  absl::StatusOr<EvalReport> limited =
      RunEvaluation(model, data->clips, options);
  ASSERT_TRUE(limited.ok());
  EXPECT_THAT(limited->protocols[0].pairs, SizeIs(1));

  std::vector<ClipEntry> missing = data->clips;
  missing[0].path = "/nonexistent/dataset-1_bye_normal_001.bvh";
  absl::StatusOr<EvalReport> failed = RunEvaluation(model, missing, options);
  ASSERT_FALSE(failed.ok());
  EXPECT_THAT(std::string(failed.status().message()),
              HasSubstr("/nonexistent/"));
}

// A data set of bundled clips under names the code has never seen, so
// nothing can depend on a list of known contents.
class RenamedDataTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("gestyle_renamed_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  void Add(const std::string& bundled, const std::string& name) {
    const fs::path to = dir_ / ("x_" + name + ".bvh");
    if (!fs::exists(to)) fs::copy_file(testing::BundledClip(bundled), to);
  }
  void AddGestures() {
    Add("bye_normal_001", "wave-both-hands_normal_001");
    Add("bye_happy_001", "wave-both-hands_happy_001");
    Add("bye_old_001", "wave-both-hands_old_001");
    Add("guide_normal_001", "point_normal_001");
    Add("guide_tired_001", "point_happy_001");
    // Locomotion: its old clip would give wave-both-hands an old library.
    Add("guide_normal_001", "walk_normal_001");
    Add("guide_tired_001", "walk_old_001");
  }
  std::vector<ClipEntry> Clips() {
    absl::StatusOr<DataSet> data = ScanDataDir(dir_.string());
    EXPECT_TRUE(data.ok()) << data.status();
    return data.ok() ? data->clips : std::vector<ClipEntry>{};
  }
  static EvalOptions LibraryOptions() {
    EvalOptions options;
    options.style_library = StyleLibrary::kLeaveOneContentOut;
    options.protocols = {Protocol::kInter};
    options.methods = {stylize::Method::kSoft, stylize::Method::kAdaIN};
    options.strengths = {0.0f, 1.0f};
    return options;
  }

  fs::path dir_;
  const model::Model model_ = model::Model::RandomInit(3);
};

std::string ContentOfGroupName(const std::string& name) {
  return name.substr(0, name.find('_'));
}

TEST_F(RenamedDataTest, UnknownContentNamesEvaluate) {
  AddGestures();
  const std::vector<ClipEntry> clips = Clips();
  EvalOptions single;
  single.protocols = {Protocol::kIntra, Protocol::kInter};
  single.methods = {stylize::Method::kSoft};
  absl::StatusOr<EvalReport> report = RunEvaluation(model_, clips, single);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_THAT(report->contents, ElementsAre("point", "wave-both-hands"));
  ASSERT_THAT(report->protocols, SizeIs(2));
  EXPECT_THAT(report->protocols[0].pairs, SizeIs(3));  // intra
  EXPECT_THAT(report->protocols[1].pairs, SizeIs(3));  // inter

  absl::StatusOr<EvalReport> library =
      RunEvaluation(model_, clips, LibraryOptions());
  ASSERT_TRUE(library.ok()) << library.status();
  EXPECT_TRUE(library->protocols.empty());
  ASSERT_TRUE(library->library.has_value());
  std::vector<std::string> pairs;
  for (const LibraryPairReport& p : library->library->pairs) {
    pairs.push_back(absl::StrCat(p.content, " in ", p.target_style, ": [",
                                 absl::StrJoin(p.library, " "), "]"));
    for (const std::string& l : p.library) {
      EXPECT_NE(ContentOfGroupName(l), ContentOfGroupName(p.content));
    }
    EXPECT_GT(p.library_tokens, 0);
    // content, reconstruction, 2 methods x 2 strengths.
    EXPECT_THAT(p.rows, SizeIs(6));
  }
  // walk is locomotion: it neither is evaluated nor lends wave-both-hands
  // an old library.
  EXPECT_THAT(pairs, ElementsAre("point_normal_001 in happy: "
                                 "[wave-both-hands_happy_001]",
                                 "wave-both-hands_normal_001 in happy: "
                                 "[point_happy_001]"));

  EvalOptions with_walk = LibraryOptions();
  with_walk.contents = {"wave-both-hands", "point", "walk"};
  absl::StatusOr<EvalReport> walking = RunEvaluation(model_, clips, with_walk);
  ASSERT_TRUE(walking.ok()) << walking.status();
  EXPECT_THAT(walking->library->pairs, SizeIs(4));  // + walk, wave in old
}

TEST_F(RenamedDataTest, NoPairsIsAnError) {
  Add("bye_normal_001", "wave-both-hands_normal_001");
  Add("guide_normal_001", "point_normal_001");
  Add("guide_tired_001", "walk_old_001");
  const std::vector<ClipEntry> clips = Clips();
  EvalOptions single;
  single.methods = {stylize::Method::kSoft};
  for (const EvalOptions& options : {single, LibraryOptions()}) {
    absl::StatusOr<EvalReport> report = RunEvaluation(model_, clips, options);
    ASSERT_FALSE(report.ok());
    EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(report.status().message()),
                HasSubstr("no gesture content"));
  }
  AddGestures();
  EvalOptions unknown_style = LibraryOptions();
  unknown_style.styles = {"sleepy"};
  absl::StatusOr<EvalReport> report =
      RunEvaluation(model_, Clips(), unknown_style);
  ASSERT_FALSE(report.ok());
  EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(report.status().message()),
              AllOf(HasSubstr("no leave-one-content-out pairs"),
                    HasSubstr("sleepy"), HasSubstr("styles offered: happy")));
}

TEST_F(RenamedDataTest, ContentAndReconstructionRowsAreWhatTheySay) {
  AddGestures();
  absl::StatusOr<EvalReport> report =
      RunEvaluation(model_, Clips(), LibraryOptions());
  ASSERT_TRUE(report.ok()) << report.status();
  const MetricOptions metrics;
  for (const LibraryPairReport& p : report->library->pairs) {
    SCOPED_TRACE(p.content);
    ASSERT_THAT(p.rows, SizeIs(6));
    ASSERT_EQ(p.rows[0].row.kind, RowKind::kContent);
    ASSERT_EQ(p.rows[1].row.kind, RowKind::kReconstruction);
    // The content row is the content clip scored directly.
    const fs::path content = dir_ / ("x_" + p.content + ".bvh");
    ASSERT_THAT(p.references, SizeIs(1));
    const fs::path reference = dir_ / ("x_" + p.references[0] + ".bvh");
    absl::StatusOr<motion::Motion> c = motion::ReadBvhFile(content.string());
    absl::StatusOr<motion::Motion> r = motion::ReadBvhFile(reference.string());
    ASSERT_TRUE(c.ok() && r.ok());
    absl::StatusOr<Signals> cs = ExtractSignals(*c, Definition::kReference);
    absl::StatusOr<Signals> rs = ExtractSignals(*r, Definition::kReference);
    ASSERT_TRUE(cs.ok() && rs.ok());
    absl::StatusOr<std::vector<double>> direct =
        ReferenceErrors(*cs, *rs, metrics);
    ASSERT_TRUE(direct.ok());
    ASSERT_THAT(p.rows[0].reference, SizeIs(1));
    EXPECT_EQ(p.rows[0].reference[0].count, static_cast<int>(direct->size()));
    EXPECT_THAT(p.rows[0].reference[0].mean, Optional(Summarize(*direct).mean));
    EXPECT_THAT(p.rows[0].content.mean, Optional(0.0));
    absl::StatusOr<MotionQuality> quality = MeasureQuality(*c);
    ASSERT_TRUE(quality.ok());
    EXPECT_EQ(p.rows[0].quality.rotation_step_p99_deg,
              quality->rotation_step_p99_deg);
    // Every method at strength 0 is the content's upper body (the hands'
    // errors are the unchanged content's to the representation's float
    // round trip); at 1 it is not.
    const GroundTruthScore& unchanged = p.rows[0];
    for (size_t k = 2; k < p.rows.size(); ++k) {
      const GroundTruthScore& row = p.rows[k];
      SCOPED_TRACE(RowName(row.row));
      ASSERT_EQ(row.row.kind, RowKind::kMethod);
      ASSERT_TRUE(row.reference[0].mean.has_value());
      ASSERT_TRUE(row.content.mean.has_value());
      if (row.row.strength == 0.0f) {
        EXPECT_NEAR(*row.reference[0].mean, *unchanged.reference[0].mean, 1e-4);
        EXPECT_NEAR(*row.content.mean, 0.0, 1e-4);
      } else {
        EXPECT_GT(*row.content.mean, 1e-3);
      }
    }
  }
  const std::vector<RowTable>& rows = report->library->rows;
  ASSERT_THAT(rows, SizeIs(6));
  EXPECT_EQ(RowName(rows[0].row), "content (unchanged)");
  EXPECT_EQ(RowName(rows[1].row), "auto-encoder reconstruction");
  EXPECT_EQ(RowName(rows[2].row), "soft s=0");
  EXPECT_EQ(RowName(rows[5].row), "adain s=1");
  for (const RowTable& t : rows) {
    EXPECT_EQ(t.pairs, 2);
    EXPECT_EQ(t.leak_pairs, 2);
    EXPECT_LE(t.nearer_library, t.leak_pairs);
  }
  // The content is at distance 0 from itself, so never nearer the library.
  EXPECT_EQ(rows[0].nearer_library, 0);
  EXPECT_EQ(report->library->real.clips, 2);
}

TEST_F(RenamedDataTest, TheStyleJudgeJudgesTheRealTakesAndEveryRow) {
  AddGestures();
  const std::vector<ClipEntry> clips = Clips();
  absl::StatusOr<EvalReport> report =
      RunEvaluation(model_, clips, LibraryOptions());
  ASSERT_TRUE(report.ok()) << report.status();
  const JudgeReport& judge = report->library->judge;
  // Learnt from every styled take, walk's too.
  EXPECT_THAT(judge.styles, ElementsAre("happy", "old"));
  EXPECT_EQ(judge.takes, 4);
  ASSERT_THAT(judge.contents, SizeIs(2));
  EXPECT_EQ(judge.contents[0].content, "point");
  EXPECT_EQ(judge.contents[0].training_takes, 3);
  EXPECT_EQ(judge.contents[1].content, "wave-both-hands");
  EXPECT_EQ(judge.contents[1].training_takes, 2);
  for (const JudgedContent& c : judge.contents) {
    EXPECT_EQ(c.error, "");
    EXPECT_THAT(c.classes, ElementsAre("happy", "old"));
  }
  // The same verdicts as a judge built by hand, on the content clips.
  absl::StatusOr<std::vector<JudgeSample>> samples =
      LoadJudgeSamples(GroupClips(clips, false));
  ASSERT_TRUE(samples.ok()) << samples.status();
  StyleJudge by_hand(*samples);
  for (const LibraryPairReport& p : report->library->pairs) {
    SCOPED_TRACE(p.content);
    ASSERT_THAT(p.reference_judgements, SizeIs(1));
    ASSERT_TRUE(p.reference_judgements[0].has_value());
    for (const GroundTruthScore& r : p.rows) {
      ASSERT_TRUE(r.judgement.has_value()) << RowName(r.row);
    }
    const std::string content = ContentOfGroupName(p.content);
    absl::StatusOr<motion::Motion> clip =
        motion::ReadBvhFile((dir_ / ("x_" + p.content + ".bvh")).string());
    ASSERT_TRUE(clip.ok());
    absl::StatusOr<StyleJudgement> direct =
        by_hand.Judge(content, *ComputeStyleFeatures(*clip));
    ASSERT_TRUE(direct.ok()) << direct.status();
    EXPECT_EQ(p.rows[0].judgement->full.scores, direct->full.scores);
    EXPECT_EQ(p.rows[0].judgement->dynamics.scores, direct->dynamics.scores);
  }
  // The real takes, then the library rows; two pairs, one take each.
  ASSERT_THAT(judge.rows, SizeIs(7));
  EXPECT_EQ(judge.rows[0].name, kRealTakesRow);
  EXPECT_FALSE(judge.rows[0].row.has_value());
  EXPECT_EQ(judge.rows[1].name, "content (unchanged)");
  EXPECT_EQ(judge.rows[6].name, "adain s=1");
  for (const JudgeRowTable& t : judge.rows) {
    SCOPED_TRACE(t.name);
    EXPECT_EQ(t.motions, 2);
    EXPECT_EQ(t.judged, 2);
    for (const RecognitionTable* v : {&t.full, &t.dynamics}) {
      EXPECT_EQ(v->overall.judged, 2);
      EXPECT_EQ(v->seen.judged, 2);  // the random model holds nothing out
      EXPECT_EQ(v->held_out.judged, 0);
      EXPECT_THAT(v->by_style, SizeIs(1));  // both pairs target happy
      EXPECT_EQ(v->by_style.at("happy").judged, 2);
      EXPECT_GE(v->top_prediction_count, 1);
    }
  }
}

TEST(AggregateJudgementsTest, CountsTakesOnceAndSplitsHeldOutStyles) {
  auto judgement = [](const std::string& full, const std::string& dynamics) {
    StyleJudgement j;
    for (auto [verdict, predicted] :
         {std::pair{&j.full, full}, std::pair{&j.dynamics, dynamics}}) {
      verdict->classes = {"happy", "old", "sad"};
      verdict->scores = {0.2, 0.3, 0.5};
      verdict->predicted =
          static_cast<int>(std::find(verdict->classes.begin(),
                                     verdict->classes.end(), predicted) -
                           verdict->classes.begin());
    }
    return j;
  };
  auto pair = [&](const std::string& target, std::vector<int> references,
                  const std::string& predicted) {
    LibraryPairReport p;
    p.target_style = target;
    p.pair.references = references;
    for (size_t k = 0; k < references.size(); ++k) {
      p.reference_judgements.push_back(judgement(target, "sad"));
    }
    GroundTruthScore content;
    content.row = RowId{RowKind::kContent};
    content.judgement = judgement(predicted, predicted);
    p.rows.push_back(content);
    return p;
  };
  // Two content clips share the references 7 and 8 (happy); the old pair
  // has reference 9 and one content row without a verdict.
  std::vector<LibraryPairReport> pairs = {pair("happy", {7, 8}, "sad"),
                                          pair("happy", {7, 8}, "happy"),
                                          pair("old", {9}, "sad")};
  pairs[2].rows[0].judgement.reset();
  const std::vector<std::string> held_out = {"old"};
  const std::vector<JudgeRowTable> rows = AggregateJudgements(pairs, held_out);
  ASSERT_THAT(rows, SizeIs(2));
  const JudgeRowTable& real = rows[0];
  EXPECT_EQ(real.motions, 3);  // 7, 8 and 9, each once
  EXPECT_EQ(real.judged, 3);
  EXPECT_EQ(real.full.overall.recognised, 3);
  EXPECT_EQ(real.full.seen.judged, 2);
  EXPECT_EQ(real.full.held_out.judged, 1);
  EXPECT_EQ(real.dynamics.overall.recognised, 0);
  EXPECT_EQ(real.dynamics.top_prediction, "sad");
  EXPECT_EQ(real.dynamics.top_prediction_count, 3);
  EXPECT_EQ(real.dynamics.confusion.at("happy").at("sad"), 2);
  const JudgeRowTable& content = rows[1];
  EXPECT_EQ(content.name, "content (unchanged)");
  EXPECT_EQ(content.motions, 3);
  EXPECT_EQ(content.judged, 2);
  EXPECT_EQ(content.full.overall.recognised, 1);
  EXPECT_THAT(content.full.overall.Fraction(), Optional(0.5));
  EXPECT_EQ(content.full.held_out.judged, 0);
  EXPECT_EQ(content.full.held_out.Fraction(), std::nullopt);
  // A tie between happy and sad goes to the first by name.
  EXPECT_EQ(content.full.top_prediction, "happy");
  EXPECT_EQ(content.full.top_prediction_count, 1);
}

TEST_F(RenamedDataTest, RefusesBadLibraryOptions) {
  AddGestures();
  const std::vector<ClipEntry> clips = Clips();
  struct Case {
    const char* what;
    std::function<void(EvalOptions&)> change;
    const char* message;
  };
  const Case cases[] = {
      {"intra", [](EvalOptions& o) { o.protocols = {Protocol::kIntra}; },
       "inter protocol"},
      {"strength", [](EvalOptions& o) { o.strengths = {1.5f}; }, "1.5"},
      {"no strength", [](EvalOptions& o) { o.strengths.clear(); },
       "no strengths"},
      {"single sweep",
       [](EvalOptions& o) {
         o.style_library = StyleLibrary::kSingle;
         o.protocols = {Protocol::kInter};
       },
       "one strength"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    EvalOptions options = LibraryOptions();
    c.change(options);
    absl::StatusOr<EvalReport> report = RunEvaluation(model_, clips, options);
    ASSERT_FALSE(report.ok());
    EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(report.status().message()), HasSubstr(c.message));
  }
  EXPECT_THAT(ParseStyleLibrary("leave-one-content-out"),
              absl::StatusOr<StyleLibrary>(StyleLibrary::kLeaveOneContentOut));
  EXPECT_FALSE(ParseStyleLibrary("loo").ok());
}

// ------------------------------------------------- copying diagnostics

// A library of two clips, 3 and 2 tokens: columns 0 1 2 | 3 4 hold the
// positions 0 1 2 | 0 1. Each content token's weights are chosen so that
// every figure is known by hand; token 3 puts all its weight on column 3,
// which is position 0 of clip 1, so a count by bank column instead of
// position within the clip would call it same-position.
TEST(DiagnoseSwapTest, HandMadeWeightsOnATwoClipLibrary) {
  model::Mat w = model::Mat::Zero(5, 4);
  w(3, 0) = 1.0f;              // clip 1 position 0: near n = 0
  w.col(1).setConstant(0.2f);  // uniform: every position is within 0..2
  w(0, 2) = 0.5f;              // position 0: not near n = 2
  w(2, 2) = 0.5f;              // position 2: near
  w(3, 3) = 1.0f;              // clip 1 position 0: not near n = 3
  const std::vector<int> clips = {3, 2};
  absl::StatusOr<SwapDiagnostics> d = DiagnoseSwap(w, clips);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->bank_tokens, 5);
  EXPECT_EQ(d->content_tokens, 4);
  EXPECT_NEAR(d->same_position_mass, (1 + 1 + 0.5 + 0) / 4, 1e-6);
  // Bank tokens within +-1: n = 0: 0 1 | 0 1; n = 1: all five; n = 2:
  // 1 2 | 1; n = 3: 2.
  EXPECT_NEAR(d->same_position_chance, (4 + 5 + 3 + 1) / 5.0 / 4, 1e-6);
  // exp(entropy): one-hot 1, uniform over five 5, two halves 2, one-hot 1.
  EXPECT_NEAR(d->effective_bank_size, (1 + 5 + 2 + 1) / 4.0, 1e-5);
  // Clip totals: clip 0 0.6 + 1.0, clip 1 1 + 0.4 + 1.
  EXPECT_EQ(d->top_clip, 1);
  EXPECT_NEAR(d->top_clip_share, 2.4 / 4, 1e-6);
  EXPECT_NEAR(d->top_clip_chance, 3.0 / 5, 1e-9);
}

// The pattern the issue suspects: content token n takes style token n.
// It reaches the full same-position mass with a one-token effective bank,
// while a shift by three positions takes none of it.
TEST(DiagnoseSwapTest, PositionCopyingAgainstAShiftOnOneClip) {
  constexpr int kN = 5;
  const std::vector<int> clip = {kN};
  absl::StatusOr<SwapDiagnostics> copy =
      DiagnoseSwap(model::Mat::Identity(kN, kN), clip);
  ASSERT_TRUE(copy.ok()) << copy.status();
  EXPECT_NEAR(copy->same_position_mass, 1.0, 1e-9);
  // 2, 3, 3, 3, 2 tokens within +-1 of n = 0..4, out of 5.
  EXPECT_NEAR(copy->same_position_chance, 13.0 / 25, 1e-9);
  EXPECT_NEAR(copy->effective_bank_size, 1.0, 1e-9);
  EXPECT_NEAR(copy->top_clip_share, 1.0, 1e-9);
  EXPECT_NEAR(copy->top_clip_chance, 1.0, 1e-9);

  model::Mat shifted = model::Mat::Zero(kN, kN);
  for (int n = 0; n < kN; ++n) shifted((n + 3) % kN, n) = 1.0f;
  absl::StatusOr<SwapDiagnostics> shift = DiagnoseSwap(shifted, clip);
  ASSERT_TRUE(shift.ok()) << shift.status();
  EXPECT_NEAR(shift->same_position_mass, 0.0, 1e-9);
  EXPECT_NEAR(shift->same_position_chance, 13.0 / 25, 1e-9);

  // Uniform weights sit exactly at chance and use the whole bank.
  absl::StatusOr<SwapDiagnostics> uniform =
      DiagnoseSwap(model::Mat::Constant(kN, kN, 1.0f / kN), clip);
  ASSERT_TRUE(uniform.ok()) << uniform.status();
  EXPECT_NEAR(uniform->same_position_mass, uniform->same_position_chance, 1e-6);
  EXPECT_NEAR(uniform->effective_bank_size, kN, 1e-4);
}

TEST(DiagnoseSwapTest, RefusesBadInput) {
  const model::Mat good = model::Mat::Identity(3, 3);
  model::Mat negative = good;
  negative(0, 1) = -0.5f;
  model::Mat nan = good;
  nan(1, 1) = std::nanf("");
  model::Mat zero_column = good;
  zero_column.col(2).setZero();
  struct Case {
    const char* what;
    model::Mat weights;
    std::vector<int> clips;
    const char* message;
  };
  const Case cases[] = {
      {"no rows", model::Mat(0, 3), {3}, "empty weights"},
      {"no columns", model::Mat(3, 0), {3}, "empty weights"},
      {"no clips", good, {}, "no clips"},
      {"empty clip", good, {3, 0}, "clip 1 has 0 tokens"},
      {"clips short", good, {1, 1}, "hold 2 tokens"},
      {"negative", negative, {3}, "negative"},
      {"nan", nan, {3}, "not finite"},
      {"zero column", zero_column, {3}, "content token 2"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    absl::StatusOr<SwapDiagnostics> d = DiagnoseSwap(c.weights, c.clips);
    ASSERT_FALSE(d.ok());
    EXPECT_EQ(d.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(d.status().message()), HasSubstr(c.message));
  }
}

TEST(AggregateCopyingTest, MeansPerMethodInTheGivenOrder) {
  SwapDiagnostics a, b, c;
  a.bank_tokens = 10;
  a.same_position_mass = 0.8;
  b.bank_tokens = 20;
  b.same_position_mass = 0.4;
  c.bank_tokens = 7;
  c.effective_bank_size = 3;
  const std::vector<MethodCopying> rows = {{stylize::Method::kSoft, a},
                                           {stylize::Method::kHard, c},
                                           {stylize::Method::kSoft, b}};
  const std::vector<CopyingTable> tables =
      AggregateCopying(rows, {stylize::Method::kHard, stylize::Method::kAdaIN,
                              stylize::Method::kSoft});
  ASSERT_THAT(tables, SizeIs(2));  // AdaIN has no rows
  EXPECT_EQ(tables[0].method, stylize::Method::kHard);
  EXPECT_EQ(tables[0].pairs, 1);
  EXPECT_DOUBLE_EQ(tables[0].effective_bank_size, 3);
  EXPECT_EQ(tables[1].method, stylize::Method::kSoft);
  EXPECT_EQ(tables[1].pairs, 2);
  EXPECT_DOUBLE_EQ(tables[1].bank_tokens, 15);
  EXPECT_DOUBLE_EQ(tables[1].same_position_mass, 0.6);
}

// On real clips: every soft and hard result carries its diagnostics, over
// the bank the pair was built with, and the baselines none.
TEST_F(RenamedDataTest, SwapRowsCarryCopyingDiagnostics) {
  AddGestures();
  const std::vector<ClipEntry> clips = Clips();
  EvalOptions single;
  single.protocols = {Protocol::kInter};
  single.methods = {stylize::Method::kSoft, stylize::Method::kHard,
                    stylize::Method::kAdaIN};
  absl::StatusOr<EvalReport> report = RunEvaluation(model_, clips, single);
  ASSERT_TRUE(report.ok()) << report.status();
  const ProtocolReport& inter = report->protocols[0];
  for (const PairReport& p : inter.pairs) {
    SCOPED_TRACE(p.content + " x " + p.style);
    ASSERT_THAT(p.methods, SizeIs(3));
    EXPECT_GT(p.style_tokens, 0);
    for (const MethodPairScore& m : p.methods) {
      if (m.method == stylize::Method::kAdaIN) {
        EXPECT_FALSE(m.copying.has_value());
        continue;
      }
      ASSERT_TRUE(m.copying.has_value());
      EXPECT_EQ(m.copying->bank_tokens, p.style_tokens);
      EXPECT_GT(m.copying->content_tokens, 0);
      EXPECT_NEAR(m.copying->top_clip_share, 1.0, 1e-5);  // one clip
      EXPECT_GE(m.copying->effective_bank_size, 1.0 - 1e-5);
      EXPECT_LE(m.copying->effective_bank_size, p.style_tokens + 1e-3);
      if (m.method == stylize::Method::kHard) {
        EXPECT_NEAR(m.copying->effective_bank_size, 1.0, 1e-9);  // one-hot
      }
    }
  }
  ASSERT_THAT(inter.copying, SizeIs(2));
  EXPECT_EQ(inter.copying[0].method, stylize::Method::kSoft);
  EXPECT_EQ(inter.copying[1].method, stylize::Method::kHard);
  EXPECT_EQ(inter.copying[0].pairs, static_cast<int>(inter.pairs.size()));

  EvalOptions library = LibraryOptions();  // soft and AdaIN
  absl::StatusOr<EvalReport> loo = RunEvaluation(model_, clips, library);
  ASSERT_TRUE(loo.ok()) << loo.status();
  for (const LibraryPairReport& p : loo->library->pairs) {
    ASSERT_THAT(p.copying, SizeIs(1));
    EXPECT_EQ(p.copying[0].method, stylize::Method::kSoft);
    EXPECT_EQ(p.copying[0].diagnostics.bank_tokens, p.library_tokens);
  }
  ASSERT_THAT(loo->library->copying, SizeIs(1));
  EXPECT_EQ(loo->library->copying[0].pairs,
            static_cast<int>(loo->library->pairs.size()));

  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      stylize::BuildStyle(model_, *motion::ReadBvhFile(clips[0].path));
  ASSERT_TRUE(style.ok()) << style.status();
  absl::StatusOr<SwapDiagnostics> adain =
      DiagnoseCopying(model_, **style, *motion::ReadBvhFile(clips[0].path),
                      stylize::Method::kAdaIN);
  EXPECT_EQ(adain.status().code(), absl::StatusCode::kInvalidArgument);
}

// ---------------------------------------------------------- the CLI

class EvalCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("gestyle_eval_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  int Gestyle(const std::vector<std::string>& args, std::string* err) {
    std::string cmd = ShellQuote(GESTYLE_CLI);
    for (const std::string& a : args) absl::StrAppend(&cmd, " ", ShellQuote(a));
    absl::StrAppend(&cmd, " >", ShellQuote((dir_ / "out.txt").string()), " 2>",
                    ShellQuote((dir_ / "err.txt").string()));
    const int status = std::system(cmd.c_str());
    *err = ReadAll(dir_ / "err.txt");
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

  fs::path dir_;
};

TEST_F(EvalCliTest, EvalOnASmallManifestWritesTheTables) {
  const fs::path manifest = dir_ / "clips.csv";
  std::ofstream(manifest)
      << "path,content,style\n"
         "content/dataset-1_bye_normal_001.bvh,bye,normal\n"
         "styles/dataset-1_bye_happy_001.bvh,bye,happy\n"
         "styles/dataset-1_guide_tired_001.bvh,guide,tired\n";
  const fs::path json_path = dir_ / "eval.json", md = dir_ / "eval.md",
                 svg = dir_ / "eval.svg";
  std::string err;
  ASSERT_EQ(Gestyle({"eval",
                     "--random-init",
                     "1",
                     "--data",
                     testing::BundledDir().string(),
                     "--manifest",
                     manifest.string(),
                     "--protocol",
                     "both",
                     "--contents",
                     "bye,guide",
                     "--methods",
                     "soft,hard",
                     "--json",
                     json_path.string(),
                     "--markdown",
                     md.string(),
                     "--svg",
                     svg.string(),
                     "--quiet"},
                    &err),
            0)
      << err;
  const nlohmann::json j = nlohmann::json::parse(ReadAll(json_path));
  EXPECT_EQ(j["definition"], "reference");
  EXPECT_EQ(j["trim"], 60);
  EXPECT_EQ(j["model"]["source"], "random-init:1");
  EXPECT_EQ(j["data"]["clips"], 3);
  for (const char* protocol : {"intra", "inter"}) {
    SCOPED_TRACE(protocol);
    const nlohmann::json& p = j["protocols"][protocol];
    EXPECT_EQ(p["pairs"], 1);
    ASSERT_TRUE(p["methods"].contains("soft"));
    ASSERT_TRUE(p["methods"].contains("hard"));
    EXPECT_FALSE(p["methods"].contains("adain"));
    for (const char* error : {"content", "style"}) {
      const nlohmann::json& e = p["methods"]["soft"][error];
      for (const char* key :
           {"mean", "worst", "w25", "pairs", "pairs_w25", "errors"}) {
        EXPECT_TRUE(e.contains(key)) << error << "." << key;
      }
    }
    EXPECT_TRUE(p["methods"]["soft"]["content"]["mean"].is_number());
    EXPECT_TRUE(p["methods"]["soft"]["style"].contains("result_windows"));
    EXPECT_TRUE(p["table1"].contains("content"));
    EXPECT_TRUE(p["table1"].contains("style"));
    EXPECT_TRUE(p["methods"]["soft"].contains("reference"));
    ASSERT_EQ(p["pair_results"].size(), 1u);
    // Copying diagnostics: per method, and per pair with its bank size.
    EXPECT_EQ(p["copying"]["soft"]["pairs"], 1);
    EXPECT_TRUE(p["copying"]["hard"]["same_position_chance"].is_number());
    const nlohmann::json& pair = p["pair_results"][0];
    EXPECT_GT(pair["style_tokens"].get<int>(), 0);
    EXPECT_EQ(pair["methods"]["hard"]["copying"]["bank_tokens"],
              pair["style_tokens"]);
    EXPECT_EQ(pair["methods"]["hard"]["copying"]["effective_bank_size"], 1.0);
    // Motion quality per method and per pair.
    for (const char* key :
         {"rotation_step_p99_deg", "rotation_step_ratio", "foot_skate_cm_per_s",
          "contact_share_left", "contact_share_right", "penetration_cm",
          "penetration_max_cm"}) {
      EXPECT_TRUE(p["methods"]["soft"]["quality"].contains(key)) << key;
    }
    EXPECT_TRUE(
        pair["methods"]["soft"]["quality"]["penetration_cm"].is_number());
  }
  // bye_normal (111 frames at 30 fps) is 101 frames after the 60-frame
  // trims: no style window, so no style error (null, not a number).
  EXPECT_TRUE(
      j["protocols"]["intra"]["methods"]["soft"]["style"]["mean"].is_null());
  EXPECT_EQ(j["protocols"]["intra"]["table1"]["pairs"], 1);
  // Both protocols pooled, as Table 4 reports them.
  EXPECT_EQ(j["combined"]["pairs"], 2);
  EXPECT_TRUE(j["combined"]["methods"]["soft"]["content"]["mean"].is_number());
  EXPECT_EQ(j["protocols"]["intra"]["pair_results"][0]["reference"],
            "bye_happy_001");
  EXPECT_THAT(ReadAll(md),
              AllOf(HasSubstr("## intra-scenario transfer (1 pairs)"),
                    HasSubstr("Copying diagnostics (inter;"),
                    HasSubstr("| Method | rotation step p99 (deg) | pops"),
                    HasSubstr("| Hard swap (19) | 1 | ")));
  const std::string plot = ReadAll(svg);
  EXPECT_THAT(plot, StartsWith("<svg xmlns=\"http://www.w3.org/2000/svg\""));
  EXPECT_THAT(plot, HasSubstr("</svg>"));
}

TEST_F(EvalCliTest, MetricsPrintsTheSixFigures) {
  const std::string clip = testing::BundledClip("bye_happy_001").string();
  std::string err;
  ASSERT_EQ(Gestyle({"metrics", "--content", clip, "--style", clip, "--result",
                     clip, "--definition", "paper-text", "--json"},
                    &err),
            0)
      << err;
  const nlohmann::json j = nlohmann::json::parse(ReadAll(dir_ / "out.txt"));
  EXPECT_EQ(j["definition"], "paper-text");
  EXPECT_EQ(j["trim"], 0);
  for (const char* error : {"content", "style"}) {
    for (const char* key : {"mean", "worst", "w25", "count"}) {
      EXPECT_TRUE(j[error].contains(key)) << error << "." << key;
    }
  }
  EXPECT_EQ(j["content"]["mean"], 0.0);
  EXPECT_GT(j["style"]["result_windows"], 0);
  // The result is the content: no penetration, its own pops, the same
  // contact shares and skate.
  const nlohmann::json& q = j["quality"];
  EXPECT_EQ(q["result"]["penetration_cm"], 0.0);
  EXPECT_EQ(q["result"]["rotation_step_ratio"], 1.0);
  for (const char* key : {"contact_share_left", "contact_share_right",
                          "foot_skate_cm_per_s", "rotation_step_p99_deg"}) {
    EXPECT_EQ(q["result"][key], q["content"][key]) << key;
  }
  EXPECT_GE(q["result"]["contact_share_left"].get<double>(), 0.0);
  EXPECT_LE(q["result"]["contact_share_left"].get<double>(), 1.0);
}

// Every "mean X", "worst X" and "w25 X" of `text` with X "n/a" or a number
// and its unit (m, m/s); the count of figures checked in *figures.
void ExpectUnitsOnEveryFigure(const std::string& text, int* figures) {
  static const std::regex kFigure(
      R"((mean|worst|w25) (n/a|(-?[0-9.]+(e[-+][0-9]+)?) (\S+)))");
  *figures = 0;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), kFigure);
       it != std::sregex_iterator(); ++it) {
    ++*figures;
    const std::smatch& m = *it;
    if (m[2] == "n/a") continue;
    EXPECT_THAT(m[5].str(), ::testing::AnyOf("m", "m/s")) << m[0];
  }
}

// The demo's case: a result as long as its content, bye_normal (111 frames
// at 30 fps, 221 at 60), is too short for a style window after the
// reference trims of 60 frames.
TEST_F(EvalCliTest, MetricsOfAShortClipSayWhatLengthIsNeededAndStillScore) {
  const std::string content = testing::BundledClip("bye_normal_001").string();
  const std::string style = testing::BundledClip("bye_happy_001").string();
  std::string err;
  ASSERT_EQ(Gestyle({"metrics", "--content", content, "--style", style,
                     "--result", content},
                    &err),
            0)
      << err;
  const std::string out = ReadAll(dir_ / "out.txt");
  EXPECT_THAT(out, HasSubstr("trim 60 frames (1.00 s) at each end"));
  EXPECT_THAT(out, ::testing::ContainsRegex(
                       "content error +mean 0 m +worst 0 m +w25 0 m "));
  EXPECT_THAT(out, ::testing::ContainsRegex(
                       "style error +mean n/a +worst n/a +w25 n/a "));
  EXPECT_THAT(out, HasSubstr("no style error: the result and the style clip "
                             "each need at least 250 frames (4.17 s) at 60 "
                             "fps,\n    130 frames (2.17 s) for one style "
                             "window plus the trim of 60 frames at each end;"
                             "\n    the result has 221 frames (3.68 s), the "
                             "style clip 445 frames (7.42 s);\n    --trim 45 "
                             "or less gives one\n"));
  // ... and a style error at that trim, said to be one.
  EXPECT_THAT(out, ::testing::ContainsRegex(
                       "at --trim 45 mean [0-9.]+ m/s +worst [0-9.]+ m/s "
                       "+w25 n/a +\\(1 result windows against 4 style "
                       "windows; a smaller trim than the tables' 60"));
  int figures = 0;
  ExpectUnitsOnEveryFigure(out, &figures);
  EXPECT_EQ(figures, 9) << out;

  ASSERT_EQ(Gestyle({"metrics", "--content", content, "--style", style,
                     "--result", content, "--json"},
                    &err),
            0)
      << err;
  const nlohmann::json j = nlohmann::json::parse(ReadAll(dir_ / "out.txt"));
  EXPECT_EQ(j["units"]["content"], "m");
  EXPECT_EQ(j["units"]["style"], "m/s");
  EXPECT_EQ(j["units"]["trim"], "frames");
  EXPECT_TRUE(j["style"]["mean"].is_null());
  EXPECT_EQ(j["style"]["min_frames"], 130);
  EXPECT_EQ(j["style"]["largest_trim"], 45);
  EXPECT_EQ(j["style"]["at_largest_trim"]["trim"], 45);
  EXPECT_TRUE(j["style"]["at_largest_trim"]["mean"].is_number());
  EXPECT_EQ(j["style"]["at_largest_trim"]["result_windows"], 1);

  // A trim the user chose is kept: the reason, and no other trim's value.
  ASSERT_EQ(Gestyle({"metrics", "--content", content, "--style", style,
                     "--result", content, "--trim", "60"},
                    &err),
            0)
      << err;
  const std::string chosen = ReadAll(dir_ / "out.txt");
  EXPECT_THAT(chosen, HasSubstr("--trim 45 or less gives one"));
  EXPECT_THAT(chosen, ::testing::Not(HasSubstr("at --trim")));
}

TEST_F(EvalCliTest, MetricsPrintUnitsOfTheDefinition) {
  const std::string clip = testing::BundledClip("bye_happy_001").string();
  const std::string other = testing::BundledClip("bye_old_001").string();
  std::string err;
  ASSERT_EQ(Gestyle({"metrics", "--content", clip, "--style", other, "--result",
                     clip, "--definition", "paper-text"},
                    &err),
            0)
      << err;
  const std::string out = ReadAll(dir_ / "out.txt");
  EXPECT_THAT(out, ::testing::ContainsRegex(
                       "style error +mean [0-9.]+ m +worst [0-9.]+ m +w25 "));
  EXPECT_THAT(out, ::testing::Not(HasSubstr("no style error")));
  int figures = 0;
  ExpectUnitsOnEveryFigure(out, &figures);
  EXPECT_EQ(figures, 6) << out;
  ASSERT_EQ(Gestyle({"metrics", "--content", clip, "--style", other, "--result",
                     clip, "--definition", "paper-text", "--json"},
                    &err),
            0)
      << err;
  const nlohmann::json j = nlohmann::json::parse(ReadAll(dir_ / "out.txt"));
  EXPECT_EQ(j["units"]["style"], "m");
  EXPECT_TRUE(j["style"]["mean"].is_number());
  EXPECT_FALSE(j["style"].contains("at_largest_trim"));
}

TEST_F(EvalCliTest, MetricsJudgeTheStyleOfAResult) {
  const fs::path data = dir_ / "data";
  fs::create_directories(data);
  for (const auto& [bundled, name] :
       std::vector<std::pair<std::string, std::string>>{
           {"bye_happy_001", "wave_happy_001"},
           {"bye_old_001", "wave_old_001"},
           {"guide_normal_001", "point_normal_001"},
           {"guide_tired_001", "point_old_001"}}) {
    fs::copy_file(testing::BundledClip(bundled), data / ("x_" + name + ".bvh"));
  }
  const std::string result = (data / "x_wave_old_001.bvh").string();
  std::string err;
  // Judge only: point is left out, so wave's two takes are the classes.
  ASSERT_EQ(
      Gestyle({"metrics", "--result", result, "--data", data.string(),
               "--content-name", "point", "--target-style", "old", "--json"},
              &err),
      0)
      << err;
  nlohmann::json j = nlohmann::json::parse(ReadAll(dir_ / "out.txt"));
  EXPECT_FALSE(j.contains("content"));
  EXPECT_EQ(j["judge"]["content"], "point");
  EXPECT_EQ(j["judge"]["training_takes"], 2);
  EXPECT_EQ(j["judge"]["classes"], nlohmann::json({"happy", "old"}));
  EXPECT_EQ(j["judge"]["chance"], 0.5);
  for (const char* set : {"full", "dynamics"}) {
    SCOPED_TRACE(set);
    EXPECT_EQ(j["judge"][set]["predicted"], "old");
    EXPECT_EQ(j["judge"][set]["recognised"], true);
    EXPECT_GT(j["judge"][set]["scores"]["old"].get<double>(), 0.5);
  }
  ASSERT_EQ(Gestyle({"metrics", "--result", result, "--data", data.string(),
                     "--content-name", "point", "--target-style", "happy"},
                    &err),
            0)
      << err;
  const std::string text = ReadAll(dir_ / "out.txt");
  EXPECT_THAT(text, HasSubstr("fitted on 2 real takes of contents other "
                              "than 'point', 2 styles (chance 50 %)"));
  EXPECT_THAT(text, ::testing::ContainsRegex(
                        "full +predicted old \\(score [0-9.]+\\); target "
                        "happy not recognised"));
  EXPECT_THAT(text, HasSubstr("<- target"));

  // With the paper's errors: the content and target from the file names.
  ASSERT_EQ(
      Gestyle({"metrics", "--content",
               (data / "x_point_normal_001.bvh").string(), "--style", result,
               "--result", result, "--data", data.string(), "--json"},
              &err),
      0)
      << err;
  j = nlohmann::json::parse(ReadAll(dir_ / "out.txt"));
  EXPECT_TRUE(j["content"]["mean"].is_number());
  EXPECT_EQ(j["judge"]["content"], "point");
  EXPECT_EQ(j["judge"]["target_style"], "old");

  // Usage: the judge needs the content; its options need --data.
  EXPECT_EQ(
      Gestyle({"metrics", "--result", result, "--data", data.string()}, &err),
      2);
  EXPECT_THAT(err, HasSubstr("--content-name"));
  EXPECT_EQ(Gestyle({"metrics", "--content", result, "--style", result,
                     "--result", result, "--target-style", "old"},
                    &err),
            2);
  EXPECT_THAT(err, HasSubstr("give --data"));
  EXPECT_EQ(Gestyle({"metrics", "--result", result}, &err), 2);
  EXPECT_EQ(Gestyle({"metrics", "--content", result, "--result", result}, &err),
            2);
  // Held out, wave leaves one style: the judge cannot be fitted.
  EXPECT_EQ(Gestyle({"metrics", "--result", result, "--data", data.string(),
                     "--content-name", "wave"},
                    &err),
            1);
  EXPECT_THAT(err, HasSubstr("hold 1 style(s) [old]"));
}

TEST_F(EvalCliTest, BadManifestAndOptionsFail) {
  const fs::path manifest = dir_ / "bad.csv";
  std::ofstream(manifest) << "a.bvh,bye,normal\nb.bvh,bye\n";
  std::string err;
  EXPECT_EQ(Gestyle({"eval", "--random-init", "1", "--data", dir_.string(),
                     "--manifest", manifest.string(), "--protocol", "intra"},
                    &err),
            1);
  EXPECT_THAT(err, HasSubstr("bad.csv:2: expected 3 fields"));
  EXPECT_EQ(Gestyle({"eval", "--random-init", "1", "--data", dir_.string(),
                     "--protocol", "sideways"},
                    &err),
            2);
  EXPECT_THAT(err, HasSubstr("--protocol"));
  EXPECT_EQ(Gestyle({"metrics", "--content", "x.bvh", "--style", "y.bvh",
                     "--result", "z.bvh", "--definition", "paper"},
                    &err),
            2);
  EXPECT_THAT(err, HasSubstr("paper"));
}

}  // namespace
}  // namespace gestyle::eval
