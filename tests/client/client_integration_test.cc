// End-to-end tests of gestyle-client (and the Python client) against a live
// gestyle-server serving a random model with the bundled styles.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "gestyle/motion/bvh.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "testing/data.h"
#include "testing/files.h"
#include "testing/process.h"
#include "testing/rig_variants.h"

namespace gestyle::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using namespace std::chrono_literals;

constexpr auto kCommandTimeout = 25s;

class ClientIntegrationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("gestyle-client-test-" + std::to_string(getpid()));
    std::filesystem::create_directories(dir_);
    absl::StatusOr<std::unique_ptr<ServerProcess>> server =
        ServerProcess::Start(
            {GESTYLE_SERVER_BIN, "--listen", "127.0.0.1:0", "--random_init",
             "7", "--styles_dir", (BundledDir() / "styles").string(),
             "--metrics-listen", "127.0.0.1:0"},
            15s);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
  }

  void TearDown() override {
    server_.reset();  // stops the server even when the test failed
    std::error_code ignored;
    std::filesystem::remove_all(dir_, ignored);
  }

  ProcessResult Client(std::vector<std::string> args) {
    args.insert(args.begin(), GESTYLE_CLIENT_BIN);
    args.push_back("--server");
    args.push_back(server_->address());
    return RunProcess(args, kCommandTimeout);
  }

  std::string Path(const std::string& name) const {
    return (dir_ / name).string();
  }

  std::filesystem::path dir_;
  std::unique_ptr<ServerProcess> server_;
};

motion::Motion ReadClip(const std::string& path) {
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(path);
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? *std::move(m) : motion::Motion();
}

// Largest rotation angle (radians) between the same joint in two clips.
double MaxRotationDifference(const motion::Motion& a, const motion::Motion& b) {
  double worst = 0;
  for (size_t i = 0; i < a.rotations.size() && i < b.rotations.size(); ++i) {
    worst = std::max(worst, a.rotations[i].angularDistance(b.rotations[i]));
  }
  return worst;
}

TEST_F(ClientIntegrationTest, StylizeWritesContentSkeletonWithStreamedPoses) {
  const std::string content_path = BundledClip("bye_normal_001").string();
  const motion::Motion content = ReadClip(content_path);
  ASSERT_GT(content.num_frames, 0);

  const ProcessResult r =
      Client({"stylize", "--in", content_path, "--style-bvh",
              BundledClip("bye_happy_001").string(), "-o", Path("out.bvh")});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.out, HasSubstr("already registered"));  // from --styles-dir
  EXPECT_THAT(r.out, HasSubstr("stylized " +
                               std::to_string(content.num_frames) + " frames"));
  // The default lookahead, the same as `gestyle stylize`'s.
  EXPECT_THAT(r.out, HasSubstr("lookahead 0,"));
  EXPECT_THAT(r.out, HasSubstr("algorithmic latency (stated by the server)"));
  EXPECT_THAT(r.out, HasSubstr("end to end (input n sent -> output n"));
  EXPECT_THAT(r.out, HasSubstr("p99"));
  EXPECT_EQ(r.err, "");  // no progress when stderr is not a terminal

  const motion::Motion out = ReadClip(Path("out.bvh"));
  EXPECT_EQ(out.num_frames, content.num_frames);
  EXPECT_NEAR(out.fps, content.fps, 1e-3);
  EXPECT_TRUE(out.skeleton.SameStructure(content.skeleton));
  const int hips = *content.skeleton.Find("Hips");
  for (int f = 0; f < out.num_frames; ++f) {
    for (int j = 0; j < out.num_joints(); ++j) {
      if (j == hips) continue;
      ASSERT_TRUE(
          out.translation(f, j).isApprox(content.translation(f, j), 1e-5))
          << "frame " << f << " joint " << content.skeleton.joint(j).name;
    }
    ASSERT_TRUE(out.translation(f, hips).allFinite());
  }
  // The server's poses, not the content's, went into the file.
  EXPECT_GT(MaxRotationDifference(out, content), 1e-3);
}

TEST_F(ClientIntegrationTest, StylizeOutputDoesNotDependOnChunking) {
  const std::string content_path = BundledClip("bye_normal_001").string();
  const std::string style = BundledClip("bye_old_001").string();
  const ProcessResult one =
      Client({"stylize", "--in", content_path, "--style-bvh", style,
              "--lookahead", "2", "-o", Path("one.bvh")});
  ASSERT_EQ(one.exit_code, 0) << Describe(one);
  const ProcessResult many =
      Client({"stylize", "--in", content_path, "--style-bvh", style,
              "--lookahead", "2", "--chunk", "7", "-o", Path("many.bvh")});
  ASSERT_EQ(many.exit_code, 0) << Describe(many);
  const motion::Motion a = ReadClip(Path("one.bvh"));
  const motion::Motion b = ReadClip(Path("many.bvh"));
  ASSERT_EQ(a.num_frames, b.num_frames);
  EXPECT_LT(MaxRotationDifference(a, b), 1e-4);
}

// --quaternion-order only changes the wire: the clip written is the same.
TEST_F(ClientIntegrationTest, StylizeOutputDoesNotDependOnQuaternionOrder) {
  const std::string content_path = BundledClip("bye_normal_001").string();
  const std::string style = BundledClip("bye_old_001").string();
  const ProcessResult wxyz =
      Client({"stylize", "--in", content_path, "--style-bvh", style,
              "--lookahead", "2", "-o", Path("wxyz.bvh")});
  ASSERT_EQ(wxyz.exit_code, 0) << Describe(wxyz);
  const ProcessResult xyzw = Client(
      {"stylize", "--in", content_path, "--style-bvh", style, "--lookahead",
       "2", "--quaternion-order", "xyzw", "-o", Path("xyzw.bvh")});
  ASSERT_EQ(xyzw.exit_code, 0) << Describe(xyzw);
  EXPECT_EQ(ReadAll(Path("xyzw.bvh")), ReadAll(Path("wxyz.bvh")));
  EXPECT_THAT(xyzw.out, HasSubstr("rig bandai-namco-1 (cm, y up)"));
}

