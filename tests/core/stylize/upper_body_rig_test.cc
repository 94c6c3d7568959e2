// Upper-body-only input (issue 30 item 2): a rig with no legs, as many
// speech-gesture generators make, stylizes; with lower_body estimated the
// model's legs come back added under the client's hips with the profile's
// names, with lower_body content the rig comes back as it went in, legless.
// Offline and streaming alike, on a synthetic legless Mixamo family rig
// (testing/rig_families.h) and on the real Mixamo take with its legs cut.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "gestyle/model/model.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/rig.h"
#include "gestyle/motion/rotation.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/stylize/style.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"
#include "testing/rig_families.h"
#include "testing/rig_variants.h"
#include "testing/shipped.h"

namespace gestyle::stylize {
namespace {

// The shared ones (testing/shipped.h) under this file's short names.
inline constexpr auto Clip = &testing::ShippedClip;
inline constexpr auto HappyStyle = &testing::ShippedHappyStyle;
using testing::ShippedModel;

constexpr const char* kMixamoLegs[] = {
    "mixamorig:LeftUpLeg",   "mixamorig:LeftLeg",     "mixamorig:LeftFoot",
    "mixamorig:LeftToeBase", "mixamorig:RightUpLeg",  "mixamorig:RightLeg",
    "mixamorig:RightFoot",   "mixamorig:RightToeBase"};

// The real Mixamo take with everything from the thighs down cut off; empty
// when the shared data is absent.
std::optional<motion::Motion> LeglessMixamoTake() {
  const std::filesystem::path path = std::filesystem::path(GESTYLE_DATA_DIR) /
                                     "foreign-rigs" / "mixamo_test_freebvh.bvh";
  if (!std::filesystem::exists(path)) return std::nullopt;
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(path.string());
  EXPECT_TRUE(m.ok()) << m.status();
  if (!m.ok()) return std::nullopt;
  return testing::WithoutSubtrees(
      *m, {"mixamorig:LeftUpLeg", "mixamorig:RightUpLeg"});
}

// The input's hips joint (the Retargeter's), by the rig's binding.
int HipsOf(const motion::Skeleton& skeleton) {
  absl::StatusOr<motion::RigInfo> info = motion::DescribeRig(skeleton, {});
  EXPECT_TRUE(info.ok()) << info.status();
  return info.ok() ? info->binding.joint[motion::kHips] : 0;
}

// `content` streamed through a session frame by frame, on the session's
// output skeleton.
motion::Motion Streamed(const motion::Motion& content,
                        const StreamOptions& options) {
  absl::StatusOr<StreamSession> session = StreamSession::Create(
      ShippedModel(), HappyStyle(), content.skeleton, options);
  EXPECT_TRUE(session.ok()) << session.status();
  motion::Motion out;
  if (!session.ok()) return out;
  out.skeleton = session->output_skeleton();
  out.fps = content.fps;
  out.Resize(content.num_frames);
  const int hips = HipsOf(content.skeleton);
  const int out_hips = session->output_joint_of_input()[hips];
  auto drain = [&] {
    OutputFrame frame;
    while (session->Pop(&frame)) {
      EXPECT_EQ(frame.rotations.size(), static_cast<size_t>(out.num_joints()));
      const int f = static_cast<int>(frame.index);
      for (int j = 0; j < out.num_joints(); ++j) {
        out.rotation(f, j) = frame.rotations[j];
      }
      out.translation(f, out_hips) = frame.hips_translation;
    }
  };
  for (int f = 0; f < content.num_frames; ++f) {
    EXPECT_TRUE(session
                    ->Push(motion::FrameRotations(content, f),
                           content.translation(f, hips))
                    .ok());
    drain();
  }
  EXPECT_TRUE(session->Finish().ok());
  drain();
  return out;
}

// The largest rotation angle and Hips translation difference between two
// clips on one skeleton.
struct Difference {
  double angle = 0;
  double hips = 0;
};
Difference Compare(const motion::Motion& a, const motion::Motion& b, int hips) {
  Difference d;
  EXPECT_EQ(a.rotations.size(), b.rotations.size());
  for (size_t i = 0; i < std::min(a.rotations.size(), b.rotations.size());
       ++i) {
    d.angle = std::max(d.angle,
                       motion::GeodesicAngle(a.rotations[i], b.rotations[i]));
  }
  for (int f = 0; f < std::min(a.num_frames, b.num_frames); ++f) {
    d.hips = std::max(d.hips,
                      (a.translation(f, hips) - b.translation(f, hips)).norm());
  }
  return d;
}

TEST(UpperBodyRigTest, ALeglessMixamoRigBindsWithoutLegs) {
  const testing::RigVariant legless = testing::MakeFamilyRig(
      Clip("bye_normal_001"),
      testing::WithoutLegs(testing::FamilyNamed("mixamo")));
  absl::StatusOr<motion::RigInfo> info =
      motion::DescribeRig(legless.motion.skeleton, {});
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->binding.profile, "mixamo");
  EXPECT_TRUE(info->binding.legless());
  EXPECT_EQ(info->binding.absent_names[motion::kUpperLegL],
            "mixamorig:LeftUpLeg");
}

TEST(UpperBodyRigTest, OneLegMissingIsStillRefusedNamingIt) {
  // One leg cut off is a broken rig, not an upper-body one.
  const testing::RigVariant whole = testing::MakeFamilyRig(
      Clip("bye_normal_001"), testing::FamilyNamed("mixamo"));
  const motion::Motion one_leg =
      testing::WithoutSubtrees(whole.motion, {"mixamorig:RightUpLeg"});
  absl::StatusOr<motion::RigInfo> info =
      motion::DescribeRig(one_leg.skeleton, {});
  ASSERT_FALSE(info.ok());
  EXPECT_THAT(info.status().message(), ::testing::HasSubstr("UpperLeg_R"));
}

TEST(UpperBodyRigTest, LegsUnderOtherNamesAreNotTakenForAbsent) {
  // Mixamo names above the hips, legs named as no profile names them: the
  // automatic mapping finds the legs; the Mixamo profile must not bind the
  // rig as a legless one and drop them.
  const testing::RigVariant whole = testing::MakeFamilyRig(
      Clip("bye_normal_001"), testing::FamilyNamed("mixamo"));
  std::vector<motion::Joint> joints = whole.motion.skeleton.joints();
  for (motion::Joint& j : joints) {
    for (const char* leg : kMixamoLegs) {
      if (j.name == leg) j.name = "bone_" + j.name.substr(10);
    }
  }
  const motion::Skeleton renamed(std::move(joints));
  absl::StatusOr<motion::RigInfo> info = motion::DescribeRig(renamed, {});
  if (info.ok()) {
    EXPECT_FALSE(info->binding.legless()) << info->binding.profile;
  } else {
    EXPECT_THAT(info.status().message(), ::testing::HasSubstr("UpperLeg"));
  }
}

TEST(UpperBodyRigTest, EstimatedLegsComeBackUnderTheHipsWithTheProfilesNames) {
  const motion::Motion original = Clip("bye_normal_001");
  const testing::RigVariant whole =
      testing::MakeFamilyRig(original, testing::FamilyNamed("mixamo"));
  const testing::RigVariant legless = testing::MakeFamilyRig(
      original, testing::WithoutLegs(testing::FamilyNamed("mixamo")));
  const StylizeOptions options;  // lower_body estimated
  absl::StatusOr<motion::Motion> got =
      StylizeOffline(*ShippedModel(), *HappyStyle(), legless.motion, options);
  ASSERT_TRUE(got.ok()) << got.status();
  const motion::Skeleton& in = legless.motion.skeleton;
  const motion::Skeleton& out = got->skeleton;
  ASSERT_EQ(out.num_joints(), in.num_joints() + 8);
  ASSERT_TRUE(out.Validate().ok());
  const int hips = *out.Find("mixamorig:Hips");
  for (const char* leg : kMixamoLegs) {
    ASSERT_TRUE(out.Find(leg).has_value()) << leg;
  }
  EXPECT_EQ(out.parent(*out.Find("mixamorig:LeftUpLeg")), hips);
  EXPECT_EQ(out.parent(*out.Find("mixamorig:RightUpLeg")), hips);
  EXPECT_EQ(out.parent(*out.Find("mixamorig:LeftFoot")),
            *out.Find("mixamorig:LeftLeg"));
  // The client's joints keep their names, parents and offsets.
  for (int j = 0; j < in.num_joints(); ++j) {
    const std::optional<int> o = out.Find(in.joint(j).name);
    ASSERT_TRUE(o.has_value()) << in.joint(j).name;
    EXPECT_EQ(in.joint(j).offset, out.joint(*o).offset);
    if (in.parent(j) >= 0) {
      EXPECT_EQ(out.joint(out.parent(*o)).name, in.joint(in.parent(j)).name);
    }
  }
  // The added legs have a leg's shape: in the rest pose the feet hang below
  // the hips by about the whole rig's leg length.
  const std::vector<Eigen::Vector3d> rest = motion::RestPositions(out);
  const std::vector<Eigen::Vector3d> whole_rest =
      motion::RestPositions(whole.motion.skeleton);
  const motion::Skeleton& ws = whole.motion.skeleton;
  const double leg = (whole_rest[*ws.Find("mixamorig:LeftFoot")] -
                      whole_rest[*ws.Find("mixamorig:Hips")])
                         .norm();
  const double added = (rest[*out.Find("mixamorig:LeftFoot")] -
                        rest[*out.Find("mixamorig:Hips")])
                           .norm();
  RecordProperty("leg_cm", std::to_string(leg));
  RecordProperty("added_leg_cm", std::to_string(added));
  EXPECT_NEAR(added, leg, 0.15 * leg);
  EXPECT_LT(rest[*out.Find("mixamorig:LeftFoot")].y(),
            rest[hips].y() - 0.7 * leg);

  // The whole rig's stylized result, against which: the feet stand on the
  // clip's floor, near the whole rig's estimated feet.
  absl::StatusOr<motion::Motion> want =
      StylizeOffline(*ShippedModel(), *HappyStyle(), whole.motion, options);
  ASSERT_TRUE(want.ok()) << want.status();
  const std::vector<Eigen::Vector3d> pg = motion::GlobalPositions(*got);
  const std::vector<Eigen::Vector3d> pw = motion::GlobalPositions(*want);
  double worst_foot = 0;
  double worst_floor = 0;
  for (int f = 0; f < got->num_frames; ++f) {
    double low_got = std::numeric_limits<double>::infinity();
    double low_want = low_got;
    for (const char* leg_joint : kMixamoLegs) {
      const size_t g =
          static_cast<size_t>(f) * out.num_joints() + *out.Find(leg_joint);
      const size_t w =
          static_cast<size_t>(f) * ws.num_joints() + *ws.Find(leg_joint);
      worst_foot = std::max(worst_foot, (pg[g] - pw[w]).norm());
      low_got = std::min(low_got, pg[g].y());
      low_want = std::min(low_want, pw[w].y());
    }
    worst_floor = std::max(worst_floor, std::abs(low_got - low_want));
  }
  RecordProperty("worst_leg_joint_cm", std::to_string(worst_foot));
  RecordProperty("worst_floor_cm", std::to_string(worst_floor));
  // Measured: 1.4 cm and 1.8 cm (the hips' turn about the spine is read
  // off the shoulders instead of the legs, and the floor off the model's
  // reference legs under the client's hips).
  EXPECT_LT(worst_floor, 5.0);
  EXPECT_LT(worst_foot, 8.0);
}

// The dataset's own rig without its legs is retargeted with no alignment
// (its rest pose is the model's): the body above the hips comes back as the
// whole rig's does, exactly with lower_body content, and the added legs
// carry the model's names.
TEST(UpperBodyRigTest, TheModelsOwnRigWithoutLegsGivesTheWholeRigsUpperBody) {
  const motion::Motion whole = Clip("bye_normal_001");
  const motion::Motion legless =
      testing::WithoutSubtrees(whole, {"UpperLeg_L", "UpperLeg_R"});
  absl::StatusOr<motion::RigInfo> info =
      motion::DescribeRig(legless.skeleton, {});
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_FALSE(info->is_model_rig);
  EXPECT_TRUE(info->model_rest_pose);
  for (const LowerBody lower : {LowerBody::kContent, LowerBody::kEstimated}) {
    SCOPED_TRACE(lower == LowerBody::kContent ? "content" : "estimated");
    StylizeOptions options;
    options.lower_body = lower;
    absl::StatusOr<motion::Motion> want =
        StylizeOffline(*ShippedModel(), *HappyStyle(), whole, options);
    absl::StatusOr<motion::Motion> got =
        StylizeOffline(*ShippedModel(), *HappyStyle(), legless, options);
    ASSERT_TRUE(want.ok() && got.ok());
    double worst = 0;
    for (int j = 0; j < legless.num_joints(); ++j) {
      const std::string& name = legless.skeleton.joint(j).name;
      if (name == "joint_Root" || name == "Hips") continue;
      const int w = *whole.skeleton.Find(name);
      const int g = *got->skeleton.Find(name);
      for (int f = 0; f < legless.num_frames; ++f) {
        worst = std::max(worst, motion::GeodesicAngle(got->rotation(f, g),
                                                      want->rotation(f, w)));
      }
    }
    EXPECT_LT(worst, 1e-6);
    if (lower == LowerBody::kEstimated) {
      EXPECT_EQ(got->num_joints(), whole.num_joints());
      for (const char* leg : {"UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L",
                              "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R"}) {
        EXPECT_TRUE(got->skeleton.Find(leg).has_value()) << leg;
      }
    } else {
      EXPECT_EQ(got->num_joints(), legless.num_joints());
    }
  }
}

TEST(UpperBodyRigTest, ContentLowerBodyReturnsTheRigLegless) {
  const testing::RigVariant legless = testing::MakeFamilyRig(
      Clip("bye_normal_001"),
      testing::WithoutLegs(testing::FamilyNamed("mixamo")));
  StylizeOptions options;
  options.lower_body = LowerBody::kContent;
  absl::StatusOr<motion::Motion> got =
      StylizeOffline(*ShippedModel(), *HappyStyle(), legless.motion, options);
  ASSERT_TRUE(got.ok()) << got.status();
  ASSERT_TRUE(got->skeleton.SameStructure(legless.motion.skeleton));
  // The hips as they came in, the body above them stylized.
  const int hips = HipsOf(legless.motion.skeleton);
  double moved = 0;
  for (int f = 0; f < got->num_frames; ++f) {
    EXPECT_LT((got->translation(f, hips) - legless.motion.translation(f, hips))
                  .norm(),
              1e-6);
    EXPECT_LT(motion::GeodesicAngle(got->rotation(f, hips),
                                    legless.motion.rotation(f, hips)),
              1e-6);
    for (int j = 0; j < got->num_joints(); ++j) {
      moved =
          std::max(moved, motion::GeodesicAngle(got->rotation(f, j),
                                                legless.motion.rotation(f, j)));
    }
  }
  EXPECT_GT(moved, 0.05);
}

// Every family's rig without its legs is found, by its profile or the
// automatic mapping: the upper body as the family's own mapping has it, no
// legs, and a stylized result with the model's legs added.
class UpperBodyFamilyTest
    : public ::testing::TestWithParam<testing::RigFamily> {};

TEST_P(UpperBodyFamilyTest, TheLeglessRigMapsAndStylizes) {
  const testing::RigFamily family = testing::WithoutLegs(GetParam());
  const testing::RigVariant legless =
      testing::MakeFamilyRig(Clip("bye_normal_001"), family);
  const motion::Skeleton& s = legless.motion.skeleton;
  absl::StatusOr<motion::RigInfo> info = motion::DescribeRig(s, {});
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_TRUE(info->binding.legless()) << info->binding.profile;
  const std::vector<std::string> want = testing::ExpectedMapping(GetParam());
  for (int k = 0; k < motion::kUpperLegL; ++k) {
    ASSERT_GE(info->binding.joint[k], 0) << motion::ModelJointNames()[k];
    EXPECT_EQ(s.joint(info->binding.joint[k]).name, want[k])
        << motion::ModelJointNames()[k] << " (" << info->binding.profile << ")";
  }
  StylizeOptions options;
  options.lookahead_tokens = 2;
  absl::StatusOr<motion::Motion> got =
      StylizeOffline(*ShippedModel(), *HappyStyle(), legless.motion, options);
  ASSERT_TRUE(got.ok()) << got.status();
  const motion::Skeleton& out = got->skeleton;
  EXPECT_GE(out.num_joints(), s.num_joints() + 6);  // toes where named
  EXPECT_TRUE(out.Validate().ok());

  // The added legs stand in the rig's units and axes: in the rest pose the
  // left foot hangs below the hips, about as far as the family's own.
  const testing::RigVariant whole =
      testing::MakeFamilyRig(Clip("bye_normal_001"), GetParam());
  absl::StatusOr<motion::RigInfo> whole_info =
      motion::DescribeRig(whole.motion.skeleton, {});
  ASSERT_TRUE(whole_info.ok()) << whole_info.status();
  const std::vector<Eigen::Vector3d> whole_rest =
      motion::RestPositions(whole.motion.skeleton);
  const std::vector<Eigen::Vector3d> rest = motion::RestPositions(out);
  const int added_foot = motion::kFootL;
  const int out_hips =
      *out.Find(s.joint(info->binding.joint[motion::kHips]).name);
  // The added left foot: the third added joint (UpperLeg_L, LowerLeg_L,
  // Foot_L come first), found through the stream's layout below.
  absl::StatusOr<StreamSession> session =
      StreamSession::Create(ShippedModel(), HappyStyle(), s, [&] {
        StreamOptions o;
        o.lookahead_tokens = 2;
        o.input_fps = legless.motion.fps;
        return o;
      }());
  ASSERT_TRUE(session.ok()) << session.status();
  ASSERT_GE(session->added_joints().size(), 6u);
  const int foot = session->added_joints()[2];
  const Eigen::Vector3d up =
      GetParam().z_up ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitY();
  const double family_leg =
      (whole_rest[whole_info->binding.joint[added_foot]] -
       whole_rest[whole_info->binding.joint[motion::kHips]])
          .norm();
  const Eigen::Vector3d leg = rest[foot] - rest[out_hips];
  EXPECT_NEAR(leg.norm(), family_leg, 0.2 * family_leg);
  EXPECT_LT(leg.dot(up), -0.7 * family_leg);

  // Streaming equals offline on this layout too.
  const motion::Motion streamed = Streamed(legless.motion, [&] {
    StreamOptions o;
    o.lookahead_tokens = 2;
    o.input_fps = legless.motion.fps;
    return o;
  }());
  ASSERT_TRUE(streamed.skeleton.SameStructure(out, 0.0));
  const Difference d = Compare(streamed, *got, out_hips);
  EXPECT_LT(d.angle, 1e-3);
  EXPECT_LT(d.hips, 1e-3 * (GetParam().metres ? 0.01 : 1.0));
}

INSTANTIATE_TEST_SUITE_P(
    Families, UpperBodyFamilyTest, ::testing::ValuesIn(testing::RigFamilies()),
    [](const ::testing::TestParamInfo<testing::RigFamily>& info) {
      std::string name = info.param.name;
      for (char& c : name) {
        if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
      }
      return name;
    });

class UpperBodyStreamTest : public ::testing::TestWithParam<LowerBody> {};

TEST_P(UpperBodyStreamTest, StreamingEqualsOfflineOnTheSyntheticRig) {
  const testing::RigVariant legless = testing::MakeFamilyRig(
      Clip("bye_normal_001"),
      testing::WithoutLegs(testing::FamilyNamed("mixamo")));
  StylizeOptions offline_options;
  offline_options.lookahead_tokens = 2;
  offline_options.lower_body = GetParam();
  absl::StatusOr<motion::Motion> offline = StylizeOffline(
      *ShippedModel(), *HappyStyle(), legless.motion, offline_options);
  ASSERT_TRUE(offline.ok()) << offline.status();
  StreamOptions options;
  options.lookahead_tokens = 2;
  options.input_fps = legless.motion.fps;
  options.lower_body = GetParam();
  const motion::Motion streamed = Streamed(legless.motion, options);
  ASSERT_TRUE(streamed.skeleton.SameStructure(offline->skeleton, 0.0));
  const Difference d =
      Compare(streamed, *offline, *offline->skeleton.Find("mixamorig:Hips"));
  EXPECT_LT(d.angle, 1e-3);
  EXPECT_LT(d.hips, 1e-3);
}

TEST_P(UpperBodyStreamTest, TheRealMixamoTakeWithItsLegsCut) {
  const std::optional<motion::Motion> take = LeglessMixamoTake();
  if (!take.has_value()) {
    GTEST_SKIP() << "no ../shared/data/foreign-rigs/mixamo_test_freebvh.bvh";
  }
  StylizeOptions offline_options;
  offline_options.lookahead_tokens = 2;
  offline_options.lower_body = GetParam();
  absl::StatusOr<motion::Motion> offline =
      StylizeOffline(*ShippedModel(), *HappyStyle(), *take, offline_options);
  ASSERT_TRUE(offline.ok()) << offline.status();
  if (GetParam() == LowerBody::kEstimated) {
    EXPECT_EQ(offline->num_joints(), take->num_joints() + 8);
    for (const char* leg : kMixamoLegs) {
      EXPECT_TRUE(offline->skeleton.Find(leg).has_value()) << leg;
    }
    // The result is a BVH like any other: it writes and reads back.
    absl::StatusOr<motion::Motion> back =
        motion::ParseBvh(motion::WriteBvh(*offline), "result");
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_TRUE(back->skeleton.SameStructure(offline->skeleton, 1e-3));
  } else {
    EXPECT_TRUE(offline->skeleton.SameStructure(take->skeleton, 0.0));
  }
  StreamOptions options;
  options.lookahead_tokens = 2;
  options.input_fps = take->fps;
  options.lower_body = GetParam();
  const motion::Motion streamed = Streamed(*take, options);
  ASSERT_TRUE(streamed.skeleton.SameStructure(offline->skeleton, 0.0));
  const Difference d =
      Compare(streamed, *offline, *offline->skeleton.Find("mixamorig:Hips"));
  EXPECT_LT(d.angle, 1e-3);
  EXPECT_LT(d.hips, 1e-3);
}

INSTANTIATE_TEST_SUITE_P(LowerBodies, UpperBodyStreamTest,
                         ::testing::Values(LowerBody::kEstimated,
                                           LowerBody::kContent),
                         [](const ::testing::TestParamInfo<LowerBody>& info) {
                           return info.param == LowerBody::kEstimated
                                      ? "Estimated"
                                      : "Content";
                         });

}  // namespace
}  // namespace gestyle::stylize
