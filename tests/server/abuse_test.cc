// Abuse cases from the server-hardening review (issue 13), each followed by
// a healthy stream on the same server: clients that stop reading, batch
// work beside live streams, resumed streams, reflection without the token,
// ListStyles paging and the bank-directory quota.
#include <dirent.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/representation.h"
#include "gmock/gmock.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "server_fixture.h"
#include "testing/data.h"
#include "testing/process.h"

namespace gestyle::server {
namespace {

using gestyle::testing::ServerProcess;
using ::testing::HasSubstr;
using testing::MakeBlock;
using ::testing::Not;
using testing::ReadText;
using testing::SkeletonOnly;

constexpr char kContent[] = "bye_normal_001";
constexpr char kStyle[] = "bye_happy_001";

std::unique_ptr<ServerProcess> StartServerProcess(
    std::vector<std::string> extra) {
  std::vector<std::string> argv = {GESTYLE_SERVER_BIN, "--listen=127.0.0.1:0",
                                   "--random-init=3",
                                   "--styles-dir=", "--metrics-listen="};
  argv.insert(argv.end(), extra.begin(), extra.end());
  absl::StatusOr<std::unique_ptr<ServerProcess>> server =
      ServerProcess::Start(argv, std::chrono::seconds(30));
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? *std::move(server) : nullptr;
}

// The pid of this process's child gestyle-server (ServerProcess does not
// expose it); 0 when there is none.
pid_t ChildServerPid() {
  DIR* proc = opendir("/proc");
  if (proc == nullptr) return 0;
  pid_t found = 0;
  while (dirent* e = readdir(proc)) {
    int pid = 0;
    if (!absl::SimpleAtoi(e->d_name, &pid)) continue;
    std::ifstream stat(std::string("/proc/") + e->d_name + "/stat");
    std::string line;
    std::getline(stat, line);
    // pid (comm) state ppid ...
    const size_t close = line.rfind(')');
    const size_t open = line.find('(');
    if (close == std::string::npos || open == std::string::npos) continue;
    const std::string comm = line.substr(open + 1, close - open - 1);
    std::vector<std::string> rest = absl::StrSplit(line.substr(close + 2), ' ');
    int ppid = 0;
    if (rest.size() > 1 && absl::SimpleAtoi(rest[1], &ppid) &&
        ppid == getpid() && comm == "gestyle-server") {
      found = pid;
      break;
    }
  }
  closedir(proc);
  return found;
}

// Resident set size of `pid` in bytes (from /proc/<pid>/statm), -1 if it
// cannot be read.
int64_t ResidentBytes(pid_t pid) {
  std::ifstream statm("/proc/" + std::to_string(pid) + "/statm");
  int64_t pages = 0, resident = -1;
  if (!(statm >> pages >> resident)) return -1;
  return resident * sysconf(_SC_PAGESIZE);
}

// A channel of its own (its own TCP connection), as a separate client has.
std::shared_ptr<grpc::Channel> OwnChannel(const std::string& address) {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(),
                                   args);
}

class AbuseProcessTest : public ::testing::Test {
 protected:
  void SetUp() override {
    content_text_ = ReadText(gestyle::testing::BundledClip(kContent));
    absl::StatusOr<motion::Motion> content =
        motion::ParseBvh(content_text_, kContent);
    ASSERT_TRUE(content.ok()) << content.status();
    content_ = *std::move(content);
    style_text_ = ReadText(gestyle::testing::BundledClip(kStyle));
  }

  // Registers the style clip on `server`; its id.
  std::string RegisterStyle(const std::string& address,
                            const std::string& token = "") {
    auto stub = v1::GestyleService::NewStub(
        grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
    grpc::ClientContext ctx;
    if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + token);
    v1::StyleInfo info;
    auto writer = stub->RegisterStyle(&ctx, &info);
    v1::RegisterStyleRequest req;
    req.mutable_header()->set_name("happy");
    req.set_bvh_chunk(style_text_);
    writer->Write(req);
    writer->WritesDone();
    grpc::Status s = writer->Finish();
    EXPECT_TRUE(s.ok()) << s.error_message();
    return info.style_id();
  }

  v1::StreamConfig Config(const std::string& style_id) const {
    v1::StreamConfig c;
    c.set_style_id(style_id);
    c.set_input_fps(content_.fps);
    c.set_lookahead_tokens(0);
    c.set_skeleton_bvh(SkeletonOnly(content_text_));
    return c;
  }
  // One whole stream of the content clip, read to the end: its status, and
  // the number of frames received in `frames`.
  grpc::Status HealthyStream(v1::GestyleService::Stub* stub,
                             const std::string& style_id, int* frames,
                             const std::string& token = "") {
    grpc::ClientContext ctx;
    if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + token);
    ctx.set_deadline(std::chrono::system_clock::now() +
                     std::chrono::seconds(60));
    int64_t received = 0;
    const grpc::Status s = testing::StreamClip(stub, &ctx, Config(style_id),
                                               content_, 8, &received);
    *frames = static_cast<int>(received);
    return s;
  }
  std::string content_text_;
  motion::Motion content_;
  std::string style_text_;
};