// A clip on a Mixamo rig in metres and Z up (testing/rig_variants.h)
// streams on its own skeleton and comes back on it.
TEST_F(ClientIntegrationTest, StylizeAForeignRigClip) {
  const motion::Motion bandai =
      ReadClip(BundledClip("bye_normal_001").string());
  const RigVariant variant =
      MakeRigVariant(bandai, {.metres_z_up = true, .prefix = "mixamorig:"});
  const std::string in = Path("mixamo.bvh");
  ASSERT_TRUE(motion::WriteBvhFile(variant.motion, in).ok());
  const std::string style = BundledClip("bye_old_001").string();
  ProcessResult r = Client({"stylize", "--in", in, "--style-bvh", style,
                            "--lookahead", "20", "-o", Path("out.bvh")});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.out, HasSubstr("rig mixamo (m, z up)"));
  const motion::Motion out = ReadClip(Path("out.bvh"));
  const motion::Motion content = ReadClip(in);
  EXPECT_TRUE(out.skeleton.SameStructure(content.skeleton));
  // Joints outside the model keep the content's rotations.
  for (int j : variant.fingers) {
    for (int f = 0; f < out.num_frames; f += 10) {
      ASSERT_LT(out.rotation(f, j).angularDistance(content.rotation(f, j)),
                1e-5)
          << content.skeleton.joint(j).name << " frame " << f;
    }
  }
  EXPECT_GT(MaxRotationDifference(out, content), 1e-3);

  // A profile the clip does not fit, and a bad value.
  r = Client({"stylize", "--in", in, "--style-bvh", style, "--rig", "smpl",
              "-o", Path("smpl.bvh")});
  EXPECT_EQ(r.exit_code, 1) << Describe(r);
  EXPECT_THAT(r.err, HasSubstr("smpl"));
  r = Client({"stylize", "--in", in, "--style-bvh", style, "--up", "sideways",
              "-o", Path("bad.bvh")});
  EXPECT_EQ(r.exit_code, 2) << Describe(r);
  EXPECT_THAT(r.err, HasSubstr("--up"));
}

// An upper-body rig (the Mixamo variant with its legs cut off) comes back
// with the model's legs added under its hips, as the server's ready message
// says, and the client says so too; --lower-body content keeps it legless.
TEST_F(ClientIntegrationTest, StylizeALeglessRigAddsTheEstimatedLegs) {
  const motion::Motion bandai =
      ReadClip(BundledClip("bye_normal_001").string());
  const RigVariant variant = MakeRigVariant(bandai, {.prefix = "mixamorig:"});
  const motion::Motion legless = WithoutSubtrees(
      variant.motion, {"mixamorig:LeftUpLeg", "mixamorig:RightUpLeg"});
  ASSERT_EQ(legless.num_joints() + 8, variant.motion.num_joints());
  const std::string in = Path("legless.bvh");
  ASSERT_TRUE(motion::WriteBvhFile(legless, in).ok());
  const std::string style = BundledClip("bye_old_001").string();
  ProcessResult r = Client({"stylize", "--in", in, "--style-bvh", style,
                            "--chunk", "5", "-o", Path("out.bvh")});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.out, HasSubstr("legs: the rig has none; the model's estimated "
                               "legs were added under mixamorig:Hips: "
                               "mixamorig:LeftUpLeg, mixamorig:LeftLeg"));
  const motion::Motion out = ReadClip(Path("out.bvh"));
  ASSERT_EQ(out.num_joints(), legless.num_joints() + 8);
  ASSERT_EQ(out.num_frames, legless.num_frames);
  const std::optional<int> knee = out.skeleton.Find("mixamorig:LeftLeg");
  ASSERT_TRUE(knee.has_value());
  EXPECT_EQ(out.skeleton.joint(out.skeleton.parent(*knee)).name,
            "mixamorig:LeftUpLeg");
  // The legs move with the model's estimate (little: a random model).
  double bend = 0;
  for (int f = 0; f < out.num_frames; ++f) {
    bend = std::max(
        bend, out.rotation(f, *knee).angularDistance(out.rotation(0, *knee)));
  }
  EXPECT_GT(bend, 1e-5);

  // The load client takes the longer output frames too.
  r = Client({"load", "--clip", in, "--streams", "2", "--duration", "1",
              "--json", Path("load.json")});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  {
    std::ifstream report_file(Path("load.json"));
    const nlohmann::json report = nlohmann::json::parse(report_file);
    EXPECT_EQ(report.at("protocol_errors"), 0)
        << report.at("first_protocol_error");
    EXPECT_EQ(report.at("frames").at("received"),
              report.at("frames").at("sent"));
  }

  r = Client({"stylize", "--in", in, "--style-bvh", style, "--lower-body",
              "content", "-o", Path("own.bvh")});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.out, Not(HasSubstr("legs:")));
  EXPECT_TRUE(
      ReadClip(Path("own.bvh")).skeleton.SameStructure(legless.skeleton));
}

