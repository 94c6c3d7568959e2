#include "service.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <ctime>
#include <filesystem>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/str_replace.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/rotation.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/stylize/style.h"
#include "gestyle/stylize/transfer.h"
#include "gmock/gmock.h"
#include "google/rpc/error_details.pb.h"
#include "google/rpc/status.pb.h"
#include "gtest/gtest.h"
#include "server_fixture.h"
#include "style_id.h"
#include "testing/rig_families.h"
#include "testing/rig_variants.h"

namespace gestyle::server {
namespace {

using ::testing::HasSubstr;
using testing::MakeBlock;
using testing::ReadText;
using testing::ServerFixture;
using testing::SkeletonOnly;

constexpr char kContent[] = "bye_normal_001";
constexpr char kStyle[] = "bye_happy_001";

// Collects a stream's responses on a reader thread, so a test can wait for
// the n-th output frame after each write.
class StreamClient {
 public:
  StreamClient(v1::GestyleService::Stub* stub)
      : stream_(stub->Stylize(&context_)) {}

  ~StreamClient() {
    if (reader_.joinable()) {
      context_.TryCancel();
      reader_.join();
    }
  }

  bool Configure(const v1::StreamConfig& config, v1::StreamReady* ready) {
    v1::StylizeRequest req;
    *req.mutable_config() = config;
    if (!stream_->Write(req)) return false;
    v1::StylizeResponse resp;
    if (!stream_->Read(&resp) || !resp.has_ready()) return false;
    *ready = resp.ready();
    reader_ = std::thread([this] { ReadLoop(); });
    return true;
  }

  bool Send(const v1::PoseBlock& block) {
    v1::StylizeRequest req;
    *req.mutable_poses() = block;
    return stream_->Write(req);
  }
  bool SendRaw(const v1::StylizeRequest& req) { return stream_->Write(req); }

  // Waits until output frame `index` has arrived; false on timeout / end.
  bool WaitFor(int64_t index, std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_for(lock, timeout, [&] {
      return static_cast<int64_t>(indices_.size()) > index || done_;
    }) && static_cast<int64_t>(indices_.size()) > index;
  }

  grpc::Status Close() {
    stream_->WritesDone();
    reader_.join();
    return stream_->Finish();
  }

  std::vector<int64_t> indices() {
    std::lock_guard<std::mutex> lock(mu_);
    return indices_;
  }
  std::vector<float> rotations() {
    std::lock_guard<std::mutex> lock(mu_);
    return rotations_;
  }

 private:
  void ReadLoop() {
    v1::StylizeResponse resp;
    while (stream_->Read(&resp)) {
      std::lock_guard<std::mutex> lock(mu_);
      for (uint32_t k = 0; k < resp.frames().frame_count(); ++k) {
        indices_.push_back(resp.frames().first_frame() + k);
      }
      rotations_.insert(rotations_.end(), resp.frames().rotations().begin(),
                        resp.frames().rotations().end());
      cv_.notify_all();
    }
    std::lock_guard<std::mutex> lock(mu_);
    done_ = true;
    cv_.notify_all();
  }

  grpc::ClientContext context_;
  std::unique_ptr<
      grpc::ClientReaderWriter<v1::StylizeRequest, v1::StylizeResponse>>
      stream_;
  std::thread reader_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<int64_t> indices_;
  std::vector<float> rotations_;
  bool done_ = false;
};

class ServiceTest : public ServerFixture {
 protected:
  // Fixtures with other server settings override this.
  virtual void Start() { StartServer(); }

