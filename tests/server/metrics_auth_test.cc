// Prometheus endpoint and bearer-token checks, on an in-process server.
#include <map>
#include <sstream>
#include <string>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "metrics.h"
#include "server_fixture.h"
#include "server_metrics.h"

namespace gestyle::server {
namespace {

using ::testing::HasSubstr;
using testing::MakeBlock;
using testing::ReadText;
using testing::ServerFixture;
using testing::SkeletonOnly;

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
    v1::StylizeRequest req;
    req.mutable_config()->set_style_id(info.style_id());
    req.mutable_config()->set_input_fps(content.fps);
    req.mutable_config()->set_skeleton_bvh(SkeletonOnly(content_text));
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
    if (m["gestyle_active_streams"] == 0 && !m.empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(m["gestyle_active_streams"], 0);
  EXPECT_EQ(m["gestyle_streams_total"], 1);
  EXPECT_EQ(m["gestyle_frames_in_total"], content.num_frames);
  EXPECT_EQ(m["gestyle_frames_out_total"], content.num_frames);
  EXPECT_EQ(m["gestyle_frame_latency_seconds_count"], content.num_frames);
  // Three tasks (the config, the one block, the end of input), each queued
  // then run, the config's timed apart; every output frame's whole server
  // time; at least two writes (the ready message and the frames), each
  // waited for and written.
  EXPECT_EQ(m["gestyle_stream_stage_seconds_count{stage=\"queued\"}"], 3);
  EXPECT_EQ(m["gestyle_stream_stage_seconds_count{stage=\"configure\"}"], 1);
  EXPECT_EQ(m["gestyle_stream_stage_seconds_count{stage=\"model\"}"], 2);
  EXPECT_EQ(m["gestyle_worker_queue_depth_count"], 3);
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

TEST_F(ServerFixture, BearerTokenIsRequiredWhenConfigured) {
  ServiceOptions options;
  options.auth_token = "s3cret";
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

}  // namespace
}  // namespace gestyle::server