// --flush-every N ends an utterance every N frames: each stretch comes back
// as a stream of its frames alone would give it.
TEST_F(ClientIntegrationTest, StylizeFlushEveryStylizesEachStretchAlone) {
  const std::string content_path = BundledClip("bye_normal_001").string();
  const motion::Motion content = ReadClip(content_path);
  const int every = 40;
  ASSERT_GT(content.num_frames, every + 20);
  const std::string style = BundledClip("bye_old_001").string();
  ProcessResult r =
      Client({"stylize", "--in", content_path, "--style-bvh", style,
              "--lookahead", "1", "--chunk", "7", "--flush-every",
              std::to_string(every), "-o", Path("flushed.bvh")});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  const motion::Motion flushed = ReadClip(Path("flushed.bvh"));
  ASSERT_EQ(flushed.num_frames, content.num_frames);
  const size_t n = static_cast<size_t>(content.num_joints());
  for (int from = 0; from < content.num_frames; from += every) {
    const int to = std::min(from + every, content.num_frames);
    SCOPED_TRACE(::testing::Message() << "frames " << from << ".." << to);
    motion::Motion part = content;
    part.num_frames = to - from;
    part.rotations.assign(content.rotations.begin() + from * n,
                          content.rotations.begin() + to * n);
    part.translations.assign(content.translations.begin() + from * n,
                             content.translations.begin() + to * n);
    const std::string path = Path("part" + std::to_string(from) + ".bvh");
    ASSERT_TRUE(motion::WriteBvhFile(part, path).ok());
    r = Client({"stylize", "--in", path, "--style-bvh", style, "--lookahead",
                "1", "-o", Path("alone.bvh")});
    ASSERT_EQ(r.exit_code, 0) << Describe(r);
    const motion::Motion alone = ReadClip(Path("alone.bvh"));
    double worst = 0;
    for (int f = from; f < to; ++f) {
      for (size_t j = 0; j < n; ++j) {
        worst = std::max(worst, flushed.rotation(f, j).angularDistance(
                                    alone.rotation(f - from, j)));
      }
    }
    EXPECT_LT(worst, 1e-4);
  }
  // A flush point that is not a frame of the clip is the user's error.
  r = Client({"stylize", "--in", content_path, "--style-bvh", style,
              "--flush-at", "0", "-o", Path("bad.bvh")});
  EXPECT_EQ(r.exit_code, 2) << Describe(r);
  EXPECT_THAT(r.err, HasSubstr("--flush-at"));
}

TEST_F(ClientIntegrationTest, RealtimeStylizeIsPacedAtTheClipRate) {
  const std::string content_path = BundledClip("bye_normal_001").string();
  const motion::Motion content = ReadClip(content_path);
  const ProcessResult r =
      Client({"stylize", "--in", content_path, "--style-bvh",
              BundledClip("bye_happy_001").string(), "--realtime", "--chunk",
              "6", "-o", Path("live.bvh")});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  // The last frame cannot leave before (frames - 1) / fps.
  EXPECT_GE(r.seconds, (content.num_frames - 1) / content.fps - 0.05);
  EXPECT_EQ(ReadClip(Path("live.bvh")).num_frames, content.num_frames);
}

TEST_F(ClientIntegrationTest, StylesRegisterListGetDelete) {
  // A clip the server does not know yet: the first 80 frames of a style.
  motion::Motion clip = ReadClip(BundledClip("bye_old_001").string());
  ASSERT_GT(clip.num_frames, 80);
  clip.num_frames = 80;
  clip.rotations.resize(80 * clip.num_joints());
  clip.translations.resize(80 * clip.num_joints());
  ASSERT_TRUE(motion::WriteBvhFile(clip, Path("short.bvh")).ok());

  const ProcessResult first = Client(
      {"styles", "register", Path("short.bvh"), "--name", "short", "--json"});
  ASSERT_EQ(first.exit_code, 0) << Describe(first);
  const nlohmann::json info = nlohmann::json::parse(first.out);
  const std::string id = info.at("style_id");
  EXPECT_FALSE(id.empty());
  EXPECT_EQ(info.at("name"), "short");
  EXPECT_EQ(info.at("frames"), 80);
  EXPECT_TRUE(info.at("newly_created").get<bool>());

  const ProcessResult again =
      Client({"styles", "register", Path("short.bvh"), "--json"});
  ASSERT_EQ(again.exit_code, 0) << Describe(again);
  const nlohmann::json info2 = nlohmann::json::parse(again.out);
  EXPECT_EQ(info2.at("style_id"), id);
  EXPECT_FALSE(info2.at("newly_created").get<bool>());

  const ProcessResult list = Client({"styles", "list", "--json"});
  ASSERT_EQ(list.exit_code, 0) << Describe(list);
  std::vector<std::string> ids;
  const nlohmann::json listed = nlohmann::json::parse(list.out);
  for (const nlohmann::json& s : listed.at("styles")) {
    ids.push_back(s.at("style_id"));
  }
  EXPECT_THAT(ids, ::testing::Contains(id));
  EXPECT_EQ(ids.size(), 4u);  // the three bundled styles and this one

  const ProcessResult text_list = Client({"styles", "list"});
  ASSERT_EQ(text_list.exit_code, 0) << Describe(text_list);
  EXPECT_THAT(text_list.out, HasSubstr(id));
  EXPECT_THAT(text_list.out, HasSubstr("4 styles"));

  const ProcessResult get = Client({"styles", "get", id, "--json"});
  ASSERT_EQ(get.exit_code, 0) << Describe(get);
  EXPECT_EQ(nlohmann::json::parse(get.out).at("frames"), 80);

  const ProcessResult del = Client({"styles", "delete", id});
  ASSERT_EQ(del.exit_code, 0) << Describe(del);

  const ProcessResult gone = Client({"styles", "get", id});
  EXPECT_EQ(gone.exit_code, 1) << Describe(gone);
  EXPECT_THAT(gone.err, HasSubstr("GetStyle: NOT_FOUND"));
  const ProcessResult twice = Client({"styles", "delete", id});
  EXPECT_EQ(twice.exit_code, 1) << Describe(twice);
  EXPECT_THAT(twice.err, HasSubstr("DeleteStyle: NOT_FOUND"));

  const ProcessResult after = Client({"styles", "list"});
  ASSERT_EQ(after.exit_code, 0) << Describe(after);
  EXPECT_THAT(after.out, Not(HasSubstr(id)));
}

