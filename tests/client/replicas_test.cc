// Scale-out tests: several gestyle-server processes on loopback ports, the
// client spreading streams over them, styles shared through a bank
// directory or registered again where missing, replicas killed or drained
// mid-stream with every stream resuming on the survivors; TLS and bearer
// tokens with certificates made by openssl.
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_join.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/representation.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "testing/data.h"
#include "testing/process.h"

namespace gestyle::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using namespace std::chrono_literals;

constexpr auto kCommandTimeout = 40s;
// A resumed call's body rotations against the uninterrupted stream's
// (radians): rounding, far below the ~1e-3 of positions restarted at 0.
constexpr double kResumedBodyBound = 1e-4;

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

// The same, over the joints above the Hips and over the legs apart, from
// frame `from` on: a resumed stream's foot lock starts afresh on the new
// replica (the held feet are re-planted at the seam), while the model's
// output converges.
std::pair<double, double> MaxDifferenceBodyAndLegs(const motion::Motion& a,
                                                   const motion::Motion& b,
                                                   int64_t from = 0) {
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(a.skeleton);
  EXPECT_TRUE(binding.ok()) << binding.status();
  std::vector<char> leg(static_cast<size_t>(a.num_joints()), 0);
  if (binding.ok()) {
    for (int j : binding->lower) leg[static_cast<size_t>(j)] = 1;
  }
  double body = 0, legs = 0;
  const size_t n = static_cast<size_t>(a.num_joints());
  for (size_t i = static_cast<size_t>(from) * n;
       i < a.rotations.size() && i < b.rotations.size(); ++i) {
    double& worst = leg[i % n] ? legs : body;
    worst = std::max(worst, a.rotations[i].angularDistance(b.rotations[i]));
  }
  return {body, legs};
}

nlohmann::json ReadJson(const std::string& path) {
  std::ifstream in(path);
  if (!in) return nlohmann::json::object();
  return nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
}

// A client run in the background while the test kills or drains servers.
class Background {
 public:
  explicit Background(std::vector<std::string> argv)
      : thread_([this, argv = std::move(argv)] {
          result_ = RunProcess(argv, kCommandTimeout);
        }) {}
  ProcessResult Wait() {
    thread_.join();
    return result_;
  }

 private:
  ProcessResult result_;
  std::thread thread_;
};

class ReplicasTest : public ::testing::Test {
 protected:
  void SetUp() override {
    static std::atomic<int> counter{0};
    dir_ = std::filesystem::temp_directory_path() /
           ("gestyle-replicas-test-" + std::to_string(getpid()) + "-" +
            std::to_string(counter++));
    std::filesystem::create_directories(dir_);
  }

  void TearDown() override {
    // Stop them all at once; each then exits within its drain.
    for (std::unique_ptr<ServerProcess>& s : servers_) s->Signal(SIGTERM);
    servers_.clear();
    std::error_code ignored;
    std::filesystem::remove_all(dir_, ignored);
  }

  // Starts a replica serving the random model with the bundled styles;
  // `bank_dir` empty: none.
  ServerProcess* StartServer(const std::string& bank_dir,
                             const std::vector<std::string>& extra = {}) {
    std::vector<std::string> argv = {
        GESTYLE_SERVER_BIN,
        "--listen=127.0.0.1:0",
        "--random-init=7",
        "--styles-dir=" + (BundledDir() / "styles").string(),
        "--bank-dir=" + bank_dir,
        "--metrics-listen=127.0.0.1:0"};
    // The replicas share the directory on purpose (deploy/README.md).
    if (!bank_dir.empty()) argv.push_back("--bank-dir-shared");
    argv.insert(argv.end(), extra.begin(), extra.end());
    absl::StatusOr<std::unique_ptr<ServerProcess>> server =
        ServerProcess::Start(argv, 15s);
    EXPECT_TRUE(server.ok()) << server.status();
    if (!server.ok()) return nullptr;
    servers_.push_back(*std::move(server));
    return servers_.back().get();
  }

  bool StartServers(int n, const std::string& bank_dir) {
    for (int i = 0; i < n; ++i) {
      if (StartServer(bank_dir) == nullptr) return false;
    }
    return true;
  }