// Item 2: four clients that write but never read fill --max-streams 4.
// The server stops reading them once their output is bounded, cancels each
// with RESOURCE_EXHAUSTED once its write has made no progress for
// --idle-timeout, and then serves a fifth client; the server's memory stays
// bounded throughout.
TEST_F(AbuseProcessTest, ClientsThatStopReadingAreCutAndFreeTheirSlots) {
#if defined(__SANITIZE_ADDRESS__)
  // The stall detection runs against wall-clock timeouts, which the
  // sanitizers' 3-10x slowdown turns into a race; the release suite runs it.
  GTEST_SKIP() << "timing-based stalled-client case: run in the release "
                  "build, not under ASan";
#endif
  constexpr int kStalled = 4;
  std::unique_ptr<ServerProcess> server = StartServerProcess(
      {"--max-streams=4", "--idle-timeout=2s", "--max-unsent-bytes=262144"});
  ASSERT_NE(server, nullptr);
  const pid_t pid = ChildServerPid();
  ASSERT_GT(pid, 0);
  const std::string style_id = RegisterStyle(server->address());
  auto stub = v1::GestyleService::NewStub(OwnChannel(server->address()));
  int frames = 0;
  grpc::Status warm = HealthyStream(stub.get(), style_id, &frames);
  ASSERT_TRUE(warm.ok()) << warm.error_message();
  ASSERT_EQ(frames, content_.num_frames);
  const int64_t rss_start = ResidentBytes(pid);
  ASSERT_GT(rss_start, 0);

  // Each stalled client: a writer thread that writes frames and never reads
  // a reply, until the server gives up on the stream (or 1M frames, far
  // beyond any bound). Once the fifth client has been served, each reads
  // what it had been sent, so it can see the status the server ended it
  // with.
  struct Stalled {
    std::unique_ptr<v1::GestyleService::Stub> stub;
    grpc::ClientContext ctx;
    std::unique_ptr<
        grpc::ClientReaderWriter<v1::StylizeRequest, v1::StylizeResponse>>
        stream;
    std::thread writer;
    int64_t frames_written = 0;
  };
  std::vector<std::unique_ptr<Stalled>> stalled;
  for (int i = 0; i < kStalled; ++i) {
    auto c = std::make_unique<Stalled>();
    c->stub = v1::GestyleService::NewStub(OwnChannel(server->address()));
    c->ctx.set_deadline(std::chrono::system_clock::now() +
                        std::chrono::seconds(60));
    c->stream = c->stub->Stylize(&c->ctx);
    Stalled* raw = c.get();
    c->writer = std::thread([this, raw, style_id] {
      v1::StylizeRequest req;
      *req.mutable_config() = Config(style_id);
      if (!raw->stream->Write(req)) return;
      int64_t f = 0;
      while (f < (1 << 20)) {
        const int at = static_cast<int>(f % (content_.num_frames - 8));
        v1::StylizeRequest block;
        *block.mutable_poses() = MakeBlock(content_, at, 8);
        block.mutable_poses()->set_first_frame(f);
        if (!raw->stream->Write(block)) break;
        f += 8;
      }
      raw->frames_written = f;
    });
    stalled.push_back(std::move(c));
  }

  // A fifth client retries until it is served; the server's RSS is sampled
  // meanwhile. The bound on the wait only catches a server that never frees
  // the slots (before the fix they were held forever).
  int64_t rss_peak = rss_start;
  bool served = false;
  const auto start = std::chrono::steady_clock::now();
  const auto give_up = start + std::chrono::seconds(60);
  // Let the stalled streams take their slots first.
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  while (!served && std::chrono::steady_clock::now() < give_up) {
    rss_peak = std::max(rss_peak, ResidentBytes(pid));
    grpc::Status s = HealthyStream(stub.get(), style_id, &frames);
    if (s.ok()) {
      served = true;
      EXPECT_EQ(frames, content_.num_frames);
    } else {
      ASSERT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
          << s.error_message();
      ASSERT_THAT(s.error_message(), HasSubstr("max-streams"));
      for (int k = 0; k < 5; ++k) {
        rss_peak = std::max(rss_peak, ResidentBytes(pid));
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
    }
  }
  const double served_after =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  rss_peak = std::max(rss_peak, ResidentBytes(pid));
  EXPECT_TRUE(served);
  // Every writer first: a writer stops only when the server has ended its
  // stream (or at the deadline). Reading a stream the server has not cut
  // yet would unblock its output and let it run on.
  for (const auto& c : stalled) c->writer.join();
  for (int i = 0; i < kStalled; ++i) {
    SCOPED_TRACE(i);
    Stalled& c = *stalled[i];
    v1::StylizeResponse resp;
    while (c.stream->Read(&resp)) {
    }
    const grpc::Status s = c.stream->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
        << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr("client stopped reading"));
    // The server stopped reading: the client could not write without end.
    EXPECT_LT(c.frames_written, 1 << 20);
  }
  const int64_t growth = rss_peak - rss_start;
  std::printf(
      "stalled clients: fifth served after %.2f s; server RSS %.1f MB at "
      "start, peak growth %.2f MB; frames written per stalled client:",
      served_after, rss_start / 1e6, growth / 1e6);
  for (const auto& c : stalled) {
    std::printf(" %lld", static_cast<long long>(c->frames_written));
  }
  std::printf("\n");
#if defined(__SANITIZE_THREAD__)
  // ThreadSanitizer's allocator and shadow memory grow with every block a
  // stream touches (about 6x here), so the bound is for the real server.
  std::printf("ThreadSanitizer build: the RSS bound is not checked\n");
#else
  EXPECT_LE(growth, int64_t{16} << 20);
#endif
  // And the server is healthy afterwards.
  grpc::Status after = HealthyStream(stub.get(), style_id, &frames);
  EXPECT_TRUE(after.ok()) << after.error_message();
  EXPECT_EQ(frames, content_.num_frames);
}

