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

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "testing/data.h"
#include "testing/files.h"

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

  // The motions the page embeds, without their BVH text.
  nlohmann::json Motions(const fs::path& page) const {
    const std::string html = ReadAll(page);
    const std::size_t begin = html.find(kOpen);
    EXPECT_NE(begin, std::string::npos) << html.substr(0, 200);
    if (begin == std::string::npos) return nullptr;
    const std::size_t from = begin + std::strlen(kOpen);
    nlohmann::json data = nlohmann::json::parse(
        html.substr(from, html.find("</script>", from) - from));
    for (nlohmann::json& m : data["motions"]) m.erase("bvh");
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

}  // namespace
}  // namespace gestyle
