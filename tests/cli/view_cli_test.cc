// `gestyle view` run as a user would, against a stand-in viewer bundle (a
// page holding only the motions marker), so the motions it embeds and what
// it prints are checked without Node.js or a browser
// (tests/viewer/viewer.test.mjs shows them in one).
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/rig.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "testing/data.h"
#include "testing/files.h"
#include "testing/rig_variants.h"

namespace gestyle {
namespace {

namespace fs = std::filesystem;
using ::gestyle::testing::ReadAll;
using ::gestyle::testing::ShellQuote;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr char kMarker[] = "<!--gestyle:motions-->";
constexpr char kOpen[] =
    "<script type=\"application/json\" id=\"gestyle-motions\">";

class ViewCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("gestyle_view_cli_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_ / "viewer");
    std::ofstream(dir_ / "viewer" / "gestyle-viewer.html")
        << "<html><body>" << kMarker << "</body></html>\n";
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Exit status; stdout in *out, stderr in *err.
  int View(std::vector<std::string> args, std::string* out, std::string* err) {
    args.insert(args.end(), {"--viewer-dir", (dir_ / "viewer").string()});
    std::string cmd = ShellQuote(GESTYLE_CLI) + " view";
    for (const std::string& a : args) cmd.append(" ").append(ShellQuote(a));
    cmd.append(" >").append(ShellQuote((dir_ / "out.txt").string()));
    cmd.append(" 2>").append(ShellQuote((dir_ / "err.txt").string()));
    const int status = std::system(cmd.c_str());
    *out = ReadAll(dir_ / "out.txt");
    *err = ReadAll(dir_ / "err.txt");
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

  // The motions the page embeds, without their BVH text unless `keep_bvh`.
  nlohmann::json Motions(const fs::path& page, bool keep_bvh = false) const {
    const std::string html = ReadAll(page);
    const std::size_t begin = html.find(kOpen);
    EXPECT_NE(begin, std::string::npos) << html.substr(0, 200);
    if (begin == std::string::npos) return nullptr;
    const std::size_t from = begin + std::strlen(kOpen);
    nlohmann::json data = nlohmann::json::parse(
        html.substr(from, html.find("</script>", from) - from));
    if (!keep_bvh) {
      for (nlohmann::json& m : data["motions"]) m.erase("bvh");
    }
    return data["motions"];
  }

  fs::path dir_;
};

std::string Clip(const std::string& name) {
  return testing::BundledClip(name).string();
}

TEST_F(ViewCliTest, StyleClipsAreShownAndEveryMotionHasItsRole) {
  const fs::path page = dir_ / "view.html", plot = dir_ / "plot.svg";
  std::string out, err;
  // As demo.sh calls it: content, one result per style clip, the clips.
  ASSERT_EQ(
      View({Clip("bye_normal_001"), Clip("bye_happy_001"), Clip("bye_old_001"),
            "--style", Clip("bye_happy_001"), "--style", Clip("bye_old_001"),
            "-o", page.string(), "--plot", plot.string()},
           &out, &err),
      0)
      << err;
  const nlohmann::json motions = Motions(page);
  ASSERT_EQ(motions.size(), 5u) << motions.dump();
  const auto field = [&](const char* key) {
    std::vector<std::string> v;
    for (const nlohmann::json& m : motions) {
      v.push_back(m.contains(key) ? m[key].get<std::string>() : "-");
    }
    return v;
  };
  EXPECT_THAT(field("role"),
              ElementsAre("content", "result", "result", "style", "style"));
  EXPECT_THAT(field("name"),
              ElementsAre("bye normal", "bye normal \u00d7 happy style",
                          "bye normal \u00d7 old style", "happy", "old"));
  EXPECT_THAT(field("style"), ElementsAre("-", "happy", "old", "-", "-"));
  EXPECT_EQ(motions[3]["file"], "dataset-1_bye_happy_001.bvh");
  EXPECT_THAT(out, HasSubstr("5 motions (content: bye normal, bye normal "
                             "\u00d7 happy style, bye normal \u00d7 old "
                             "style, style clip: happy, style clip: old)"));
  // The plot has a line per motion, the style clips named as such.
  const std::string svg = ReadAll(plot);
  EXPECT_THAT(svg, HasSubstr(">style clip: happy</text>"));
  EXPECT_THAT(svg, HasSubstr(">content: bye normal</text>"));
  std::size_t lines = 0;
  for (std::size_t at = svg.find("<polyline"); at != std::string::npos;
       at = svg.find("<polyline", at + 1)) {
    ++lines;
  }
  EXPECT_EQ(lines, 5u);
}

TEST_F(ViewCliTest, LabelsOverrideTheDerivedNamesButNotTheRoles) {
  const fs::path page = dir_ / "view.html";
  std::string out, err;
  // One --style for every result; empty labels keep their defaults.
  ASSERT_EQ(
      View({Clip("bye_normal_001"), Clip("bye_happy_001"), Clip("bye_old_001"),
            "--style", Clip("guide_tired_001"), "--labels", "plain,,mine",
            "--style-labels", "weary", "-o", page.string()},
           &out, &err),
      0)
      << err;
  const nlohmann::json motions = Motions(page);
  ASSERT_EQ(motions.size(), 4u);
  EXPECT_EQ(motions[0]["name"], "plain");
  EXPECT_EQ(motions[1]["name"], "plain \u00d7 weary style");
  EXPECT_EQ(motions[1]["style"], "weary");
  EXPECT_EQ(motions[2]["name"], "mine");
  EXPECT_EQ(motions[2]["role"], "result");
  EXPECT_EQ(motions[3]["name"], "weary");
  EXPECT_EQ(motions[3]["role"], "style");
}

TEST_F(ViewCliTest, WithoutStyleMotionsHaveNoRole) {
  const fs::path page = dir_ / "view.html";
  std::string out, err;
  ASSERT_EQ(
      View({Clip("bye_normal_001"), Clip("bye_happy_001"), "-o", page.string()},
           &out, &err),
      0)
      << err;
  const nlohmann::json motions = Motions(page);
  ASSERT_EQ(motions.size(), 2u);
  EXPECT_EQ(motions[0]["name"], "dataset-1_bye_normal_001");
  EXPECT_FALSE(motions[0].contains("role"));
  EXPECT_FALSE(motions[1].contains("role"));
}

TEST_F(ViewCliTest, StyleUsageErrors) {
  const fs::path page = dir_ / "view.html";
  std::string out, err;
  EXPECT_EQ(
      View({Clip("bye_normal_001"), Clip("bye_happy_001"), Clip("bye_old_001"),
            Clip("bye_old_001"), "--style", Clip("bye_happy_001"), "--style",
            Clip("bye_old_001"), "-o", page.string()},
           &out, &err),
      2);
  EXPECT_THAT(err, HasSubstr("3 stylized results for 2 --style clips"));
  EXPECT_EQ(
      View({"--style", Clip("bye_happy_001"), "-o", page.string()}, &out, &err),
      2);
  EXPECT_THAT(err, HasSubstr("expected the content BVH"));
  EXPECT_EQ(View({Clip("bye_normal_001"), "--style", Clip("bye_happy_001"),
                  "--style-labels", "a,b", "-o", page.string()},
                 &out, &err),
            2);
  EXPECT_THAT(err, HasSubstr("--style-labels has 2 labels for 1 --style"));
  EXPECT_FALSE(fs::exists(page));
}

// The coordinates of the plot's polyline, x and y of each point.
std::vector<double> PlotPoints(const std::string& svg) {
  std::vector<double> out;
  const std::string key = "points=\"";
  const size_t from = svg.find(key);
  if (from == std::string::npos) return out;
  const size_t begin = from + key.size();
  std::istringstream in(svg.substr(begin, svg.find('"', begin) - begin));
  std::string point;
  while (in >> point) {
    const size_t comma = point.find(',');
    out.push_back(std::stod(point.substr(0, comma)));
    out.push_back(std::stod(point.substr(comma + 1)));
  }
  return out;
}

// The viewer and the plot take every motion in centimetres and Y up: a
// clip in metres and Z up is turned into that world from its rig, so its
// joints stand where the motion's do in centimetres, Y up.
TEST_F(ViewCliTest, AMetresZUpRigIsShownInCentimetresYUp) {
  absl::StatusOr<motion::Motion> clip =
      motion::ReadBvhFile(Clip("bye_normal_001"));
  ASSERT_TRUE(clip.ok()) << clip.status();
  const testing::RigVariant mz = testing::MakeRigVariant(
      *clip, {.metres_z_up = true, .prefix = "mixamorig:"});
  const fs::path mz_file = dir_ / "mz.bvh";
  ASSERT_TRUE(motion::WriteBvhFile(mz.motion, mz_file.string()).ok());

  const fs::path page = dir_ / "view.html";
  std::string out, err;
  ASSERT_EQ(View({mz_file.string(), "-o", page.string()}, &out, &err), 0)
      << err;
  const nlohmann::json motions = Motions(page, /*keep_bvh=*/true);
  ASSERT_EQ(motions.size(), 1u);
  EXPECT_EQ(
      motions[0]["rig"],
      nlohmann::json({{"profile", "mixamo"}, {"units", "m"}, {"up", "z"}}));
  absl::StatusOr<motion::Motion> shown =
      motion::ParseBvh(motions[0]["bvh"].get<std::string>(), "page");
  ASSERT_TRUE(shown.ok()) << shown.status();
  const std::vector<Eigen::Vector3d> got = motion::GlobalPositions(*shown);
  const std::vector<Eigen::Vector3d> want =
      testing::PositionsInOriginalWorld(mz, mz.motion);
  ASSERT_EQ(got.size(), want.size());
  double worst = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    worst = std::max(worst, (got[i] - want[i]).norm());
  }
  EXPECT_LT(worst, 1e-3) << "cm";
  // The plot's distances are in metres either way: the clip's plot is that
  // of the page's motion, which is in centimetres.
  const fs::path shown_file = dir_ / "shown.bvh";
  ASSERT_TRUE(motion::WriteBvhFile(*shown, shown_file.string()).ok());
  const fs::path shown_plot = dir_ / "shown.svg", mz_plot = dir_ / "mz.svg";
  for (const auto& [file, plot] :
       {std::pair(shown_file, shown_plot), std::pair(mz_file, mz_plot)}) {
    ASSERT_EQ(View({file.string(), "--labels", "clip", "--plot", plot.string()},
                   &out, &err),
              0)
        << err;
  }
  const std::vector<double> want_points = PlotPoints(ReadAll(shown_plot));
  const std::vector<double> got_points = PlotPoints(ReadAll(mz_plot));
  ASSERT_EQ(got_points.size(), 2u * static_cast<size_t>(mz.motion.num_frames));
  ASSERT_EQ(got_points.size(), want_points.size());
  for (size_t i = 0; i < got_points.size(); ++i) {
    EXPECT_NEAR(got_points[i], want_points[i], 0.011) << i;
  }

  // A rig asked for must fit.
  EXPECT_EQ(View({mz_file.string(), "-o", page.string(), "--rig", "smpl"}, &out,
                 &err),
            1);
  EXPECT_THAT(err, HasSubstr(mz_file.string()));
}

// Per model joint, the name of the joint the page's "joints" maps it to
// in the page's own BVH text ("-" for -1), so that an index is checked
// against the joint list the viewer reads.
std::map<std::string, std::string> MappedNames(const nlohmann::json& entry) {
  std::map<std::string, std::string> out;
  absl::StatusOr<motion::Motion> shown =
      motion::ParseBvh(entry["bvh"].get<std::string>(), "page");
  EXPECT_TRUE(shown.ok()) << shown.status();
  if (!shown.ok()) return out;
  for (const auto& [model, index] : entry["joints"].items()) {
    const int j = index.get<int>();
    out[model] = j < 0 ? "-"
                 : j < shown->num_joints()
                     ? shown->skeleton.joint(j).name
                     : "out of range " + std::to_string(j);
  }
  return out;
}

// The page finds the hands, arms and hips of any rig by the rig's mapping:
// each entry carries, per model joint, the index of the BVH joint playing
// it; a motion whose rig cannot be described has none (the page then goes
// by joint names).
TEST_F(ViewCliTest, EveryDescribedRigCarriesItsModelJoints) {
  absl::StatusOr<motion::Motion> clip =
      motion::ReadBvhFile(Clip("bye_normal_001"));
  ASSERT_TRUE(clip.ok()) << clip.status();
  const testing::RigVariant mixamo =
      testing::MakeRigVariant(*clip, {.prefix = "mixamorig:"});
  const fs::path mixamo_file = dir_ / "mixamo.bvh";
  ASSERT_TRUE(motion::WriteBvhFile(mixamo.motion, mixamo_file.string()).ok());
  // Not a humanoid: two joints.
  const fs::path stick = dir_ / "stick.bvh";
  std::ofstream(stick) << "HIERARCHY\nROOT base\n{\n  OFFSET 0 0 0\n"
                       << "  CHANNELS 6 Xposition Yposition Zposition "
                       << "Zrotation Xrotation Yrotation\n  JOINT tip\n  {\n"
                       << "    OFFSET 0 10 0\n    CHANNELS 3 Zrotation "
                       << "Xrotation Yrotation\n    End Site\n    {\n"
                       << "      OFFSET 0 5 0\n    }\n  }\n}\nMOTION\n"
                       << "Frames: 2\nFrame Time: 0.0333333\n"
                       << "0 0 0 0 0 0 0 0 0\n0 0 0 0 0 0 10 0 0\n";

  const fs::path page = dir_ / "view.html";
  std::string out, err;
  ASSERT_EQ(View({Clip("bye_normal_001"), mixamo_file.string(), stick.string(),
                  "-o", page.string()},
                 &out, &err),
            0)
      << err;
  const nlohmann::json motions = Motions(page, /*keep_bvh=*/true);
  ASSERT_EQ(motions.size(), 3u);
  const std::array<std::string_view, motion::kModelJoints> names =
      motion::ModelJointNames();

  // The model's own rig: every model joint is the joint of its name, below
  // the floor root joint_Root.
  ASSERT_TRUE(motions[0].contains("joints")) << motions[0]["rig"];
  EXPECT_EQ(motions[0]["joints"].size(), 21u);
  EXPECT_EQ(motions[0]["joints"]["Hips"], 1);
  EXPECT_EQ(motions[0]["joints"]["Hand_L"], 9);
  EXPECT_EQ(motions[0]["joints"]["Hand_R"], 13);
  const std::map<std::string, std::string> bandai = MappedNames(motions[0]);
  for (std::string_view name : names) {
    EXPECT_EQ(bandai.at(std::string(name)), name);
  }

  // A Mixamo rig: the Hips at the root, a Spine1 and fingers in between.
  EXPECT_EQ(motions[1]["rig"]["profile"], "mixamo");
  ASSERT_TRUE(motions[1].contains("joints"));
  const motion::Skeleton& rig = mixamo.motion.skeleton;
  EXPECT_EQ(motions[1]["joints"]["Hips"], 0);
  EXPECT_EQ(motions[1]["joints"]["Hand_L"],
            rig.Find("mixamorig:LeftHand").value_or(-2));
  EXPECT_EQ(motions[1]["joints"]["Hand_R"],
            rig.Find("mixamorig:RightHand").value_or(-2));
  const std::map<std::string, std::string> mixamo_names =
      MappedNames(motions[1]);
  EXPECT_EQ(mixamo_names.size(), 21u);
  for (const auto& [model, name] : testing::MixamoNames()) {
    EXPECT_EQ(mixamo_names.at(model), "mixamorig:" + name) << model;
  }

  // No rig, no mapping.
  EXPECT_FALSE(motions[2].contains("rig"));
  EXPECT_FALSE(motions[2].contains("joints"));

  // Poser's hand names through a custom profile (--rig FILE.json) without
  // toes: the hands are the renamed joints, the toes -1.
  std::vector<motion::Joint> joints = clip->skeleton.joints();
  for (motion::Joint& j : joints) {
    if (j.name == "Hand_L") j.name = "lHand";
    if (j.name == "Hand_R") j.name = "rHand";
  }
  motion::Motion poser = *clip;
  poser.skeleton = motion::Skeleton(std::move(joints));
  const fs::path poser_file = dir_ / "poser_hands.bvh";
  ASSERT_TRUE(motion::WriteBvhFile(poser, poser_file.string()).ok());
  nlohmann::json profile = {{"name", "poser-hands"},
                            {"joints", nlohmann::json::object()}};
  for (std::string_view name : names) {
    if (name.starts_with("Toes")) continue;
    profile["joints"][std::string(name)] = std::string(name);
  }
  profile["joints"]["Hand_L"] = "lHand";
  profile["joints"]["Hand_R"] = "rHand";
  const fs::path profile_file = dir_ / "poser_hands.json";
  std::ofstream(profile_file) << profile.dump(2);
  ASSERT_EQ(View({poser_file.string(), "--rig", profile_file.string(), "-o",
                  page.string()},
                 &out, &err),
            0)
      << err;
  const nlohmann::json custom = Motions(page, /*keep_bvh=*/true);
  ASSERT_EQ(custom.size(), 1u);
  EXPECT_EQ(custom[0]["rig"]["profile"], "poser-hands");
  ASSERT_TRUE(custom[0].contains("joints"));
  EXPECT_EQ(custom[0]["joints"]["Hips"], 1);
  EXPECT_EQ(custom[0]["joints"]["Hand_L"], 9);
  EXPECT_EQ(custom[0]["joints"]["Hand_R"], 13);
  EXPECT_EQ(custom[0]["joints"]["Toes_L"], -1);
  EXPECT_EQ(custom[0]["joints"]["Toes_R"], -1);
  const std::map<std::string, std::string> custom_names =
      MappedNames(custom[0]);
  EXPECT_EQ(custom_names.at("Hand_L"), "lHand");
  EXPECT_EQ(custom_names.at("Hand_R"), "rHand");
  EXPECT_EQ(custom_names.at("Head"), "Head");
  EXPECT_EQ(custom_names.at("Toes_L"), "-");
}

}  // namespace
}  // namespace gestyle