// A style's name works wherever its id does; --name on a client's
// registered clip renames it, and a name another style holds is refused
// naming it. The --styles-dir styles are read-only: their names are fixed
// and they are not deleted (issue 29 items 7 and 12).
TEST_F(ClientIntegrationTest, StyleNamesWorkWhereIdsDo) {
  const std::string preloaded =
      (BundledDir() / "styles" / "dataset-1_bye_happy_001.bvh").string();
  const ProcessResult fixed =
      Client({"styles", "register", preloaded, "--name", "cheerful"});
  EXPECT_EQ(fixed.exit_code, 1) << Describe(fixed);
  EXPECT_THAT(fixed.err, HasSubstr("FAILED_PRECONDITION"));
  EXPECT_THAT(fixed.err, HasSubstr("names are fixed"));
  const ProcessResult kept =
      Client({"styles", "delete", "dataset-1_bye_happy_001"});
  EXPECT_EQ(kept.exit_code, 1) << Describe(kept);
  EXPECT_THAT(kept.err, HasSubstr("read-only"));
  EXPECT_EQ(Client({"styles", "get", "dataset-1_bye_happy_001"}).exit_code, 0);

  // A clip of the client's own (any BVH on the model's rig makes a style).
  const std::string happy = BundledClip("guide_normal_001").string();
  const ProcessResult first =
      Client({"styles", "register", happy, "--name", "first"});
  ASSERT_EQ(first.exit_code, 0) << Describe(first);
  const ProcessResult renamed =
      Client({"styles", "register", happy, "--name", "cheerful"});
  ASSERT_EQ(renamed.exit_code, 0) << Describe(renamed);
  EXPECT_THAT(renamed.out, HasSubstr("from 'first' to 'cheerful'"));
  const ProcessResult get = Client({"styles", "get", "cheerful", "--json"});
  ASSERT_EQ(get.exit_code, 0) << Describe(get);
  const std::string id = nlohmann::json::parse(get.out).at("style_id");
  EXPECT_EQ(nlohmann::json::parse(get.out).at("name"), "cheerful");
  // Without --name the default name neither renames nor collides.
  const ProcessResult again = Client({"styles", "register", happy});
  ASSERT_EQ(again.exit_code, 0) << Describe(again);
  EXPECT_THAT(again.out, HasSubstr("already registered"));
  EXPECT_EQ(Client({"styles", "get", "cheerful"}).exit_code, 0);

  const std::string content = BundledClip("bye_normal_001").string();
  const ProcessResult stylized = Client(
      {"stylize", "--in", content, "--style", "cheerful", "-o", Path("o.bvh")});
  ASSERT_EQ(stylized.exit_code, 0) << Describe(stylized);
  EXPECT_EQ(ReadClip(Path("o.bvh")).num_frames, ReadClip(content).num_frames);

  const ProcessResult taken =
      Client({"styles", "register",
              (BundledDir() / "styles" / "dataset-1_bye_old_001.bvh").string(),
              "--name", "cheerful"});
  EXPECT_EQ(taken.exit_code, 1) << Describe(taken);
  EXPECT_THAT(taken.err, HasSubstr("ALREADY_EXISTS"));
  EXPECT_THAT(taken.err, HasSubstr(id));

  const ProcessResult unknown = Client({"styles", "get", "nobody"});
  EXPECT_EQ(unknown.exit_code, 1) << Describe(unknown);
  EXPECT_THAT(unknown.err, HasSubstr("no style is named 'nobody'"));
  const ProcessResult del = Client({"styles", "delete", "cheerful"});
  ASSERT_EQ(del.exit_code, 0) << Describe(del);
  EXPECT_EQ(Client({"styles", "get", id}).exit_code, 1);
}

TEST_F(ClientIntegrationTest, ModelInfoDescribesLatencyPerLookahead) {
  const ProcessResult r = Client({"model-info", "--json"});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  const nlohmann::json info = nlohmann::json::parse(r.out);
  EXPECT_EQ(info.at("joint_names").size(), 22u);
  const auto& latency = info.at("latency_frames_by_lookahead");
  ASSERT_EQ(latency.size(), info.at("max_lookahead_tokens").get<size_t>() + 1);
  for (size_t f = 1; f < latency.size(); ++f) {
    EXPECT_GT(latency[f].get<int>(), latency[f - 1].get<int>()) << "f=" << f;
  }
  const ProcessResult text = Client({"model-info"});
  ASSERT_EQ(text.exit_code, 0) << Describe(text);
  EXPECT_THAT(text.out, HasSubstr("latency by lookahead"));
}

