// Runs the built `gestyle` tool (GESTYLE_CLI) as a user would and checks
// its exit status, its output files and what it prints.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gestyle/model/config.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/rig.h"
#include "gestyle/stylize/transfer.h"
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
using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::MatchesRegex;
using ::testing::Not;

struct Result {
  int exit_code = -1;
  std::string out;
  std::string err;
};

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ =
        fs::temp_directory_path() /
        ("gestyle_cli_test_" + std::to_string(::getpid()) + "_" + info->name());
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

  static std::string Clip(const std::string& name) {
    return testing::BundledClip(name).string();
  }

  // A bundled clip re-expressed on a Mixamo rig (testing/rig_variants.h),
  // written to `file`; the variant in `*variant` if given.
  std::string RigVariantFile(const std::string& file,
                             const testing::RigVariantOptions& options,
                             testing::RigVariant* variant = nullptr) const {
    absl::StatusOr<motion::Motion> clip =
        motion::ReadBvhFile(Clip("bye_normal_001"));
    EXPECT_TRUE(clip.ok()) << clip.status();
    const std::string path = Temp(file).string();
    testing::RigVariant made = testing::MakeRigVariant(*clip, options);
    const absl::Status s = motion::WriteBvhFile(made.motion, path);
    EXPECT_TRUE(s.ok()) << s;
    if (variant != nullptr) *variant = std::move(made);
    return path;
  }

 private:
  fs::path dir_;
};

TEST_F(CliTest, StylizeWritesAParsableClip) {
  const std::string out = Temp("out.bvh").string();
  const Result r = Gestyle({"stylize", "--random-init", "3", "--content",
                            Clip("bye_normal_001"), "--style",
                            Clip("bye_happy_001"), "-o", out});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, AllOf(HasSubstr("111 frames"), HasSubstr("us/pose"),
                           HasSubstr("soft")));
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(out);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_frames, 111);
  EXPECT_NEAR(m->fps, 30.0, 1e-3);
}

TEST_F(CliTest, StylizeTakesMethodLookaheadAndAModelFile) {
  const fs::path model_path = Temp("model.safetensors");
  ASSERT_TRUE(model::Model::RandomInit(3).Save(model_path.string()).ok());
  const std::string out = Temp("out.bvh").string();
  const Result r =
      Gestyle({"stylize", "--model", model_path.string(), "--content",
               Clip("guide_normal_001"), "--style", Clip("guide_tired_001"),
               "--out", out, "--method", "adain", "--lookahead", "4"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, AllOf(HasSubstr("adain"), HasSubstr("lookahead 4")));
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(out);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_frames, 86);
}

TEST_F(CliTest, StylizeNamesABadInputFile) {
  const std::string missing = Temp("no_such_clip.bvh").string();
  const std::string out = Temp("out.bvh").string();
  Result r = Gestyle({"stylize", "--random-init", "3", "--content", missing,
                      "--style", Clip("bye_happy_001"), "-o", out});
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.err, HasSubstr(missing));
  EXPECT_FALSE(fs::exists(out));

  // A style clip too short for one token.
  const fs::path short_clip = Temp("short.bvh");
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(Clip("bye_old_001"));
  ASSERT_TRUE(m.ok());
  m->num_frames = 3;
  m->rotations.resize(3 * m->num_joints());
  m->translations.resize(3 * m->num_joints());
  ASSERT_TRUE(motion::WriteBvhFile(*m, short_clip.string()).ok());
  r = Gestyle({"stylize", "--random-init", "3", "--content",
               Clip("bye_normal_001"), "--style", short_clip.string(), "-o",
               out});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err,
              AllOf(HasSubstr(short_clip.string()), HasSubstr("at least 16")));
}