  std::string Spec() const {
    std::vector<std::string> addresses;
    for (const std::unique_ptr<ServerProcess>& s : servers_) {
      addresses.push_back(s->address());
    }
    return absl::StrJoin(addresses, ",");
  }

  static ProcessResult Client(std::vector<std::string> args) {
    args.insert(args.begin(), GESTYLE_CLIENT_BIN);
    return RunProcess(args, kCommandTimeout);
  }
  static std::vector<std::string> ClientArgv(std::vector<std::string> args) {
    args.insert(args.begin(), GESTYLE_CLIENT_BIN);
    return args;
  }

  std::string Path(const std::string& name) const {
    return (dir_ / name).string();
  }

  // The first 80 frames of a bundled style: a clip no server knows yet.
  std::string NewStyleClip() {
    motion::Motion clip = ReadClip(BundledClip("bye_old_001").string());
    EXPECT_GT(clip.num_frames, 80);
    clip.num_frames = 80;
    clip.rotations.resize(80 * clip.num_joints());
    clip.translations.resize(80 * clip.num_joints());
    const std::string path = Path("new_style.bvh");
    EXPECT_TRUE(motion::WriteBvhFile(clip, path).ok());
    return path;
  }

  std::filesystem::path dir_;
  std::vector<std::unique_ptr<ServerProcess>> servers_;
};

TEST_F(ReplicasTest, SharedBankDirMakesAStyleRegisteredThroughOneUsableByAll) {
  const std::string bank = Path("bank");
  ASSERT_TRUE(StartServers(3, bank));
  const std::string style = NewStyleClip();
  const ProcessResult reg = Client({"styles", "register", style, "--server",
                                    servers_[0]->address(), "--json"});
  ASSERT_EQ(reg.exit_code, 0) << Describe(reg);
  const std::string id = nlohmann::json::parse(reg.out).at("style_id");
  EXPECT_TRUE(nlohmann::json::parse(reg.out).at("newly_created").get<bool>());

  for (int i = 1; i < 3; ++i) {
    const ProcessResult get = Client(
        {"styles", "get", id, "--server", servers_[i]->address(), "--json"});
    ASSERT_EQ(get.exit_code, 0) << "replica " << i << ": " << Describe(get);
    EXPECT_EQ(nlohmann::json::parse(get.out).at("frames"), 80);
  }

  const ProcessResult load =
      Client({"load", "--server", Spec(), "--streams", "6", "--duration", "1.5",
              "--style", id, "--quiet", "--json", Path("load.json")});
  ASSERT_EQ(load.exit_code, 0) << Describe(load);
  const nlohmann::json report = ReadJson(Path("load.json"));
  EXPECT_EQ(report.at("streams").at("ok"), 6);
  EXPECT_EQ(report.at("completeness").at("streams_complete"), 6);
  EXPECT_EQ(report.at("recovery").at("retries"), 0);
  EXPECT_EQ(report.at("recovery").at("reregistrations"), 0);
  // Stream i ran on replica i mod 3: every replica served the style.
  const nlohmann::json& per_stream = report.at("per_stream");
  ASSERT_EQ(per_stream.size(), 6u);
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(per_stream[i].at("replicas"),
              nlohmann::json::array({servers_[i % 3]->address()}))
        << "stream " << i;
  }
}