TEST_F(ClientIntegrationTest, ShortLoadRunDeliversEveryFrameWithoutErrors) {
  const ProcessResult r = Client({"load", "--streams", "4", "--duration", "2",
                                  "--json", Path("load.json")});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  std::ifstream in(Path("load.json"));
  const nlohmann::json report = nlohmann::json::parse(in);
  const int64_t expected = 4 * 120;  // 4 streams x 2 s x 60 fps
  EXPECT_EQ(report.at("frames").at("sent"), expected);
  EXPECT_EQ(report.at("frames").at("received"), expected);
  EXPECT_EQ(report.at("streams").at("ok"), 4);
  EXPECT_EQ(report.at("streams").at("held"), 4);
  EXPECT_TRUE(report.at("errors").empty()) << report.at("errors");
  EXPECT_EQ(report.at("protocol_errors"), 0)
      << report.at("first_protocol_error");
  const nlohmann::json& latency = report.at("latency_ms");
  EXPECT_EQ(latency.at("count"), expected);
  EXPECT_LE(latency.at("p50").get<double>(), latency.at("p99").get<double>());
  EXPECT_LE(latency.at("p99").get<double>(), latency.at("max").get<double>());
  EXPECT_GE(report.at("server_latency").at("frames").get<int>(), 0);
  EXPECT_THAT(r.out, HasSubstr("p99.9"));
  // End to end (input n sent -> output n received) holds the stated
  // latency too: outputs leave a token stride (8 model frames, 133 ms) at a
  // time, so the frame of each group that needs all of the latency waits
  // it, the others up to a stride less.
  const nlohmann::json& e2e = report.at("end_to_end_ms");
  EXPECT_EQ(e2e.at("count"), expected);
  const double stated_ms =
      1e3 * report.at("server_latency").at("seconds").get<double>();
  const double stride_ms = 1e3 * 8 / 60.0;
  EXPECT_GT(stated_ms, 0);
  EXPECT_GE(e2e.at("p50").get<double>(), stated_ms - stride_ms);
  EXPECT_GE(e2e.at("p99").get<double>(), 0.9 * stated_ms);
  EXPECT_GE(e2e.at("p50").get<double>(), latency.at("p50").get<double>());
  EXPECT_THAT(r.out, HasSubstr("end to end per frame"));
}

// Streams shorter than one token (16 model frames) come back whole: the
// session pads them inside. --realtime with --progress shows the live line
// (plain lines, stderr is not a terminal) and the summary says what the
// figures measure.
TEST_F(ClientIntegrationTest, ShortStreamsPassThroughWithLiveProgress) {
  const motion::Motion clip = ReadClip(BundledClip("bye_normal_001").string());
  ASSERT_GT(clip.num_frames, 15);
  for (int frames : {1, 5, 15}) {
    SCOPED_TRACE(::testing::Message() << frames << " frames");
    motion::Motion shortened = clip;
    shortened.Resize(frames);
    std::copy_n(clip.rotations.begin(), shortened.rotations.size(),
                shortened.rotations.begin());
    std::copy_n(clip.translations.begin(), shortened.translations.size(),
                shortened.translations.begin());
    const std::string in = Path("short.bvh"), out = Path("short_out.bvh");
    ASSERT_TRUE(motion::WriteBvhFile(shortened, in).ok());
    const ProcessResult r = Client({"stylize", "--in", in, "--style-bvh",
                                    BundledClip("bye_happy_001").string(), "-o",
                                    out, "--realtime", "--progress"});
    ASSERT_EQ(r.exit_code, 0) << Describe(r);
    EXPECT_THAT(r.out,
                HasSubstr("stylized " + std::to_string(frames) + " frames"));
    EXPECT_THAT(r.out, HasSubstr("beyond that (input n+"));
    EXPECT_THAT(r.err, HasSubstr("stylize " + std::to_string(frames) + "/" +
                                 std::to_string(frames) + " received 100%"));
    EXPECT_EQ(ReadClip(out).num_frames, frames);
  }
  const ProcessResult both =
      Client({"stylize", "--in", BundledClip("bye_normal_001").string(),
              "--style", "x", "-o", Path("x.bvh"), "--progress", "--quiet"});
  EXPECT_EQ(both.exit_code, 2) << Describe(both);
  EXPECT_THAT(both.err, HasSubstr("exclude each other"));
}

// `load --format ghz`: ghz's JSON report (durations in ns), one request per
// output frame.
TEST_F(ClientIntegrationTest, LoadWritesAGhzReport) {
  const ProcessResult r =
      Client({"load", "--streams", "2", "--duration", "1", "--quiet", "--json",
              Path("ghz.json"), "--format", "ghz"});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  std::ifstream in(Path("ghz.json"));
  const nlohmann::json g = nlohmann::json::parse(in);
  for (const char* key :
       {"date", "count", "total", "average", "fastest", "slowest", "rps",
        "errorDistribution", "statusCodeDistribution", "latencyDistribution",
        "histogram", "details", "options", "tags"}) {
    EXPECT_TRUE(g.contains(key)) << key;
  }
  EXPECT_EQ(g.at("count"), 2 * 60);
  EXPECT_EQ(g.at("statusCodeDistribution").at("OK"), 2 * 60);
  EXPECT_TRUE(g.at("errorDistribution").empty());
  EXPECT_TRUE(g.at("total").is_number_integer());
  EXPECT_GE(g.at("total").get<int64_t>(), 900'000'000);  // ~1 s, in ns
  EXPECT_LE(g.at("fastest").get<int64_t>(), g.at("average").get<int64_t>());
  EXPECT_LE(g.at("average").get<int64_t>(), g.at("slowest").get<int64_t>());
  EXPECT_NEAR(g.at("rps").get<double>(),
              g.at("count").get<double>() / (g.at("total").get<double>() / 1e9),
              1e-6);
  ASSERT_EQ(g.at("latencyDistribution").size(), 7u);
  EXPECT_EQ(g.at("latencyDistribution")[2].at("percentage"), 50);
  EXPECT_TRUE(g.at("latencyDistribution")[2].at("latency").is_number_integer());
  ASSERT_EQ(g.at("histogram").size(), 11u);
  int64_t counted = 0;
  for (const nlohmann::json& b : g.at("histogram")) {
    EXPECT_TRUE(b.at("mark").is_number());
    counted += b.at("count").get<int64_t>();
  }
  EXPECT_EQ(counted, 2 * 60);
  EXPECT_THAT(g.at("date").get<std::string>(), ::testing::EndsWith("Z"));

  const ProcessResult bad = Client({"load", "--format", "ghz", "--quiet"});
  EXPECT_EQ(bad.exit_code, 2) << Describe(bad);
  EXPECT_THAT(bad.err, HasSubstr("--format needs --json"));
}