TEST_F(CliTest, StylizeUsageErrors) {
  const std::string out = Temp("out.bvh").string();
  const std::vector<std::vector<std::string>> bad = {
      // (no model is fine: the shipped one; tests/common/command_line_test)
      {"stylize", "--random-init", "3", "--content", Clip("bye_normal_001"),
       "--content", Clip("bye_old_001"), "--style", Clip("bye_happy_001"), "-o",
       out},  // one content only
      {"stylize", "--random-init", "3", "--content", Clip("bye_normal_001"),
       "--stlye", Clip("bye_happy_001"), "-o", out},  // typo
      {"stylize", "--random-init", "3", "--model", "m.safetensors", "--content",
       Clip("bye_normal_001"), "--style", Clip("bye_happy_001"), "-o", out},
      {"stylize", "--random-init", "3", "--content", Clip("bye_normal_001"),
       "--style", Clip("bye_happy_001"), "-o", out, "--method", "fancy"},
      {"stylize", "--random-init", "3", "--content", Clip("bye_normal_001"),
       "--style", Clip("bye_happy_001"), "-o", out, "--lookahead", "21"},
      {"stylize", "--random-init", "x", "--content", Clip("bye_normal_001"),
       "--style", Clip("bye_happy_001"), "-o", out},
      {"stylize", "--random-init", "3", "--content", Clip("bye_normal_001"),
       "-o", out},
  };
  for (const auto& args : bad) {
    const Result r = Gestyle(args);
    EXPECT_EQ(r.exit_code, 2) << args[3] << ": " << r.err;
    EXPECT_THAT(r.err, HasSubstr("usage: gestyle stylize"));
  }
  EXPECT_FALSE(fs::exists(out));
}