TEST_F(ReplicasTest, WithoutSharedBanksStreamsRegisterTheStyleWhereMissing) {
  ASSERT_TRUE(StartServers(3, ""));
  const std::string style = NewStyleClip();
  // The load client registers the clip through the first replica; streams
  // placed on the others meet NOT_FOUND and register it there.
  const ProcessResult load =
      Client({"load", "--server", Spec(), "--streams", "6", "--duration", "1.5",
              "--style-bvh", style, "--quiet", "--json", Path("load.json")});
  ASSERT_EQ(load.exit_code, 0) << Describe(load);
  const nlohmann::json report = ReadJson(Path("load.json"));
  EXPECT_EQ(report.at("streams").at("ok"), 6);
  EXPECT_EQ(report.at("completeness").at("streams_complete"), 6);
  EXPECT_GE(report.at("recovery").at("reregistrations").get<int>(), 2);
  EXPECT_EQ(report.at("recovery").at("recovered_errors").at("NOT_FOUND"),
            report.at("recovery").at("retries"));
  const nlohmann::json& per_stream = report.at("per_stream");
  ASSERT_EQ(per_stream.size(), 6u);
  // Streams i and i + 3 share replica i % 3. On replicas 1 and 2 at least
  // one of the two met NOT_FOUND and registered the clip; the other may
  // have opened after that registration finished and found the style.
  int registered_by[3] = {0, 0, 0};
  for (int i = 0; i < 6; ++i) {
    SCOPED_TRACE(per_stream[i].dump());
    EXPECT_TRUE(per_stream[i].at("complete").get<bool>());
    const int reregistrations = per_stream[i].at("reregistrations").get<int>();
    EXPECT_LE(reregistrations, i % 3 == 0 ? 0 : 1);
    registered_by[i % 3] += reregistrations;
    // Registered where it was missing, then served there.
    EXPECT_EQ(per_stream[i].at("replicas").back(), servers_[i % 3]->address());
  }
  EXPECT_GE(registered_by[1], 1);
  EXPECT_GE(registered_by[2], 1);
  const std::string id = report.at("config").at("style_id");
  for (int i = 1; i < 3; ++i) {
    const ProcessResult get =
        Client({"styles", "get", id, "--server", servers_[i]->address()});
    EXPECT_EQ(get.exit_code, 0) << "replica " << i << ": " << Describe(get);
  }
  // Without the clip a replica lacking the style is an error that names it.
  ServerProcess* fresh = StartServer("");
  ASSERT_NE(fresh, nullptr);
  const ProcessResult no_clip =
      Client({"load", "--server", fresh->address(), "--streams", "1",
              "--duration", "0.5", "--style", id, "--quiet"});
  EXPECT_EQ(no_clip.exit_code, 1) << Describe(no_clip);
  EXPECT_THAT(no_clip.out, HasSubstr("NOT_FOUND"));
}

TEST_F(ReplicasTest, AReplicaMissingALibraryGetsAllOfItsClips) {
  ASSERT_TRUE(StartServers(2, ""));
  const std::string fresh_clip = NewStyleClip();
  // A library of a bundled clip and one no replica knows; streams on the
  // second replica meet NOT_FOUND and register the whole library there.
  const ProcessResult load =
      Client({"load", "--server", Spec(), "--streams", "2", "--duration", "1",
              "--style", BundledClip("bye_happy_001").string(), "--style",
              fresh_clip, "--quiet", "--json", Path("load.json")});
  ASSERT_EQ(load.exit_code, 0) << Describe(load);
  const nlohmann::json report = ReadJson(Path("load.json"));
  EXPECT_EQ(report.at("completeness").at("streams_complete"), 2);
  EXPECT_EQ(report.at("per_stream")[1].at("reregistrations"), 1);
  const std::string id = report.at("config").at("style_id");
  for (int i = 0; i < 2; ++i) {
    const ProcessResult get = Client(
        {"styles", "get", id, "--server", servers_[i]->address(), "--json"});
    ASSERT_EQ(get.exit_code, 0) << "replica " << i << ": " << Describe(get);
    const nlohmann::json info = nlohmann::json::parse(get.out);
    EXPECT_EQ(info.at("clips"), 2) << "replica " << i;
    EXPECT_EQ(info.at("frames").get<int>(),
              80 + ReadClip(BundledClip("bye_happy_001").string()).num_frames)
        << "replica " << i;
  }
}

