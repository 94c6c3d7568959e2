// `gestyle view` run as a user would, against a stand-in viewer bundle (a
// page holding only the motions marker), so the motions it embeds and what
// it prints are checked without Node.js or a browser
// (tests/viewer/viewer.test.mjs shows them in one).
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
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

}  // namespace
}  // namespace gestyle