  void SetUp() override {
    Start();
    if (HasFatalFailure()) return;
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

  v1::StreamConfig Config(int lookahead) const {
    v1::StreamConfig c;
    c.set_style_id(style_id_);
    c.set_input_fps(content_.fps);
    c.set_lookahead_tokens(lookahead);
    c.set_skeleton_bvh(SkeletonOnly(content_text_));
    return c;
  }

  // Registers a style library over the RPC: each clip in 16 KiB chunks,
  // clip_start on the first chunk of every clip (of the first too when
  // `mark_first`).
  grpc::Status RegisterClips(const std::vector<std::string>& clips,
                             const std::string& name,
                             const std::vector<std::string>& compose,
                             v1::StyleInfo* info, bool mark_first = false) {
    grpc::ClientContext ctx;
    auto writer = stub_->RegisterStyle(&ctx, info);
    v1::RegisterStyleRequest req;
    req.mutable_header()->set_name(name);
    for (const std::string& id : compose) {
      req.mutable_header()->add_compose_style_ids(id);
    }
    if (clips.empty()) writer->Write(req);
    for (size_t k = 0; k < clips.size(); ++k) {
      for (size_t at = 0; at < clips[k].size(); at += 16384) {
        req.set_clip_start(at == 0 && (k > 0 || mark_first));
        req.set_bvh_chunk(clips[k].substr(at, 16384));
        if (!writer->Write(req)) break;
        req.clear_header();
      }
    }
    writer->WritesDone();
    return writer->Finish();
  }

  // Output rotations of a whole stream of content_ at `strength` (unset:
  // the server's default); the StreamReady in `ready`.
  std::vector<float> StreamAll(std::optional<float> strength,
                               v1::StreamReady* ready) {
    StreamClient client(stub_.get());
    v1::StreamConfig config = Config(20);
    if (strength) config.set_strength(*strength);
    EXPECT_TRUE(client.Configure(config, ready));
    for (int f = 0; f < content_.num_frames; f += 5) {
      EXPECT_TRUE(client.Send(
          MakeBlock(content_, f, std::min(5, content_.num_frames - f))));
    }
    grpc::Status s = client.Close();
    EXPECT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(static_cast<int>(client.indices().size()), content_.num_frames);
    return client.rotations();
  }

  // Largest angle between streamed rotations and `expected`'s.
  double WorstAngle(const std::vector<float>& rot,
                    const motion::Motion& expected) const {
    const int J = content_.num_joints();
    double worst = 0;
    for (int f = 0; f < expected.num_frames; ++f) {
      for (int j = 0; j < J; ++j) {
        const float* q = &rot[(static_cast<size_t>(f) * J + j) * 4];
        Eigen::Quaterniond streamed(q[0], q[1], q[2], q[3]);
        worst = std::max(worst, motion::GeodesicAngle(streamed.normalized(),
                                                      expected.rotation(f, j)));
      }
    }
    return worst;
  }

  std::string content_text_;
  motion::Motion content_;
  std::string style_id_;
};

TEST_F(ServiceTest, ModelInfoDescribesModelAndLatencies) {
  grpc::ClientContext ctx;
  v1::ModelInfo info;
  ASSERT_TRUE(stub_->GetModelInfo(&ctx, {}, &info).ok());
  EXPECT_EQ(info.model_id(), model_->id());
  EXPECT_EQ(info.joint_names_size(), 22);
  EXPECT_EQ(info.upper_joints_size(), 13);
  EXPECT_EQ(info.lower_joints_size(), 8);
  EXPECT_EQ(info.parameters(), 73983u);
  ASSERT_EQ(info.latency_frames_by_lookahead_size(), 21);
  for (int f = 1; f <= 20; ++f) {
    EXPECT_EQ(info.latency_frames_by_lookahead(f) -
                  info.latency_frames_by_lookahead(f - 1),
              8u)
        << "each lookahead token adds 8 model frames";
  }
}

TEST_F(ServiceTest, RegisterIsIdempotentAndContentAddressed) {
  const std::string text = ReadText(gestyle::testing::BundledClip(kStyle));
  v1::StyleInfo again;
  ASSERT_TRUE(Register(text, "happy-again", &again).ok());
  EXPECT_EQ(again.style_id(), style_id_);
  EXPECT_FALSE(again.newly_created());
  EXPECT_GT(again.tokens(), 0u);
  EXPECT_EQ(again.frames(),
            static_cast<uint32_t>(motion::ParseBvh(text, "s")->num_frames));

  v1::StyleInfo other;
  ASSERT_TRUE(Register(ReadText(gestyle::testing::BundledClip("bye_old_001")),
                       "old", &other)
                  .ok());
  EXPECT_NE(other.style_id(), style_id_);
  EXPECT_TRUE(other.newly_created());

  grpc::ClientContext list_ctx;
  v1::ListStylesResponse list;
  ASSERT_TRUE(stub_->ListStyles(&list_ctx, {}, &list).ok());
  EXPECT_EQ(list.styles_size(), 2);
}

TEST_F(ServiceTest, DeleteThenGetIsNotFoundNamingTheId) {
  {
    grpc::ClientContext ctx;
    v1::DeleteStyleRequest req;
    req.set_style_id(style_id_);
    v1::DeleteStyleResponse resp;
    ASSERT_TRUE(stub_->DeleteStyle(&ctx, req, &resp).ok());
    EXPECT_TRUE(resp.deleted());
  }
  grpc::ClientContext ctx;
  v1::GetStyleRequest req;
  req.set_style_id(style_id_);
  v1::StyleInfo info;
  grpc::Status s = stub_->GetStyle(&ctx, req, &info);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr(style_id_));
}

// DeleteStyle, GetStyle and StylizeClip refuse ids that are not style ids
// (the path traversal of issue 13) and leave the files they name alone.
TEST_F(ServiceTest, PathLikeStyleIdsAreRefusedEverywhere) {
  const std::string ids[] = {"../victim/v1", "/etc/hostname",
                             std::string("secret.txt\0", 11)};
  for (const std::string& id : ids) {
    SCOPED_TRACE(id);
    {
      grpc::ClientContext ctx;
      v1::DeleteStyleRequest req;
      req.set_style_id(id);
      v1::DeleteStyleResponse resp;
      grpc::Status s = stub_->DeleteStyle(&ctx, req, &resp);
      // Not an id, so a name: one no style has (names never touch a file).
      EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
      EXPECT_THAT(s.error_message(), HasSubstr("no style is named"));
    }
    {
      grpc::ClientContext ctx;
      v1::GetStyleRequest req;
      req.set_style_id(id);
      v1::StyleInfo info;
      grpc::Status s = stub_->GetStyle(&ctx, req, &info);
      EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
    }
    {
      grpc::ClientContext ctx;
      v1::StylizeClipRequest req;
      req.set_style_id(id);
      req.set_content_bvh(content_text_);
      v1::StylizeClipResponse resp;
      grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
      EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
    }
  }
  EXPECT_TRUE(std::filesystem::exists("/etc/hostname"));
  // The server is still healthy: the registered style still streams.
  grpc::ClientContext ctx;
  v1::GetStyleRequest req;
  req.set_style_id(style_id_);
  v1::StyleInfo info;
  EXPECT_TRUE(stub_->GetStyle(&ctx, req, &info).ok());
}

// A style's name works wherever its id does, registering its clip again
// under another name renames it, and a name is unique (issue 17, point 5).
TEST_F(ServiceTest, NamesWorkWhereverIdsDo) {
  const std::string happy_text =
      ReadText(gestyle::testing::BundledClip(kStyle));
  {
    grpc::ClientContext ctx;
    v1::GetStyleRequest req;
    req.set_style_id("happy");
    v1::StyleInfo info;
    grpc::Status s = stub_->GetStyle(&ctx, req, &info);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(info.style_id(), style_id_);
  }
  {
    grpc::ClientContext ctx;
    v1::StylizeClipRequest req;
    req.set_style_id("happy");
    req.set_content_bvh(content_text_);
    v1::StylizeClipResponse resp;
    grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(resp.style_id(), style_id_);
    EXPECT_EQ(static_cast<int>(resp.frames()), content_.num_frames);
  }
  {
    StreamClient client(stub_.get());
    v1::StreamConfig config = Config(0);
    config.set_style_id("happy");
    v1::StreamReady ready;
    ASSERT_TRUE(client.Configure(config, &ready));
    ASSERT_TRUE(client.Send(MakeBlock(content_, 0, content_.num_frames)));
    grpc::Status s = client.Close();
    EXPECT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(static_cast<int>(client.indices().size()), content_.num_frames);
  }
  {
    v1::StyleInfo composed;
    grpc::Status s =
        RegisterClips({ReadText(gestyle::testing::BundledClip("bye_old_001"))},
                      "with-happy", {"happy"}, &composed);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(composed.clips(), 2u);
  }
  // Renamed: the same clip under a new name.
  {
    v1::StyleInfo info;
    grpc::Status s = Register(happy_text, "cheerful", &info);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(info.style_id(), style_id_);
    EXPECT_EQ(info.name(), "cheerful");
    EXPECT_FALSE(info.newly_created());
    EXPECT_TRUE(info.renamed());
    EXPECT_EQ(info.previous_name(), "happy");
  }
  {
    grpc::ClientContext ctx;
    v1::GetStyleRequest req;
    req.set_style_id("happy");
    v1::StyleInfo info;
    grpc::Status s = stub_->GetStyle(&ctx, req, &info);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_THAT(s.error_message(), HasSubstr("no style is named 'happy'"));
  }
  // Taken: another style under the name is ALREADY_EXISTS naming the holder.
  {
    v1::StyleInfo info;
    grpc::Status s =
        Register(ReadText(gestyle::testing::BundledClip("bye_old_001")),
                 "cheerful", &info);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::ALREADY_EXISTS);
    EXPECT_THAT(s.error_message(), HasSubstr(style_id_));
  }
  // A name that looks like an id is refused, naming the field.
  {
    v1::StyleInfo info;
    grpc::Status s = Register(happy_text, std::string(32, 'e'), &info);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("header.name: "));
  }
  {
    grpc::ClientContext ctx;
    v1::DeleteStyleRequest req;
    req.set_style_id("cheerful");
    v1::DeleteStyleResponse resp;
    grpc::Status s = stub_->DeleteStyle(&ctx, req, &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_TRUE(resp.deleted());
  }
  {
    grpc::ClientContext ctx;
    v1::GetStyleRequest req;
    req.set_style_id(style_id_);
    v1::StyleInfo info;
    EXPECT_EQ(stub_->GetStyle(&ctx, req, &info).error_code(),
              grpc::StatusCode::NOT_FOUND);
  }
}

// The google.rpc.BadRequest of an INVALID_ARGUMENT `status`, decoded as a
// client does from grpc-status-details-bin; nullopt when there is none.
std::optional<google::rpc::BadRequest> BadRequestOf(
    const grpc::Status& status) {
  if (status.error_details().empty()) return std::nullopt;
  google::rpc::Status details;
  EXPECT_TRUE(details.ParseFromString(status.error_details()));
  EXPECT_EQ(details.code(), static_cast<int>(status.error_code()));
  EXPECT_EQ(details.message(), status.error_message());
  for (const google::protobuf::Any& any : details.details()) {
    google::rpc::BadRequest bad;
    if (any.Is<google::rpc::BadRequest>() && any.UnpackTo(&bad)) return bad;
  }
  return std::nullopt;
}

TEST_F(ServiceTest, InvalidArgumentsCarryBadRequestFieldViolations) {
  auto stream_status = [this](const v1::StreamConfig& config) {
    grpc::ClientContext ctx;
    auto stream = stub_->Stylize(&ctx);
    v1::StylizeRequest req;
    *req.mutable_config() = config;
    stream->Write(req);
    stream->WritesDone();
    v1::StylizeResponse resp;
    while (stream->Read(&resp)) {
    }
    return stream->Finish();
  };
  v1::StreamConfig config = Config(0);
  config.set_input_fps(-3);
  grpc::Status s = stream_status(config);
  ASSERT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  std::optional<google::rpc::BadRequest> bad = BadRequestOf(s);
  ASSERT_TRUE(bad.has_value()) << s.error_message();
  ASSERT_EQ(bad->field_violations_size(), 1);
  EXPECT_EQ(bad->field_violations(0).field(), "config.input_fps");
  EXPECT_THAT(bad->field_violations(0).description(), HasSubstr("outside"));
  EXPECT_THAT(s.error_message(), HasSubstr("config.input_fps: "));

  config = Config(0);
  config.set_request_id("tab\there");
  s = stream_status(config);
  bad = BadRequestOf(s);
  ASSERT_TRUE(bad.has_value()) << s.error_message();
  EXPECT_EQ(bad->field_violations(0).field(), "config.request_id");

  // Unary calls too, and an indexed field of a nested message.
  {
    grpc::ClientContext ctx;
    v1::StylizeClipRequest req;
    req.set_style_id(style_id_);
    req.set_content_bvh(content_text_);
    req.set_lookahead_tokens(21);
    v1::StylizeClipResponse resp;
    s = stub_->StylizeClip(&ctx, req, &resp);
    bad = BadRequestOf(s);
    ASSERT_TRUE(bad.has_value()) << s.error_message();
    EXPECT_EQ(bad->field_violations(0).field(), "lookahead_tokens");
  }
  {
    v1::StyleInfo info;
    s = RegisterClips({}, "c", {"", "happy"}, &info);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    bad = BadRequestOf(s);
    ASSERT_TRUE(bad.has_value()) << s.error_message();
    EXPECT_EQ(bad->field_violations(0).field(), "header.compose_style_ids[0]");
  }
  // No field, or not INVALID_ARGUMENT: no details.
  {
    grpc::ClientContext ctx;
    auto stream = stub_->Stylize(&ctx);
    v1::StylizeRequest req;
    *req.mutable_poses() = MakeBlock(content_, 0, 1);
    stream->Write(req);
    stream->WritesDone();
    v1::StylizeResponse resp;
    while (stream->Read(&resp)) {
    }
    s = stream->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_TRUE(s.error_details().empty()) << s.error_message();
  }
  config = Config(0);
  config.set_style_id("nobody");
  s = stream_status(config);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_TRUE(s.error_details().empty());
}

// The field a refusal names is carried with it (wire/field_error.h) from
// wherever it is checked: the clip parser, the registry's name lookup, a
// handler's own check, and an inline style clip the registry refuses.
TEST_F(ServiceTest, FieldViolationsNameTheFieldWhereverItIsChecked) {
  const auto clip = [this](void (*mutate)(v1::StylizeClipRequest*)) {
    grpc::ClientContext ctx;
    v1::StylizeClipRequest req;
    req.set_style_id(style_id_);
    req.set_content_bvh(content_text_);
    mutate(&req);
    v1::StylizeClipResponse resp;
    return stub_->StylizeClip(&ctx, req, &resp);
  };
  const struct {
    const char* name;
    void (*mutate)(v1::StylizeClipRequest*);
    const char* field;
  } cases[] = {
      {"strength", [](auto* r) { r->set_strength(2); }, "strength"},
      {"model", [](auto* r) { r->set_model("nonesuch"); }, "model"},
      {"empty style",
       [](auto* r) {
         r->set_style_id("");
         r->set_style_bvh("x");
         r->set_content_bvh("HIERARCHY\n");
       },
       "content_bvh"},
      {"style name", [](auto* r) { r->set_style_id(std::string(300, 'n')); },
       "style_id"},
      {"inline clip",
       [](auto* r) {
         r->clear_style_id();
         r->add_style_library_bvh("HIERARCHY\n");
       },
       "style_library_bvh[0]"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    const grpc::Status s = clip(c.mutate);
    ASSERT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << s.error_message();
    std::optional<google::rpc::BadRequest> bad = BadRequestOf(s);
    ASSERT_TRUE(bad.has_value()) << s.error_message();
    ASSERT_EQ(bad->field_violations_size(), 1);
    EXPECT_EQ(bad->field_violations(0).field(), c.field);
    EXPECT_THAT(s.error_message(), ::testing::StartsWith(c.field));
  }
  {
    grpc::ClientContext ctx;
    v1::ListStylesRequest req;
    req.set_page_token("not-a-token");
    v1::ListStylesResponse resp;
    const grpc::Status s = stub_->ListStyles(&ctx, req, &resp);
    std::optional<google::rpc::BadRequest> bad = BadRequestOf(s);
    ASSERT_TRUE(bad.has_value()) << s.error_message();
    EXPECT_EQ(bad->field_violations(0).field(), "page_token");
    EXPECT_THAT(bad->field_violations(0).description(),
                HasSubstr("not a next_page_token"));
  }
}

// The stream reactor's own refusals (an empty style id, a block out of
// place or of the wrong size) carry their field as data through the one
// status mapping too, the description the message after "<field>: ".
TEST_F(ServiceTest, StreamRefusalsOfTheReactorNameTheirField) {
  {
    grpc::ClientContext ctx;
    auto stream = stub_->Stylize(&ctx);
    v1::StylizeRequest req;
    *req.mutable_config() = Config(0);
    req.mutable_config()->clear_style_id();
    stream->Write(req);
    stream->WritesDone();
    v1::StylizeResponse resp;
    while (stream->Read(&resp)) {
    }
    const grpc::Status s = stream->Finish();
    ASSERT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    std::optional<google::rpc::BadRequest> bad = BadRequestOf(s);
    ASSERT_TRUE(bad.has_value()) << s.error_message();
    ASSERT_EQ(bad->field_violations_size(), 1);
    EXPECT_EQ(bad->field_violations(0).field(), "config.style_id");
    EXPECT_EQ(bad->field_violations(0).description(),
              "empty; give a style id or name");
  }
  const struct {
    const char* name;
    v1::PoseBlock (*block)(const motion::Motion&);
    const char* field;
  } cases[] = {
      {"no frames",
       [](const motion::Motion& m) {
         v1::PoseBlock b = MakeBlock(m, 0, 1);
         b.set_frame_count(0);
         return b;
       },
       "poses.frame_count"},
      {"a gap", [](const motion::Motion& m) { return MakeBlock(m, 3, 1); },
       "poses.first_frame"},
      {"short rotations",
       [](const motion::Motion& m) {
         v1::PoseBlock b = MakeBlock(m, 0, 2);
         b.mutable_rotations()->RemoveLast();
         return b;
       },
       "poses.rotations"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    StreamClient client(stub_.get());
    v1::StreamReady ready;
    ASSERT_TRUE(client.Configure(Config(0), &ready));
    client.Send(c.block(content_));
    const grpc::Status s = client.Close();
    ASSERT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << s.error_message();
    EXPECT_THAT(s.error_message(), ::testing::StartsWith(c.field));
    std::optional<google::rpc::BadRequest> bad = BadRequestOf(s);
    ASSERT_TRUE(bad.has_value()) << s.error_message();
    ASSERT_EQ(bad->field_violations_size(), 1);
    EXPECT_EQ(bad->field_violations(0).field(), c.field);
    EXPECT_EQ(bad->field_violations(0).description(),
              s.error_message().substr(std::string(c.field).size() + 2));
  }
}

// StreamConfig.request_id comes back in StreamReady, and every output frame
// n carries its time code n / input_fps (start_frame counted).
TEST_F(ServiceTest, RequestIdIsEchoedAndFramesCarryTimeCodes) {
  for (const int start : {0, 4}) {
    SCOPED_TRACE(start);
    grpc::ClientContext ctx;
    auto stream = stub_->Stylize(&ctx);
    v1::StylizeRequest req;
    *req.mutable_config() = Config(0);
    req.mutable_config()->set_request_id("utterance-42");
    req.mutable_config()->set_start_frame(start);
    ASSERT_TRUE(stream->Write(req));
    for (int f = 0; f < content_.num_frames; f += 7) {
      v1::PoseBlock block =
          MakeBlock(content_, f, std::min(7, content_.num_frames - f));
      block.set_first_frame(start + f);
      *req.mutable_poses() = block;
      ASSERT_TRUE(stream->Write(req));
    }
    stream->WritesDone();
    v1::StylizeResponse resp;
    ASSERT_TRUE(stream->Read(&resp));
    ASSERT_TRUE(resp.has_ready());
    EXPECT_EQ(resp.ready().request_id(), "utterance-42");
    int64_t frames = 0;
    while (stream->Read(&resp)) {
      const v1::PoseBlock& out = resp.frames();
      ASSERT_EQ(out.time_codes_size(), static_cast<int>(out.frame_count()));
      for (uint32_t k = 0; k < out.frame_count(); ++k) {
        const uint64_t n = out.first_frame() + k;
        EXPECT_DOUBLE_EQ(out.time_codes(k), static_cast<double>(n) / 30.0);
      }
      frames += out.frame_count();
    }
    grpc::Status s = stream->Finish();
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(frames, content_.num_frames);
  }
  grpc::ClientContext ctx;
  v1::StylizeClipRequest req;
  req.set_style_id(style_id_);
  req.set_content_bvh(content_text_);
  req.set_request_id("clip-7");
  v1::StylizeClipResponse resp;
  grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(resp.request_id(), "clip-7");
}

TEST_F(ServiceTest, BadStyleClipNamesTheLine) {
  std::string text = ReadText(gestyle::testing::BundledClip(kStyle));
  text.resize(text.size() / 2);  // truncated mid-frame
  v1::StyleInfo info;
  grpc::Status s = Register(text, "broken", &info);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("broken:"));
}

// At every strength, a stream equals the offline result (and StylizeClip's)
// at that strength; unset means stylize::kDefaultStrength.
TEST_F(ServiceTest, StreamEqualsOfflineStylize) {
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      registry_->Get(style_id_);
  ASSERT_TRUE(style.ok());
  const std::optional<float> strengths[] = {std::nullopt, 0.0f, 0.3f, 1.0f};
  std::vector<std::vector<float>> streamed;
  for (const std::optional<float>& strength : strengths) {
    SCOPED_TRACE(strength ? *strength : -1.0f);
    v1::StreamReady ready;
    streamed.push_back(StreamAll(strength, &ready));
    EXPECT_EQ(ready.model_id(), model_->id());
    EXPECT_EQ(ready.joint_names_size(), content_.num_joints());
    EXPECT_FLOAT_EQ(ready.strength(),
                    strength.value_or(stylize::kDefaultStrength));

    stylize::StylizeOptions options;
    if (strength) options.strength = *strength;
    absl::StatusOr<motion::Motion> offline =
        stylize::StylizeOffline(*model_, **style, content_, options);
    ASSERT_TRUE(offline.ok()) << offline.status();
    // float32 on the wire: ~1e-7 relative, far inside the 1e-4 rad contract.
    EXPECT_LE(WorstAngle(streamed.back(), *offline), 1e-4);

    grpc::ClientContext ctx;
    v1::StylizeClipRequest req;
    req.set_style_id(style_id_);
    req.set_content_bvh(content_text_);
    if (strength) req.set_strength(*strength);
    v1::StylizeClipResponse resp;
    grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(resp.result_bvh(), motion::WriteBvh(*offline));
  }
  // The strength reaches the model: none and full differ.
  stylize::StylizeOptions none;
  none.strength = 0.0f;
  absl::StatusOr<motion::Motion> none_offline =
      stylize::StylizeOffline(*model_, **style, content_, none);
  ASSERT_TRUE(none_offline.ok());
  EXPECT_GT(WorstAngle(streamed[3], *none_offline), 1e-3);
}

TEST_F(ServiceTest, EmitsFrameOnceItsLatencyHasArrived) {
  StreamClient client(stub_.get());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(Config(2), &ready));
  const int latency = static_cast<int>(ready.latency_frames());
  ASSERT_GT(latency, 0);
  for (int f = 0; f < content_.num_frames; ++f) {
    ASSERT_TRUE(client.Send(MakeBlock(content_, f, 1)));
    const int due = f - latency;
    if (due >= 0) {
      EXPECT_TRUE(client.WaitFor(due, std::chrono::seconds(5)))
          << "output " << due << " not sent after input " << f;
    }
  }
  ASSERT_TRUE(client.Close().ok());
  EXPECT_EQ(static_cast<int>(client.indices().size()), content_.num_frames);
}

// A live avatar talks in utterances: a Flush emits every frame held so far
// without more input or a half-close, and the stream goes on; each segment
// comes back as a stream of its frames alone would (the second one starts
// afresh), with indices that keep counting.
TEST_F(ServiceTest, AFlushEmitsEveryHeldFrameAndTheNextSegmentStartsAfresh) {
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      registry_->Get(style_id_);
  ASSERT_TRUE(style.ok());
  const int first = 40;
  ASSERT_GT(content_.num_frames, first + 20);
  StreamClient client(stub_.get());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(Config(1), &ready));
  ASSERT_GT(static_cast<int>(ready.latency_frames()), 0);
  for (int f = 0; f < first; ++f) {
    ASSERT_TRUE(client.Send(MakeBlock(content_, f, 1)));
  }
  v1::StylizeRequest flush;
  flush.mutable_flush();
  ASSERT_TRUE(client.SendRaw(flush));
  EXPECT_TRUE(client.WaitFor(first - 1, std::chrono::seconds(5)))
      << "the held frames did not come out at the flush";
  for (int f = first; f < content_.num_frames; ++f) {
    ASSERT_TRUE(client.Send(MakeBlock(content_, f, 1)));
  }
  ASSERT_TRUE(client.SendRaw(flush));  // a flush right before the end
  ASSERT_TRUE(client.Close().ok());
  const std::vector<int64_t> indices = client.indices();
  ASSERT_EQ(static_cast<int>(indices.size()), content_.num_frames);
  for (int f = 0; f < content_.num_frames; ++f) EXPECT_EQ(indices[f], f);