TEST_F(ReplicasTest, KillingAReplicaMidRunResumesEveryStreamOnTheSurvivors) {
  ASSERT_TRUE(StartServers(3, Path("bank")));
  const std::string killed = servers_[1]->address();
  // 7 s at 60 fps with the smallest resume window (279 frames: the band's
  // context and what is in flight): the break at 5.5 s comes past the
  // window, so resumed calls resend only the context.
  Background load(ClientArgv({"load", "--server", Spec(), "--streams", "6",
                              "--duration", "7", "--resume-window", "0",
                              "--quiet", "--json", Path("load.json")}));
  std::this_thread::sleep_for(5500ms);
  servers_[1]->Signal(SIGKILL);
  const ProcessResult r = load.Wait();
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  const nlohmann::json report = ReadJson(Path("load.json"));
  EXPECT_EQ(report.at("streams").at("ok"), 6);
  EXPECT_EQ(report.at("completeness").at("streams_complete"), 6);
  EXPECT_EQ(report.at("completeness").at("gaps"), 0);
  EXPECT_EQ(report.at("completeness").at("out_of_order"), 0);
  EXPECT_EQ(report.at("frames").at("received"), 6 * 420);
  const nlohmann::json& recovery = report.at("recovery");
  EXPECT_GE(recovery.at("resumes").get<int>(), 2);
  EXPECT_GT(recovery.at("frames_resent").get<int>(), 0);
  EXPECT_GT(recovery.at("duplicates_dropped").get<int>(), 0);
  const nlohmann::json& resume_ms = recovery.at("resume_ms");
  EXPECT_GE(resume_ms.at("count").get<int>(), 2);
  EXPECT_LT(resume_ms.at("max").get<double>(), 2000);
  for (const nlohmann::json& s : report.at("per_stream")) {
    SCOPED_TRACE(s.dump());
    EXPECT_EQ(s.at("frames_received"), 420);
    EXPECT_EQ(s.at("gaps"), 0);
    EXPECT_EQ(s.at("out_of_order"), 0);
    EXPECT_TRUE(s.at("complete").get<bool>());
    if (s.at("replicas").front() == killed) {
      EXPECT_GE(s.at("resumes").get<int>(), 1);
      EXPECT_NE(s.at("replicas").back(), killed);
    } else {
      EXPECT_EQ(s.at("calls"), 1);
    }
  }
  std::printf("resume after SIGKILL: %s ms (stall %s ms), %d frames resent\n",
              resume_ms.dump().c_str(), recovery.at("stall_ms").dump().c_str(),
              recovery.at("frames_resent").get<int>());
}

// A stylize stream on replica A, uninterrupted on B for reference.
class StylizeResumeTest : public ReplicasTest {
 protected:
  void SetUp() override {
    ReplicasTest::SetUp();
    ASSERT_TRUE(StartServers(2, Path("bank")));
    content_ = BundledClip("bye_normal_001").string();
    style_ = BundledClip("bye_old_001").string();
    const ProcessResult ref =
        Client({"stylize", "--server", servers_[1]->address(), "--in", content_,
                "--style-bvh", style_, "-o", Path("ref.bvh")});
    ASSERT_EQ(ref.exit_code, 0) << Describe(ref);
  }

  void ExpectSameAsReference(const std::string& path) {
    const motion::Motion content = ReadClip(content_);
    const motion::Motion out = ReadClip(path);
    const motion::Motion ref = ReadClip(Path("ref.bvh"));
    ASSERT_EQ(out.num_frames, content.num_frames);
    ASSERT_EQ(ref.num_frames, content.num_frames);
    // The clip fits the resume window: the new call resent from frame 0,
    // so the output is the uninterrupted one (to the BVH text's rounding).
    EXPECT_LT(MaxRotationDifference(out, ref), 1e-4);
  }

  std::string content_;
  std::string style_;
};

TEST_F(StylizeResumeTest, KilledReplicaResumesExactlyOnTheOther) {
  const std::string killed = servers_[0]->address();
  Background run(
      ClientArgv({"stylize", "--server", Spec(), "--in", content_,
                  "--style-bvh", style_, "--realtime", "-o", Path("out.bvh")}));
  std::this_thread::sleep_for(1500ms);
  servers_[0]->Signal(SIGKILL);
  const ProcessResult r = run.Wait();
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.out, HasSubstr("resumed: " + killed + " broke"));
  EXPECT_THAT(r.out,
              HasSubstr(servers_[1]->address() + " resent from input frame 0"));
  ExpectSameAsReference(Path("out.bvh"));
}

