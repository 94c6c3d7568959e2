#include "gestyle/wire/stream.h"

#include <string>
#include <string_view>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gestyle/model/config.h"
#include "gestyle/motion/rig.h"
#include "gestyle/stylize/transfer.h"
#include "gestyle/wire/field_error.h"
#include "gestyle/wire/fields.h"
#include "gestyle/wire/joints.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::wire {
namespace {

using ::testing::ElementsAre;
using ::testing::StartsWith;

// Stands in for the server's default skeleton.
motion::Skeleton ThreeJoints() {
  std::vector<motion::Joint> joints(3);
  joints[0].name = "Hips";
  joints[1].name = "Spine";
  joints[1].parent = 0;
  joints[2].name = "Head";
  joints[2].parent = 1;
  return motion::Skeleton(joints);
}

// A StreamConfig.skeleton_bvh of two joints.
constexpr char kTwoJointBvh[] =
    "HIERARCHY\nROOT Pelvis\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition "
    "Yposition Zposition Zrotation Xrotation Yrotation\n  JOINT Chest\n  {\n"
    "    OFFSET 0 1 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n    {\n      OFFSET 0 1 0\n    }\n  }\n}\nMOTION\n"
    "Frames: 0\nFrame Time: 0.0333333\n";

TEST(ParseStreamConfigTest, AnEmptyConfigTakesEveryDefault) {
  absl::StatusOr<StreamSettings> s =
      ParseStreamConfig(v1::StreamConfig(), ThreeJoints());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->options.method, stylize::Method::kSoft);
  EXPECT_EQ(s->options.lookahead_tokens, 0);
  EXPECT_EQ(s->options.input_fps, model::kModelFps);
  EXPECT_EQ(s->options.strength, stylize::kDefaultStrength);
  EXPECT_EQ(s->options.start_frame, 0);
  EXPECT_TRUE(s->skeleton.SameStructure(ThreeJoints()));
  EXPECT_THAT(s->wire_to_joint, ElementsAre(0, 1, 2));
  EXPECT_EQ(s->quaternion_order, v1::QUATERNION_ORDER_WXYZ);
  EXPECT_EQ(s->options.lower_body, stylize::LowerBody::kEstimated);
  // The rig is detected, and never from a file.
  EXPECT_EQ(s->options.rig.profile, "auto");
  EXPECT_EQ(s->options.rig.units, motion::Units::kAuto);
  EXPECT_EQ(s->options.rig.up, motion::UpAxis::kAuto);
  EXPECT_FALSE(s->options.rig.allow_profile_files);
}

TEST(ParseStreamConfigTest, TakesTheRigAndTheQuaternionOrder) {
  v1::StreamConfig config;
  config.mutable_rig()->set_profile("mixamo");
  config.mutable_rig()->set_units("m");
  config.mutable_rig()->set_up("Z");
  config.set_quaternion_order(v1::QUATERNION_ORDER_XYZW);
  absl::StatusOr<StreamSettings> s = ParseStreamConfig(config, ThreeJoints());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->options.rig.profile, "mixamo");
  EXPECT_EQ(s->options.rig.units, motion::Units::kMetres);
  EXPECT_EQ(s->options.rig.up, motion::UpAxis::kZ);
  EXPECT_FALSE(s->options.rig.allow_profile_files);
  EXPECT_EQ(s->quaternion_order, v1::QUATERNION_ORDER_XYZW);

  // "auto" is as good as unset.
  config.mutable_rig()->set_profile("auto");
  config.mutable_rig()->set_units("auto");
  config.mutable_rig()->set_up("auto");
  s = ParseStreamConfig(config, ThreeJoints());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->options.rig.units, motion::Units::kAuto);
  EXPECT_EQ(s->options.rig.up, motion::UpAxis::kAuto);
}

// A custom profile travels as its JSON text, passed on unchanged.
TEST(ParseStreamConfigTest, TakesACustomProfilesText) {
  std::string json = "{\"name\": \"my-rig\", \"joints\": {";
  bool first = true;
  for (std::string_view name : motion::ModelJointNames()) {
    const std::string joint(name);
    absl::StrAppend(&json, first ? "" : ", ", "\"", joint, "\": \"my_", joint,
                    "\"");
    first = false;
  }
  json += "}}";
  v1::StreamConfig config;
  config.mutable_rig()->set_profile(json);
  absl::StatusOr<StreamSettings> s = ParseStreamConfig(config, ThreeJoints());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->options.rig.profile, json);
}

TEST(ParseStreamConfigTest, TakesEveryFieldGiven) {
  v1::StreamConfig config;
  config.set_method(v1::METHOD_HARD_SWAP);
  config.set_lookahead_tokens(3);
  config.set_input_fps(30);
  config.set_strength(0.75f);
  config.set_start_frame(480);
  config.set_skeleton_bvh(kTwoJointBvh);
  config.add_joint_names("Chest");
  config.add_joint_names("Pelvis");
  absl::StatusOr<StreamSettings> s = ParseStreamConfig(config, ThreeJoints());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->options.method, stylize::Method::kHard);
  EXPECT_EQ(s->options.lookahead_tokens, 3);
  EXPECT_EQ(s->options.input_fps, 30);
  EXPECT_EQ(s->options.strength, 0.75f);
  EXPECT_EQ(s->options.start_frame, 480);
  ASSERT_EQ(s->skeleton.num_joints(), 2);
  EXPECT_EQ(s->skeleton.joint(0).name, "Pelvis");
  // joint_names map onto the config's skeleton, not the default one.
  EXPECT_THAT(s->wire_to_joint, ElementsAre(1, 0));
}

