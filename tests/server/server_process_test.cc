// gestyle-server as a process: SIGTERM drains, --bank-dir survives a
// restart, a corrupt persisted bank is skipped.
#include <signal.h>

#include <filesystem>
#include <fstream>
#include <future>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "gestyle/motion/bvh.h"
#include "gmock/gmock.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "server_fixture.h"
#include "testing/process.h"

namespace gestyle::server {
namespace {

using gestyle::testing::ServerProcess;
using ::testing::HasSubstr;
using testing::MakeBlock;
using testing::ReadText;
using testing::StreamConfigRequest;

std::unique_ptr<ServerProcess> StartServer(std::vector<std::string> extra) {
  std::vector<std::string> argv = {GESTYLE_SERVER_BIN, "--listen=127.0.0.1:0",
                                   "--random-init=3",
                                   "--styles-dir=", "--metrics-listen="};
  argv.insert(argv.end(), extra.begin(), extra.end());
  absl::StatusOr<std::unique_ptr<ServerProcess>> server =
      ServerProcess::Start(argv, std::chrono::seconds(30));
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? *std::move(server) : nullptr;
}

// The server's log (its stderr) as JSON objects, one a line; a line that
// is not a JSON object with a level fails the test (issue 29 item 11).
std::vector<nlohmann::json> ReadLog(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::vector<nlohmann::json> lines;
  std::string line;
  while (std::getline(in, line)) {
    const nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
    EXPECT_TRUE(j.is_object() && j.contains("level") && j.contains("event"))
        << "not a log line: " << line;
    if (j.is_object()) lines.push_back(j);
  }
  return lines;
}

// The lines of event `event`.
std::vector<nlohmann::json> Events(const std::vector<nlohmann::json>& log,
                                   const std::string& event) {
  std::vector<nlohmann::json> out;
  for (const nlohmann::json& j : log) {
    if (j.value("event", "") == event) out.push_back(j);
  }
  return out;
}

std::filesystem::path LogPath(const std::string& test) {
  return std::filesystem::temp_directory_path() /
         absl::StrCat("gestyle_", test, "_", ::getpid(), ".log");
}

std::string RegisterClip(v1::GestyleService::Stub* stub,
                         const std::string& text) {
  grpc::ClientContext ctx;
  v1::StyleInfo info;
  auto writer = stub->RegisterStyle(&ctx, &info);
  v1::RegisterStyleRequest req;
  req.mutable_header()->set_name("happy");
  req.set_bvh_chunk(text);
  writer->Write(req);
  writer->WritesDone();
  grpc::Status s = writer->Finish();
  EXPECT_TRUE(s.ok()) << s.error_message();
  return info.style_id();
}

// grpc.health.v1.Health/Check with the empty service name, by hand (the
// health proto is not shipped with Debian's gRPC): 1 SERVING, 2 NOT_SERVING,
// -1 on an RPC error.
// `service` names the service asked about (HealthCheckRequest.service).
int HealthStatus(const std::shared_ptr<grpc::Channel>& channel,
                 const std::string& service = "") {
  grpc::GenericStub stub(channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  // HealthCheckRequest { string service = 1; }: tag 0x0a, length, bytes.
  std::string encoded;
  if (!service.empty()) {
    encoded.push_back(0x0a);
    encoded.push_back(static_cast<char>(service.size()));
    encoded += service;
  }
  grpc::Slice slice(encoded);
  grpc::ByteBuffer request(&slice, 1);
  grpc::ByteBuffer response;
  std::promise<grpc::Status> done;
  stub.UnaryCall(&ctx, "/grpc.health.v1.Health/Check", grpc::StubOptions(),
                 &request, &response,
                 [&done](grpc::Status s) { done.set_value(std::move(s)); });
  const grpc::Status status = done.get_future().get();
  if (status.error_code() == grpc::StatusCode::NOT_FOUND) return -2;
  if (!status.ok()) return -1;
  std::vector<grpc::Slice> slices;
  if (!response.Dump(&slices).ok()) return -1;
  std::string bytes;
  for (const grpc::Slice& slice : slices) {
    bytes.append(reinterpret_cast<const char*>(slice.begin()), slice.size());
  }
  // HealthCheckResponse { ServingStatus status = 1; }: tag 0x08, varint.
  if (bytes.empty()) return 0;  // status UNKNOWN (default, not encoded)
  return bytes.size() == 2 && bytes[0] == 0x08 ? bytes[1] : -1;
}

TEST(ServerProcessTest, SigtermDrainsOpenStreamsAndRefusesNewOnes) {
  std::unique_ptr<ServerProcess> server = StartServer({"--drain-timeout=20s"});
  ASSERT_NE(server, nullptr);
  auto channel = grpc::CreateChannel(server->address(),
                                     grpc::InsecureChannelCredentials());
  auto stub = v1::GestyleService::NewStub(channel);
  const std::string content_text =
      ReadText(gestyle::testing::BundledClip("bye_normal_001"));
  motion::Motion content = *motion::ParseBvh(content_text, "content");
  const std::string id = RegisterClip(
      stub.get(), ReadText(gestyle::testing::BundledClip("bye_happy_001")));
  // Health answers for the server ("") and per service name; another name
  // is NOT_FOUND (grpc.health.v1).
  EXPECT_EQ(HealthStatus(channel), 1);
  EXPECT_EQ(HealthStatus(channel, "gestyle.v1.GestyleService"), 1);
  EXPECT_EQ(HealthStatus(channel, "no.such.Service"), -2);

  grpc::ClientContext ctx;
  auto stream = stub->Stylize(&ctx);
  v1::StylizeRequest req = StreamConfigRequest(id, content.fps, content_text);
  ASSERT_TRUE(stream->Write(req));
  v1::StylizeResponse resp;
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_ready());
  const int half = content.num_frames / 2;
  *req.mutable_poses() = MakeBlock(content, 0, half);
  ASSERT_TRUE(stream->Write(req));

  EXPECT_EQ(HealthStatus(channel), 1);
  server->Signal(SIGTERM);
  // Health turns NOT_SERVING, then new streams are refused while draining.
  int health = 1;
  for (int attempt = 0; attempt < 200 && health == 1; ++attempt) {
    health = HealthStatus(channel);
    if (health == 1) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(health, 2);
  EXPECT_EQ(HealthStatus(channel, "gestyle.v1.GestyleService"), 2);
  {
    grpc::ClientContext c;
    auto refused = stub->Stylize(&c);
    refused->WritesDone();
    v1::StylizeResponse r;
    while (refused->Read(&r)) {
    }
    grpc::Status st = refused->Finish();
    EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAVAILABLE)
        << st.error_message();
  }

  // The open stream completes with every frame.
  *req.mutable_poses() = MakeBlock(content, half, content.num_frames - half);
  ASSERT_TRUE(stream->Write(req));
  stream->WritesDone();
  int frames = 0;
  int64_t next = 0;
  while (stream->Read(&resp)) {
    if (!resp.has_frames()) continue;
    EXPECT_EQ(static_cast<int64_t>(resp.frames().first_frame()), next);
    next += resp.frames().frame_count();
    frames += resp.frames().frame_count();
  }
  grpc::Status s = stream->Finish();
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(frames, content.num_frames);
  absl::StatusOr<int> code = server->WaitExit(std::chrono::seconds(15));
  ASSERT_TRUE(code.ok()) << code.status();
  EXPECT_EQ(*code, 0);
}

// Issue 29 item 14: a second server on a port in use used to start and share
// it (SO_REUSEPORT); now it refuses to start and says why.
TEST(ServerProcessTest, ASecondServerOnAPortInUseRefusesToStart) {
  std::unique_ptr<ServerProcess> first = StartServer({});
  ASSERT_NE(first, nullptr);
  const gestyle::testing::ProcessResult second = gestyle::testing::RunProcess(
      {GESTYLE_SERVER_BIN, "--listen=" + first->address(), "--random-init=3",
       "--styles-dir=", "--metrics-listen="},
      std::chrono::seconds(30));
  EXPECT_EQ(second.exit_code, 1) << gestyle::testing::Describe(second);
  EXPECT_THAT(second.err, HasSubstr("cannot listen on " + first->address()));
  EXPECT_THAT(second.err, HasSubstr("another server"));
}

// Issue 29 item 11: stdout's start-up lines were plain text; now they are
// lines of the log, JSON with a level and an event, each with its port.
TEST(ServerProcessTest, StdoutHandsOverThePortsInJsonLines) {
  absl::StatusOr<std::unique_ptr<ServerProcess>> started = ServerProcess::Start(
      {GESTYLE_SERVER_BIN, "--listen=127.0.0.1:0", "--random-init=3",
       "--styles-dir=", "--metrics-listen=127.0.0.1:0",
       "--health-listen=127.0.0.1:0"},
      std::chrono::seconds(30));
  ASSERT_TRUE(started.ok()) << started.status();
  const std::unique_ptr<ServerProcess>& server = *started;
  std::vector<std::string> events;
  for (absl::string_view line :
       absl::StrSplit(server->startup_stdout(), '\n', absl::SkipEmpty())) {
    const nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
    ASSERT_TRUE(j.is_object() && j.contains("level") && j.contains("ts"))
        << "not a JSON log line on stdout: " << line;
    events.push_back(j.value("event", ""));
    EXPECT_GT(j.value("port", 0), 0) << line;
    if (events.back() == "listening") {
      EXPECT_EQ(j.value("port", 0), server->port());
      EXPECT_EQ(j.value("level", ""), "info");
    }
  }
  EXPECT_THAT(events, ::testing::ElementsAre("health_listening",
                                             "metrics_listening", "listening"));
}

// Issue 29 item 8: a second server on a bank directory in use refuses to
// start, naming the server that holds it; with --bank-dir-shared on both,
// replicas share it.
TEST(ServerProcessTest, ASecondServerOnABankDirInUseRefusesToStart) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("gestyle_bankdir_lock_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  const std::string bank_flag = "--bank-dir=" + dir.string();
  {
    std::unique_ptr<ServerProcess> first = StartServer({bank_flag});
    ASSERT_NE(first, nullptr);
    const gestyle::testing::ProcessResult second = gestyle::testing::RunProcess(
        {GESTYLE_SERVER_BIN, "--listen=127.0.0.1:0", "--random-init=3",
         "--styles-dir=", "--metrics-listen=", bank_flag},
        std::chrono::seconds(30));
    EXPECT_EQ(second.exit_code, 1) << gestyle::testing::Describe(second);
    EXPECT_THAT(second.err, HasSubstr("startup_failed"));
    EXPECT_THAT(second.err, HasSubstr("in use by another gestyle-server (pid " +
                                      std::to_string(first->pid())));
  }
  std::unique_ptr<ServerProcess> a =
      StartServer({bank_flag, "--bank-dir-shared"});
  std::unique_ptr<ServerProcess> b =
      StartServer({bank_flag, "--bank-dir-shared"});
  EXPECT_NE(a, nullptr);
  EXPECT_NE(b, nullptr);
  std::filesystem::remove_all(dir);
}

TEST(ServerProcessTest, BankDirSurvivesRestartAndSkipsCorruptFiles) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("gestyle_bankdir_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  const std::string bank_flag = "--bank-dir=" + dir.string();
  std::string id;
  {
    std::unique_ptr<ServerProcess> server = StartServer({bank_flag});
    ASSERT_NE(server, nullptr);
    auto stub = v1::GestyleService::NewStub(grpc::CreateChannel(
        server->address(), grpc::InsecureChannelCredentials()));
    id = RegisterClip(stub.get(),
                      ReadText(gestyle::testing::BundledClip("bye_happy_001")));
    ASSERT_FALSE(id.empty());
  }
  {
    std::ofstream corrupt(dir / "0123456789abcdef0123456789abcdef.style");
    corrupt << "gestyle-style 1\nclip ../../etc/passwd\n";
  }
  std::unique_ptr<ServerProcess> server = StartServer({bank_flag});
  ASSERT_NE(server, nullptr);
  auto stub = v1::GestyleService::NewStub(grpc::CreateChannel(
      server->address(), grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  v1::GetStyleRequest req;
  req.set_style_id(id);
  v1::StyleInfo info;
  grpc::Status s = stub->GetStyle(&ctx, req, &info);
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(info.name(), "happy");
  grpc::ClientContext list_ctx;
  v1::ListStylesResponse list;
  ASSERT_TRUE(stub->ListStyles(&list_ctx, {}, &list).ok());
  EXPECT_EQ(list.styles_size(), 1) << "the corrupt file is skipped";
  EXPECT_TRUE(server->Alive());
  server.reset();
  std::filesystem::remove_all(dir);
}

// Issue 29 item 11: a stream cut at the drain deadline was logged
// "code":0,"peer":"unknown" while its client saw UNAVAILABLE; start-up
// lines were plain text; RegisterStyle left no line. Every line is JSON with
// a level, codes are names, and each call's end and each change to the bank
// is logged with its peer.
TEST(ServerProcessTest, TheLogSaysWhatClientsSawInJsonLines) {
  const std::filesystem::path log_path = LogPath("drain_cut");
  std::vector<std::string> argv = {
      GESTYLE_SERVER_BIN, "--listen=127.0.0.1:0", "--random-init=3",
      "--styles-dir=",    "--metrics-listen=",    "--drain-timeout=1s"};
  absl::StatusOr<std::unique_ptr<ServerProcess>> started =
      ServerProcess::Start(argv, std::chrono::seconds(30), log_path.string());
  ASSERT_TRUE(started.ok()) << started.status();
  std::unique_ptr<ServerProcess> server = *std::move(started);
  auto stub = v1::GestyleService::NewStub(grpc::CreateChannel(
      server->address(), grpc::InsecureChannelCredentials()));
  const std::string content_text =
      ReadText(gestyle::testing::BundledClip("bye_normal_001"));
  motion::Motion content = *motion::ParseBvh(content_text, "content");
  const std::string id = RegisterClip(
      stub.get(), ReadText(gestyle::testing::BundledClip("bye_happy_001")));
  // A stream left open (never half-closed) past the drain deadline.
  grpc::ClientContext ctx;
  auto stream = stub->Stylize(&ctx);
  v1::StylizeRequest req = StreamConfigRequest(id, content.fps, content_text);
  ASSERT_TRUE(stream->Write(req));
  v1::StylizeResponse resp;
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_ready());
  *req.mutable_poses() = MakeBlock(content, 0, content.num_frames / 2);
  ASSERT_TRUE(stream->Write(req));
  server->Signal(SIGTERM);
  while (stream->Read(&resp)) {
  }
  const grpc::Status cut = stream->Finish();
  EXPECT_EQ(cut.error_code(), grpc::StatusCode::UNAVAILABLE)
      << cut.error_message();
  absl::StatusOr<int> code = server->WaitExit(std::chrono::seconds(15));
  ASSERT_TRUE(code.ok()) << code.status();

  const std::vector<nlohmann::json> log = ReadLog(log_path);
  std::filesystem::remove(log_path);
  const std::vector<nlohmann::json> listening = Events(log, "listening");
  ASSERT_EQ(listening.size(), 1u);
  EXPECT_EQ(listening[0]["port"], server->port());
  EXPECT_EQ(listening[0]["level"], "info");
  const std::vector<nlohmann::json> ends = Events(log, "stream_end");
  ASSERT_EQ(ends.size(), 1u);
  EXPECT_EQ(ends[0]["code"], "UNAVAILABLE");
  EXPECT_EQ(ends[0]["level"], "warning");
  EXPECT_THAT(std::string(ends[0]["message"]), HasSubstr("drain deadline"));
  EXPECT_THAT(std::string(ends[0]["peer"]), HasSubstr("127.0.0.1:"));
  EXPECT_EQ(Events(log, "drain_deadline").size(), 1u);
  // RegisterStyle's end, with its peer.
  bool registered = false;
  for (const nlohmann::json& j : Events(log, "call_end")) {
    if (j["method"] != "RegisterStyle") continue;
    registered = true;
    EXPECT_EQ(j["code"], "OK");
    EXPECT_THAT(std::string(j["peer"]), HasSubstr("127.0.0.1:"));
  }
  EXPECT_TRUE(registered);
  const std::vector<nlohmann::json> audit = Events(log, "style_registered");
  ASSERT_EQ(audit.size(), 1u);
  EXPECT_EQ(audit[0]["style"], id);
  EXPECT_EQ(audit[0]["name"], "happy");
  EXPECT_EQ(audit[0]["created"], true);
  EXPECT_THAT(std::string(audit[0]["peer"]), HasSubstr("127.0.0.1:"));
}

// Issue 32 item 4: a stream that goes idle after a Flush and more frames
// sends its held frames before the idle timeout ends it, and its log line
// counts the whole stream's frames (it said frames_out 0).
TEST(ServerProcessTest, AnIdleStreamsHeldFramesAreSentAndLogged) {
  const std::filesystem::path log_path = LogPath("idle_end");
  std::vector<std::string> argv = {
      GESTYLE_SERVER_BIN, "--listen=127.0.0.1:0", "--random-init=3",
      "--styles-dir=",    "--metrics-listen=",    "--idle-timeout=1s"};
  absl::StatusOr<std::unique_ptr<ServerProcess>> started =
      ServerProcess::Start(argv, std::chrono::seconds(30), log_path.string());
  ASSERT_TRUE(started.ok()) << started.status();
  std::unique_ptr<ServerProcess> server = *std::move(started);
  auto stub = v1::GestyleService::NewStub(grpc::CreateChannel(
      server->address(), grpc::InsecureChannelCredentials()));
  const std::string content_text =
      ReadText(gestyle::testing::BundledClip("bye_normal_001"));
  motion::Motion content = *motion::ParseBvh(content_text, "content");
  const std::string id = RegisterClip(
      stub.get(), ReadText(gestyle::testing::BundledClip("bye_happy_001")));
  grpc::ClientContext ctx;
  auto stream = stub->Stylize(&ctx);
  v1::StylizeRequest req = StreamConfigRequest(id, content.fps, content_text);
  ASSERT_TRUE(stream->Write(req));
  v1::StylizeResponse resp;
  ASSERT_TRUE(stream->Read(&resp));
  ASSERT_TRUE(resp.has_ready());
  constexpr int kSegment = 20;
  *req.mutable_poses() = MakeBlock(content, 0, kSegment);
  ASSERT_TRUE(stream->Write(req));
  req.mutable_flush();
  ASSERT_TRUE(stream->Write(req));
  *req.mutable_poses() = MakeBlock(content, kSegment, kSegment);
  ASSERT_TRUE(stream->Write(req));
  int64_t frames = 0;
  while (stream->Read(&resp)) frames += resp.frames().frame_count();
  const grpc::Status ended = stream->Finish();
  EXPECT_EQ(ended.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_THAT(ended.error_message(), HasSubstr("held frames were sent first"));
  EXPECT_EQ(frames, 2 * kSegment);
  server->Signal(SIGTERM);
  absl::StatusOr<int> code = server->WaitExit(std::chrono::seconds(15));
  ASSERT_TRUE(code.ok()) << code.status();
  const std::vector<nlohmann::json> log = ReadLog(log_path);
  std::filesystem::remove(log_path);
  const std::vector<nlohmann::json> ends = Events(log, "stream_end");
  ASSERT_EQ(ends.size(), 1u);
  EXPECT_EQ(ends[0]["code"], "DEADLINE_EXCEEDED");
  EXPECT_EQ(ends[0]["frames_in"], 2 * kSegment);
  EXPECT_EQ(ends[0]["frames_out"], 2 * kSegment);
}

// Issue 29 item 14: a token accepted over plaintext gets a warning at start.
TEST(ServerProcessTest, ATokenWithoutTlsIsWarnedAbout) {
  const std::filesystem::path token =
      std::filesystem::temp_directory_path() /
      absl::StrCat("gestyle_token_", ::getpid());
  std::ofstream(token) << "secret-token\n";
  for (const bool with_token : {false, true}) {
    const std::filesystem::path log_path = LogPath("token");
    std::vector<std::string> argv = {GESTYLE_SERVER_BIN, "--listen=127.0.0.1:0",
                                     "--random-init=3",
                                     "--styles-dir=", "--metrics-listen="};
    if (with_token) argv.push_back("--auth-token-file=" + token.string());
    {
      absl::StatusOr<std::unique_ptr<ServerProcess>> server =
          ServerProcess::Start(argv, std::chrono::seconds(30),
                               log_path.string());
      ASSERT_TRUE(server.ok()) << server.status();
    }
    const std::vector<nlohmann::json> log = ReadLog(log_path);
    std::filesystem::remove(log_path);
    const std::vector<nlohmann::json> warned =
        Events(log, "token_over_plaintext");
    ASSERT_EQ(warned.size(), with_token ? 1u : 0u);
    if (with_token) {
      EXPECT_EQ(warned[0]["level"], "warning");
      EXPECT_THAT(std::string(warned[0]["message"]), HasSubstr("--tls-cert"));
      EXPECT_EQ(Events(log, "listening").at(0)["token"], true);
    }
  }
  std::filesystem::remove(token);
}

}  // namespace
}  // namespace gestyle::server