// One call of `method` through a generic stub (no generated code: the
// reflection and health protos are not installed): `request` (serialized)
// sent once, then half-close; the status and the replies, concatenated.
struct RawCall {
  grpc::Status status;
  std::string replies;
  int messages = 0;
};

RawCall CallRaw(const std::string& address, const std::string& method,
                const std::string& request, const std::string& token) {
  RawCall out;
  grpc::GenericStub stub(
      grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
  grpc::CompletionQueue cq;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + token);
  std::unique_ptr<grpc::GenericClientAsyncReaderWriter> call =
      stub.PrepareCall(&ctx, method, &cq);
  // One operation at a time: each waits for its own completion.
  auto await = [&cq](intptr_t tag) {
    void* got = nullptr;
    bool ok = false;
    EXPECT_TRUE(cq.Next(&got, &ok));
    EXPECT_EQ(reinterpret_cast<intptr_t>(got), tag);
    return ok;
  };
  call->StartCall(reinterpret_cast<void*>(1));
  if (await(1)) {
    const grpc::Slice slice(request);
    const grpc::ByteBuffer buffer(&slice, 1);
    call->Write(buffer, reinterpret_cast<void*>(2));
    await(2);
    call->WritesDone(reinterpret_cast<void*>(3));
    await(3);
    for (;;) {
      grpc::ByteBuffer reply;
      call->Read(&reply, reinterpret_cast<void*>(4));
      if (!await(4)) break;
      std::vector<grpc::Slice> slices;
      EXPECT_TRUE(reply.Dump(&slices).ok());
      for (const grpc::Slice& s : slices) {
        out.replies.append(reinterpret_cast<const char*>(s.begin()), s.size());
      }
      ++out.messages;
    }
  }
  call->Finish(&out.status, reinterpret_cast<void*>(5));
  await(5);
  cq.Shutdown();
  void* tag;
  bool ok;
  while (cq.Next(&tag, &ok)) {
  }
  return out;
}