TEST_F(ClientIntegrationTest, LoadWithChunksThatDoNotDivideTheRun) {
  // 60 frames per stream in blocks of 7: the last block holds 4.
  const ProcessResult r =
      Client({"load", "--streams", "3", "--duration", "1", "--chunk", "7",
              "--lookahead", "1", "--quiet", "--json", Path("load.json")});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  std::ifstream in(Path("load.json"));
  const nlohmann::json report = nlohmann::json::parse(in);
  EXPECT_EQ(report.at("frames").at("received"), 3 * 60);
  EXPECT_EQ(report.at("streams").at("ok"), 3);
}

TEST_F(ClientIntegrationTest, FailuresNameTheStatusCode) {
  const ProcessResult unknown = Client(
      {"stylize", "--in", BundledClip("bye_normal_001").string(), "--style",
       "000000000000000000000000000000ad", "-o", Path("x.bvh")});
  EXPECT_EQ(unknown.exit_code, 1) << Describe(unknown);
  EXPECT_THAT(unknown.err, HasSubstr("Stylize: NOT_FOUND"));
  EXPECT_FALSE(std::filesystem::exists(Path("x.bvh")));

  const ProcessResult load =
      Client({"load", "--streams", "2", "--duration", "0.5", "--style",
              "000000000000000000000000000000ad", "--quiet", "--json",
              Path("bad.json")});
  EXPECT_EQ(load.exit_code, 1) << Describe(load);
  std::ifstream in(Path("bad.json"));
  const nlohmann::json report = nlohmann::json::parse(in);
  EXPECT_EQ(report.at("errors").at("NOT_FOUND"), 2);

  // A port nobody listens on: the one the server had, once it is stopped.
  const std::string address = server_->address();
  server_.reset();
  const ProcessResult down = RunProcess(
      {GESTYLE_CLIENT_BIN, "model-info", "--server", address, "--timeout", "5"},
      kCommandTimeout);
  EXPECT_EQ(down.exit_code, 1) << Describe(down);
  EXPECT_THAT(down.err, HasSubstr("GetModelInfo: UNAVAILABLE"));

  const ProcessResult usage = RunProcess(
      {GESTYLE_CLIENT_BIN, "load", "--streams", "10001"}, kCommandTimeout);
  EXPECT_EQ(usage.exit_code, 2) << Describe(usage);
  EXPECT_THAT(usage.err, HasSubstr("--streams"));
}

// StyleInfo as `styles register ... --json` prints it.
nlohmann::json RegisterJson(const ProcessResult& r) {
  EXPECT_EQ(r.exit_code, 0) << Describe(r);
  return r.exit_code == 0 ? nlohmann::json::parse(r.out) : nlohmann::json();
}

TEST_F(ClientIntegrationTest, StylesRegisterBuildsALibraryInOneCall) {
  const std::string happy = BundledClip("bye_happy_001").string();
  const std::string tired = BundledClip("guide_tired_001").string();
  // Both are bundled styles the server registered at start.
  const nlohmann::json a =
      RegisterJson(Client({"styles", "register", happy, "--json"}));
  const nlohmann::json b =
      RegisterJson(Client({"styles", "register", "--style", tired, "--json"}));
  ASSERT_FALSE(a.is_null());
  ASSERT_FALSE(b.is_null());

  const nlohmann::json ab =
      RegisterJson(Client({"styles", "register", "--style", happy, "--style",
                           tired, "--name", "happy-tired", "--json"}));
  ASSERT_FALSE(ab.is_null());
  EXPECT_EQ(ab.at("clips"), 2);
  EXPECT_EQ(ab.at("name"), "happy-tired");
  EXPECT_TRUE(ab.at("newly_created").get<bool>());
  // The bank is the union of the clips' own tokens and frames.
  EXPECT_EQ(ab.at("tokens").get<int>(),
            a.at("tokens").get<int>() + b.at("tokens").get<int>());
  EXPECT_EQ(ab.at("frames").get<int>(),
            a.at("frames").get<int>() + b.at("frames").get<int>());
  const std::string id = ab.at("style_id");
  EXPECT_NE(id, a.at("style_id"));
  EXPECT_NE(id, b.at("style_id"));

  // The same set of clips, in another order and from a directory: the
  // same style.
  std::filesystem::create_directories(Path("lib"));
  std::filesystem::copy_file(tired, Path("lib/1.bvh"));
  std::filesystem::copy_file(happy, Path("lib/2.bvh"));
  const nlohmann::json dir = RegisterJson(
      Client({"styles", "register", "--style-dir", Path("lib"), "--json"}));
  ASSERT_FALSE(dir.is_null());
  EXPECT_EQ(dir.at("style_id"), id);
  EXPECT_FALSE(dir.at("newly_created").get<bool>());

  // Composing the registered styles gives the same set of clips.
  const nlohmann::json composed = RegisterJson(Client(
      {"styles", "register", "--compose", a.at("style_id").get<std::string>(),
       "--compose", b.at("style_id").get<std::string>(), "--json"}));
  ASSERT_FALSE(composed.is_null());
  EXPECT_EQ(composed.at("style_id"), id);
  EXPECT_EQ(composed.at("clips"), 2);

  const ProcessResult text = Client({"styles", "get", id});
  ASSERT_EQ(text.exit_code, 0) << Describe(text);
  EXPECT_THAT(text.out, HasSubstr("clips     2"));

  // An empty directory is the user's error, before anything is sent.
  std::filesystem::create_directories(Path("empty"));
  const ProcessResult empty =
      Client({"styles", "register", "--style-dir", Path("empty")});
  EXPECT_EQ(empty.exit_code, 1) << Describe(empty);
  EXPECT_THAT(empty.err, HasSubstr("--style-dir"));
  EXPECT_THAT(empty.err, HasSubstr(Path("empty")));
}

