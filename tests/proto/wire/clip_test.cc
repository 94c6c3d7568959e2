#include "gestyle/wire/clip.h"

#include <fstream>
#include <functional>
#include <optional>
#include <sstream>
#include <string>

#include "gestyle/model/config.h"
#include "gestyle/stylize/transfer.h"
#include "gestyle/wire/field_error.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::wire {
namespace {

using ::testing::Optional;
using ::testing::StartsWith;

std::string ReadText(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return std::move(text).str();
}

// A request that passes: a bundled clip as the content, a style by id.
v1::StylizeClipRequest Valid() {
  static const std::string* content = new std::string(
      ReadText(gestyle::testing::BundledClip("bye_normal_001")));
  v1::StylizeClipRequest request;
  request.set_style_id("happy");
  request.set_content_bvh(*content);
  return request;
}

TEST(ParseClipRequestTest, AValidRequestTakesItsDefaults) {
  absl::StatusOr<ClipSettings> s = ParseClipRequest(Valid());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->options.method, stylize::Method::kSoft);
  EXPECT_EQ(s->options.lookahead_tokens, model::kMaxLookahead);
  EXPECT_EQ(s->options.strength, stylize::kDefaultStrength);
  EXPECT_EQ(s->options.lower_body, stylize::LowerBody::kEstimated);
  EXPECT_EQ(s->options.rig.profile, "auto");
  EXPECT_FALSE(s->options.rig.allow_profile_files);
  EXPECT_EQ(s->style_id, "happy");
  EXPECT_TRUE(s->inline_style.empty());
  EXPECT_GT(s->content.num_frames, 0);
  EXPECT_EQ(s->model, "");
}

TEST(ParseClipRequestTest, TakesEveryOptionGiven) {
  v1::StylizeClipRequest request = Valid();
  request.set_method(v1::METHOD_HARD_SWAP);
  request.set_lookahead_tokens(3);
  request.set_strength(0.25f);
  request.set_lower_body(v1::LOWER_BODY_CONTENT);
  request.set_request_id("job-7");
  request.set_model("realtime");
  absl::StatusOr<ClipSettings> s = ParseClipRequest(request);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->options.method, stylize::Method::kHard);
  EXPECT_EQ(s->options.lookahead_tokens, 3);
  EXPECT_EQ(s->options.strength, 0.25f);
  EXPECT_EQ(s->options.lower_body, stylize::LowerBody::kContent);
  EXPECT_EQ(s->request_id, "job-7");
  EXPECT_EQ(s->model, "realtime");
}

TEST(ParseClipRequestTest, InlineClipsComeInOrderNamedByTheirFields) {
  v1::StylizeClipRequest request = Valid();
  request.clear_style_id();
  request.set_style_bvh("a");
  request.add_style_library_bvh("b");
  request.add_style_library_bvh("c");
  absl::StatusOr<ClipSettings> s = ParseClipRequest(request);
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_EQ(s->inline_style.size(), 3u);
  EXPECT_EQ(s->inline_style[0].source, "style_bvh");
  EXPECT_EQ(s->inline_style[0].text, "a");
  EXPECT_EQ(s->inline_style[2].source, "style_library_bvh[1]");
  EXPECT_EQ(s->inline_style[2].text, "c");
  EXPECT_EQ(s->style_id, "");
}

// One bad field per case: InvalidArgument starting "<field>: " and naming
// the field as data, as the server's BadRequest reports it.
TEST(ParseClipRequestTest, RefusesEachBadFieldNamingIt) {
  const struct {
    const char* name;
    std::function<void(v1::StylizeClipRequest*)> mutate;
    const char* field;
  } cases[] = {
      {"request id", [](auto* r) { r->set_request_id("tab\there"); },
       "request_id"},
      {"method", [](auto* r) { r->set_method(static_cast<v1::Method>(99)); },
       "method"},
      {"lookahead", [](auto* r) { r->set_lookahead_tokens(21); },
       "lookahead_tokens"},
      {"strength", [](auto* r) { r->set_strength(1.5f); }, "strength"},
      {"units", [](auto* r) { r->mutable_rig()->set_units("km"); },
       "rig.units"},
      {"profile",
       [](auto* r) { r->mutable_rig()->set_profile("/etc/hostname"); },
       "rig.profile"},
      {"lower body",
       [](auto* r) { r->set_lower_body(static_cast<v1::LowerBody>(42)); },
       "lower_body"},
      {"content not BVH", [](auto* r) { r->set_content_bvh("HIERARCHY\n"); },
       "content_bvh"},
      // A profile the content's skeleton does not fit: core's NotFound is
      // the client's argument.
      {"content off its rig",
       [](auto* r) { r->mutable_rig()->set_profile("smpl"); }, "content_bvh"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    v1::StylizeClipRequest request = Valid();
    c.mutate(&request);
    absl::StatusOr<ClipSettings> s = ParseClipRequest(request);
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(s.status().message()),
                StartsWith(std::string(c.field) + ":"));
    EXPECT_THAT(FieldOf(s.status()), Optional(std::string(c.field)));
  }
}

TEST(ParseClipRequestTest, NeedsExactlyOneStyleSource) {
  v1::StylizeClipRequest neither = Valid();
  neither.clear_style_id();
  v1::StylizeClipRequest both = Valid();
  both.set_style_bvh("a");
  for (const v1::StylizeClipRequest& request : {neither, both}) {
    absl::StatusOr<ClipSettings> s = ParseClipRequest(request);
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(s.status().message()),
                StartsWith("give exactly one of"));
    EXPECT_EQ(FieldOf(s.status()), std::nullopt);
  }
}

TEST(FieldErrorTest, TagFieldTakesTheCheckersPathAndNothingElse) {
  EXPECT_THAT(
      FieldOf(TagField(absl::InvalidArgumentError("rig.up: bad"), "rig")),
      Optional(std::string("rig.up")));
  EXPECT_THAT(FieldOf(TagField(absl::InvalidArgumentError("content_bvh:3: bad"),
                               "content_bvh")),
              Optional(std::string("content_bvh")));
  // Another field's message, a prose source, another code: no field.
  EXPECT_EQ(FieldOf(TagField(absl::InvalidArgumentError("strength: x"), "rig")),
            std::nullopt);
  EXPECT_EQ(
      FieldOf(TagField(absl::InvalidArgumentError("clip 2: x"), "clip 2")),
      std::nullopt);
  EXPECT_EQ(FieldOf(TagField(absl::NotFoundError("rig: x"), "rig")),
            std::nullopt);
  // The first field named is kept.
  EXPECT_THAT(FieldOf(TagField(FieldError("a", "x"), "a")),
              Optional(std::string("a")));
  const absl::Status joint =
      ClientArgument(absl::NotFoundError("lacks Hips"), "content_bvh");
  EXPECT_EQ(joint.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(joint.message(), "content_bvh: lacks Hips");
  EXPECT_THAT(FieldOf(joint), Optional(std::string("content_bvh")));
}

}  // namespace
}  // namespace gestyle::wire