// Item 6: with --auth-token-file, server reflection needs the token like
// every GestyleService call; health checks stay open for probes.
TEST_F(AbuseProcessTest, ReflectionNeedsTheTokenAndHealthDoesNot) {
  const std::string token = "s3cret-token";
  const std::string token_file = ::testing::TempDir() + "/abuse_token";
  {
    std::ofstream out(token_file);
    out << token << "\n";
  }
  std::unique_ptr<ServerProcess> server =
      StartServerProcess({"--auth-token-file=" + token_file});
  ASSERT_NE(server, nullptr);
  constexpr char kReflection[] =
      "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo";
  // ServerReflectionRequest{list_services (field 7) = "*"}.
  const std::string list_services("\x3a\x01*", 3);
  const RawCall refused =
      CallRaw(server->address(), kReflection, list_services, "");
  EXPECT_EQ(refused.status.error_code(), grpc::StatusCode::UNAUTHENTICATED)
      << refused.status.error_message();
  EXPECT_THAT(refused.status.error_message(), HasSubstr("bearer token"));
  EXPECT_THAT(refused.replies, Not(HasSubstr("gestyle")));
  const RawCall wrong =
      CallRaw(server->address(), kReflection, list_services, "not-it");
  EXPECT_EQ(wrong.status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(wrong.replies, Not(HasSubstr("gestyle")));
  const RawCall allowed =
      CallRaw(server->address(), kReflection, list_services, token);
  EXPECT_TRUE(allowed.status.ok()) << allowed.status.error_message();
  EXPECT_EQ(allowed.messages, 1);
  EXPECT_THAT(allowed.replies, HasSubstr("gestyle.v1.GestyleService"));
  // HealthCheckRequest{} -> HealthCheckResponse{status: SERVING (1)}.
  const RawCall health =
      CallRaw(server->address(), "/grpc.health.v1.Health/Check", "", "");
  EXPECT_TRUE(health.status.ok()) << health.status.error_message();
  EXPECT_EQ(health.replies, std::string("\x08\x01", 2));
  // GestyleService itself still refuses a call without the token...
  auto stub = v1::GestyleService::NewStub(OwnChannel(server->address()));
  int frames = 0;
  EXPECT_EQ(HealthyStream(stub.get(), "", &frames).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  // ...and serves one with it.
  const std::string style_id = RegisterStyle(server->address(), token);
  grpc::Status s = HealthyStream(stub.get(), style_id, &frames, token);
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(frames, content_.num_frames);
}

// The clip `text` with its frames repeated `copies` times (a long clip
// from a short one; the seams do not matter for load).
std::string RepeatFrames(const std::string& text, int copies) {
  const size_t time = text.find("Frame Time:");
  const size_t frames_at = text.find("Frames:");
  const size_t body = text.find('\n', time) + 1;
  int frames = 0;
  EXPECT_TRUE(absl::SimpleAtoi(absl::StripAsciiWhitespace(text.substr(
                                   frames_at + 7, time - frames_at - 7)),
                               &frames));
  std::string out = text.substr(0, frames_at);
  out += "Frames: " + std::to_string(frames * copies) + "\n";
  out += text.substr(time, body - time);
  std::string lines = text.substr(body);
  if (!lines.empty() && lines.back() != '\n') lines += '\n';
  for (int k = 0; k < copies; ++k) out += lines;
  return out;
}

class AbuseTest : public testing::ServerFixture {
 protected:
  void SetUpServer(ServiceOptions options,
                   StyleRegistry::Options registry_options = {}) {
    StartServer(options, registry_options);
    content_text_ = ReadText(gestyle::testing::BundledClip(kContent));
    absl::StatusOr<motion::Motion> content =
        motion::ParseBvh(content_text_, kContent);
    ASSERT_TRUE(content.ok()) << content.status();
    content_ = *std::move(content);
    v1::StyleInfo info;
    grpc::Status s = Register(ReadText(gestyle::testing::BundledClip(kStyle)),
                              "happy", &info);
    ASSERT_TRUE(s.ok()) << s.error_message();
    style_id_ = info.style_id();
  }

  v1::StreamConfig Config() const {
    v1::StreamConfig c;
    c.set_style_id(style_id_);
    c.set_input_fps(content_.fps);
    c.set_lookahead_tokens(0);
    c.set_skeleton_bvh(SkeletonOnly(content_text_));
    return c;
  }

  // A whole stream of the content clip, blocks of 8, read to the end: OK
  // and every frame back in order, or the first thing that went wrong.
  ::testing::AssertionResult HealthyStream() {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() +
                     std::chrono::seconds(60));
    auto stream = stub_->Stylize(&ctx);
    v1::StylizeRequest req;
    *req.mutable_config() = Config();
    stream->Write(req);
    std::thread writer([&] {
      for (int f = 0; f < content_.num_frames; f += 8) {
        v1::StylizeRequest block;
        *block.mutable_poses() =
            MakeBlock(content_, f, std::min(8, content_.num_frames - f));
        if (!stream->Write(block)) break;
      }
      stream->WritesDone();
    });
    v1::StylizeResponse resp;
    int64_t next = 0;
    bool in_order = true;
    while (stream->Read(&resp)) {
      if (!resp.has_frames()) continue;
      in_order =
          in_order && static_cast<int64_t>(resp.frames().first_frame()) == next;
      next += resp.frames().frame_count();
    }
    writer.join();
    grpc::Status s = stream->Finish();
    if (!s.ok()) {
      return ::testing::AssertionFailure()
             << "status " << s.error_code() << ": " << s.error_message();
    }
    if (!in_order || next != content_.num_frames) {
      return ::testing::AssertionFailure()
             << next << " frames of " << content_.num_frames
             << (in_order ? "" : ", out of order");
    }
    return ::testing::AssertionSuccess();
  }

  std::string content_text_;
  motion::Motion content_;
  std::string style_id_;
};

// Item 4: whole-clip work has its own threads and a bounded queue, so two
// large StylizeClip calls (one running, one waiting) leave the streams'
// workers free: whole streams complete while both calls are still in
// progress, a third call beyond the queue is refused, and both calls then
// succeed. (Speed under load is for bench/, not for a test.)
TEST_F(AbuseTest, StreamsKeepFlowingDuringTwoLargeStylizeClips) {
  ServiceOptions options;
  options.workers = 2;
  options.clip_workers = 1;
  options.clip_queue = 1;
  SetUpServer(options);
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  args.SetMaxSendMessageSize(-1);
  auto big_stub = v1::GestyleService::NewStub(grpc::CreateCustomChannel(
      server_address_, grpc::InsecureChannelCredentials(), args));
  // As long as a message may be (16 MiB): the longer each call runs, the
  // surer the streams below finish while both are still in progress, even
  // on a loaded machine.
  constexpr int kCopies = 110;
  const std::string big = RepeatFrames(content_text_, kCopies);
  ASSERT_LT(big.size(), size_t{16} << 20);
  std::atomic<int> clips_done{0};
  grpc::Status clip_status[2];
  std::vector<std::thread> clips;
  // Waits until `done` or no clip call has finished; false if one has.
  auto wait_for = [&](auto done) {
    while (!done() && clips_done.load() == 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return clips_done.load() == 0;
  };
  bool accepted = true;
  for (int i = 0; i < 2 && accepted; ++i) {
    clips.emplace_back([&, i] {
      grpc::ClientContext ctx;
      v1::StylizeClipRequest req;
      req.set_style_id(style_id_);
      req.set_content_bvh(big);
      v1::StylizeClipResponse resp;
      clip_status[i] = big_stub->StylizeClip(&ctx, req, &resp);
      if (clip_status[i].ok() &&
          resp.frames() !=
              static_cast<uint32_t>(content_.num_frames * kCopies)) {
        clip_status[i] = grpc::Status(grpc::StatusCode::INTERNAL,
                                      "wrong frame count in the result");
      }
      ++clips_done;
    });
    // The first call running on the clip thread before the second comes, so
    // the second is the one queued (with one clip thread and a queue of one,
    // a second call that came while the first still waited for the thread
    // would be refused).
    accepted = wait_for([&, i] {
      const ServiceCounters& c = service_->counters();
      return i == 0 ? c.clips_running.load() == 1
                    : c.clips_in_progress.load() == 2;
    });
  }
  if (!accepted) {
    for (std::thread& t : clips) t.join();
    FAIL() << "a clip call finished early: " << clip_status[0].error_message()
           << " / " << clip_status[1].error_message();
  }
  for (int k = 0; k < 3; ++k) {
    SCOPED_TRACE(k);
    EXPECT_TRUE(HealthyStream());
  }
  // Whole streams were served while neither batch call had finished.
  EXPECT_EQ(clips_done.load(), 0);
  EXPECT_EQ(service_->counters().clips_in_progress.load(), 2);
  EXPECT_EQ(service_->counters().clips_running.load(), 1);
  {
    grpc::ClientContext ctx;
    v1::StylizeClipRequest req;
    req.set_style_id(style_id_);
    req.set_content_bvh(content_text_);
    v1::StylizeClipResponse resp;
    grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
        << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr("--clip-queue"));
  }
  for (std::thread& t : clips) t.join();
  for (const grpc::Status& s : clip_status) {
    EXPECT_TRUE(s.ok()) << s.error_message();
  }
  EXPECT_TRUE(HealthyStream());
}

// Output of one stream fed absolute frames [first, end) of the content clip
// repeated without end (frame f is content frame f % n), in blocks of 8,
// numbered from `numbered_from` (the config's start_frame when
// `set_start_frame`). Rotations by absolute frame in `rotations`.
struct StreamOutput {
  grpc::Status status;
  int64_t first_index = -1;
  int64_t frames = 0;
  std::vector<float> rotations;
};

StreamOutput RunCycled(v1::GestyleService::Stub* stub, v1::StreamConfig config,
                       const motion::Motion& content, int64_t first,
                       int64_t end, bool set_start_frame) {
  StreamOutput out;
  if (set_start_frame) config.set_start_frame(first);
  const int64_t numbered_from = set_start_frame ? first : 0;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() +
                   std::chrono::seconds(120));
  auto stream = stub->Stylize(&ctx);
  v1::StylizeRequest req;
  *req.mutable_config() = config;
  stream->Write(req);
  std::thread writer([&] {
    for (int64_t f = first; f < end; f += 8) {
      v1::StylizeRequest block;
      v1::PoseBlock* poses = block.mutable_poses();
      const int64_t count = std::min<int64_t>(8, end - f);
      for (int64_t k = 0; k < count; ++k) {
        v1::PoseBlock one = MakeBlock(
            content, static_cast<int>((f + k) % content.num_frames), 1);
        poses->mutable_rotations()->Add(one.rotations().begin(),
                                        one.rotations().end());
        poses->mutable_hips_translations()->Add(one.hips_translations().begin(),
                                                one.hips_translations().end());
      }
      poses->set_first_frame(numbered_from + (f - first));
      poses->set_frame_count(count);
      if (!stream->Write(block)) break;
    }
    stream->WritesDone();
  });
  v1::StylizeResponse resp;
  while (stream->Read(&resp)) {
    if (!resp.has_frames()) continue;
    if (out.first_index < 0) out.first_index = resp.frames().first_frame();
    out.frames += resp.frames().frame_count();
    out.rotations.insert(out.rotations.end(), resp.frames().rotations().begin(),
                         resp.frames().rotations().end());
  }
  writer.join();
  out.status = stream->Finish();
  return out;
}