// `--content-dir IN --out-dir OUT`: every .bvh in IN, sorted, to
// OUT/<name>.bvh; a bad file is reported (stderr and manifest) and the
// others still run; a clip shorter than a token passes; exit 1 when any
// failed.
TEST_F(CliTest, BatchStylizesADirectoryAndWritesAManifest) {
  const fs::path in = Temp("in"), out = Temp("out");
  fs::create_directories(in);
  fs::copy_file(Clip("bye_normal_001"), in / "b_bye.bvh");
  fs::copy_file(Clip("guide_normal_001"), in / "a_guide.bvh");
  {
    std::ofstream bad(in / "c_broken.bvh");
    bad << "HIERARCHY\nROOT Hips\n{\n";
  }
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(Clip("bye_old_001"));
  ASSERT_TRUE(m.ok()) << m.status();
  m->num_frames = 3;  // shorter than one token: padded inside
  m->rotations.resize(3 * m->num_joints());
  m->translations.resize(3 * m->num_joints());
  ASSERT_TRUE(motion::WriteBvhFile(*m, (in / "d_short.bvh").string()).ok());
  {
    std::ofstream ignored(in / "notes.txt");
    ignored << "not a clip\n";
  }

  const Result r =
      Gestyle({"stylize", "--random-init", "3", "--content-dir", in.string(),
               "--out-dir", out.string(), "--style", Clip("bye_happy_001")});
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_THAT(r.err, HasSubstr((in / "c_broken.bvh").string()));
  EXPECT_THAT(r.err, HasSubstr("1 of 4 files failed"));
  EXPECT_THAT(r.err, Not(HasSubstr("elapsed")));  // no bar off a terminal
  EXPECT_THAT(r.out, HasSubstr("wrote 3 of 4 files"));
  for (const char* name : {"a_guide", "b_bye", "d_short"}) {
    absl::StatusOr<motion::Motion> input =
        motion::ReadBvhFile((in / (std::string(name) + ".bvh")).string());
    absl::StatusOr<motion::Motion> output =
        motion::ReadBvhFile((out / (std::string(name) + ".bvh")).string());
    ASSERT_TRUE(input.ok() && output.ok()) << name;
    EXPECT_EQ(output->num_frames, input->num_frames) << name;
  }
  EXPECT_FALSE(fs::exists(out / "c_broken.bvh"));

  std::ifstream manifest_file(out / "manifest.json");
  const nlohmann::json manifest = nlohmann::json::parse(manifest_file);
  EXPECT_EQ(manifest.at("content_dir"), in.string());
  EXPECT_EQ(manifest.at("succeeded"), 3);
  EXPECT_EQ(manifest.at("failed"), 1);
  EXPECT_EQ(manifest.at("style").at("clips"),
            nlohmann::json::array({Clip("bye_happy_001")}));
  EXPECT_EQ(manifest.at("options").at("method"), "soft");
  EXPECT_EQ(manifest.at("options").at("lookahead_tokens"),
            stylize::kDefaultLookahead);
  EXPECT_EQ(manifest.at("model").at("source"), "random-init:3");
  const nlohmann::json& files = manifest.at("files");
  ASSERT_EQ(files.size(), 4u);
  const std::vector<std::string> order = {"a_guide", "b_bye", "c_broken",
                                          "d_short"};
  for (size_t k = 0; k < order.size(); ++k) {
    const nlohmann::json& f = files[k];
    EXPECT_EQ(f.at("input"), (in / (order[k] + ".bvh")).string());
    if (order[k] == "c_broken") {
      EXPECT_EQ(f.at("status"), "failed");
      EXPECT_TRUE(f.at("output").is_null());
      EXPECT_FALSE(f.at("error").get<std::string>().empty());
    } else {
      EXPECT_EQ(f.at("status"), "ok") << f.at("error");
      EXPECT_EQ(f.at("output"), (out / (order[k] + ".bvh")).string());
      EXPECT_TRUE(f.at("error").is_null());
    }
  }
  EXPECT_EQ(files[3].at("frames"), 3);

  // All good: exit 0. --progress draws plain lines on stderr.
  fs::remove(in / "c_broken.bvh");
  const Result good = Gestyle({"stylize", "--random-init", "3", "--content-dir",
                               in.string(), "--out-dir", out.string(),
                               "--style", Clip("bye_happy_001"), "--progress"});
  EXPECT_EQ(good.exit_code, 0) << good.err;
  EXPECT_THAT(good.err, HasSubstr("stylize 3/3 files 100%"));

  // Usage: both modes at once, a half of batch mode, OUT = IN.
  for (const std::vector<std::string>& args :
       std::vector<std::vector<std::string>>{
           {"--content-dir", in.string(), "--out-dir", out.string(),
            "--content", Clip("bye_normal_001")},
           {"--content-dir", in.string()},
           {"--content-dir", in.string(), "--out-dir", in.string()},
           {"--content-dir", in.string(), "--out-dir", out.string(),
            "--progress", "--quiet"}}) {
    std::vector<std::string> full = {"stylize", "--random-init", "3", "--style",
                                     Clip("bye_happy_001")};
    full.insert(full.end(), args.begin(), args.end());
    const Result u = Gestyle(full);
    EXPECT_EQ(u.exit_code, 2) << u.err;
    EXPECT_THAT(u.err, HasSubstr("usage: gestyle stylize"));
  }
}

// The bank's token count from the "style  N clips, T tokens" line.
int StyleTokens(const std::string& out) {
  const size_t at = out.find(" tokens, built");
  if (at == std::string::npos) return -1;
  const size_t start = out.rfind(' ', at - 1) + 1;
  return std::stoi(out.substr(start, at - start));
}