  const std::vector<float> all = client.rotations();
  const size_t per_frame = 4 * static_cast<size_t>(content_.num_joints());
  const auto segment = [&](int from, int to) {
    motion::Motion m = content_;
    m.num_frames = to - from;
    const size_t n = static_cast<size_t>(content_.num_joints());
    m.rotations.assign(content_.rotations.begin() + from * n,
                       content_.rotations.begin() + to * n);
    m.translations.assign(content_.translations.begin() + from * n,
                          content_.translations.begin() + to * n);
    return m;
  };
  stylize::StylizeOptions options;
  options.lookahead_tokens = 1;
  for (const auto& [from, to] :
       {std::pair{0, first}, std::pair{first, content_.num_frames}}) {
    SCOPED_TRACE(::testing::Message() << "frames " << from << ".." << to);
    absl::StatusOr<motion::Motion> offline =
        stylize::StylizeOffline(*model_, **style, segment(from, to), options);
    ASSERT_TRUE(offline.ok()) << offline.status();
    const std::vector<float> streamed(all.begin() + from * per_frame,
                                      all.begin() + to * per_frame);
    EXPECT_LE(WorstAngle(streamed, *offline), 1e-4);
  }
  // Before the config a flush is refused, as poses are.
  grpc::ClientContext ctx;
  auto early = stub_->Stylize(&ctx);
  ASSERT_TRUE(early->Write(flush));
  early->WritesDone();
  v1::StylizeResponse response;
  while (early->Read(&response)) {
  }
  const grpc::Status refused = early->Finish();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(refused.error_message(), HasSubstr("must be a config"));
}

// An upper-body rig (issue 30 item 2): the ready message names the rig's
// hips joint and the legs the server adds (last in joint_names and in
// every output frame) with the output skeleton's hierarchy; the stream
// equals StylizeOffline, which writes the legs in the same place.
TEST_F(ServiceTest, ALeglessRigStreamsWithTheEstimatedLegsNamedInReady) {
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      registry_->Get(style_id_);
  ASSERT_TRUE(style.ok());
  const motion::Motion legless = gestyle::testing::WithoutSubtrees(
      gestyle::testing::MakeRigVariant(content_, {.prefix = "mixamorig:"})
          .motion,
      {"mixamorig:LeftUpLeg", "mixamorig:RightUpLeg"});
  v1::StreamConfig config = Config(1);
  config.set_skeleton_bvh(SkeletonOnly(motion::WriteBvh(legless)));
  StreamClient client(stub_.get());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(config, &ready));
  EXPECT_EQ(ready.hips_joint(), "mixamorig:Hips");
  const std::vector<std::string> legs = {
      "mixamorig:LeftUpLeg",   "mixamorig:LeftLeg",     "mixamorig:LeftFoot",
      "mixamorig:LeftToeBase", "mixamorig:RightUpLeg",  "mixamorig:RightLeg",
      "mixamorig:RightFoot",   "mixamorig:RightToeBase"};
  EXPECT_THAT(ready.added_joint_names(), ::testing::ElementsAreArray(legs));
  const int J = legless.num_joints();
  ASSERT_EQ(ready.joint_names_size(), J + 8);
  for (int j = 0; j < J; ++j) {
    EXPECT_EQ(ready.joint_names(j), legless.skeleton.joint(j).name);
  }
  absl::StatusOr<motion::Motion> hierarchy =
      motion::ParseBvh(ready.output_skeleton_bvh(), "output_skeleton_bvh");
  ASSERT_TRUE(hierarchy.ok()) << hierarchy.status();
  ASSERT_EQ(hierarchy->num_joints(), J + 8);

  const int hips = *legless.skeleton.Find("mixamorig:Hips");
  for (int f = 0; f < legless.num_frames; ++f) {
    v1::PoseBlock block;
    block.set_first_frame(f);
    block.set_frame_count(1);
    for (int j = 0; j < J; ++j) {
      const Eigen::Quaterniond& q = legless.rotation(f, j);
      for (double c : {q.w(), q.x(), q.y(), q.z()}) block.add_rotations(c);
    }
    for (int a = 0; a < 3; ++a) {
      block.add_hips_translations(legless.translation(f, hips)[a]);
    }
    ASSERT_TRUE(client.Send(block));
  }
  ASSERT_TRUE(client.Close().ok());
  stylize::StylizeOptions options;
  options.lookahead_tokens = 1;
  absl::StatusOr<motion::Motion> offline =
      stylize::StylizeOffline(*model_, **style, legless, options);
  ASSERT_TRUE(offline.ok()) << offline.status();
  ASSERT_EQ(offline->num_joints(), J + 8);
  for (int j = 0; j < J + 8; ++j) {
    EXPECT_EQ(offline->skeleton.joint(j).name, ready.joint_names(j));
  }
  const std::vector<float> rotations = client.rotations();
  ASSERT_EQ(rotations.size(),
            static_cast<size_t>(legless.num_frames) * (J + 8) * 4);
  double worst = 0;
  for (size_t i = 0; i < offline->rotations.size(); ++i) {
    const Eigen::Quaterniond q(rotations[4 * i], rotations[4 * i + 1],
                               rotations[4 * i + 2], rotations[4 * i + 3]);
    worst = std::max(
        worst, motion::GeodesicAngle(q.normalized(), offline->rotations[i]));
  }
  EXPECT_LT(worst, 1e-4);
  // The model's own skeleton names its Hips and adds nothing.
  StreamClient plain(stub_.get());
  ASSERT_TRUE(plain.Configure(Config(1), &ready));
  EXPECT_EQ(ready.hips_joint(), "Hips");
  EXPECT_EQ(ready.added_joint_names_size(), 0);
  EXPECT_EQ(ready.output_skeleton_bvh(), "");
}