// Item 8: a stream resumed at frame 10,000 with StreamConfig.start_frame
// counts token positions from there, so once the resumed frames fill the
// model's context its output equals the uninterrupted stream's; resumed
// without it (positions from 0) it does not.
TEST_F(AbuseTest, ResumeAtFrame10000EqualsTheUninterruptedTail) {
  SetUpServer({});
  constexpr int64_t kResume = 10000;
  constexpr int64_t kEnd = kResume + 600;
  constexpr int64_t kWarmUp = 300;  // > attention window + receptive fields
  ASSERT_EQ(content_.fps, 30);      // 10,000 frames = 2,500 tokens exactly
  const StreamOutput whole =
      RunCycled(stub_.get(), Config(), content_, 0, kEnd, false);
  ASSERT_TRUE(whole.status.ok()) << whole.status.error_message();
  ASSERT_EQ(whole.first_index, 0);
  ASSERT_EQ(whole.frames, kEnd);
  const StreamOutput resumed =
      RunCycled(stub_.get(), Config(), content_, kResume, kEnd, true);
  ASSERT_TRUE(resumed.status.ok()) << resumed.status.error_message();
  EXPECT_EQ(resumed.first_index, kResume);
  ASSERT_EQ(resumed.frames, kEnd - kResume);
  const StreamOutput unpositioned =
      RunCycled(stub_.get(), Config(), content_, kResume, kEnd, false);
  ASSERT_TRUE(unpositioned.status.ok()) << unpositioned.status.error_message();
  ASSERT_EQ(unpositioned.frames, kEnd - kResume);

  const size_t per_frame = static_cast<size_t>(content_.num_joints()) * 4;
  // The model's output converges once the band holds resumed frames; the
  // foot lock starts afresh on a resumed stream (its held feet are
  // re-planted at the seam), so the legs are held to a looser bound.
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(content_.skeleton);
  ASSERT_TRUE(binding.ok()) << binding.status();
  std::vector<char> leg(static_cast<size_t>(content_.num_joints()), 0);
  for (int j : binding->lower) leg[static_cast<size_t>(j)] = 1;
  double worst_resumed = 0, worst_unpositioned = 0, worst_legs = 0;
  for (int64_t f = kResume + kWarmUp; f < kEnd; ++f) {
    for (size_t i = 0; i < per_frame; i += 4) {
      auto angle = [&](const std::vector<float>& rot, int64_t local) {
        const float* a = &whole.rotations[f * per_frame + i];
        const float* b = &rot[local * per_frame + i];
        // In double: a float dot product near 1 is off by ~1e-3 rad.
        const Eigen::Quaterniond qa(a[0], a[1], a[2], a[3]);
        const Eigen::Quaterniond qb(b[0], b[1], b[2], b[3]);
        return qa.normalized().angularDistance(qb.normalized());
      };
      if (leg[i / 4]) {
        worst_legs =
            std::max(worst_legs, angle(resumed.rotations, f - kResume));
        continue;
      }
      worst_resumed =
          std::max(worst_resumed, angle(resumed.rotations, f - kResume));
      worst_unpositioned = std::max(worst_unpositioned,
                                    angle(unpositioned.rotations, f - kResume));
    }
  }
  std::printf(
      "resume at %lld: worst angle %.3g rad with start_frame, %.3g "
      "without\n",
      static_cast<long long>(kResume), worst_resumed, worst_unpositioned);
  EXPECT_LE(worst_resumed, 1e-4);
  EXPECT_LE(worst_legs, 0.5) << "legs";
  // Positions matter (so the check above can fail): the random model's
  // output moves by ~5e-4 rad without them, far above rounding.
  EXPECT_GT(worst_unpositioned, 1e-5);
  EXPECT_TRUE(HealthyStream());
}