TEST_F(StylizeResumeTest, StreamCancelledAtTheDrainDeadlineResumes) {
  // A third replica that drains quickly, first in the list.
  ServerProcess* draining = StartServer(Path("bank"), {"--drain-timeout=0.3s"});
  ASSERT_NE(draining, nullptr);
  const std::string spec = draining->address() + "," + servers_[1]->address();
  Background run(
      ClientArgv({"stylize", "--server", spec, "--in", content_, "--style-bvh",
                  style_, "--realtime", "-o", Path("out.bvh")}));
  std::this_thread::sleep_for(1200ms);
  draining->Signal(SIGTERM);
  const ProcessResult r = run.Wait();
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.out, HasSubstr("resumed: " + draining->address() + " broke"));
  ExpectSameAsReference(Path("out.bvh"));
  const absl::StatusOr<int> exit_code = draining->WaitExit(10s);
  ASSERT_TRUE(exit_code.ok()) << exit_code.status();
  EXPECT_EQ(*exit_code, 0);
}

TEST_F(StylizeResumeTest, PythonClientResumesOnTheOtherReplica) {
  if (std::string(GESTYLE_PYTHON).empty()) {
    GTEST_SKIP() << "no python3 with grpcio and protobuf was found at "
                    "configure time (see GESTYLE_PYTHON)";
  }
  const std::string killed = servers_[0]->address();
  Background run({GESTYLE_PYTHON,
                  GESTYLE_PYTHON_CLIENT_DIR "/example_stream.py", "--server",
                  Spec(), "--in", content_, "--style-bvh", style_, "--realtime",
                  "-o", Path("py.bvh")});
  std::this_thread::sleep_for(1500ms);
  servers_[0]->Signal(SIGKILL);
  const ProcessResult r = run.Wait();
  ASSERT_EQ(r.exit_code, 0) << Describe(r);
  EXPECT_THAT(r.out, HasSubstr("resumed: " + killed + " broke"));
  EXPECT_THAT(r.out, HasSubstr("stylized 111 frames"));
  ExpectSameAsReference(Path("py.bvh"));
}