// A stream that goes idle (issue 32 item 4): before it ends with
// DEADLINE_EXCEEDED, the frames it holds come out, edge-padded as at a
// flush (equal to the offline result of the frames sent), and the status
// says so. Before, they were dropped (frames_out 0 in the log).
class IdleStreamTest : public ServiceTest {
 protected:
  void Start() override {
    ServiceOptions options;
    options.idle_timeout = absl::Milliseconds(400);
    StartServer(options);
  }
};

TEST_F(IdleStreamTest, AnIdleStreamSendsItsHeldFramesBeforeEnding) {
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      registry_->Get(style_id_);
  ASSERT_TRUE(style.ok());
  const int sent = 40;
  ASSERT_GT(content_.num_frames, sent);
  StreamClient client(stub_.get());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(Config(1), &ready));
  ASSERT_GT(static_cast<int>(ready.latency_frames()), 0);
  for (int f = 0; f < sent; ++f) {
    ASSERT_TRUE(client.Send(MakeBlock(content_, f, 1)));
  }
  // Nothing more: the idle timeout ends the stream, its held frames first.
  EXPECT_TRUE(client.WaitFor(sent - 1, std::chrono::seconds(10)))
      << "the held frames did not come out when the stream went idle";
  const grpc::Status s = client.Close();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_THAT(s.error_message(), HasSubstr("--idle-timeout"));
  EXPECT_THAT(s.error_message(), HasSubstr(" held frames were sent first"));
  const std::vector<int64_t> indices = client.indices();
  ASSERT_EQ(static_cast<int>(indices.size()), sent);
  for (int f = 0; f < sent; ++f) EXPECT_EQ(indices[f], f);
  motion::Motion part = content_;
  part.num_frames = sent;
  const size_t n = static_cast<size_t>(content_.num_joints());
  part.rotations.resize(sent * n);
  part.translations.resize(sent * n);
  stylize::StylizeOptions options;
  options.lookahead_tokens = 1;
  absl::StatusOr<motion::Motion> offline =
      stylize::StylizeOffline(*model_, **style, part, options);
  ASSERT_TRUE(offline.ok()) << offline.status();
  EXPECT_LE(WorstAngle(client.rotations(), *offline), 1e-4);
}

TEST_F(IdleStreamTest, AnIdleStreamWithNothingHeldSaysSo) {
  StreamClient client(stub_.get());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(Config(1), &ready));
  const grpc::Status s = [&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    EXPECT_FALSE(client.WaitFor(0, std::chrono::seconds(3)));
    return client.Close();
  }();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_THAT(s.error_message(), HasSubstr("no frames were held"));
}

TEST_F(ServiceTest, FirstMessageMustBeConfig) {
  grpc::ClientContext ctx;
  auto stream = stub_->Stylize(&ctx);
  v1::StylizeRequest req;
  *req.mutable_poses() = MakeBlock(content_, 0, 1);
  stream->Write(req);
  stream->WritesDone();
  v1::StylizeResponse resp;
  while (stream->Read(&resp)) {
  }
  grpc::Status s = stream->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("config"));
}

struct BadConfigCase {
  const char* name;
  void (*mutate)(v1::StreamConfig*);
  grpc::StatusCode code;
  const char* message;
};

TEST_F(ServiceTest, BadConfigsAreRefusedNamingTheField) {
  const BadConfigCase cases[] = {
      {"unknown style",
       [](v1::StreamConfig* c) {
         c->set_style_id("000000000000000000000000000000ff");
       },
       grpc::StatusCode::NOT_FOUND, "000000000000000000000000000000ff"},
      {"path-like style (a name nobody has)",
       [](v1::StreamConfig* c) { c->set_style_id("../victim/v1"); },
       grpc::StatusCode::NOT_FOUND, "no style is named"},
      {"empty style", [](v1::StreamConfig* c) { c->clear_style_id(); },
       grpc::StatusCode::INVALID_ARGUMENT, "style_id"},
      {"lookahead", [](v1::StreamConfig* c) { c->set_lookahead_tokens(21); },
       grpc::StatusCode::INVALID_ARGUMENT, "lookahead_tokens"},
      {"fps", [](v1::StreamConfig* c) { c->set_input_fps(-3); },
       grpc::StatusCode::INVALID_ARGUMENT, "input_fps"},
      {"joint names", [](v1::StreamConfig* c) { c->add_joint_names("Hips"); },
       grpc::StatusCode::INVALID_ARGUMENT, "joint_names"},
      {"skeleton",
       [](v1::StreamConfig* c) {
         c->set_skeleton_bvh("HIERARCHY\nROOT x {\n");
       },
       grpc::StatusCode::INVALID_ARGUMENT, "config.skeleton_bvh:"},
      {"skeleton lacking a model joint",
       [](v1::StreamConfig* c) {
         // A left hand named as a finger: no profile fits, and the
         // automatic mapping finds no left hand.
         c->set_skeleton_bvh(
             absl::StrReplaceAll(c->skeleton_bvh(), {{"Hand_L", "Thumb_L"}}));
       },
       grpc::StatusCode::INVALID_ARGUMENT, "config.skeleton_bvh: "},
      {"strength above 1", [](v1::StreamConfig* c) { c->set_strength(1.5f); },
       grpc::StatusCode::INVALID_ARGUMENT, "config.strength"},
      {"strength below 0", [](v1::StreamConfig* c) { c->set_strength(-0.1f); },
       grpc::StatusCode::INVALID_ARGUMENT, "config.strength"},
      {"NaN strength",
       [](v1::StreamConfig* c) { c->set_strength(std::nanf("")); },
       grpc::StatusCode::INVALID_ARGUMENT, "config.strength"},
      {"rig units",
       [](v1::StreamConfig* c) { c->mutable_rig()->set_units("km"); },
       grpc::StatusCode::INVALID_ARGUMENT, "config.rig.units: "},
      {"rig profile the skeleton does not fit",
       [](v1::StreamConfig* c) { c->mutable_rig()->set_profile("smpl"); },
       grpc::StatusCode::INVALID_ARGUMENT, "config.skeleton_bvh: "},
      {"quaternion order",
       [](v1::StreamConfig* c) {
         c->set_quaternion_order(static_cast<v1::QuaternionOrder>(9));
       },
       grpc::StatusCode::INVALID_ARGUMENT, "config.quaternion_order: "},
      {"style id of 16 digits (a name nobody has)",
       [](v1::StreamConfig* c) { c->set_style_id("00000000000000ff"); },
       grpc::StatusCode::NOT_FOUND, "config.style_id"},
  };
  for (const BadConfigCase& c : cases) {
    SCOPED_TRACE(c.name);
    grpc::ClientContext ctx;
    auto stream = stub_->Stylize(&ctx);
    v1::StylizeRequest req;
    *req.mutable_config() = Config(0);
    c.mutate(req.mutable_config());
    stream->Write(req);
    stream->WritesDone();
    v1::StylizeResponse resp;
    while (stream->Read(&resp)) {
    }
    grpc::Status s = stream->Finish();
    EXPECT_EQ(s.error_code(), c.code);
    EXPECT_THAT(s.error_message(), HasSubstr(c.message));
  }
}

TEST_F(ServiceTest, BadBlockEndsStreamAfterDeliveringAcceptedFrames) {
  StreamClient client(stub_.get());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(Config(0), &ready));
  const int good = static_cast<int>(ready.latency_frames()) + 20;
  ASSERT_LT(good, content_.num_frames);
  ASSERT_TRUE(client.Send(MakeBlock(content_, 0, good)));
  v1::PoseBlock bad = MakeBlock(content_, good, 1);
  bad.mutable_rotations()->RemoveLast();
  client.Send(bad);
  grpc::Status s = client.Close();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("poses.rotations"));
  // Every frame whose latency had been covered was delivered, in order.
  std::vector<int64_t> indices = client.indices();
  ASSERT_GE(static_cast<int>(indices.size()),
            good - static_cast<int>(ready.latency_frames()));
  for (size_t i = 0; i < indices.size(); ++i)
    EXPECT_EQ(indices[i], static_cast<int64_t>(i));
}

TEST_F(ServiceTest, NonUnitQuaternionNamesFrameAndJoint) {
  StreamClient client(stub_.get());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(Config(0), &ready));
  v1::PoseBlock block = MakeBlock(content_, 0, 3);
  const int J = content_.num_joints();
  const int hand = *content_.skeleton.Find("Hand_L");
  for (int a = 0; a < 4; ++a)
    block.set_rotations((2 * J + hand) * 4 + a, 0.25f);
  client.Send(block);
  grpc::Status s = client.Close();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("frame 2"));
  EXPECT_THAT(s.error_message(), HasSubstr("Hand_L"));
  // Frames 0 and 1 were accepted and held (within the latency): said, not
  // dropped silently.
  EXPECT_THAT(s.error_message(),
              HasSubstr("the output of frames 0..1, which were accepted and "
                        "held, is not sent"));
}

// `block` with each rotation's w moved after its x, y, z.
v1::PoseBlock ToXyzw(v1::PoseBlock block) {
  float* r = block.mutable_rotations()->mutable_data();
  for (int i = 0; i < block.rotations_size(); i += 4) {
    std::rotate(r + i, r + i + 1, r + i + 4);
  }
  return block;
}

