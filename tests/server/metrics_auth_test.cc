// Prometheus endpoint and bearer-token checks, on an in-process server.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "load.h"
#include "metrics.h"
#include "server_fixture.h"
#include "server_metrics.h"

namespace gestyle::server {
namespace {

using ::testing::HasSubstr;
using testing::MakeBlock;
using ::testing::Not;
using testing::ReadText;
using testing::ServerFixture;
using testing::SkeletonOnly;
using testing::StreamConfigRequest;

// The page's samples by series, "name" or "name{labels}" (labels sorted).
std::map<std::string, double> ScrapeMetrics(int port) {
  std::map<std::string, double> out;
  absl::StatusOr<std::string> page =
      client::FetchMetricsPage(absl::StrCat("127.0.0.1:", port));
  if (!page.ok()) return out;
  absl::StatusOr<client::MetricSamples> samples =
      client::ParseMetricsPage(*page);
  if (!samples.ok()) return out;
  for (const auto& [name, series] : *samples) {
    for (const auto& [labels, value] : series) {
      out[labels.empty() ? name : absl::StrCat(name, "{", labels, "}")] = value;
    }
  }
  return out;
}

TEST_F(ServerFixture, MetricsEndpointCountsStreamsFramesAndErrors) {
  StartServer();
  absl::StatusOr<std::unique_ptr<MetricsServer>> metrics =
      MetricsServer::Start("127.0.0.1:0", service_.get());
  ASSERT_TRUE(metrics.ok()) << metrics.status();
  const std::string content_text =
      ReadText(gestyle::testing::BundledClip("bye_normal_001"));
  motion::Motion content = *motion::ParseBvh(content_text, "c");
  v1::StyleInfo info;
  ASSERT_TRUE(Register(ReadText(gestyle::testing::BundledClip("bye_happy_001")),
                       "h", &info)
                  .ok());
  {
    grpc::ClientContext ctx;
    auto stream = stub_->Stylize(&ctx);
    v1::StylizeRequest req =
        StreamConfigRequest(info.style_id(), content.fps, content_text);
    stream->Write(req);
    *req.mutable_poses() = MakeBlock(content, 0, content.num_frames);
    stream->Write(req);
    stream->WritesDone();
    v1::StylizeResponse resp;
    while (stream->Read(&resp)) {
    }
    ASSERT_TRUE(stream->Finish().ok());
  }
  {
    grpc::ClientContext ctx;
    v1::GetStyleRequest req;
    req.set_style_id("0000000000000000000000000000ffff");
    v1::StyleInfo ignored;
    EXPECT_FALSE(stub_->GetStyle(&ctx, req, &ignored).ok());
  }
  std::map<std::string, double> m;
  for (int attempt = 0; attempt < 50; ++attempt) {
    m = ScrapeMetrics((*metrics)->port());
    // A task's stage is recorded just after it runs, so the last one (the
    // end of input, which finishes the stream) can land after OnDone.
    if (m["gestyle_active_streams"] == 0 && !m.empty() &&
        m["gestyle_stream_stage_seconds_count{stage=\"model\"}"] >= 2) {
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(m["gestyle_active_streams"], 0);
  EXPECT_EQ(m["gestyle_streams_total"], 1);
  EXPECT_EQ(m["gestyle_frames_in_total"], content.num_frames);
  EXPECT_EQ(m["gestyle_frames_out_total"], content.num_frames);
  EXPECT_EQ(m["gestyle_frame_latency_seconds_count"], content.num_frames);
  // Three tasks (the config, the one block, the end of input), each queued
  // then run, the config's timed apart (and run on the set-up pool, so the
  // streams' worker queue saw two); every output frame's whole server
  // time; at least two writes (the ready message and the frames), each
  // waited for and written.
  EXPECT_EQ(m["gestyle_stream_stage_seconds_count{stage=\"queued\"}"], 3);
  EXPECT_EQ(m["gestyle_stream_stage_seconds_count{stage=\"configure\"}"], 1);
  EXPECT_EQ(m["gestyle_stream_stage_seconds_count{stage=\"model\"}"], 2);
  EXPECT_EQ(m["gestyle_worker_queue_depth_count"], 2);
  EXPECT_EQ(m["gestyle_stream_stage_seconds_count{stage=\"total\"}"],
            content.num_frames);
  EXPECT_GE(m["gestyle_stream_stage_seconds_count{stage=\"write\"}"], 2);
  EXPECT_EQ(m["gestyle_stream_stage_seconds_count{stage=\"write\"}"],
            m["gestyle_stream_stage_seconds_count{stage=\"write_wait\"}"]);
  EXPECT_EQ(m["gestyle_writes_in_flight_count"],
            m["gestyle_stream_stage_seconds_count{stage=\"write\"}"]);
  EXPECT_EQ(m["gestyle_writes_in_flight_now"], 0);
  EXPECT_GT(m["gestyle_process_cpu_seconds_total"], 0);
  EXPECT_EQ(m["gestyle_errors_total{code=\"NOT_FOUND\"}"], 1);
  EXPECT_EQ(m["gestyle_styles"], 1);
  EXPECT_GT(m["gestyle_bank_cache_bytes"], 0);
  EXPECT_GE(m["gestyle_bank_cache_hits_total"], 1);
}

// The load client's view of the server (gestyle-client load
// --server-metrics): the stage histograms read before and after a run give
// that run's own figures, not the server's totals.
TEST_F(ServerFixture, LoadReportsTheServersStagesOverItsRun) {
  StartServer();
  absl::StatusOr<std::unique_ptr<MetricsServer>> metrics =
      MetricsServer::Start("127.0.0.1:0", service_.get());
  ASSERT_TRUE(metrics.ok()) << metrics.status();
  const std::string content_text =
      ReadText(gestyle::testing::BundledClip("bye_normal_001"));
  v1::StyleInfo info;
  ASSERT_TRUE(Register(ReadText(gestyle::testing::BundledClip("bye_happy_001")),
                       "h", &info)
                  .ok());
  absl::StatusOr<client::WireClip> clip =
      client::ToWire(*motion::ParseBvh(content_text, "c"));
  ASSERT_TRUE(clip.ok()) << clip.status();
  client::LoadOptions options;
  options.connect.server = server_address_;
  options.streams = 2;
  options.duration_seconds = 1;
  options.fps = 60;
  options.chunk = 8;
  options.style_id = info.style_id();
  options.skeleton_bvh = SkeletonOnly(content_text);
  options.server_metrics = absl::StrCat("127.0.0.1:", (*metrics)->port());
  for (int run = 0; run < 2; ++run) {
    SCOPED_TRACE(run);
    absl::StatusOr<client::LoadReport> report =
        client::RunLoadTest(options, *clip, nullptr);
    ASSERT_TRUE(report.ok()) << report.status();
    ASSERT_EQ(report->frames_received, 2 * 60);
    ASSERT_TRUE(report->server.has_value());
    std::map<std::string, double> counts;
    for (const client::HistogramDelta& d : report->server->stages) {
      counts[d.label] = d.count;
    }
    // Per stream: one config, 8 blocks (60 frames in 8s), the end of input.
    EXPECT_EQ(counts["stage=\"configure\""], 2);
    EXPECT_EQ(counts["stage=\"model\""], 2 * (8 + 1));
    EXPECT_EQ(counts["stage=\"total\""], 2 * 60);
    EXPECT_GE(report->server->cpu_seconds, 0);
  }
  // A metrics address that does not answer fails the run before it starts.
  options.server_metrics = "127.0.0.1:1";
  absl::StatusOr<client::LoadReport> unreachable =
      client::RunLoadTest(options, *clip, nullptr);
  EXPECT_EQ(unreachable.status().code(), absl::StatusCode::kUnavailable);
}

TEST_F(ServerFixture, BearerTokenIsRequiredWhenConfigured) {
  ServiceOptions options;
  options.auth_tokens = {{"s3cret", TokenScope::kAdmin}};
  StartServer(options);
  {
    grpc::ClientContext ctx;
    v1::ModelInfo info;
    grpc::Status s = stub_->GetModelInfo(&ctx, {}, &info);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_THAT(s.error_message(), HasSubstr("bearer token"));
  }
  {
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", "Bearer wrong!");
    v1::ModelInfo info;
    EXPECT_EQ(stub_->GetModelInfo(&ctx, {}, &info).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
  {
    grpc::ClientContext ctx;
    auto stream = stub_->Stylize(&ctx);
    v1::StylizeResponse resp;
    EXPECT_FALSE(stream->Read(&resp));
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  {
    v1::StyleInfo info;
    EXPECT_EQ(Register("x", "x", &info).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
  // The scheme is case-insensitive (RFC 7235); the token is not.
  for (const char* token :
       {"Bearer s3cret", "bearer s3cret", "BEARER s3cret"}) {
    SCOPED_TRACE(token);
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", token);
    v1::ModelInfo info;
    grpc::Status s = stub_->GetModelInfo(&ctx, {}, &info);
    EXPECT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(info.model_id(), model_->id());
  }
  for (const char* token : {"Bearer S3CRET", "Bearers3cret", "Basic s3cret"}) {
    SCOPED_TRACE(token);
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", token);
    v1::ModelInfo info;
    EXPECT_EQ(stub_->GetModelInfo(&ctx, {}, &info).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
}

// Issue 29 item 7: any client could delete a style or take its name for
// another clip. With scoped tokens, a read token streams, lists and
// registers (a new style, or one under its own name), but deleting or
// renaming is PERMISSION_DENIED; the admin token does both. The audit
// line names the token that did it.
TEST_F(ServerFixture, AReadTokenMayNotDeleteOrRenameAStyle) {
  ServiceOptions options;
  options.auth_tokens = {{"r3ad", TokenScope::kRead},
                         {"adm1n", TokenScope::kAdmin}};
  StartServer(options);
  auto call = [](const char* token) {
    auto ctx = std::make_unique<grpc::ClientContext>();
    ctx->AddMetadata("authorization", std::string("Bearer ") + token);
    return ctx;
  };
  auto register_as = [&](const char* token, const std::string& name,
                         v1::StyleInfo* info) {
    auto ctx = call(token);
    auto writer = stub_->RegisterStyle(ctx.get(), info);
    v1::RegisterStyleRequest req;
    req.mutable_header()->set_name(name);
    req.set_bvh_chunk(ReadText(gestyle::testing::BundledClip("bye_happy_001")));
    writer->Write(req);
    writer->WritesDone();
    return writer->Finish();
  };
  v1::StyleInfo info;
  grpc::Status s = register_as("r3ad", "mine", &info);
  ASSERT_TRUE(s.ok()) << s.error_message();
  const std::string id = info.style_id();
  // Again under its own name: no rename, allowed.
  s = register_as("r3ad", "mine", &info);
  EXPECT_TRUE(s.ok()) << s.error_message();
  s = register_as("r3ad", "theirs", &info);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_THAT(s.error_message(), HasSubstr("scope admin"));
  {
    auto ctx = call("r3ad");
    v1::ListStylesResponse list;
    ASSERT_TRUE(stub_->ListStyles(ctx.get(), {}, &list).ok());
    ASSERT_EQ(list.styles_size(), 1);
    EXPECT_EQ(list.styles(0).name(), "mine");
  }
  v1::DeleteStyleRequest del;
  del.set_style_id(id);
  {
    auto ctx = call("r3ad");
    v1::DeleteStyleResponse resp;
    s = stub_->DeleteStyle(ctx.get(), del, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED);
    EXPECT_THAT(s.error_message(), HasSubstr("scope admin"));
    EXPECT_TRUE(registry_->Describe(id).ok());
  }
  s = register_as("adm1n", "theirs", &info);
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_TRUE(info.renamed());
  {
    auto ctx = call("adm1n");
    v1::DeleteStyleResponse resp;
    s = stub_->DeleteStyle(ctx.get(), del, &resp);
    EXPECT_TRUE(s.ok()) << s.error_message();
    EXPECT_TRUE(resp.deleted());
  }
}

TEST(AuthTokensTest, AFileGivesTokensWithScopesAndErrorsNameTheLine) {
  absl::StatusOr<std::vector<AuthToken>> one = ParseAuthTokens("s3cret\n");
  ASSERT_TRUE(one.ok()) << one.status();
  ASSERT_EQ(one->size(), 1u);
  EXPECT_EQ((*one)[0].token, "s3cret");
  EXPECT_EQ((*one)[0].scope, TokenScope::kAdmin);  // as one token always was
  absl::StatusOr<std::vector<AuthToken>> two =
      ParseAuthTokens("# operators\nadmin a1\n\n  read  r1  \nread\tr2\n");
  ASSERT_TRUE(two.ok()) << two.status();
  ASSERT_EQ(two->size(), 3u);
  EXPECT_EQ((*two)[0].scope, TokenScope::kAdmin);
  EXPECT_EQ((*two)[1].token, "r1");
  EXPECT_EQ((*two)[1].scope, TokenScope::kRead);
  EXPECT_EQ((*two)[2].token, "r2");
  for (const char* bad : {"admin a1\nwrite s3cret\n", "admin a1\nread a b\n",
                          "read a\nadmin a\n", "\n# none\n"}) {
    SCOPED_TRACE(bad);
    absl::StatusOr<std::vector<AuthToken>> parsed = ParseAuthTokens(bad);
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument);
    // Never the token itself.
    EXPECT_THAT(parsed.status().message(), Not(HasSubstr("s3cret")));
  }
  EXPECT_THAT(ParseAuthTokens("admin a1\nwrite s3cret\n").status().message(),
              HasSubstr("line 2"));
}

// grpc_server_handled_total (go-grpc-prometheus) counts every call by
// method and final code; gestyle_build_info names version and model.
TEST_F(ServerFixture, MetricsCountHandledCallsAndNameTheBuild) {
  StartServer();
  absl::StatusOr<std::unique_ptr<MetricsServer>> metrics =
      MetricsServer::Start("127.0.0.1:0", service_.get());
  ASSERT_TRUE(metrics.ok()) << metrics.status();
  for (int i = 0; i < 2; ++i) {
    grpc::ClientContext ctx;
    v1::ModelInfo info;
    ASSERT_TRUE(
        stub_->GetModelInfo(&ctx, v1::GetModelInfoRequest(), &info).ok());
  }
  {
    grpc::ClientContext ctx;
    v1::GetStyleRequest req;
    req.set_style_id("nobody");
    v1::StyleInfo info;
    EXPECT_EQ(stub_->GetStyle(&ctx, req, &info).error_code(),
              grpc::StatusCode::NOT_FOUND);
  }
  {
    // A stream refused for its config counts under Stylize.
    grpc::ClientContext ctx;
    auto stream = stub_->Stylize(&ctx);
    v1::StylizeRequest req;
    req.mutable_config()->set_style_id("nobody");
    stream->Write(req);
    stream->WritesDone();
    v1::StylizeResponse resp;
    while (stream->Read(&resp)) {
    }
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::NOT_FOUND);
  }
  v1::StyleInfo style;
  ASSERT_TRUE(Register(ReadText(gestyle::testing::BundledClip("bye_happy_001")),
                       "h", &style)
                  .ok());
  std::map<std::string, double> m;
  auto series = [](absl::string_view method, absl::string_view code,
                   absl::string_view type) {
    return absl::StrCat("grpc_server_handled_total{grpc_code=\"", code,
                        "\",grpc_method=\"", method,
                        "\",grpc_service=\"gestyle.v1.GestyleService\","
                        "grpc_type=\"",
                        type, "\"}");
  };
  // The status is counted as it is sent, a moment after the client sees it.
  for (int attempt = 0; attempt < 100; ++attempt) {
    m = ScrapeMetrics((*metrics)->port());
    if (m[series("Stylize", "NOT_FOUND", "bidi_stream")] == 1 &&
        m[series("RegisterStyle", "OK", "client_stream")] == 1) {
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(m[series("GetModelInfo", "OK", "unary")], 2);
  EXPECT_EQ(m[series("GetStyle", "NOT_FOUND", "unary")], 1);
  EXPECT_EQ(m[series("Stylize", "NOT_FOUND", "bidi_stream")], 1);
  EXPECT_EQ(m[series("RegisterStyle", "OK", "client_stream")], 1);
  // Every method shows its OK series from the start, at 0.
  EXPECT_EQ(m.count(series("DeleteStyle", "OK", "unary")), 1u);
  EXPECT_EQ(m[series("DeleteStyle", "OK", "unary")], 0);
  EXPECT_EQ(m.count(series("GetStyle", "OK", "unary")), 1u);

  // version as --version prints it (project(VERSION)); revision is the git
  // description, whatever the tree's state.
  int builds = 0;
  for (const auto& [key, value] : m) {
    if (!absl::StartsWith(key, "gestyle_build_info{")) continue;
    ++builds;
    EXPECT_THAT(key,
                HasSubstr(absl::StrCat("model_id=\"", model_->id(), "\"")));
    EXPECT_THAT(key, HasSubstr(absl::StrCat("version=\"",
                                            GESTYLE_EXPECTED_VERSION, "\"")));
    EXPECT_EQ(value, 1);
  }
  EXPECT_EQ(builds, 1);
}

// Issue 29 item 14: gestyle_frame_latency_seconds is the server's work
// only (tens of microseconds); gestyle_frame_residence_seconds is a frame's
// whole time in the server, arrival to output written, so it includes the
// frames the model waits for: here a pause of 300 ms between two blocks,
// which the frames output only once the second block came wait through.
TEST_F(ServerFixture, ResidenceTimeCountsTheWaitForLaterFrames) {
  StartServer();
  absl::StatusOr<std::unique_ptr<MetricsServer>> metrics =
      MetricsServer::Start("127.0.0.1:0", service_.get());
  ASSERT_TRUE(metrics.ok()) << metrics.status();
  const std::string content_text =
      ReadText(gestyle::testing::BundledClip("bye_normal_001"));
  motion::Motion content = *motion::ParseBvh(content_text, "c");
  v1::StyleInfo info;
  ASSERT_TRUE(Register(ReadText(gestyle::testing::BundledClip("bye_happy_001")),
                       "h", &info)
                  .ok());
  {
    grpc::ClientContext ctx;
    auto stream = stub_->Stylize(&ctx);
    v1::StylizeRequest req =
        StreamConfigRequest(info.style_id(), content.fps, content_text);
    ASSERT_TRUE(stream->Write(req));
    v1::StylizeResponse resp;
    ASSERT_TRUE(stream->Read(&resp));
    ASSERT_TRUE(resp.has_ready());
    ASSERT_GT(resp.ready().latency_frames(), 0);
    // Not a whole number of token strides: the first block's last frames
    // need the second block's.
    const int first = content.num_frames / 2 + 3;
    *req.mutable_poses() = MakeBlock(content, 0, first);
    ASSERT_TRUE(stream->Write(req));
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    *req.mutable_poses() =
        MakeBlock(content, first, content.num_frames - first);
    ASSERT_TRUE(stream->Write(req));
    stream->WritesDone();
    while (stream->Read(&resp)) {
    }
    ASSERT_TRUE(stream->Finish().ok());
  }
  std::map<std::string, double> m;
  for (int attempt = 0; attempt < 50; ++attempt) {
    m = ScrapeMetrics((*metrics)->port());
    if (m["gestyle_frame_residence_seconds_count"] == content.num_frames) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(m["gestyle_frame_residence_seconds_count"], content.num_frames);
  EXPECT_EQ(m["gestyle_frame_latency_seconds_count"], content.num_frames);
  // Some frames waited through the pause; the server's work never did.
  EXPECT_LT(m["gestyle_frame_residence_seconds_bucket{le=\"0.2\"}"],
            content.num_frames);
  EXPECT_EQ(m["gestyle_frame_latency_seconds_bucket{le=\"0.25\"}"],
            content.num_frames);
  EXPECT_GT(m["gestyle_frame_residence_seconds_sum"],
            m["gestyle_frame_latency_seconds_sum"] + 0.3);
}

// Issue 29 item 14: /metrics had no process metrics. prometheus-cpp has no
// process collector; they are read from /proc/self at each scrape.
TEST_F(ServerFixture, MetricsReportTheProcesssMemoryAndFileDescriptors) {
  StartServer();
  absl::StatusOr<std::unique_ptr<MetricsServer>> metrics =
      MetricsServer::Start("127.0.0.1:0", service_.get());
  ASSERT_TRUE(metrics.ok()) << metrics.status();
  std::map<std::string, double> before = ScrapeMetrics((*metrics)->port());
  ASSERT_GT(before["process_open_fds"], 0);
  // 20 more descriptors show as 20 more.
  std::vector<int> fds;
  for (int i = 0; i < 20; ++i) fds.push_back(dup(0));
  std::map<std::string, double> after = ScrapeMetrics((*metrics)->port());
  for (int fd : fds) close(fd);
  // Other threads (gRPC, civetweb) may open or close a socket meanwhile.
  EXPECT_NEAR(after["process_open_fds"] - before["process_open_fds"], 20, 3);
  EXPECT_GE(after["process_max_fds"], after["process_open_fds"]);
  // Resident memory: between 1 MB and the process's peak so far.
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  EXPECT_GT(after["process_resident_memory_bytes"], 1 << 20);
  EXPECT_LE(after["process_resident_memory_bytes"],
            static_cast<double>(usage.ru_maxrss) * 1024 * 1.05);
  EXPECT_GE(after["process_virtual_memory_bytes"],
            after["process_resident_memory_bytes"]);
  EXPECT_GT(after["process_cpu_seconds_total"], 0);
  EXPECT_EQ(after.count("gestyle_process_cpu_seconds_total"), 1u);
}

// A metrics port in use said only "null context when constructing
// CivetServer"; now it says the port is in use.
TEST(MetricsServerTest, APortInUseIsSaidToBeInUse) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  ASSERT_EQ(listen(fd, 1), 0);
  socklen_t length = sizeof(addr);
  ASSERT_EQ(getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &length), 0);
  const std::string address = absl::StrCat("127.0.0.1:", ntohs(addr.sin_port));
  absl::StatusOr<std::unique_ptr<MetricsServer>> metrics =
      MetricsServer::Start(address, nullptr);
  close(fd);
  ASSERT_FALSE(metrics.ok());
  EXPECT_THAT(
      metrics.status().message(),
      HasSubstr(absl::StrCat("port ", ntohs(addr.sin_port), " is in use")));
  EXPECT_THAT(metrics.status().message(), HasSubstr(address));
}

}  // namespace
}  // namespace gestyle::server