TEST_F(CliTest, RepeatedStyleBuildsOneLibraryWhateverTheOrder) {
  const std::string happy = Clip("bye_happy_001"), old = Clip("bye_old_001");
  const auto run = [&](const std::vector<std::string>& styles,
                       const std::string& out) {
    std::vector<std::string> args = {"stylize",   "--random-init",        "3",
                                     "--content", Clip("bye_normal_001"), "-o",
                                     out};
    for (const std::string& s : styles) {
      args.push_back("--style");
      args.push_back(s);
    }
    return Gestyle(args);
  };
  const Result a = run({happy}, Temp("a.bvh").string());
  const Result b = run({old}, Temp("b.bvh").string());
  const Result ab = run({happy, old}, Temp("ab.bvh").string());
  const Result ba = run({old, happy}, Temp("ba.bvh").string());
  for (const Result* r : {&a, &b, &ab, &ba}) {
    ASSERT_EQ(r->exit_code, 0) << r->err;
  }
  EXPECT_THAT(a.out, HasSubstr("1 clip,"));
  EXPECT_THAT(ab.out, HasSubstr("2 clips,"));
  // The bank is the union of each clip's own tokens.
  EXPECT_GT(StyleTokens(a.out), 0);
  EXPECT_GT(StyleTokens(b.out), 0);
  EXPECT_EQ(StyleTokens(ab.out), StyleTokens(a.out) + StyleTokens(b.out));
  // The swap attends over both clips, so the result is neither clip's alone,
  // and the clips' order on the command line does not matter.
  const std::string out_ab = ReadAll(Temp("ab.bvh"));
  EXPECT_NE(out_ab, ReadAll(Temp("a.bvh")));
  EXPECT_NE(out_ab, ReadAll(Temp("b.bvh")));
  EXPECT_EQ(out_ab, ReadAll(Temp("ba.bvh")));
}

TEST_F(CliTest, StyleDirAddsItsBvhFilesAndRefusesAnEmptyDirectory) {
  const fs::path dir = Temp("styles");
  fs::create_directories(dir);
  fs::copy_file(Clip("bye_happy_001"), dir / "b.bvh");
  fs::copy_file(Clip("guide_tired_001"), dir / "a.BVH");
  std::ofstream(dir / "notes.txt") << "not a clip";
  const Result from_dir = Gestyle(
      {"stylize", "--random-init", "3", "--content", Clip("bye_normal_001"),
       "--style-dir", dir.string(), "-o", Temp("dir.bvh").string()});
  ASSERT_EQ(from_dir.exit_code, 0) << from_dir.err;
  EXPECT_THAT(from_dir.out, HasSubstr("2 clips,"));
  const Result listed = Gestyle(
      {"stylize", "--random-init", "3", "--content", Clip("bye_normal_001"),
       "--style", Clip("bye_happy_001"), "--style", Clip("guide_tired_001"),
       "-o", Temp("listed.bvh").string()});
  ASSERT_EQ(listed.exit_code, 0) << listed.err;
  EXPECT_EQ(ReadAll(Temp("dir.bvh")), ReadAll(Temp("listed.bvh")));

  // --style and --style-dir together make one library.
  const Result both =
      Gestyle({"stylize", "--random-init", "3", "--content",
               Clip("bye_normal_001"), "--style", Clip("bye_old_001"),
               "--style-dir", dir.string(), "-o", Temp("both.bvh").string()});
  ASSERT_EQ(both.exit_code, 0) << both.err;
  EXPECT_THAT(both.out, HasSubstr("3 clips,"));

  const fs::path empty = Temp("empty");
  fs::create_directories(empty);
  std::ofstream(empty / "readme.txt") << "no clips here";
  const std::string out = Temp("none.bvh").string();
  for (const fs::path& bad : {empty, Temp("missing")}) {
    const Result r = Gestyle({"stylize", "--random-init", "3", "--content",
                              Clip("bye_normal_001"), "--style-dir",
                              bad.string(), "-o", out});
    EXPECT_EQ(r.exit_code, 1) << bad;
    EXPECT_THAT(r.err,
                AllOf(HasSubstr("--style-dir"), HasSubstr(bad.string())));
  }
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(CliTest, LibraryErrorNamesTheBadClipsFile) {
  const fs::path short_clip = Temp("short.bvh");
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(Clip("bye_old_001"));
  ASSERT_TRUE(m.ok());
  m->num_frames = 3;
  m->rotations.resize(3 * m->num_joints());
  m->translations.resize(3 * m->num_joints());
  ASSERT_TRUE(motion::WriteBvhFile(*m, short_clip.string()).ok());
  const Result r =
      Gestyle({"stylize", "--random-init", "3", "--content",
               Clip("bye_normal_001"), "--style", Clip("bye_happy_001"),
               "--style", short_clip.string(), "-o", Temp("out.bvh").string()});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err,
              AllOf(HasSubstr(short_clip.string()), HasSubstr("at least 16"),
                    Not(HasSubstr(Clip("bye_happy_001")))));
}