// Output rotations of a whole stream of `content` (blocks of 5 frames,
// reordered to xyzw when `config` asks for it); its ready in `*ready`.
std::vector<float> StreamClip(v1::GestyleService::Stub* stub,
                              const v1::StreamConfig& config,
                              const motion::Motion& content,
                              v1::StreamReady* ready) {
  StreamClient client(stub);
  EXPECT_TRUE(client.Configure(config, ready));
  for (int f = 0; f < content.num_frames; f += 5) {
    const v1::PoseBlock block =
        MakeBlock(content, f, std::min(5, content.num_frames - f));
    EXPECT_TRUE(client.Send(
        config.quaternion_order() == v1::QUATERNION_ORDER_XYZW ? ToXyzw(block)
                                                               : block));
  }
  const grpc::Status s = client.Close();
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(static_cast<int>(client.indices().size()), content.num_frames);
  return client.rotations();
}

// xyzw in, xyzw out: the same stream as wxyz, each rotation reordered.
TEST_F(ServiceTest, QuaternionOrderXyzwStreamsTheSameRotationsReordered) {
  v1::StreamReady wxyz_ready, xyzw_ready;
  const std::vector<float> wxyz =
      StreamClip(stub_.get(), Config(20), content_, &wxyz_ready);
  v1::StreamConfig config = Config(20);
  config.set_quaternion_order(v1::QUATERNION_ORDER_XYZW);
  const std::vector<float> xyzw =
      StreamClip(stub_.get(), config, content_, &xyzw_ready);
  EXPECT_EQ(wxyz_ready.quaternion_order(), v1::QUATERNION_ORDER_WXYZ);
  EXPECT_EQ(xyzw_ready.quaternion_order(), v1::QUATERNION_ORDER_XYZW);
  ASSERT_EQ(xyzw.size(), wxyz.size());
  ASSERT_EQ(wxyz.size(), static_cast<size_t>(content_.num_frames) *
                             content_.num_joints() * 4);
  for (size_t i = 0; i < wxyz.size(); i += 4) {
    ASSERT_EQ(xyzw[i + 3], wxyz[i]) << "rotation " << i / 4;
    for (int a = 0; a < 3; ++a) {
      ASSERT_EQ(xyzw[i + a], wxyz[i + 1 + a]) << "rotation " << i / 4;
    }
  }
  // The stylized motion, not the input echoed.
  EXPECT_GT(WorstAngle(wxyz, content_), 1e-3);
}

TEST_F(ServiceTest, ReadyStatesTheRigInEffect) {
  StreamClient client(stub_.get());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(Config(0), &ready));
  EXPECT_EQ(ready.rig().profile(), "bandai-namco-1");
  EXPECT_EQ(ready.rig().units(), "cm");
  EXPECT_EQ(ready.rig().up(), "y");

  grpc::ClientContext ctx;
  v1::ModelInfo info;
  ASSERT_TRUE(stub_->GetModelInfo(&ctx, {}, &info).ok());
  EXPECT_THAT(info.rig_profiles(), ::testing::Contains("mixamo"));
  EXPECT_EQ(info.rig_profiles(0), "bandai-namco-1");
}

// A StylizeClip's rig options are checked as the request's fields, and a
// content skeleton the rig does not fit is the content's argument.
TEST_F(ServiceTest, StylizeClipRigErrorsNameTheField) {
  const struct {
    const char* name;
    void (*mutate)(v1::RigOptions*);
    const char* field;
    const char* message;
  } cases[] = {
      {"units", [](v1::RigOptions* r) { r->set_units("km"); }, "rig.units",
       "rig.units: unknown units \"km\""},
      {"up", [](v1::RigOptions* r) { r->set_up("w"); }, "rig.up",
       "rig.up: unknown up axis \"w\""},
      // Never read as a file.
      {"path", [](v1::RigOptions* r) { r->set_profile("/etc/hostname"); },
       "rig.profile", "rig.profile: unknown rig profile \"/etc/hostname\""},
      {"json", [](v1::RigOptions* r) { r->set_profile("{\"joints\": 3}"); },
       "rig.profile", "rig.profile: "},
      {"profile the content does not fit",
       [](v1::RigOptions* r) { r->set_profile("smpl"); }, "content_bvh",
       "content_bvh: "},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    grpc::ClientContext ctx;
    v1::StylizeClipRequest req;
    req.set_style_id(style_id_);
    req.set_content_bvh(content_text_);
    c.mutate(req.mutable_rig());
    v1::StylizeClipResponse resp;
    const grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), ::testing::StartsWith(c.message));
    std::optional<google::rpc::BadRequest> bad = BadRequestOf(s);
    ASSERT_TRUE(bad.has_value()) << s.error_message();
    EXPECT_EQ(bad->field_violations(0).field(), c.field);
  }
}

// A clip on a Mixamo rig (testing/rig_variants.h) streams, on its own
// skeleton and in xyzw, as StylizeClip stylizes it.
TEST_F(ServiceTest, AForeignRigStreamsAsStylizeClipStylizesIt) {
  const std::string variant_text =
      motion::WriteBvh(gestyle::testing::MakeRigVariant(content_).motion);
  absl::StatusOr<motion::Motion> variant =
      motion::ParseBvh(variant_text, "variant");
  ASSERT_TRUE(variant.ok()) << variant.status();

  grpc::ClientContext ctx;
  v1::StylizeClipRequest req;
  req.set_style_id(style_id_);
  req.set_content_bvh(variant_text);
  v1::StylizeClipResponse resp;
  const grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  absl::StatusOr<motion::Motion> offline =
      motion::ParseBvh(resp.result_bvh(), "result");
  ASSERT_TRUE(offline.ok()) << offline.status();
  EXPECT_TRUE(offline->skeleton.SameStructure(variant->skeleton));

  v1::StreamConfig config = Config(20);
  config.set_skeleton_bvh(SkeletonOnly(variant_text));
  config.set_quaternion_order(v1::QUATERNION_ORDER_XYZW);
  v1::StreamReady ready;
  const std::vector<float> streamed =
      StreamClip(stub_.get(), config, *variant, &ready);
  EXPECT_EQ(ready.rig().profile(), "mixamo");
  EXPECT_EQ(ready.rig().units(), "cm");
  ASSERT_EQ(streamed.size(), static_cast<size_t>(variant->num_frames) *
                                 variant->num_joints() * 4);
  double worst = 0;
  const int J = variant->num_joints();
  for (int f = 0; f < variant->num_frames; ++f) {
    for (int j = 0; j < J; ++j) {
      const float* q = &streamed[(static_cast<size_t>(f) * J + j) * 4];
      const Eigen::Quaterniond got(q[3], q[0], q[1], q[2]);
      worst = std::max(worst, motion::GeodesicAngle(got.normalized(),
                                                    offline->rotation(f, j)));
    }
  }
  // The BVH's Euler channels round to 1e-6 degrees; the stream equals the
  // offline result to 1e-4 rad.
  EXPECT_LE(worst, 1e-4);
}

// A classic Biovision/MotionBuilder skeleton (Hips, Chest, Chest2,
// LeftCollar, LeftShoulder, LeftElbow, LeftWrist, LeftHip, LeftKnee,
// LeftAnkle; no toes) as StreamConfig.skeleton_bvh, with no rig options:
// no built-in profile fits it, the automatic mapping does (issue 31), and it
// streams as StylizeClip stylizes it.
TEST_F(ServiceTest, AClassicBiovisionSkeletonStreamsWithNoRigOptions) {
  gestyle::testing::RigFamily biovision;
  for (const gestyle::testing::RigFamily& f : gestyle::testing::RigFamilies()) {
    if (f.name == "biovision") biovision = f;
  }
  ASSERT_EQ(biovision.name, "biovision");
  const std::string text = motion::WriteBvh(
      gestyle::testing::MakeFamilyRig(content_, biovision).motion);
  absl::StatusOr<motion::Motion> clip = motion::ParseBvh(text, "biovision");
  ASSERT_TRUE(clip.ok()) << clip.status();

  grpc::ClientContext ctx;
  v1::StylizeClipRequest req;
  req.set_style_id(style_id_);
  req.set_content_bvh(text);
  v1::StylizeClipResponse resp;
  const grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  absl::StatusOr<motion::Motion> offline =
      motion::ParseBvh(resp.result_bvh(), "result");
  ASSERT_TRUE(offline.ok()) << offline.status();
  EXPECT_TRUE(offline->skeleton.SameStructure(clip->skeleton));

  v1::StreamConfig config = Config(20);
  config.set_skeleton_bvh(SkeletonOnly(text));
  v1::StreamReady ready;
  const std::vector<float> streamed =
      StreamClip(stub_.get(), config, *clip, &ready);
  EXPECT_EQ(ready.rig().profile(), "auto");
  EXPECT_EQ(ready.rig().units(), "cm");
  EXPECT_EQ(ready.rig().up(), "y");
  const int J = clip->num_joints();
  ASSERT_EQ(streamed.size(), static_cast<size_t>(clip->num_frames) * J * 4);
  double worst = 0;
  for (int f = 0; f < clip->num_frames; ++f) {
    for (int j = 0; j < J; ++j) {
      const float* q = &streamed[(static_cast<size_t>(f) * J + j) * 4];
      const Eigen::Quaterniond got(q[0], q[1], q[2], q[3]);
      worst = std::max(worst, motion::GeodesicAngle(got.normalized(),
                                                    offline->rotation(f, j)));
    }
  }
  EXPECT_LE(worst, 1e-4);
}

TEST_F(ServiceTest, StylizeClipMatchesOffline) {
  grpc::ClientContext ctx;
  v1::StylizeClipRequest req;
  req.set_style_id(style_id_);
  req.set_content_bvh(content_text_);
  v1::StylizeClipResponse resp;
  grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  absl::StatusOr<motion::Motion> result =
      motion::ParseBvh(resp.result_bvh(), "result");
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->num_frames, content_.num_frames);
  EXPECT_DOUBLE_EQ(result->fps, content_.fps);
}

TEST_F(ServiceTest, ModelInfoAndStyleInfoDescribeStrengthAndClips) {
  grpc::ClientContext ctx;
  v1::ModelInfo model_info;
  ASSERT_TRUE(stub_->GetModelInfo(&ctx, {}, &model_info).ok());
  EXPECT_FLOAT_EQ(model_info.default_strength(), stylize::kDefaultStrength);

  grpc::ClientContext get_ctx;
  v1::GetStyleRequest req;
  req.set_style_id(style_id_);
  v1::StyleInfo info;
  ASSERT_TRUE(stub_->GetStyle(&get_ctx, req, &info).ok());
  EXPECT_EQ(info.clips(), 1u);
  EXPECT_EQ(info.style_id().size(), kStyleIdDigits);
  EXPECT_NEAR(info.duration_seconds(),
              content_.num_frames > 0 ? info.frames() / info.fps() : 0, 1e-9);
}