// A start_frame beyond the session's range is refused naming the field.
TEST_F(AbuseTest, StartFrameOutOfRangeIsRefused) {
  SetUpServer({});
  v1::StreamConfig config = Config();
  config.set_start_frame(uint64_t{1} << 40);
  grpc::ClientContext ctx;
  auto stream = stub_->Stylize(&ctx);
  v1::StylizeRequest req;
  *req.mutable_config() = config;
  stream->Write(req);
  stream->WritesDone();
  v1::StylizeResponse resp;
  while (stream->Read(&resp)) {
  }
  grpc::Status s = stream->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("config.start_frame"));
  EXPECT_TRUE(HealthyStream());
}

// Variant `k` of a clip: the same motion (k spaces end its first frame's
// line), so a distinct style with its own id and files.
std::string ClipVariant(const std::string& text, int k) {
  const size_t time = text.find("Frame Time:");
  const size_t first_frame_end = text.find('\n', text.find('\n', time) + 1);
  EXPECT_NE(first_frame_end, std::string::npos);
  std::string out = text;
  out.insert(first_frame_end, std::string(k, ' '));
  return out;
}

// Item 5: many styles with the longest names. ListStyles answers a page at
// a time (capped at the server's maximum whatever page_size asks), the
// pages cover every style once, and a bad page_token (1 MB of it, or a
// forged one) is INVALID_ARGUMENT without echoing it.
TEST_F(AbuseTest, ListStylesIsPagedAndBadTokensAreRefused) {
  ServiceOptions options;
  options.list_page_size = 10;
  options.max_list_page_size = 25;
  SetUpServer(options);
  const std::string tired =
      ReadText(gestyle::testing::BundledClip("guide_tired_001"));
  constexpr int kStyles = 120;
  for (int k = 0; k < kStyles; ++k) {
    v1::StyleInfo info;
    std::string name = std::to_string(k);
    name.resize(kMaxStyleNameBytes, 'n');
    grpc::Status s = Register(ClipVariant(tired, k), name, &info);
    ASSERT_TRUE(s.ok()) << k << ": " << s.error_message();
  }
  std::set<std::string> seen;
  std::string token;
  int pages = 0;
  do {
    grpc::ClientContext ctx;
    v1::ListStylesRequest req;
    req.set_page_size(UINT32_MAX);
    req.set_page_token(token);
    v1::ListStylesResponse page;
    grpc::Status s = stub_->ListStyles(&ctx, req, &page);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_LE(page.styles_size(), 25);
    for (const v1::StyleInfo& info : page.styles()) {
      EXPECT_TRUE(seen.insert(info.style_id()).second) << info.style_id();
    }
    token = page.next_page_token();
    ASSERT_LT(++pages, 100);
  } while (!token.empty());
  EXPECT_EQ(seen.size(), static_cast<size_t>(kStyles + 1));  // and "happy"
  EXPECT_EQ(pages, (kStyles + 1 + 24) / 25);
  {
    grpc::ClientContext ctx;
    v1::ListStylesResponse page;
    ASSERT_TRUE(stub_->ListStyles(&ctx, {}, &page).ok());
    EXPECT_EQ(page.styles_size(), 10) << "the default page size";
  }
  for (const std::string& bad :
       {std::string(1 << 20, 'A'), std::string("not base64 at all!"),
        absl::WebSafeBase64Escape(std::string("L1") + std::string(32, 'g') +
                                  "name")}) {
    grpc::ClientContext ctx;
    v1::ListStylesRequest req;
    req.set_page_token(bad);
    v1::ListStylesResponse page;
    grpc::Status s = stub_->ListStyles(&ctx, req, &page);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("page_token"));
    EXPECT_LT(s.error_message().size(), 200u);
    EXPECT_EQ(page.styles_size(), 0);
  }
  EXPECT_TRUE(HealthyStream());
}

