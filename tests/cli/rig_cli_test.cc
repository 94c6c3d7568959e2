// `gestyle rig inspect` (issue 31), run as a user would: how a file's rig
// maps onto the model, what is skipped and why, units, up axis and
// confidence; an ambiguous rig's problems and a profile to edit.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "gestyle/motion/bvh.h"
#include "gestyle/motion/rig.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "testing/data.h"
#include "testing/files.h"
#include "testing/rig_families.h"

namespace gestyle {
namespace {

namespace fs = std::filesystem;
using ::gestyle::testing::ReadAll;
using ::gestyle::testing::ShellQuote;
using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

struct Result {
  int exit_code = -1;
  std::string out;
  std::string err;
};

class RigCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("gestyle_rig_cli_test_" + std::to_string(::getpid()) + "_" +
            info->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path Temp(const std::string& name) const { return dir_ / name; }

  Result Gestyle(const std::vector<std::string>& args) const {
    std::string cmd = ShellQuote(GESTYLE_CLI);
    for (const std::string& a : args) cmd.append(" ").append(ShellQuote(a));
    const fs::path out = Temp("stdout.txt"), err = Temp("stderr.txt");
    cmd.append(" >").append(ShellQuote(out.string()));
    cmd.append(" 2>").append(ShellQuote(err.string()));
    const int status = std::system(cmd.c_str());
    Result r;
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = ReadAll(out);
    r.err = ReadAll(err);
    return r;
  }

  // The bundled clip on `family`'s rig, written to a file.
  std::string FamilyFile(const testing::RigFamily& family) const {
    absl::StatusOr<motion::Motion> clip =
        motion::ReadBvhFile(testing::BundledClip("bye_normal_001").string());
    EXPECT_TRUE(clip.ok()) << clip.status();
    const std::string path = Temp(family.name + ".bvh").string();
    const absl::Status s = motion::WriteBvhFile(
        testing::MakeFamilyRig(*clip, family).motion, path);
    EXPECT_TRUE(s.ok()) << s;
    return path;
  }

 private:
  fs::path dir_;
};

TEST_F(RigCliTest, ShowsTheAutomaticMappingOfAClassicBiovisionFile) {
  const std::string file = FamilyFile(testing::FamilyNamed("biovision"));
  Result r = Gestyle({"rig", "inspect", file});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(
      r.out,
      AllOf(HasSubstr("rig         auto (detected: no built-in profile's "
                      "names fit; found by the hierarchy's shape"),
            HasSubstr("confidence  0.90\n"), HasSubstr("sides       names\n"),
            HasSubstr("units       cm (detected: the rest pose stands"),
            HasSubstr("up          y (detected: the rest pose's head is above "
                      "its hips along +Y)"),
            HasSubstr("Shoulder_L     -> LeftCollar               1.00  name"),
            HasSubstr("UpperArm_L     -> LeftShoulder             0.90  name "
                      "(collar or upper arm"),
            HasSubstr("Toes_L         -> (none)  the rig has no toe: the "
                      "model holds it at its reference pose"),
            HasSubstr("\"UpperLeg_L\": \"LeftHip\",\n")));

  r = Gestyle({"rig", "inspect", file, "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  const nlohmann::json& rig = j["rig"];
  EXPECT_TRUE(rig["matches"].get<bool>());
  EXPECT_EQ(rig["profile"], "auto");
  EXPECT_TRUE(rig["automatic"].get<bool>());
  EXPECT_NEAR(rig["confidence"].get<double>(), 0.9, 1e-9);
  EXPECT_EQ(rig["units"], "cm");
  EXPECT_EQ(rig["up"], "y");
  EXPECT_EQ(rig["mapping"][6]["model_joint"], "UpperArm_L");
  EXPECT_EQ(rig["mapping"][6]["rig_joint"], "LeftShoulder");
  EXPECT_TRUE(rig["mapping"][16]["rig_joint"].is_null());
  EXPECT_EQ(rig["profile_json"]["joints"]["Toes_L"], nlohmann::json::array());
  // The profile as printed binds the file's rig, as --rig takes it.
  const fs::path profile = Temp("profile.json");
  std::ofstream(profile) << rig["profile_json"].dump();
  r = Gestyle({"rig", "inspect", file, "--rig", profile.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("rig         my-rig (given)"));
}

TEST_F(RigCliTest, SaysWhatIsSkippedAndWhyInMetresAndZUp) {
  const std::string file = FamilyFile(testing::FamilyNamed("unreal"));
  Result r = Gestyle({"rig", "inspect", file});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(
      r.out,
      AllOf(HasSubstr("up          z (detected"),
            HasSubstr("Spine          -> spine_01"),
            HasSubstr("(folded: spine_02)"),
            HasSubstr("skipped     23 joints: 1 folded into a model joint "
                      "above them, 22 passed through"),
            HasSubstr("    root                         above the hips\n"),
            HasSubstr("    upperarm_twist_01_l          twist bone\n"),
            HasSubstr("    ik_foot_l                    helper (ik)\n"),
            HasSubstr("    index_01_l                   finger\n")));
  const std::string rigify = FamilyFile(testing::FamilyNamed("rigify"));
  r = Gestyle({"rig", "inspect", rigify, "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  EXPECT_EQ(j["rig"]["units"], "m");
  EXPECT_EQ(j["rig"]["units_source"], "detected");
  EXPECT_EQ(j["rig"]["up"], "z");
  bool found = false;
  for (const nlohmann::json& s : j["rig"]["skipped"]) {
    if (s["joint"] == "DEF-upper_arm.L.001") {
      found = true;
      EXPECT_TRUE(s["folded"].get<bool>());
      EXPECT_EQ(s["reason"], "folded into UpperArm_L");
    }
  }
  EXPECT_TRUE(found) << j.dump(2);
}

TEST_F(RigCliTest, AnAmbiguousRigIsNotMappedAndAProfileIsOffered) {
  const std::string file = FamilyFile(testing::Anonymized(
      testing::WithExtraArmJoints(testing::FamilyNamed("biovision"))));
  Result r = Gestyle({"rig", "inspect", file});
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_THAT(r.out,
              AllOf(HasSubstr("rig         not mapped"),
                    HasSubstr("the automatic mapping is not sure enough"),
                    HasSubstr("problems\n    UpperArm_L 'joint"),
                    HasSubstr("as likely"), HasSubstr("best guess"),
                    HasSubstr("pass it as --rig FILE.json"),
                    HasSubstr("\"name\": \"my-rig\"")));
  r = Gestyle({"rig", "inspect", file, "--json"});
  EXPECT_EQ(r.exit_code, 1);
  const nlohmann::json j = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  EXPECT_FALSE(j["rig"]["matches"].get<bool>());
  EXPECT_FALSE(j["rig"]["problems"].empty());
  EXPECT_EQ(j["rig"]["profile_json"]["name"], "my-rig");
  EXPECT_THAT(r.err, HasSubstr("automatic mapping is not sure enough"));

  // The other commands say so, and where to look.
  r = Gestyle({"convert", file, "-o", Temp("out.bvh").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("not mapped onto the model (gestyle rig "
                               "inspect says why"));
}

// An upper-body rig (issue 30 item 2): inspect says what becomes of the
// legs, and stylize adds them and says so, or leaves them out with
// --lower-body content.
TEST_F(RigCliTest, ALeglessRigIsInspectedAndStylizedWithItsLegsNamed) {
  const std::string file =
      FamilyFile(testing::WithoutLegs(testing::FamilyNamed("mixamo")));
  Result r = Gestyle({"rig", "inspect", file});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out,
              AllOf(HasSubstr("mixamo (detected: a built-in profile's names)"),
                    HasSubstr("UpperLeg_L     -> (none)  the rig has no legs: "
                              "with --lower-body estimated (the default) the "
                              "model's leg is added to the result as "
                              "mixamorig:LeftUpLeg")));
  const std::string style = testing::BundledClip("bye_happy_001").string();
  r = Gestyle({"stylize", "--random-init", "3", "--content", file, "--style",
               style, "-o", Temp("out.bvh").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("legs      none in the rig: the model's "
                               "estimated legs added under mixamorig:Hips: "
                               "mixamorig:LeftUpLeg, mixamorig:LeftLeg"));
  absl::StatusOr<motion::Motion> in = motion::ReadBvhFile(file);
  absl::StatusOr<motion::Motion> out =
      motion::ReadBvhFile(Temp("out.bvh").string());
  ASSERT_TRUE(in.ok() && out.ok());
  EXPECT_EQ(out->num_joints(), in->num_joints() + 8);
  r = Gestyle({"stylize", "--random-init", "3", "--content", file, "--style",
               style, "--lower-body", "content", "-o",
               Temp("own.bvh").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out,
              HasSubstr("legs      none in the rig, none in the result"));
  absl::StatusOr<motion::Motion> own =
      motion::ReadBvhFile(Temp("own.bvh").string());
  ASSERT_TRUE(own.ok());
  EXPECT_EQ(own->num_joints(), in->num_joints());
}

TEST_F(RigCliTest, TheRealMixamoFileAndUsage) {
  const fs::path real =
      fs::path(GESTYLE_DATA_DIR) / "foreign-rigs" / "mixamo_test_freebvh.bvh";
  if (fs::exists(real)) {
    const Result r = Gestyle({"rig", "inspect", real.string()});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_THAT(r.out,
                AllOf(HasSubstr("mixamo (detected: a built-in profile's "
                                "names)"),
                      HasSubstr("skipped     34 joints: 1 folded"),
                      HasSubstr("mixamorig:LeftEye            face (eye)")));
  }
  Result r = Gestyle({"rig"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("inspect"));
  r = Gestyle({"rig", "inspect"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("expected one BVH file"));
  r = Gestyle({"rig", "inspect", "--help"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_THAT(r.out, HasSubstr("gestyle rig inspect FILE.bvh"));
  r = Gestyle({"rig", "inspect", Temp("missing.bvh").string()});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.out, Not(HasSubstr("mapping")));
}

}  // namespace
}  // namespace gestyle