TEST_F(ServiceTest, RegisterStyleLibraryWithClipStart) {
  const std::string happy = ReadText(gestyle::testing::BundledClip(kStyle));
  const std::string old =
      ReadText(gestyle::testing::BundledClip("bye_old_001"));
  v1::StyleInfo library;
  grpc::Status s = RegisterClips({happy, old}, "pair", {}, &library);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_TRUE(library.newly_created());
  EXPECT_EQ(library.clips(), 2u);
  EXPECT_NE(library.style_id(), style_id_);

  // The other order, with the first clip marked too: the same style.
  v1::StyleInfo again;
  s = RegisterClips({old, happy}, "pair again", {}, &again, true);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(again.style_id(), library.style_id());
  EXPECT_FALSE(again.newly_created());

  // The same as the registry's own library of the two.
  absl::StatusOr<StyleRegistry::Registered> direct =
      registry_->Register("", std::vector<ClipView>{{happy, ""}, {old, ""}});
  ASSERT_TRUE(direct.ok());
  EXPECT_EQ(direct->record.id, library.style_id());
  EXPECT_EQ(library.tokens(), static_cast<uint32_t>(direct->record.tokens));

  // Composing the two registered one-clip styles gives it again.
  v1::StyleInfo old_info;
  ASSERT_TRUE(Register(old, "old", &old_info).ok());
  v1::StyleInfo composed;
  s = RegisterClips({}, "composed", {style_id_, old_info.style_id()},
                    &composed);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(composed.style_id(), library.style_id());

  // The library streams.
  StreamClient client(stub_.get());
  v1::StreamConfig config = Config(0);
  config.set_style_id(library.style_id());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(config, &ready));
  ASSERT_TRUE(client.Send(MakeBlock(content_, 0, content_.num_frames)));
  EXPECT_TRUE(client.Close().ok());
  EXPECT_EQ(static_cast<int>(client.indices().size()), content_.num_frames);
}

TEST_F(ServiceTest, BadLibraryRegistrationsNameTheField) {
  const std::string happy = ReadText(gestyle::testing::BundledClip(kStyle));
  const std::string unknown(kStyleIdDigits, 'e');
  struct Case {
    const char* name;
    std::vector<std::string> clips;
    std::string style_name;
    std::vector<std::string> compose;
    grpc::StatusCode code;
    const char* message;
  } cases[] = {
      {"bad second clip",
       {happy, happy.substr(0, happy.size() / 2)},
       "lib",
       {},
       grpc::StatusCode::INVALID_ARGUMENT,
       "clip 1"},
      {"unknown composed style",
       {},
       "c",
       {style_id_, unknown},
       grpc::StatusCode::NOT_FOUND,
       "compose_style_ids[1]"},
      {"path-like composed id (a name nobody has)",
       {happy},
       "c",
       {"../x"},
       grpc::StatusCode::NOT_FOUND,
       "header.compose_style_ids[0]"},
      {"empty composed id",
       {happy},
       "c",
       {""},
       grpc::StatusCode::INVALID_ARGUMENT,
       "header.compose_style_ids[0]"},
      {"long name",
       {happy},
       std::string(257, 'n'),
       {},
       grpc::StatusCode::INVALID_ARGUMENT,
       "header.name"},
      {"nothing",
       {},
       "empty",
       {},
       grpc::StatusCode::INVALID_ARGUMENT,
       "no clip data"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    v1::StyleInfo info;
    grpc::Status s = RegisterClips(c.clips, c.style_name, c.compose, &info);
    EXPECT_EQ(s.error_code(), c.code) << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr(c.message));
  }
}

// A message the server cannot parse fails the call; before, it read as the
// end of the stream and the clips received so far were registered.
TEST_F(ServiceTest, UnparsableMessageIsInvalidArgumentNotTheEnd) {
  const std::string old =
      ReadText(gestyle::testing::BundledClip("bye_old_001"));
  {
    grpc::ClientContext ctx;
    v1::StyleInfo info;
    auto writer = stub_->RegisterStyle(&ctx, &info);
    v1::RegisterStyleRequest req;
    req.set_bvh_chunk(old);
    ASSERT_TRUE(writer->Write(req));
    // proto3 strings must be UTF-8: the server's parse of this fails (the
    // client's protobuf only logs).
    req.clear_bvh_chunk();
    req.mutable_header()->set_name("\xff\xfe");
    writer->Write(req);
    writer->WritesDone();
    grpc::Status s = writer->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << s.error_message();
    EXPECT_THAT(s.error_message(),
                HasSubstr("message 1: not a valid RegisterStyleRequest"));
  }
  grpc::ClientContext list_ctx;
  v1::ListStylesResponse list;
  ASSERT_TRUE(stub_->ListStyles(&list_ctx, {}, &list).ok());
  EXPECT_EQ(list.styles_size(), 1) << "nothing was registered";

  // The same for a stream's config.
  grpc::ClientContext ctx;
  auto stream = stub_->Stylize(&ctx);
  v1::StylizeRequest req;
  *req.mutable_config() = Config(0);
  req.mutable_config()->add_joint_names("\xff");
  stream->Write(req);
  stream->WritesDone();
  v1::StylizeResponse resp;
  while (stream->Read(&resp)) {
  }
  grpc::Status s = stream->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("not a valid StylizeRequest"));
}

TEST_F(ServiceTest, StylizeClipWithAnInlineLibrary) {
  const std::string happy = ReadText(gestyle::testing::BundledClip(kStyle));
  const std::string old =
      ReadText(gestyle::testing::BundledClip("bye_old_001"));
  absl::StatusOr<StyleRegistry::Registered> pair =
      registry_->Register("", std::vector<ClipView>{{happy, ""}, {old, ""}});
  ASSERT_TRUE(pair.ok());
  {
    grpc::ClientContext ctx;
    v1::StylizeClipRequest req;
    req.set_style_bvh(happy);
    req.add_style_library_bvh(old);
    req.set_content_bvh(content_text_);
    req.set_strength(0.75f);
    v1::StylizeClipResponse resp;
    grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(resp.style_id(), pair->record.id);
    absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
        registry_->Get(pair->record.id);
    ASSERT_TRUE(style.ok());
    stylize::StylizeOptions options;
    options.strength = 0.75f;
    absl::StatusOr<motion::Motion> offline =
        stylize::StylizeOffline(*model_, **style, content_, options);
    ASSERT_TRUE(offline.ok());
    EXPECT_EQ(resp.result_bvh(), motion::WriteBvh(*offline));
  }
  {
    // The library alone, in the other order.
    grpc::ClientContext ctx;
    v1::StylizeClipRequest req;
    req.add_style_library_bvh(old);
    req.add_style_library_bvh(happy);
    req.set_content_bvh(content_text_);
    v1::StylizeClipResponse resp;
    grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(resp.style_id(), pair->record.id);
  }
  struct Case {
    const char* name;
    void (*mutate)(v1::StylizeClipRequest*, const std::string& id);
    const char* message;
  } cases[] = {
      {"id and library",
       [](v1::StylizeClipRequest* r, const std::string& id) {
         r->set_style_id(id);
         // (A std::string: GCC 12 warns falsely (-Wrestrict) on the literal
         // once inlined here.)
         r->add_style_library_bvh(std::string(1, 'x'));
       },
       "exactly one"},
      {"neither", [](v1::StylizeClipRequest*, const std::string&) {},
       "exactly one"},
      {"bad library clip",
       [](v1::StylizeClipRequest* r, const std::string&) {
         r->add_style_library_bvh("HIERARCHY\nROOT a\n{\n");
       },
       "style_library_bvh[0]"},
      {"strength above 1",
       [](v1::StylizeClipRequest* r, const std::string& id) {
         r->set_style_id(id);
         r->set_strength(1.5f);
       },
       "strength: 1.5"},
      {"NaN strength",
       [](v1::StylizeClipRequest* r, const std::string& id) {
         r->set_style_id(id);
         r->set_strength(std::nanf(""));
       },
       "strength"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    grpc::ClientContext ctx;
    v1::StylizeClipRequest req;
    req.set_content_bvh(content_text_);
    c.mutate(&req, style_id_);
    v1::StylizeClipResponse resp;
    grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr(c.message));
  }
}

class LimitsTest : public ServerFixture {};

TEST_F(LimitsTest, MaxStreamsRefusesTheExtraStream) {
  ServiceOptions options;
  options.max_streams = 1;
  StartServer(options);
  grpc::ClientContext first_ctx;
  auto first = stub_->Stylize(&first_ctx);
  // The first stream is held open (no config yet: it waits for one).
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  grpc::ClientContext ctx;
  auto second = stub_->Stylize(&ctx);
  v1::StylizeResponse resp;
  EXPECT_FALSE(second->Read(&resp));
  grpc::Status s = second->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(s.error_message(), HasSubstr("max-streams"));
  first_ctx.TryCancel();
  first->Finish();
}

TEST_F(LimitsTest, IdleStreamIsEnded) {
  ServiceOptions options;
  options.idle_timeout = absl::Milliseconds(300);
  StartServer(options);
  grpc::ClientContext ctx;
  auto stream = stub_->Stylize(&ctx);
  v1::StylizeResponse resp;
  EXPECT_FALSE(stream->Read(&resp));
  grpc::Status s = stream->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_THAT(s.error_message(), HasSubstr("idle-timeout"));
}

}  // namespace
}  // namespace gestyle::server

