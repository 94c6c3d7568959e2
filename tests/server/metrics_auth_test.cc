// Prometheus endpoint and bearer-token checks, on an in-process server.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <map>
#include <sstream>
#include <string>

#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "metrics.h"
#include "server_fixture.h"

namespace gestyle::server {
namespace {

using ::testing::HasSubstr;
using testing::MakeBlock;
using testing::ReadText;
using testing::ServerFixture;
using testing::SkeletonOnly;

// GET http://127.0.0.1:port/path with a plain socket; the body, or "" on
// failure.
std::string HttpGet(int port, const std::string& path) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    ::close(fd);
    return "";
  }
  const std::string request =
      "GET " + path + " HTTP/1.0\r\nHost: localhost\r\n\r\n";
  if (::write(fd, request.data(), request.size()) !=
      static_cast<ssize_t>(request.size())) {
    ::close(fd);
    return "";
  }
  std::string response;
  char buf[4096];
  for (ssize_t n; (n = ::read(fd, buf, sizeof(buf))) > 0;)
    response.append(buf, n);
  ::close(fd);
  const size_t body = response.find("\r\n\r\n");
  return body == std::string::npos ? "" : response.substr(body + 4);
}

// Prometheus text format: "name{labels} value" lines -> value.
std::map<std::string, double> ParseMetrics(const std::string& text) {
  std::map<std::string, double> out;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    if (line.empty() || line[0] == '#') continue;
    const size_t space = line.rfind(' ');
    if (space == absl::string_view::npos) continue;
    double value = 0;
    if (absl::SimpleAtod(line.substr(space + 1), &value)) {
      out[std::string(line.substr(0, space))] = value;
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
    m = ParseMetrics(HttpGet((*metrics)->port(), "/metrics"));
    if (m["gestyle_active_streams"] == 0 && !m.empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(m["gestyle_active_streams"], 0);
  EXPECT_EQ(m["gestyle_streams_total"], 1);
  EXPECT_EQ(m["gestyle_frames_in_total"], content.num_frames);
  EXPECT_EQ(m["gestyle_frames_out_total"], content.num_frames);
  EXPECT_EQ(m["gestyle_frame_latency_seconds_count"], content.num_frames);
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