// Item 5: 500 registrations of distinct styles against a 2 MB
// --bank-dir-max-bytes. The directory never holds more than the quota,
// the newest styles are served, the oldest were deleted whole (NOT_FOUND,
// no orphaned clip), and the server is healthy afterwards.
TEST_F(AbuseTest, FiveHundredRegistrationsStayWithinTheBankQuota) {
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) /
      ("gestyle_abuse_quota_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  constexpr uint64_t kQuota = 2 << 20;
  StyleRegistry::Options registry_options;
  registry_options.bank_dir = dir.string();
  registry_options.bank_dir_max_bytes = kQuota;
  SetUpServer({}, registry_options);
  auto dir_bytes = [&dir] {
    uint64_t total = 0;
    for (const auto& e : std::filesystem::recursive_directory_iterator(dir)) {
      if (e.is_regular_file()) total += e.file_size();
    }
    return total;
  };
  const std::string tired =
      ReadText(gestyle::testing::BundledClip("guide_tired_001"));
  std::vector<std::string> ids;
  uint64_t peak = 0;
  for (int k = 0; k < 500; ++k) {
    v1::StyleInfo info;
    // No name: names are unique, and the quota is about the clips.
    grpc::Status s = Register(ClipVariant(tired, k), "", &info);
    ASSERT_TRUE(s.ok()) << k << ": " << s.error_message();
    ids.push_back(info.style_id());
    peak = std::max(peak, dir_bytes());
  }
  std::printf(
      "500 registrations of %zu bytes: bank dir peak %.2f MB, "
      "quota %.2f MB, %llu styles deleted\n",
      tired.size(), peak / 1e6, kQuota / 1e6,
      static_cast<unsigned long long>(registry_->stats().disk_evictions));
  EXPECT_LE(peak, kQuota);
  EXPECT_GT(registry_->stats().disk_evictions, 400u);
  auto get = [this](const std::string& id) {
    grpc::ClientContext ctx;
    v1::GetStyleRequest req;
    req.set_style_id(id);
    v1::StyleInfo info;
    return stub_->GetStyle(&ctx, req, &info).error_code();
  };
  EXPECT_EQ(get(ids.back()), grpc::StatusCode::OK);
  EXPECT_EQ(get(ids.front()), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(get(style_id_), grpc::StatusCode::NOT_FOUND) << "happy went too";
  // Every clip left belongs to a manifest left.
  size_t manifests = 0, clips = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    manifests += e.path().extension() == ".style";
  }
  for (const auto& e : std::filesystem::directory_iterator(dir / "clips")) {
    clips += e.path().extension() == ".bvh";
  }
  EXPECT_EQ(clips, manifests);
  // Registered again, the evicted style streams.
  v1::StyleInfo info;
  ASSERT_TRUE(
      Register(ReadText(gestyle::testing::BundledClip(kStyle)), "happy", &info)
          .ok());
  EXPECT_EQ(info.style_id(), style_id_);
  EXPECT_TRUE(HealthyStream());
  EXPECT_LE(dir_bytes(), kQuota);
  std::filesystem::remove_all(dir);
}

// Issue 29 item 1: twelve streams at once, each with a config of ~1 MB (a
// skeleton padded with whitespace, so that clearing the read message before
// the next read takes a while) and each cancelled by its client as soon as
// the ready message arrives. A cancellation landing between the decision to
// read on and the read's start used to finish the call, let OnDone delete
// the reactor, and then start the read on freed memory (SIGSEGV, double
// free; "stream_end" logged twice). ServiceOptions'
// read_start_delay_for_testing holds that window open, so that without the
// guard every stream hits it (under ASan a use-after-free; in a release
// build, a crash or a stream left counted). Now every stream ends once, the
// server keeps serving, and no stream is left counted as active.
TEST_F(AbuseTest, StreamsCancelledAtTheirReadyMessageEndOnce) {
  ServiceOptions options;
  options.workers = 2;
  // The cancellation lands while the next read is being started.
  options.read_start_delay_for_testing = absl::Milliseconds(20);
  SetUpServer(options);
  grpc::ChannelArguments args;
  args.SetMaxSendMessageSize(-1);
  v1::StreamConfig config = Config();
#if defined(__SANITIZE_THREAD__)
  // Under TSan a smaller pad (the delay above holds the window open):
  // parsing 1 MB per stream overflows the set-up thread's access history,
  // and TSan could then not show where an access it reports came from.
  config.mutable_skeleton_bvh()->append(64 << 10, ' ');
#else
  config.mutable_skeleton_bvh()->append(1 << 20, ' ');
#endif
  constexpr int kStreams = 12;
  constexpr int kRounds = 4;
  std::atomic<int> readies{0};
  for (int round = 0; round < kRounds; ++round) {
    std::vector<std::thread> clients;
    for (int i = 0; i < kStreams; ++i) {
      clients.emplace_back([&] {
        auto stub = v1::GestyleService::NewStub(grpc::CreateCustomChannel(
            server_address_, grpc::InsecureChannelCredentials(), args));
        grpc::ClientContext ctx;
        ctx.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::seconds(60));
        auto stream = stub->Stylize(&ctx);
        v1::StylizeRequest req;
        *req.mutable_config() = config;
        stream->Write(req);
        v1::StylizeResponse resp;
        if (stream->Read(&resp) && resp.has_ready()) ++readies;
        ctx.TryCancel();
        stream->Finish();
      });
    }
    for (std::thread& t : clients) t.join();
  }
  EXPECT_EQ(readies.load(), kStreams * kRounds);
  // Every cancelled stream is gone (OnDone ran once for each), and the
  // server still serves a whole stream.
  for (int i = 0; i < 500 && service_->counters().active_streams.load() != 0;
       ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(service_->counters().active_streams.load(), 0);
  EXPECT_TRUE(HealthyStream());
}