namespace gestyle::server {
namespace {

// Echo mode holds the frames of a batch not yet due; an idle end sends them
// too, and says so, as a real stream does.
TEST_F(LimitsTest, AnIdleEchoStreamSendsItsHeldFrames) {
  ServiceOptions options;
  options.echo = true;
  options.idle_timeout = absl::Milliseconds(300);
  StartServer(options);
  const std::string text = ReadText(gestyle::testing::BundledClip(kContent));
  motion::Motion clip = *motion::ParseBvh(text, "c");
  v1::StreamConfig config;
  config.set_style_id("any");
  config.set_input_fps(clip.fps);
  config.set_skeleton_bvh(SkeletonOnly(text));
  StreamClient client(stub_.get());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(config, &ready));
  ASSERT_TRUE(client.Send(MakeBlock(clip, 0, 5)));  // under a batch of 8
  EXPECT_TRUE(client.WaitFor(4, std::chrono::seconds(5)));
  const grpc::Status s = client.Close();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_THAT(s.error_message(),
              HasSubstr("the 5 held frames were sent first"));
  EXPECT_EQ(client.indices().size(), 5u);
}

// Echo mode: every pose back unchanged, in the messages a real stream at the
// model rate writes: a batch of one token stride (8 frames) as its last
// frame arrives, the rest at the end, with the batch's wait as the stated
// latency. Sent one frame per message (chunk 1) and as one block.
TEST_F(LimitsTest, EchoModeReturnsPosesUnchangedInTheRealPathsBatches) {
  ServiceOptions options;
  options.echo = true;
  StartServer(options);
  const std::string text = ReadText(gestyle::testing::BundledClip(kContent));
  motion::Motion clip = *motion::ParseBvh(text, "c");
  const v1::PoseBlock block = MakeBlock(clip, 0, 10);
  for (const int chunk : {1, 10}) {
    SCOPED_TRACE(chunk);
    grpc::ClientContext ctx;
    auto stream = stub_->Stylize(&ctx);
    v1::StylizeRequest req;
    req.mutable_config()->set_style_id("any");
    req.mutable_config()->set_input_fps(clip.fps);
    req.mutable_config()->set_skeleton_bvh(SkeletonOnly(text));
    ASSERT_TRUE(stream->Write(req));
    for (int first = 0; first < 10; first += chunk) {
      *req.mutable_poses() = MakeBlock(clip, first, chunk);
      ASSERT_TRUE(stream->Write(req));
    }
    v1::StylizeResponse resp;
    ASSERT_TRUE(stream->Read(&resp));
    EXPECT_EQ(resp.ready().latency_frames(), 7u);
    v1::PoseBlock all;
    std::vector<int> sizes;
    // The batch is read before the end of input, so the two frames held
    // cannot be coalesced into its message.
    bool ended = false;
    while (stream->Read(&resp)) {
      if (!ended) {
        stream->WritesDone();
        ended = true;
      }
      ASSERT_TRUE(resp.has_frames());
      const v1::PoseBlock& got = resp.frames();
      EXPECT_EQ(got.first_frame(), all.frame_count());
      sizes.push_back(static_cast<int>(got.frame_count()));
      all.set_frame_count(all.frame_count() + got.frame_count());
      all.mutable_rotations()->Add(got.rotations().begin(),
                                   got.rotations().end());
      all.mutable_hips_translations()->Add(got.hips_translations().begin(),
                                           got.hips_translations().end());
    }
    EXPECT_TRUE(stream->Finish().ok());
    EXPECT_THAT(sizes, ::testing::ElementsAre(8, 2));
    EXPECT_EQ(all.SerializeAsString(), block.SerializeAsString());
  }
}

// With echo_work_us the echo spends that much CPU per frame where the model
// would run: ten frames of 5 ms each cannot all come back in under 50 ms of
// wall time, nor in under 50 ms of the process's CPU time (the server runs
// in this process: a loop that slept or yielded would fail), and they still
// come back unchanged.
TEST_F(LimitsTest, EchoWorkIsSpentPerFrame) {
  ServiceOptions options;
  options.echo = true;
  options.echo_work_us = 5000;
  StartServer(options);
  const std::string text = ReadText(gestyle::testing::BundledClip(kContent));
  motion::Motion clip = *motion::ParseBvh(text, "c");
  const v1::PoseBlock block = MakeBlock(clip, 0, 10);
  v1::StreamConfig config;
  config.set_style_id("any");
  config.set_input_fps(clip.fps);
  config.set_skeleton_bvh(SkeletonOnly(text));
  StreamClient client(stub_.get());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(config, &ready));
  const auto start = std::chrono::steady_clock::now();
  const std::clock_t cpu_start = std::clock();
  ASSERT_TRUE(client.Send(block));
  const grpc::Status status = client.Close();
  const double cpu_seconds =
      static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
  const auto elapsed = std::chrono::steady_clock::now() - start;
  EXPECT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(client.indices().size(), 10u);
  EXPECT_GE(elapsed, std::chrono::milliseconds(50));
  EXPECT_GE(cpu_seconds, 0.050);
  EXPECT_THAT(client.rotations(),
              ::testing::ElementsAreArray(block.rotations().begin(),
                                          block.rotations().end()));
}

}  // namespace
}  // namespace gestyle::server

namespace gestyle::server {
namespace {

class StreamHygieneTest : public ServiceTest {
 protected:
  // A short healthy stream: every frame back, in order, status OK.
  void ExpectHealthyStream() {
    StreamClient client(stub_.get());
    v1::StreamReady ready;
    ASSERT_TRUE(client.Configure(Config(0), &ready));
    ASSERT_TRUE(client.Send(MakeBlock(content_, 0, content_.num_frames)));
    grpc::Status s = client.Close();
    EXPECT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(static_cast<int>(client.indices().size()), content_.num_frames);
  }

  void WaitForNoActiveStreams() {
    for (int i = 0; i < 250 && service_->counters().active_streams.load() > 0;
         ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    EXPECT_EQ(service_->counters().active_streams.load(), 0);
  }
};

TEST_F(StreamHygieneTest, ClientCancelMidStreamFreesTheSession) {
  {
    grpc::ClientContext ctx;
    auto stream = stub_->Stylize(&ctx);
    v1::StylizeRequest req;
    *req.mutable_config() = Config(0);
    ASSERT_TRUE(stream->Write(req));
    v1::StylizeResponse resp;
    ASSERT_TRUE(stream->Read(&resp));
    *req.mutable_poses() = MakeBlock(content_, 0, 40);
    ASSERT_TRUE(stream->Write(req));
    EXPECT_EQ(service_->counters().active_streams.load(), 1);
    ctx.TryCancel();
    while (stream->Read(&resp)) {
    }
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  WaitForNoActiveStreams();
  ExpectHealthyStream();
}

TEST_F(StreamHygieneTest, DeletedStyleStaysAliveForAnOpenStream) {
  StreamClient client(stub_.get());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(Config(0), &ready));
  ASSERT_TRUE(client.Send(MakeBlock(content_, 0, 30)));
  {
    grpc::ClientContext ctx;
    v1::DeleteStyleRequest req;
    req.set_style_id(style_id_);
    v1::DeleteStyleResponse resp;
    ASSERT_TRUE(stub_->DeleteStyle(&ctx, req, &resp).ok());
  }
  ASSERT_TRUE(client.Send(MakeBlock(content_, 30, content_.num_frames - 30)));
  grpc::Status s = client.Close();
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(static_cast<int>(client.indices().size()), content_.num_frames);
}

struct BadStreamCase {
  const char* name;
  // Builds the message sent after a valid config and 5 valid frames.
  void (*make)(const motion::Motion& content, v1::StylizeRequest* req);
  grpc::StatusCode code;
  const char* message;
};

TEST_F(StreamHygieneTest,
       EachBadMessageGetsAPreciseStatusAndLeavesTheServerHealthy) {
  const BadStreamCase cases[] = {
      {"second config",
       [](const motion::Motion&, v1::StylizeRequest* r) {
         r->mutable_config()->set_style_id("x");
       },
       grpc::StatusCode::INVALID_ARGUMENT, "config"},
      {"frames out of order",
       [](const motion::Motion& c, v1::StylizeRequest* r) {
         *r->mutable_poses() = MakeBlock(c, 7, 1);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "poses.first_frame: 7, expected 5"},
      {"wrong joint count",
       [](const motion::Motion& c, v1::StylizeRequest* r) {
         *r->mutable_poses() = MakeBlock(c, 5, 1);
         for (int i = 0; i < 4; ++i)
           r->mutable_poses()->mutable_rotations()->RemoveLast();
       },
       grpc::StatusCode::INVALID_ARGUMENT, "poses.rotations"},
      {"NaN rotation",
       [](const motion::Motion& c, v1::StylizeRequest* r) {
         *r->mutable_poses() = MakeBlock(c, 5, 1);
         r->mutable_poses()->set_rotations(9, std::nanf(""));
       },
       grpc::StatusCode::INVALID_ARGUMENT, "poses frame 5"},
      {"infinite translation",
       [](const motion::Motion& c, v1::StylizeRequest* r) {
         *r->mutable_poses() = MakeBlock(c, 5, 1);
         r->mutable_poses()->set_hips_translations(1, INFINITY);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "poses frame 5"},
      {"zero quaternion",
       [](const motion::Motion& c, v1::StylizeRequest* r) {
         *r->mutable_poses() = MakeBlock(c, 5, 1);
         for (int a = 4; a < 8; ++a) r->mutable_poses()->set_rotations(a, 0.f);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "quaternion"},
      {"empty block",
       [](const motion::Motion&, v1::StylizeRequest* r) {
         r->mutable_poses()->set_first_frame(5);
       },
       grpc::StatusCode::INVALID_ARGUMENT, "poses.frame_count"},
  };
  for (const BadStreamCase& c : cases) {
    SCOPED_TRACE(c.name);
    StreamClient client(stub_.get());
    v1::StreamReady ready;
    ASSERT_TRUE(client.Configure(Config(0), &ready));
    ASSERT_TRUE(client.Send(MakeBlock(content_, 0, 5)));
    v1::StylizeRequest bad;
    c.make(content_, &bad);
    if (bad.has_config()) {
      client.SendRaw(bad);
    } else {
      client.Send(bad.poses());
    }
    grpc::Status s = client.Close();
    EXPECT_EQ(s.error_code(), c.code) << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr(c.message));
    ExpectHealthyStream();
  }
  WaitForNoActiveStreams();
}

TEST_F(LimitsTest, OversizeMessageIsRefusedAndOthersContinue) {
  StartServer({}, {}, /*max_message_bytes=*/64 << 10);
  const std::string text = ReadText(gestyle::testing::BundledClip(kContent));
  motion::Motion clip = *motion::ParseBvh(text, "c");
  v1::StyleInfo info;
  ASSERT_TRUE(
      Register(ReadText(gestyle::testing::BundledClip("guide_tired_001")), "t",
               &info)
          .ok());
  grpc::ClientContext ctx;
  auto stream = stub_->Stylize(&ctx);
  v1::StylizeRequest req;
  req.mutable_config()->set_style_id(info.style_id());
  req.mutable_config()->set_input_fps(clip.fps);
  req.mutable_config()->set_skeleton_bvh(SkeletonOnly(text));
  ASSERT_TRUE(stream->Write(req));
  // 111 frames x 22 joints x 4 floats is ~39 KB; twice that exceeds 64 KiB.
  *req.mutable_poses() = MakeBlock(clip, 0, clip.num_frames);
  const google::protobuf::RepeatedField<float> once = req.poses().rotations();
  req.mutable_poses()->mutable_rotations()->MergeFrom(once);
  stream->Write(req);
  stream->WritesDone();
  v1::StylizeResponse resp;
  while (stream->Read(&resp)) {
  }
  EXPECT_EQ(stream->Finish().error_code(),
            grpc::StatusCode::RESOURCE_EXHAUSTED);
  grpc::ClientContext info_ctx;
  v1::ModelInfo model_info;
  EXPECT_TRUE(stub_->GetModelInfo(&info_ctx, {}, &model_info).ok());
}

}  // namespace
}  // namespace gestyle::server

namespace gestyle::server {
namespace {

// ListStyles pages: a small default and maximum page size.
class ListPagingTest : public ServerFixture {
 protected:
  void SetUp() override {
    ServiceOptions options;
    options.list_page_size = 2;
    options.max_list_page_size = 3;
    StartServer(options);
    const char* clips[] = {"bye_happy_001", "bye_old_001", "guide_tired_001",
                           "bye_normal_001", "guide_normal_001"};
    // Names are unique but for none: two unnamed styles share a name.
    const char* names[] = {"b", "", "a", "c", ""};
    for (int k = 0; k < 5; ++k) {
      v1::StyleInfo info;
      grpc::Status s = Register(
          ReadText(gestyle::testing::BundledClip(clips[k])), names[k], &info);
      ASSERT_TRUE(s.ok()) << clips[k] << ": " << s.error_message();
    }
  }