TEST_F(ClientIntegrationTest, StylizeWithALibraryAndAStrength) {
  const std::string content = BundledClip("bye_normal_001").string();
  const std::string happy = BundledClip("bye_happy_001").string();
  const std::string old = BundledClip("bye_old_001").string();
  const auto stylize = [&](std::vector<std::string> styles,
                           const std::string& strength,
                           const std::string& out) {
    std::vector<std::string> args = {"stylize", "--in", content, "-o",
                                     Path(out)};
    for (std::string& s : styles) {
      args.push_back("--style");
      args.push_back(std::move(s));
    }
    if (!strength.empty()) {
      args.push_back("--strength");
      args.push_back(strength);
    }
    return Client(args);
  };
  const ProcessResult lib1 = stylize({happy, old}, "1", "lib1.bvh");
  ASSERT_EQ(lib1.exit_code, 0) << Describe(lib1);
  EXPECT_THAT(lib1.out, HasSubstr("2 clips"));
  EXPECT_THAT(lib1.out, HasSubstr("strength 1"));
  const ProcessResult one1 = stylize({happy}, "1", "one1.bvh");
  ASSERT_EQ(one1.exit_code, 0) << Describe(one1);
  EXPECT_THAT(one1.out, HasSubstr("1 clip,"));
  // The swap attends over both clips' tokens.
  EXPECT_GT(MaxRotationDifference(ReadClip(Path("lib1.bvh")),
                                  ReadClip(Path("one1.bvh"))),
            1e-4);

  // Strength 0 is the content's own motion, whatever the style.
  const ProcessResult lib0 = stylize({happy, old}, "0", "lib0.bvh");
  const ProcessResult one0 = stylize({happy}, "0", "one0.bvh");
  ASSERT_EQ(lib0.exit_code, 0) << Describe(lib0);
  ASSERT_EQ(one0.exit_code, 0) << Describe(one0);
  EXPECT_THAT(lib0.out, HasSubstr("strength 0"));
  EXPECT_LT(MaxRotationDifference(ReadClip(Path("lib0.bvh")),
                                  ReadClip(Path("one0.bvh"))),
            1e-5);
  EXPECT_GT(MaxRotationDifference(ReadClip(Path("lib0.bvh")),
                                  ReadClip(Path("lib1.bvh"))),
            1e-4);

  // Unset: the server's default, which ModelInfo states.
  const ProcessResult info = Client({"model-info", "--json"});
  ASSERT_EQ(info.exit_code, 0) << Describe(info);
  const double default_strength =
      nlohmann::json::parse(info.out).at("default_strength").get<double>();
  const ProcessResult unset = stylize({happy, old}, "", "unset.bvh");
  ASSERT_EQ(unset.exit_code, 0) << Describe(unset);
  char expected[64];
  std::snprintf(expected, sizeof expected, "strength %g", default_strength);
  EXPECT_THAT(unset.out, HasSubstr(expected));

  for (const std::string bad : {"1.5", "-1", "nan", "much"}) {
    const ProcessResult r = stylize({happy}, bad, "bad.bvh");
    EXPECT_EQ(r.exit_code, 2) << bad << ": " << Describe(r);
    EXPECT_THAT(r.err, HasSubstr("--strength")) << bad;
  }
  EXPECT_FALSE(std::filesystem::exists(Path("bad.bvh")));
}

TEST_F(ClientIntegrationTest, LoadStreamsALibraryAtAStrength) {
  const ProcessResult r = Client({"load",
                                  "--streams",
                                  "2",
                                  "--duration",
                                  "1",
                                  "--style",
                                  BundledClip("bye_happy_001").string(),
                                  "--style",
                                  BundledClip("bye_old_001").string(),
                                  "--strength",
                                  "0.25",
                                  "--rig",
                                  "bandai-namco-1",
                                  "--up",
                                  "y",
                                  "--quaternion-order",
                                  "xyzw",
                                  "--quiet",
                                  "--json",
                                  Path("load.json")});
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  std::ifstream in(Path("load.json"));
  const nlohmann::json report = nlohmann::json::parse(in);
  EXPECT_EQ(report.at("streams").at("ok"), 2);
  EXPECT_EQ(report.at("frames").at("received"), 2 * 60);
  EXPECT_DOUBLE_EQ(report.at("config").at("strength").get<double>(), 0.25);
  // The rig options are recorded as given.
  EXPECT_EQ(report.at("config").at("rig"),
            nlohmann::json({{"profile", "bandai-namco-1"},
                            {"units", "auto"},
                            {"up", "y"},
                            {"quaternion_order", "xyzw"}}));
  const std::string id = report.at("config").at("style_id");
  const ProcessResult get = Client({"styles", "get", id, "--json"});
  ASSERT_EQ(get.exit_code, 0) << Describe(get);
  EXPECT_EQ(nlohmann::json::parse(get.out).at("clips"), 2);

  const ProcessResult bad =
      Client({"load", "--streams", "1", "--strength", "2"});
  EXPECT_EQ(bad.exit_code, 2) << Describe(bad);
  EXPECT_THAT(bad.err, HasSubstr("--strength"));
}