TEST(ParseStreamConfigTest, StrengthZeroIsKeptNotTheDefault) {
  v1::StreamConfig config;
  config.set_strength(0);
  absl::StatusOr<StreamSettings> s = ParseStreamConfig(config, ThreeJoints());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->options.strength, 0);
}

TEST(ParseStreamConfigTest, RefusesEachBadFieldNamingIt) {
  const struct {
    const char* name;
    void (*mutate)(v1::StreamConfig*);
    const char* message;
  } cases[] = {
      {"method",
       [](v1::StreamConfig* c) { c->set_method(static_cast<v1::Method>(42)); },
       "config.method: unknown value 42"},
      {"lookahead", [](v1::StreamConfig* c) { c->set_lookahead_tokens(25); },
       "config.lookahead_tokens: 25 is outside 0..20"},
      {"fps", [](v1::StreamConfig* c) { c->set_input_fps(-3); },
       "config.input_fps: -3 is outside 1..1000"},
      {"strength", [](v1::StreamConfig* c) { c->set_strength(1.5f); },
       "config.strength: 1.5 is outside [0, 1]"},
      {"start frame",
       [](v1::StreamConfig* c) { c->set_start_frame(uint64_t{1} << 40); },
       "config.start_frame: 1099511627776 is outside 0..68719476736"},
      {"skeleton",
       [](v1::StreamConfig* c) {
         c->set_skeleton_bvh("HIERARCHY\nROOT x {\n");
       },
       "config.skeleton_bvh:"},
      {"joint count", [](v1::StreamConfig* c) { c->add_joint_names("Hips"); },
       "config.joint_names: 1 names given, the skeleton has 3: "
       "Hips,Spine,Head"},
      {"unknown joint",
       [](v1::StreamConfig* c) {
         for (const char* n : {"Hips", "Tail", "Head"}) c->add_joint_names(n);
       },
       "config.joint_names[1]: 'Tail' is not in the skeleton"},
      {"repeated joint",
       [](v1::StreamConfig* c) {
         for (const char* n : {"Head", "Spine", "Head"}) c->add_joint_names(n);
       },
       "config.joint_names[2]: 'Head' is repeated"},
      {"quaternion order",
       [](v1::StreamConfig* c) {
         c->set_quaternion_order(static_cast<v1::QuaternionOrder>(7));
       },
       "config.quaternion_order: unknown value 7"},
      {"lower body",
       [](v1::StreamConfig* c) {
         c->set_lower_body(static_cast<v1::LowerBody>(5));
       },
       "config.lower_body: unknown value 5"},
      {"rig units",
       [](v1::StreamConfig* c) { c->mutable_rig()->set_units("km"); },
       "config.rig.units: unknown units \"km\""},
      {"rig up", [](v1::StreamConfig* c) { c->mutable_rig()->set_up("x"); },
       "config.rig.up: unknown up axis \"x\""},
      {"rig profile name",
       [](v1::StreamConfig* c) { c->mutable_rig()->set_profile("nosuch"); },
       "config.rig.profile: unknown rig profile \"nosuch\""},
      // The server never opens a file a request names.
      {"rig profile path",
       [](v1::StreamConfig* c) {
         c->mutable_rig()->set_profile("/etc/hostname");
       },
       "config.rig.profile: unknown rig profile \"/etc/hostname\""},
      {"rig profile json",
       [](v1::StreamConfig* c) {
         c->mutable_rig()->set_profile("{\"name\": \"x\", \"joints\": {}}");
       },
       "config.rig.profile: "},
      {"rig profile size",
       [](v1::StreamConfig* c) {
         c->mutable_rig()->set_profile(
             std::string(kMaxRigProfileBytes + 1, ' '));
       },
       "config.rig.profile: 65537 bytes, more than the limit of 65536"},
      {"joint of the default skeleton with skeleton_bvh",
       [](v1::StreamConfig* c) {
         c->set_skeleton_bvh(kTwoJointBvh);
         for (const char* n : {"Hips", "Chest"}) c->add_joint_names(n);
       },
       "config.joint_names[0]: 'Hips' is not in the skeleton"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    v1::StreamConfig config;
    c.mutate(&config);
    const absl::StatusOr<StreamSettings> s =
        ParseStreamConfig(config, ThreeJoints());
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(s.status().message()), StartsWith(c.message));
    // The field is carried as data too (field_error.h): the path the
    // message starts with.
    const std::string message = c.message;
    EXPECT_EQ(FieldOf(s.status()), message.substr(0, message.find(':')));
  }
}