TEST_F(CliTest, StrengthBlendsTowardsTheContentAndIsChecked) {
  const auto run = [&](const std::string& style, const std::string& strength,
                       const std::string& out) {
    return Gestyle({"stylize", "--random-init", "3", "--content",
                    Clip("bye_normal_001"), "--style", Clip(style),
                    "--strength", strength, "-o", Temp(out).string()});
  };
  const Result zero_happy = run("bye_happy_001", "0", "zh.bvh");
  const Result zero_old = run("bye_old_001", "0", "zo.bvh");
  const Result one_happy = run("bye_happy_001", "1", "oh.bvh");
  const Result one_old = run("bye_old_001", "1", "oo.bvh");
  for (const Result* r : {&zero_happy, &zero_old, &one_happy, &one_old}) {
    ASSERT_EQ(r->exit_code, 0) << r->err;
  }
  EXPECT_THAT(zero_happy.out, HasSubstr("strength 0"));
  EXPECT_THAT(one_happy.out, HasSubstr("strength 1"));
  // Strength 0 is the content's own latent: the style makes no difference.
  EXPECT_EQ(ReadAll(Temp("zh.bvh")), ReadAll(Temp("zo.bvh")));
  EXPECT_NE(ReadAll(Temp("oh.bvh")), ReadAll(Temp("oo.bvh")));
  EXPECT_NE(ReadAll(Temp("zh.bvh")), ReadAll(Temp("oh.bvh")));

  // The default is the service's default strength.
  const Result by_default = Gestyle(
      {"stylize", "--random-init", "3", "--content", Clip("bye_normal_001"),
       "--style", Clip("bye_happy_001"), "-o", Temp("default.bvh").string()});
  ASSERT_EQ(by_default.exit_code, 0) << by_default.err;
  const Result same =
      run("bye_happy_001", absl::StrCat(stylize::kDefaultStrength), "same.bvh");
  ASSERT_EQ(same.exit_code, 0) << same.err;
  EXPECT_EQ(ReadAll(Temp("default.bvh")), ReadAll(Temp("same.bvh")));

  for (const std::string bad : {"1.5", "-0.1", "nan", "inf", "strong"}) {
    const Result r = run("bye_happy_001", bad, "bad.bvh");
    EXPECT_EQ(r.exit_code, 2) << bad << ": " << r.err;
    EXPECT_THAT(r.err, AllOf(HasSubstr("--strength"),
                             HasSubstr("usage: gestyle stylize")))
        << bad;
  }
  EXPECT_FALSE(fs::exists(Temp("bad.bvh")));
}