TEST_F(ReplicasTest, BothClientsResumeLongStreamsFromTheBandsContext) {
  ASSERT_TRUE(StartServers(2, Path("bank")));
  // 10 s of content at 30 fps: past the smallest resume window (173 frames
  // at 30 fps), so resumed calls resend only the band's context.
  const motion::Motion clip = ReadClip(BundledClip("bye_normal_001").string());
  motion::Motion looped = clip;
  looped.Resize(300);
  for (int f = 0; f < 300; ++f) {
    for (int j = 0; j < clip.num_joints(); ++j) {
      looped.rotation(f, j) = clip.rotation(f % clip.num_frames, j);
      looped.translation(f, j) = clip.translation(f % clip.num_frames, j);
    }
  }
  const std::string content = Path("long.bvh");
  ASSERT_TRUE(motion::WriteBvhFile(looped, content).ok());
  const std::string style = BundledClip("bye_old_001").string();
  const ProcessResult ref =
      Client({"stylize", "--server", servers_[1]->address(), "--in", content,
              "--style-bvh", style, "-o", Path("ref.bvh")});
  ASSERT_EQ(ref.exit_code, 0) << Describe(ref);

  const std::string killed = servers_[0]->address();
  Background cpp(ClientArgv({"stylize", "--server", Spec(), "--in", content,
                             "--style-bvh", style, "--realtime",
                             "--resume-window", "0", "-o", Path("cpp.bvh")}));
  std::unique_ptr<Background> py;
  if (!std::string(GESTYLE_PYTHON).empty()) {
    py = std::make_unique<Background>(std::vector<std::string>{
        GESTYLE_PYTHON, GESTYLE_PYTHON_CLIENT_DIR "/example_stream.py",
        "--server", Spec(), "--in", content, "--style-bvh", style, "--realtime",
        "--resume-window", "0", "-o", Path("py.bvh")});
  }
  std::this_thread::sleep_for(7500ms);
  servers_[0]->Signal(SIGKILL);
  std::vector<std::pair<std::string, ProcessResult>> runs;
  runs.emplace_back("cpp.bvh", cpp.Wait());
  if (py) runs.emplace_back("py.bvh", py->Wait());
  const motion::Motion reference = ReadClip(Path("ref.bvh"));
  for (const auto& [file, r] : runs) {
    SCOPED_TRACE(file);
    ASSERT_EQ(r.exit_code, 0) << Describe(r);
    EXPECT_THAT(r.out, HasSubstr("resumed: " + killed + " broke"));
    // Resent from the context before the missing frame, not from 0.
    EXPECT_THAT(r.out, Not(HasSubstr("resent from input frame 0;")));
    EXPECT_THAT(r.out, Not(HasSubstr("resent from input frame 0\n")));
    const motion::Motion out = ReadClip(Path(file));
    ASSERT_EQ(out.num_frames, 300);
    // Every frame is in its place: before the break identical, after it
    // within the seam error of the random model (see resume_test.cc) above
    // the Hips; the legs within the foot lock's re-planting at the seam.
    const auto [difference, legs] = MaxDifferenceBodyAndLegs(out, reference);
    EXPECT_LT(difference, 0.02);
    EXPECT_LT(legs, 0.5);
    // The resumed call says where it starts (StreamConfig.start_frame), so
    // its token positions continue the uninterrupted stream's: from the
    // first frame it made, the body is the reference's to rounding (with
    // positions restarted at 0 the random model is off by ~1e-3 rad).
    const std::smatch seam = [&] {
      std::smatch m;
      static const std::regex kSeam("broke .*before output frame ([0-9]+)");
      std::regex_search(r.out, m, kSeam);
      return m;
    }();
    ASSERT_FALSE(seam.empty()) << r.out;
    const int64_t first_resumed = std::stoll(seam[1].str());
    const double after_seam =
        MaxDifferenceBodyAndLegs(out, reference, first_resumed).first;
    EXPECT_LT(after_seam, kResumedBodyBound);
    std::printf(
        "%s: resumed from the band's context, max rotation "
        "difference to the uninterrupted stream %.2e rad above the Hips "
        "(%.2e from output frame %lld, the resumed call's), %.2e in the "
        "legs\n%s",
        file.c_str(), difference, after_seam,
        static_cast<long long>(first_resumed), legs, r.out.c_str());
  }
}

// Certificates and a token for the TLS tests, made with openssl.
class SecureTest : public ReplicasTest {
 protected:
  void SetUp() override {
    ReplicasTest::SetUp();
    for (const char* cmd : {
             "openssl req -x509 -newkey ec -pkeyopt "
             "ec_paramgen_curve:prime256v1 -nodes -keyout ca.key -out ca.pem "
             "-days 1 -subj /CN=gestyle-test-ca",
             "openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 "
             "-nodes -keyout server.key -out server.csr -subj /CN=localhost",
             "printf 'subjectAltName=IP:127.0.0.1,DNS:localhost\\n' > "
             "server.ext",
             "openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key "
             "-CAcreateserial -out server.pem -days 1 -extfile server.ext",
             "openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 "
             "-nodes -keyout client.key -out client.csr -subj /CN=client",
             "printf 'extendedKeyUsage=clientAuth\\n' > client.ext",
             "openssl x509 -req -in client.csr -CA ca.pem -CAkey ca.key "
             "-CAcreateserial -out client.pem -days 1 -extfile client.ext",
             "printf 'token-for-tests\\n' > token",
         }) {
      const ProcessResult r =
          RunProcess({"/bin/sh", "-c",
                      "cd '" + dir_.string() + "' && " + std::string(cmd)},
                     20s);
      ASSERT_EQ(r.exit_code, 0) << cmd << "\n" << Describe(r);
    }
  }
};