TEST(MakeStreamReadyTest, DescribesTheSettingsInWireOrder) {
  v1::StreamConfig config;
  config.set_input_fps(30);
  config.set_lookahead_tokens(2);
  config.set_strength(0.5f);
  for (const char* n : {"Head", "Hips", "Spine"}) config.add_joint_names(n);
  absl::StatusOr<StreamSettings> s = ParseStreamConfig(config, ThreeJoints());
  ASSERT_TRUE(s.ok()) << s.status();

  const v1::StreamReady ready = MakeStreamReady(*s, "model-7", 24);
  EXPECT_EQ(ready.model_id(), "model-7");
  EXPECT_THAT(ready.joint_names(), ElementsAre("Head", "Hips", "Spine"));
  EXPECT_EQ(ready.model_fps(), model::kModelFps);
  EXPECT_EQ(ready.input_fps(), 30);
  EXPECT_EQ(ready.latency_frames(), 24u);
  EXPECT_DOUBLE_EQ(ready.latency_seconds(), 0.8);
  EXPECT_EQ(ready.lookahead_tokens(), 2u);
  // UNSPECIFIED in the config: the method in effect is the soft swap.
  EXPECT_EQ(ready.method(), v1::METHOD_SOFT_SWAP);
  EXPECT_EQ(ready.strength(), 0.5f);
  EXPECT_EQ(ready.quaternion_order(), v1::QUATERNION_ORDER_WXYZ);
  EXPECT_FALSE(ready.has_rig());  // none resolved

  // The client maps the ready's names back onto the same joints.
  absl::StatusOr<std::vector<int>> map =
      MapJoints(ready.joint_names(), s->skeleton, "ready.joint_names");
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(*map, s->wire_to_joint);
}

// 1 / 0.0333333, a clip's rounded Frame Time, is the 30 fps stream the C++
// client (whose BVH reader snaps it) would open, and the ready says so.
TEST(MakeStreamReadyTest, StatesTheSnappedInputRate) {
  v1::StreamConfig config;
  config.set_input_fps(1 / 0.0333333);
  ASSERT_NE(config.input_fps(), 30);
  absl::StatusOr<StreamSettings> s = ParseStreamConfig(config, ThreeJoints());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->options.input_fps, 30);
  const v1::StreamReady ready = MakeStreamReady(*s, "model-7", 11);
  EXPECT_EQ(ready.input_fps(), 30);
  EXPECT_DOUBLE_EQ(ready.latency_seconds(), 11.0 / 30);

  config.set_input_fps(29.97);  // a rate of its own: kept
  s = ParseStreamConfig(config, ThreeJoints());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(MakeStreamReady(*s, "model-7", 11).input_fps(), 29.97);
}

TEST(MakeStreamReadyTest, EchoesTheQuaternionOrderAndStatesTheRig) {
  v1::StreamConfig config;
  config.set_quaternion_order(v1::QUATERNION_ORDER_XYZW);
  absl::StatusOr<StreamSettings> s = ParseStreamConfig(config, ThreeJoints());
  ASSERT_TRUE(s.ok()) << s.status();
  motion::RigInfo rig;
  rig.binding.profile = "mixamo";
  rig.units = motion::Units::kMetres;
  rig.up = motion::UpAxis::kZ;
  const v1::StreamReady ready = MakeStreamReady(*s, "model-7", 21, &rig);
  EXPECT_EQ(ready.quaternion_order(), v1::QUATERNION_ORDER_XYZW);
  EXPECT_EQ(ready.rig().profile(), "mixamo");
  EXPECT_EQ(ready.rig().units(), "m");
  EXPECT_EQ(ready.rig().up(), "z");
}

TEST(MakeStreamReadyTest, TakesAndEchoesTheLowerBody) {
  v1::StreamConfig config;
  config.set_lower_body(v1::LOWER_BODY_CONTENT);
  absl::StatusOr<StreamSettings> s = ParseStreamConfig(config, ThreeJoints());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->options.lower_body, stylize::LowerBody::kContent);
  EXPECT_EQ(MakeStreamReady(*s, "model-7", 21, nullptr).lower_body(),
            v1::LOWER_BODY_CONTENT);
  EXPECT_EQ(
      MakeStreamReady(*ParseStreamConfig(v1::StreamConfig(), ThreeJoints()),
                      "model-7", 21, nullptr)
          .lower_body(),
      v1::LOWER_BODY_ESTIMATED);
}

TEST(MakeStreamReadyTest, NoLatencyWhereNothingIsComputed) {
  absl::StatusOr<StreamSettings> s =
      ParseStreamConfig(v1::StreamConfig(), ThreeJoints());
  ASSERT_TRUE(s.ok()) << s.status();
  const v1::StreamReady ready = MakeStreamReady(*s, "echo", 0);
  EXPECT_EQ(ready.model_id(), "echo");
  EXPECT_EQ(ready.latency_frames(), 0u);
  EXPECT_EQ(ready.latency_seconds(), 0);
  EXPECT_EQ(ready.input_fps(), model::kModelFps);
  EXPECT_EQ(ready.strength(), stylize::kDefaultStrength);
}

}  // namespace
}  // namespace gestyle::wire