  grpc::Status List(uint32_t page_size, const std::string& token,
                    v1::ListStylesResponse* out) {
    grpc::ClientContext ctx;
    v1::ListStylesRequest req;
    req.set_page_size(page_size);
    req.set_page_token(token);
    out->Clear();
    return stub_->ListStyles(&ctx, req, out);
  }
};

TEST_F(ListPagingTest, PagesCoverEveryStyleOnceInNameThenIdOrder) {
  std::vector<std::string> ids;
  std::string token;
  int pages = 0;
  do {
    v1::ListStylesResponse page;
    grpc::Status s = List(0, token, &page);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_LE(page.styles_size(), 2) << "the server's default page size";
    for (const v1::StyleInfo& info : page.styles()) {
      ids.push_back(info.style_id());
    }
    token = page.next_page_token();
    ASSERT_LT(++pages, 10);
  } while (!token.empty());
  EXPECT_EQ(pages, 3);
  std::vector<std::string> expected;
  for (const StyleRecord& r : registry_->List()) expected.push_back(r.id);
  EXPECT_EQ(ids, expected);

  v1::ListStylesResponse big;
  ASSERT_TRUE(List(1000, "", &big).ok());
  EXPECT_EQ(big.styles_size(), 3) << "capped at the server's maximum";
  EXPECT_FALSE(big.next_page_token().empty());
  v1::ListStylesResponse one;
  ASSERT_TRUE(List(1, "", &one).ok());
  ASSERT_EQ(one.styles_size(), 1);
  EXPECT_EQ(one.styles(0).style_id(), expected[0]);
}

TEST_F(ListPagingTest, AStyleDeletedBetweenPagesDoesNotBreakTheNext) {
  v1::ListStylesResponse first;
  ASSERT_TRUE(List(2, "", &first).ok());
  ASSERT_EQ(first.styles_size(), 2);
  {
    grpc::ClientContext ctx;
    v1::DeleteStyleRequest req;
    req.set_style_id(first.styles(1).style_id());
    v1::DeleteStyleResponse resp;
    ASSERT_TRUE(stub_->DeleteStyle(&ctx, req, &resp).ok());
  }
  v1::ListStylesResponse rest;
  ASSERT_TRUE(List(3, first.next_page_token(), &rest).ok());
  EXPECT_EQ(rest.styles_size(), 3);
  EXPECT_TRUE(rest.next_page_token().empty());
  const std::vector<StyleRecord> all = registry_->List();
  ASSERT_EQ(all.size(), 4u);
  for (int k = 0; k < rest.styles_size(); ++k) {
    EXPECT_EQ(rest.styles(k).style_id(), all[k + 1].id);
  }
}

TEST_F(ListPagingTest, BadPageTokensAreInvalidArgument) {
  v1::ListStylesResponse page;
  ASSERT_TRUE(List(2, "", &page).ok());
  const std::string good = page.next_page_token();
  ASSERT_FALSE(good.empty());
  std::string raw;
  ASSERT_TRUE(absl::WebSafeBase64Unescape(good, &raw));
  std::string not_an_id = raw;
  not_an_id[2] = 'Z';  // inside the id
  std::string wrong_tag = raw;
  wrong_tag[0] = 'X';
  const std::string long_name =
      raw.substr(0, 2 + kStyleIdDigits) + std::string(300, 'n');
  for (const std::string& token :
       {std::string("%%%"), std::string("bm90IGEgdG9rZW4"),
        absl::WebSafeBase64Escape(not_an_id),
        absl::WebSafeBase64Escape(wrong_tag),
        absl::WebSafeBase64Escape(raw.substr(0, 20)),
        absl::WebSafeBase64Escape(long_name), std::string(100000, 'A')}) {
    SCOPED_TRACE(token.substr(0, 40));
    grpc::Status s = List(2, token, &page);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("page_token"));
  }
  EXPECT_TRUE(List(2, good, &page).ok());
}

// --bank-dir-max-bytes: room for one style's files. Registering a second
// deletes the first from the bank, but a stream already using it finishes.
class BankQuotaTest : public StreamHygieneTest {
 protected:
  void Start() override {
    dir_ = std::filesystem::path(::testing::TempDir()) /
           ("gestyle_quota_" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir_);
    happy_ = ReadText(gestyle::testing::BundledClip(kStyle));
    old_ = ReadText(gestyle::testing::BundledClip("bye_old_001"));
    ASSERT_GT(old_.size(), 1024u);
    StyleRegistry::Options registry_options;
    registry_options.bank_dir = dir_.string();
    registry_options.bank_dir_max_bytes = happy_.size() + 1024;
    StartServer({}, registry_options);
  }
  void TearDown() override {
    StreamHygieneTest::TearDown();
    std::filesystem::remove_all(dir_);
  }

  std::filesystem::path dir_;
  std::string happy_, old_;
};

TEST_F(BankQuotaTest, EvictedStyleStaysAliveForAnOpenStream) {
  StreamClient client(stub_.get());
  v1::StreamReady ready;
  ASSERT_TRUE(client.Configure(Config(0), &ready));
  ASSERT_TRUE(client.Send(MakeBlock(content_, 0, 30)));
  v1::StyleInfo info;
  grpc::Status registered = Register(old_, "old", &info);
  ASSERT_TRUE(registered.ok()) << registered.error_message();
  EXPECT_EQ(registry_->stats().disk_evictions, 1u);
  EXPECT_LE(registry_->bank_dir_bytes(), happy_.size() + 1024);
  {
    grpc::ClientContext ctx;
    v1::GetStyleRequest req;
    req.set_style_id(style_id_);
    v1::StyleInfo got;
    EXPECT_EQ(stub_->GetStyle(&ctx, req, &got).error_code(),
              grpc::StatusCode::NOT_FOUND);
  }
  EXPECT_FALSE(std::filesystem::exists(dir_ / (style_id_ + ".style")));
  ASSERT_TRUE(client.Send(MakeBlock(content_, 30, content_.num_frames - 30)));
  grpc::Status s = client.Close();
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(static_cast<int>(client.indices().size()), content_.num_frames);
  // The newest style is served; the evicted one registers again.
  style_id_ = info.style_id();
  ExpectHealthyStream();
}

// One server, both models (issue 32 item 3): the real-time model beside the
// default one, chosen per stream and per call; styles registered once serve
// both.
class RealtimeModelTest : public ServiceTest {
 protected:
  void Start() override {
    ServiceOptions options;
    realtime_ = std::make_shared<const model::Model>(
        model::Model::RandomInit(12, model::Geometry::kCausal));
    options.other_models.push_back({"realtime", realtime_});
    StartServer(options);
  }

  // Streams the whole content at lookahead 0 on `model` ("" the default).
  std::vector<float> StreamOn(const std::string& model,
                              v1::StreamReady* ready) {
    StreamClient client(stub_.get());
    v1::StreamConfig config = Config(0);
    config.set_model(model);
    EXPECT_TRUE(client.Configure(config, ready));
    for (int f = 0; f < content_.num_frames; f += 5) {
      EXPECT_TRUE(client.Send(
          MakeBlock(content_, f, std::min(5, content_.num_frames - f))));
    }
    grpc::Status s = client.Close();
    EXPECT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(static_cast<int>(client.indices().size()), content_.num_frames);
    return client.rotations();
  }

  std::shared_ptr<const model::Model> realtime_;
};

TEST_F(RealtimeModelTest, AStreamChoosesTheRealtimeModelAndItsLatency) {
  v1::StreamReady standard, realtime, by_id;
  const std::vector<float> a = StreamOn("", &standard);
  const std::vector<float> b = StreamOn("realtime", &realtime);
  EXPECT_EQ(standard.model_id(), model_->id());
  EXPECT_EQ(realtime.model_id(), realtime_->id());
  EXPECT_EQ(
      static_cast<int>(realtime.latency_frames()),
      stylize::InputLatencyFrames(0, content_.fps, model::Geometry::kCausal));
  // At ~30 fps: at most 100 ms, against 11 frames for the default model.
  EXPECT_LE(realtime.latency_seconds(), 0.1);
  EXPECT_GT(standard.latency_frames(), realtime.latency_frames());
  EXPECT_NE(a, b);
  // By its id too, with the same result.
  EXPECT_EQ(StreamOn(realtime_->id(), &by_id), b);
  EXPECT_EQ(service_->counters().streams_by_model[0].load(), 1);
  EXPECT_EQ(service_->counters().streams_by_model[1].load(), 2);
}

TEST_F(RealtimeModelTest, AnUnknownModelIsRefusedNamingTheModelsServed) {
  grpc::ClientContext ctx;
  auto stream = stub_->Stylize(&ctx);
  v1::StylizeRequest req;
  *req.mutable_config() = Config(0);
  req.mutable_config()->set_model("turbo");
  stream->Write(req);
  stream->WritesDone();
  v1::StylizeResponse resp;
  EXPECT_FALSE(stream->Read(&resp));
  const grpc::Status s = stream->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("config.model: no model 'turbo'"));
  EXPECT_THAT(s.error_message(), HasSubstr("default, realtime"));
}

TEST_F(RealtimeModelTest, ModelInfoAndStylizeClipCoverEachModel) {
  for (const std::string name : {"", "realtime"}) {
    grpc::ClientContext ctx;
    v1::GetModelInfoRequest req;
    req.set_model(name);
    v1::ModelInfo info;
    ASSERT_TRUE(stub_->GetModelInfo(&ctx, req, &info).ok());
    EXPECT_EQ(info.name(), name.empty() ? "default" : name);
    EXPECT_THAT(info.models(), ::testing::ElementsAre("default", "realtime"));
    const bool causal = name == "realtime";
    EXPECT_EQ(info.model_id(), causal ? realtime_->id() : model_->id());
    EXPECT_EQ(info.geometry(), causal ? "causal" : "centered");
    ASSERT_EQ(info.latency_frames_by_lookahead_size(),
              model::kMaxLookahead + 1);
    EXPECT_EQ(info.latency_frames_by_lookahead(0), causal ? 4u : 21u);
    EXPECT_EQ(info.latency_frames_at_30fps_by_lookahead(0), causal ? 2u : 11u);
  }
  {
    grpc::ClientContext ctx;
    v1::GetModelInfoRequest req;
    req.set_model("nope");
    v1::ModelInfo info;
    EXPECT_EQ(stub_->GetModelInfo(&ctx, req, &info).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT);
  }
  std::string results[2];
  for (int i = 0; i < 2; ++i) {
    grpc::ClientContext ctx;
    v1::StylizeClipRequest req;
    req.set_style_id("happy");
    req.set_content_bvh(content_text_);
    req.set_model(i == 0 ? "default" : "realtime");
    v1::StylizeClipResponse resp;
    grpc::Status s = stub_->StylizeClip(&ctx, req, &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(static_cast<int>(resp.frames()), content_.num_frames);
    results[i] = resp.result_bvh();
  }
  EXPECT_NE(results[0], results[1]);
}

}  // namespace
}  // namespace gestyle::server