TEST_F(ClientIntegrationTest, PythonExampleMatchesTheCppClient) {
  if (std::string(GESTYLE_PYTHON).empty()) {
    GTEST_SKIP() << "no python3 with grpcio and protobuf was found at "
                    "configure time (see GESTYLE_PYTHON)";
  }
  const std::string content_path = BundledClip("bye_normal_001").string();
  const std::string style = BundledClip("bye_old_001").string();
  const ProcessResult py = RunProcess(
      {GESTYLE_PYTHON, GESTYLE_PYTHON_CLIENT_DIR "/example_stream.py",
       "--server", server_->address(), "--in", content_path, "--style-bvh",
       style, "--lookahead", "1", "-o", Path("py.bvh")},
      kCommandTimeout);
  ASSERT_EQ(py.exit_code, 0) << Describe(py);
  EXPECT_THAT(py.out, HasSubstr("stylized 111 frames"));

  const ProcessResult cpp =
      Client({"stylize", "--in", content_path, "--style-bvh", style,
              "--lookahead", "1", "-o", Path("cpp.bvh")});
  ASSERT_EQ(cpp.exit_code, 0) << Describe(cpp);
  // Both report latency the same way, with the same labels (issue 32 item
  // 5): the stated latency, the measured one beyond it, and end to end.
  for (const char* label :
       {"algorithmic latency (stated by the server): ",
        "measured per frame, beyond that (input n+",
        "measured per frame, end to end (input n sent -> output n received): "
        "p50 "}) {
    EXPECT_THAT(py.out, HasSubstr(label));
    EXPECT_THAT(cpp.out, HasSubstr(label));
  }

  const motion::Motion content = ReadClip(content_path);
  const motion::Motion a = ReadClip(Path("py.bvh"));
  const motion::Motion b = ReadClip(Path("cpp.bvh"));
  EXPECT_EQ(a.num_frames, content.num_frames);
  EXPECT_TRUE(a.skeleton.SameStructure(content.skeleton));
  ASSERT_EQ(a.num_frames, b.num_frames);
  // Both clients send the same poses and write the same channels; the
  // Python writer's 6 decimals bound the difference.
  EXPECT_LT(MaxRotationDifference(a, b), 1e-4);
  const int hips = *content.skeleton.Find("Hips");
  for (int f = 0; f < a.num_frames; ++f) {
    ASSERT_TRUE(a.translation(f, hips).isApprox(b.translation(f, hips), 1e-4))
        << "frame " << f;
  }
}

TEST_F(ClientIntegrationTest, PythonLibraryAndStrengthMatchTheCppClient) {
  if (std::string(GESTYLE_PYTHON).empty()) {
    GTEST_SKIP() << "no python3 with grpcio and protobuf was found at "
                    "configure time (see GESTYLE_PYTHON)";
  }
  const std::string content_path = BundledClip("bye_normal_001").string();
  const std::string happy = BundledClip("bye_happy_001").string();
  std::filesystem::create_directories(Path("lib"));
  std::filesystem::copy_file(BundledClip("bye_old_001"), Path("lib/old.bvh"));
  const ProcessResult py = RunProcess(
      {GESTYLE_PYTHON, GESTYLE_PYTHON_CLIENT_DIR "/example_stream.py",
       "--server", server_->address(), "--in", content_path, "--style", happy,
       "--style-dir", Path("lib"), "--strength", "0.75", "-o", Path("py.bvh")},
      kCommandTimeout);
  ASSERT_EQ(py.exit_code, 0) << Describe(py);
  EXPECT_THAT(py.out, HasSubstr("2 clips"));
  EXPECT_THAT(py.out, HasSubstr("strength 0.75"));

  const ProcessResult cpp =
      Client({"stylize", "--in", content_path, "--style", happy, "--style-dir",
              Path("lib"), "--strength", "0.75", "-o", Path("cpp.bvh")});
  ASSERT_EQ(cpp.exit_code, 0) << Describe(cpp);
  // Both registered the same library: the same id.
  const auto id_of = [](const std::string& out) {
    const size_t at = out.find("style ");
    return at == std::string::npos
               ? std::string()
               : out.substr(at + 6, out.find(' ', at + 6) - at - 6);
  };
  EXPECT_FALSE(id_of(cpp.out).empty());
  EXPECT_EQ(id_of(py.out), id_of(cpp.out));
  EXPECT_LT(MaxRotationDifference(ReadClip(Path("py.bvh")),
                                  ReadClip(Path("cpp.bvh"))),
            1e-4);

  const ProcessResult bad = RunProcess(
      {GESTYLE_PYTHON, GESTYLE_PYTHON_CLIENT_DIR "/example_stream.py",
       "--server", server_->address(), "--in", content_path, "--style", happy,
       "--strength", "1.5", "-o", Path("bad.bvh")},
      kCommandTimeout);
  EXPECT_EQ(bad.exit_code, 2) << Describe(bad);
  EXPECT_THAT(bad.err, HasSubstr("--strength"));
  EXPECT_FALSE(std::filesystem::exists(Path("bad.bvh")));
}

}  // namespace
}  // namespace gestyle::testing