TEST_F(CliTest, ModelInfoJsonReportsTheParameterCounts) {
  const Result r = Gestyle({"model-info", "--random-init", "3", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  EXPECT_EQ(j["parameters"]["total"].get<int64_t>(), 73983);
  EXPECT_EQ(j["parameters"]["autoencoder"].get<int64_t>(), 23743);
  EXPECT_EQ(j["parameters"]["transformer_encoder"].get<int64_t>(), 25152);
  EXPECT_EQ(j["parameters"]["transformer_decoder"].get<int64_t>(), 25088);
  EXPECT_EQ(j["fps"].get<int>(), model::kModelFps);
  EXPECT_EQ(j["omega"].get<int>(), model::kOmega);
  EXPECT_EQ(j["id"].get<std::string>(), model::Model::RandomInit(3).id());
  EXPECT_EQ(j["joints"]["upper"].size(), 13u);
  EXPECT_EQ(j["joints"]["lower"].size(), 8u);
  EXPECT_EQ(j["metadata"]["format"].get<std::string>(), "gestyle-model");

  // The tensors' element counts add up to the model (plus the reference
  // quaternions).
  int64_t total = 0;
  for (const auto& t : j["tensors"]) {
    int64_t n = 1;
    for (const auto& d : t["shape"]) n *= d.get<int64_t>();
    if (t["name"].get<std::string>().rfind("reference.", 0) != 0) total += n;
  }
  EXPECT_EQ(total, 73983);
}

TEST_F(CliTest, ModelInfoTextAndModelFile) {
  const fs::path model_path = Temp("model.safetensors");
  const model::Model m = model::Model::RandomInit(5);
  ASSERT_TRUE(m.Save(model_path.string()).ok());
  absl::StatusOr<model::Model> loaded = model::Model::Load(model_path.string());
  ASSERT_TRUE(loaded.ok());
  const Result r = Gestyle({"model-info", "--model", model_path.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, AllOf(HasSubstr(loaded->id()), HasSubstr("73983"),
                           HasSubstr("te.attn.q.weight"), HasSubstr("Hips")));

  const Result missing =
      Gestyle({"model-info", "--model", Temp("nope.safetensors").string()});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_THAT(missing.err, HasSubstr("nope.safetensors"));
}

TEST_F(CliTest, InspectJsonDescribesABundledClip) {
  const Result r = Gestyle({"inspect", Clip("bye_normal_001"), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  EXPECT_EQ(j["joints"].size(), 22u);
  EXPECT_EQ(j["frames"].get<int>(), 111);
  EXPECT_NEAR(j["fps"].get<double>(), 30.0, 1e-3);
  EXPECT_TRUE(j["model_profile"]["matches"].get<bool>());
  EXPECT_EQ(j["joints"][0]["name"].get<std::string>(), "joint_Root");
  EXPECT_EQ(j["joints"][1]["name"].get<std::string>(), "Hips");
}

// The model's own rig: nothing folded, joint_Root (above the Hips) passed
// through, units and axes the model's.
TEST_F(CliTest, InspectJsonShowsTheModelsOwnRig) {
  const Result r = Gestyle({"inspect", Clip("bye_normal_001"), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  const nlohmann::json& rig = j["rig"];
  EXPECT_TRUE(rig["matches"].get<bool>());
  EXPECT_EQ(rig["profile"], "bandai-namco-1");
  EXPECT_EQ(rig["profile_source"], "detected");
  EXPECT_TRUE(rig["is_model_rig"].get<bool>());
  EXPECT_EQ(rig["units"], "cm");
  EXPECT_EQ(rig["up"], "y");
  ASSERT_EQ(rig["mapping"].size(), 21u);
  EXPECT_EQ(rig["mapping"][0]["model_joint"], "Hips");
  EXPECT_EQ(rig["mapping"][0]["rig_joint"], "Hips");
  EXPECT_EQ(rig["passed_through"], nlohmann::json::array({"joint_Root"}));
}

TEST_F(CliTest, InspectShowsAForeignRigsProfileMappingUnitsAndUp) {
  testing::RigVariant variant;
  const std::string cm =
      RigVariantFile("mixamo_cm.bvh", {.prefix = "mixamorig:"}, &variant);
  const std::string passed = absl::StrCat(variant.fingers.size());
  Result r = Gestyle({"inspect", cm});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out,
              AllOf(HasSubstr("rig       mixamo (detected), cm (detected), "
                              "y up (detected)"),
                    HasSubstr("retargeted onto the model's skeleton"),
                    HasSubstr("Spine          -> mixamorig:Spine  "
                              "(folded: mixamorig:Spine1)"),
                    HasSubstr("Chest          -> mixamorig:Spine2\n"),
                    HasSubstr("(1 folded, " + passed + " passed through)")));

  r = Gestyle({"inspect", cm, "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  nlohmann::json j = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  EXPECT_FALSE(j["model_profile"]["matches"].get<bool>());
  nlohmann::json rig = j["rig"];
  EXPECT_EQ(rig["profile"], "mixamo");
  EXPECT_FALSE(rig["is_model_rig"].get<bool>());
  EXPECT_EQ(rig["units"], "cm");
  EXPECT_EQ(rig["units_source"], "detected");
  EXPECT_EQ(rig["up"], "y");
  EXPECT_EQ(rig["up_source"], "detected");
  EXPECT_GT(rig["rest_height"].get<double>(), 50);
  EXPECT_EQ(rig["mapping"][0]["rig_joint"], "mixamorig:Hips");
  EXPECT_EQ(rig["mapping"][1]["folded"],
            nlohmann::json::array({"mixamorig:Spine1"}));
  // The animated fingers keep their own motion.
  EXPECT_EQ(rig["passed_through_count"].get<size_t>(), variant.fingers.size());
  EXPECT_EQ(rig["passed_through"][0], "mixamorig:LeftHandIndex1");

  // The same motion in metres and Z up.
  const std::string m = RigVariantFile(
      "mixamo_m.bvh", {.metres_z_up = true, .prefix = "mixamorig:"});
  r = Gestyle({"inspect", m, "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = nlohmann::json::parse(r.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  EXPECT_EQ(j["rig"]["units"], "m");
  EXPECT_EQ(j["rig"]["up"], "z");
  EXPECT_LT(j["rig"]["rest_height"].get<double>(), 5);

  // Overrides are shown as given.
  r = Gestyle({"inspect", m, "--units", "cm", "--up", "z", "--rig", "mixamo"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("mixamo (given), cm (given), z up (given)"));
}

// Bandai's joints renamed as Mixamo's: its rest pose lies along X as the
// model skeleton's does, so its frames are taken as the model's.
TEST_F(CliTest, InspectOfARenamedDatasetRigTakesItsFramesAsTheModels) {
  std::string text = ReadAll(Clip("bye_normal_001"));
  for (const auto& [from, to] : ::gestyle::testing::MixamoNames()) {
    const std::string joint = "JOINT " + from + "\n";
    const std::string root = "ROOT " + from + "\n";
    for (const std::string& key : {joint, root}) {
      if (const size_t at = text.find(key); at != std::string::npos) {
        text.replace(
            at, key.size(),
            key.substr(0, key.find(' ') + 1) + "mixamorig:" + to + "\n");
      }
    }
  }
  const fs::path renamed = Temp("renamed.bvh");
  std::ofstream(renamed, std::ios::binary) << text;
  Result r = Gestyle({"inspect", renamed.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out,
              AllOf(HasSubstr("mixamo (detected), cm (the model's rig), y up "
                              "(the model's rig)"),
                    HasSubstr("laid out as the model skeleton's")));
  r = Gestyle({"inspect", renamed.string(), "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"model_rest_pose\": true"));
}

TEST_F(CliTest, RigOptionsAreCheckedEverywhere) {
  const std::string clip = Clip("bye_normal_001");
  const std::string out = Temp("out.bvh").string();
  const std::vector<std::vector<std::string>> commands = {
      {"inspect", clip},
      {"convert", clip, "-o", out},
      {"stylize", "--random-init", "3", "--content", clip, "--style",
       Clip("bye_happy_001"), "-o", out},
      {"view", clip, "--plot", Temp("plot.svg").string()},
  };
  for (const std::vector<std::string>& command : commands) {
    SCOPED_TRACE(command[0]);
    std::vector<std::string> args = command;
    args.insert(args.end(), {"--rig", "nosuch"});
    Result r = Gestyle(args);
    EXPECT_EQ(r.exit_code, 2) << r.out;
    EXPECT_THAT(r.err, AllOf(HasSubstr("--rig"), HasSubstr("nosuch"),
                             HasSubstr("mixamo")));
    args = command;
    args.insert(args.end(), {"--units", "km"});
    r = Gestyle(args);
    EXPECT_EQ(r.exit_code, 2) << r.out;
    EXPECT_THAT(r.err, HasSubstr("--units: unknown units \"km\""));
    // A profile the clip does not fit: bad input.
    args = command;
    args.insert(args.end(), {"--rig", "smpl"});
    r = Gestyle(args);
    EXPECT_EQ(r.exit_code, 1) << r.out;
    EXPECT_THAT(r.err, HasSubstr("smpl"));
  }
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(Temp("plot.svg")));
}

TEST_F(CliTest, RigFromAProfileFile) {
  const std::string clip = RigVariantFile("custom.bvh", {.prefix = "studio:"});
  // The variant's Mixamo names, under a profile of our own.
  const std::vector<std::string> rig_names = {
      "Hips",        "Spine",         "Spine2",   "Neck",
      "Head",        "LeftShoulder",  "LeftArm",  "LeftForeArm",
      "LeftHand",    "RightShoulder", "RightArm", "RightForeArm",
      "RightHand",   "LeftUpLeg",     "LeftLeg",  "LeftFoot",
      "LeftToeBase", "RightUpLeg",    "RightLeg", "RightFoot",
      "RightToeBase"};
  nlohmann::json joints;
  const auto model_names = motion::ModelJointNames();
  for (size_t k = 0; k < model_names.size(); ++k) {
    joints[std::string(model_names[k])] = rig_names[k];
  }
  const fs::path profile = Temp("studio.json");
  std::ofstream(profile) << nlohmann::json{
      {"name", "studio"},
      {"joints", joints}}.dump();
  Result r = Gestyle({"inspect", clip, "--rig", profile.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("rig       studio (given), cm (detected)"));

  // A file that is not a profile is bad input, named.
  const fs::path bad = Temp("bad.json");
  std::ofstream(bad) << "{\"name\": \"x\"}";
  r = Gestyle({"inspect", clip, "--rig", bad.string()});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr(bad.string()));
}

TEST_F(CliTest, StylizeAndConvertAForeignRigClip) {
  const std::string clip = RigVariantFile(
      "mixamo_m.bvh", {.metres_z_up = true, .prefix = "mixamorig:"});
  const std::string out = Temp("out.bvh").string();
  Result r = Gestyle({"stylize", "--random-init", "3", "--content", clip,
                      "--style", Clip("bye_happy_001"), "-o", out});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out,
              HasSubstr("rig       mixamo (detected), m (detected), z up "
                        "(detected)"));
  absl::StatusOr<motion::Motion> in = motion::ReadBvhFile(clip);
  absl::StatusOr<motion::Motion> stylized = motion::ReadBvhFile(out);
  ASSERT_TRUE(in.ok() && stylized.ok());
  // Written back on the clip's own rig.
  EXPECT_TRUE(stylized->skeleton.SameStructure(in->skeleton));

  r = Gestyle({"convert", clip, "--fps", "60", "-o", Temp("60.bvh").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("rig       mixamo (detected), m (detected)"));
}

TEST_F(CliTest, ConvertResamplesTo60Fps) {
  const std::string out = Temp("60.bvh").string();
  const Result r =
      Gestyle({"convert", Clip("guide_normal_001"), "--fps", "60", "-o", out});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(out);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_frames, 2 * 86 - 1);
  EXPECT_NEAR(m->fps, 60.0, 1e-3);
}

TEST_F(CliTest, ConvertOfATruncatedFileNamesFileAndLine) {
  const std::string text = ReadAll(Clip("bye_normal_001"));
  const fs::path truncated = Temp("truncated.bvh");
  {
    std::ofstream f(truncated, std::ios::binary);
    f << text.substr(0, text.size() * 2 / 3);  // ends inside a frame
  }
  const Result r =
      Gestyle({"convert", truncated.string(), "-o", Temp("out.bvh").string()});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, MatchesRegex(".*" + truncated.string() + ":[0-9]+: .*"));
  EXPECT_FALSE(fs::exists(Temp("out.bvh")));
}

}  // namespace
}  // namespace gestyle