// Issue 29, ExpireIfIdle: the reaper used to end expired streams (cancel a
// stalled one, finish one that never sent a config) while holding the lock
// that Stylize and RegisterStyle's handlers take (Track, OpenUpload).
// Ending a call runs gRPC's pending work on the calling thread, a new
// call's handler included, which would then wait for that lock on the very
// thread holding it: the server would hang. Now the reaper decides under
// its lock and cancels after releasing it, and a stream without a config
// is finished on a worker: at every cancellation the reaper's lock is free.
class ReaperTest : public AbuseTest {
 protected:
  void SetUpReaper(ServiceOptions options) {
    options.before_reaper_cancels_for_testing = [this] {
      ++cancels_;
      if (!service_->ReaperLockFreeForTesting()) ++under_lock_;
    };
    SetUpServer(options);
  }
  std::atomic<int> cancels_{0};
  std::atomic<int> under_lock_{0};
};

TEST_F(ReaperTest, ExpiredCallsAreEndedOutsideTheReapersLock) {
  ServiceOptions options;
  options.idle_timeout = absl::Milliseconds(500);
  options.max_unsent_bytes = 64 << 10;
  SetUpReaper(options);
  // A client that sends a long clip and never reads: with a fixed 64 KiB
  // receive window, the server's write stalls, and the reaper has it
  // cancelled (RESOURCE_EXHAUSTED).
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 64 << 10);
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  auto stub = v1::GestyleService::NewStub(grpc::CreateCustomChannel(
      server_address_, grpc::InsecureChannelCredentials(), args));
  grpc::ClientContext stalled_ctx;
  stalled_ctx.set_deadline(std::chrono::system_clock::now() +
                           std::chrono::seconds(60));
  auto stalled = stub->Stylize(&stalled_ctx);
  std::thread writer([&] {
    v1::StylizeRequest req;
    *req.mutable_config() = Config();
    if (!stalled->Write(req)) return;
    const int64_t per_round = content_.num_frames / 30 * 30;
    for (int round = 0; round < 100; ++round) {
      for (int f = 0; f + 30 <= content_.num_frames; f += 30) {
        *req.mutable_poses() = MakeBlock(content_, f, 30);
        req.mutable_poses()->set_first_frame(round * per_round + f);
        if (!stalled->Write(req)) return;
      }
    }
  });
  // The server ends the stream (its client, blocked writing, is cancelled
  // below).
  const auto give_up =
      std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (service_->counters().errors[grpc::StatusCode::RESOURCE_EXHAUSTED] ==
             0 &&
         std::chrono::steady_clock::now() < give_up) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(service_->counters().errors[grpc::StatusCode::RESOURCE_EXHAUSTED],
            1);
  stalled_ctx.TryCancel();
  writer.join();
  stalled->Finish();

  // A stream that never sends its config: DEADLINE_EXCEEDED, finished on a
  // worker.
  grpc::ClientContext idle_ctx;
  auto idle = stub_->Stylize(&idle_ctx);
  v1::StylizeResponse resp;
  EXPECT_FALSE(idle->Read(&resp));
  const grpc::Status ended = idle->Finish();
  EXPECT_EQ(ended.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_THAT(ended.error_message(), HasSubstr("idle-timeout"));

  // An upload that never half-closes: cancelled (DEADLINE_EXCEEDED).
  grpc::ClientContext upload_ctx;
  v1::StyleInfo info;
  auto upload = stub_->RegisterStyle(&upload_ctx, &info);
  v1::RegisterStyleRequest header;
  header.mutable_header()->set_name("never");
  ASSERT_TRUE(upload->Write(header));
  const grpc::Status expired = upload->Finish();
  EXPECT_EQ(expired.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);

  EXPECT_GE(cancels_.load(), 2);  // the stalled stream's and the upload's
  EXPECT_EQ(under_lock_.load(), 0);
  for (int i = 0; i < 500 && service_->counters().active_streams.load() != 0;
       ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(service_->counters().active_streams.load(), 0);
  EXPECT_TRUE(HealthyStream());
}

}  // namespace
}  // namespace gestyle::server