TEST_F(SecureTest, TlsAndTokenFromBothClients) {
  ServerProcess* server = StartServer(
      "",
      {"--tls-cert=" + Path("server.pem"), "--tls-key=" + Path("server.key"),
       "--auth-token-file=" + Path("token"), "--health-listen=127.0.0.1:0"});
  ASSERT_NE(server, nullptr);
  const std::string address = server->address();
  const std::vector<std::string> tls = {"--server", address, "--tls-ca",
                                        Path("ca.pem")};
  auto with = [&](std::vector<std::string> args,
                  const std::vector<std::string>& more) {
    args.insert(args.end(), more.begin(), more.end());
    return args;
  };

  const ProcessResult ok =
      Client(with({"model-info", "--auth-token-file", Path("token")}, tls));
  EXPECT_EQ(ok.exit_code, 0) << Describe(ok);
  const ProcessResult no_token = Client(with({"model-info"}, tls));
  EXPECT_EQ(no_token.exit_code, 1) << Describe(no_token);
  EXPECT_THAT(no_token.err, HasSubstr("UNAUTHENTICATED"));
  const ProcessResult wrong =
      Client(with({"model-info", "--auth-token", "nope"}, tls));
  EXPECT_EQ(wrong.exit_code, 1) << Describe(wrong);
  EXPECT_THAT(wrong.err, HasSubstr("UNAUTHENTICATED"));
  const ProcessResult plaintext =
      Client({"model-info", "--server", address, "--auth-token-file",
              Path("token"), "--timeout", "5"});
  EXPECT_EQ(plaintext.exit_code, 1) << Describe(plaintext);
  EXPECT_THAT(plaintext.err, HasSubstr("UNAVAILABLE"));

  // The streaming paths carry the token too.
  const ProcessResult load =
      Client(with({"load", "--streams", "2", "--duration", "1", "--quiet",
                   "--auth-token-file", Path("token")},
                  tls));
  EXPECT_EQ(load.exit_code, 0) << Describe(load);
  const ProcessResult stylize =
      Client(with({"stylize", "--in", BundledClip("bye_normal_001").string(),
                   "--style-bvh", BundledClip("bye_old_001").string(), "-o",
                   Path("tls.bvh"), "--auth-token-file", Path("token")},
                  tls));
  EXPECT_EQ(stylize.exit_code, 0) << Describe(stylize);

  if (!std::string(GESTYLE_PYTHON).empty()) {
    const ProcessResult py = RunProcess(
        {GESTYLE_PYTHON, GESTYLE_PYTHON_CLIENT_DIR "/example_stream.py",
         "--server", address, "--tls-ca", Path("ca.pem"), "--auth-token-file",
         Path("token"), "--in", BundledClip("bye_normal_001").string(),
         "--style-bvh", BundledClip("bye_old_001").string(), "-o",
         Path("py.bvh")},
        kCommandTimeout);
    EXPECT_EQ(py.exit_code, 0) << Describe(py);
    const ProcessResult py_no_token = RunProcess(
        {GESTYLE_PYTHON, GESTYLE_PYTHON_CLIENT_DIR "/example_stream.py",
         "--server", address, "--tls-ca", Path("ca.pem"), "--in",
         BundledClip("bye_normal_001").string(), "--style-bvh",
         BundledClip("bye_old_001").string(), "-o", Path("py2.bvh")},
        kCommandTimeout);
    EXPECT_EQ(py_no_token.exit_code, 1) << Describe(py_no_token);
    EXPECT_THAT(py_no_token.err, HasSubstr("UNAUTHENTICATED"));
  }
}

TEST_F(SecureTest, MutualTlsNeedsTheClientCertificate) {
  ServerProcess* server =
      StartServer("", {"--tls-cert=" + Path("server.pem"),
                       "--tls-key=" + Path("server.key"),
                       "--tls-client-ca=" + Path("ca.pem")});
  ASSERT_NE(server, nullptr);
  const ProcessResult with_cert = Client(
      {"model-info", "--server", server->address(), "--tls-ca", Path("ca.pem"),
       "--tls-cert", Path("client.pem"), "--tls-key", Path("client.key")});
  EXPECT_EQ(with_cert.exit_code, 0) << Describe(with_cert);
  const ProcessResult without =
      Client({"model-info", "--server", server->address(), "--tls-ca",
              Path("ca.pem"), "--timeout", "5"});
  EXPECT_EQ(without.exit_code, 1) << Describe(without);
  EXPECT_THAT(without.err, HasSubstr("UNAVAILABLE"));
}

}  // namespace
}  // namespace gestyle::testing
