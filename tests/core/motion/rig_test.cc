// Retargeting (rig.h): rigs described from their rest pose, and clips on
// other rigs mapped onto the model skeleton and back. Ground truth comes
// from testing/rig_variants.h: the same motion on another rig.
#include "gestyle/motion/rig.h"

#include <cmath>

#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/reference_skeleton.h"
#include "gestyle/motion/rotation.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"
#include "testing/rig_variants.h"

namespace gestyle::motion {
namespace {

using ::testing::HasSubstr;

Motion BundledContent() {
  absl::StatusOr<Motion> m =
      ReadBvhFile(testing::BundledClip("bye_normal_001").string());
  EXPECT_TRUE(m.ok()) << m.status();
  return *std::move(m);
}

// A reference pose that is not the identity, as a trained model's is.
ReferencePose SomeReference(const Motion& bandai) {
  absl::StatusOr<ProfileBinding> b = ProfileBinding::Bind(bandai.skeleton);
  EXPECT_TRUE(b.ok());
  const Motion* motions[] = {&bandai};
  return MeanReferencePose(motions, *b);
}

// The retargeter of `rig` as DescribeRig detects it, onto the model
// skeleton with SomeReference(bandai).
absl::StatusOr<Retargeter> DetectedRetargeter(const Skeleton& rig,
                                              const Motion& bandai) {
  absl::StatusOr<RigInfo> info = DescribeRig(rig, {});
  if (!info.ok()) return info.status();
  return Retargeter::Create(rig, *info, BandaiReferenceSkeleton(),
                            SomeReference(bandai));
}

struct Case {
  const char* name;
  testing::RigVariantOptions options;
  Units units;
  UpAxis up;
};

class RigVariantTest : public ::testing::TestWithParam<Case> {};

TEST_P(RigVariantTest, DescribesTheRigFromItsRestPose) {
  const Motion bandai = BundledContent();
  const testing::RigVariant v =
      testing::MakeRigVariant(bandai, GetParam().options);
  absl::StatusOr<RigInfo> info = DescribeRig(v.motion.skeleton, {});
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_FALSE(info->is_model_rig);
  EXPECT_EQ(info->units, GetParam().units);
  EXPECT_EQ(info->up, GetParam().up);
  EXPECT_TRUE(info->units_detected);
  EXPECT_TRUE(info->up_detected);
  // Spine1 is folded into the Spine; the fingers are passed through.
  const int spine =
      *v.motion.skeleton.Find(GetParam().options.prefix + "Spine");
  const int spine1 =
      *v.motion.skeleton.Find(GetParam().options.prefix + "Spine1");
  EXPECT_EQ(info->binding.chain_end[1], spine1);
  EXPECT_EQ(info->binding.model_joint_of[spine], 1);
  EXPECT_EQ(info->binding.model_joint_of[spine1], 1);
  for (int finger : v.fingers) {
    EXPECT_EQ(info->binding.model_joint_of[finger], -1);
  }
}

TEST_P(RigVariantTest, ModelPoseHasTheRigsJointPositions) {
  const Motion bandai = BundledContent();
  const testing::RigVariant v =
      testing::MakeRigVariant(bandai, GetParam().options);
  absl::StatusOr<Retargeter> r = DetectedRetargeter(v.motion.skeleton, bandai);
  ASSERT_TRUE(r.ok()) << r.status();
  absl::StatusOr<Motion> to_model = r->ToModel(v.motion);
  ASSERT_TRUE(to_model.ok()) << to_model.status();
  const Motion& model = *to_model;
  ASSERT_EQ(model.num_frames, bandai.num_frames);
  const std::vector<Eigen::Vector3d> got = GlobalPositions(model);
  const std::vector<Eigen::Vector3d> want = GlobalPositions(bandai);
  // Every model joint where the original has it (Spine1 rests on the
  // straight line it was inserted on, so nothing bends the chain).
  double worst = 0;
  for (int f = 0; f < bandai.num_frames; ++f) {
    for (int j = 1; j < bandai.num_joints(); ++j) {
      const int pj = *model.skeleton.Find(bandai.skeleton.joint(j).name);
      worst = std::max(worst, (got[f * model.num_joints() + pj] -
                               want[f * bandai.num_joints() + j])
                                  .norm());
    }
  }
  EXPECT_LT(worst, 1e-6);
}

TEST_P(RigVariantTest, ComesBackUnchangedThroughTheModelSkeleton) {
  const Motion bandai = BundledContent();
  const testing::RigVariant v =
      testing::MakeRigVariant(bandai, GetParam().options);
  absl::StatusOr<Retargeter> r = DetectedRetargeter(v.motion.skeleton, bandai);
  ASSERT_TRUE(r.ok()) << r.status();
  absl::StatusOr<Motion> to_model = r->ToModel(v.motion);
  ASSERT_TRUE(to_model.ok()) << to_model.status();
  absl::StatusOr<Motion> from_model = r->FromModel(*to_model, v.motion);
  ASSERT_TRUE(from_model.ok()) << from_model.status();
  const Motion& back = *from_model;
  ASSERT_EQ(back.num_frames, v.motion.num_frames);
  double worst_angle = 0;
  double worst_translation = 0;
  for (size_t i = 0; i < back.rotations.size(); ++i) {
    worst_angle = std::max(
        worst_angle, GeodesicAngle(back.rotations[i], v.motion.rotations[i]));
    worst_translation =
        std::max(worst_translation,
                 (back.translations[i] - v.motion.translations[i]).norm());
  }
  EXPECT_LT(worst_angle, 1e-6);
  EXPECT_LT(worst_translation, 1e-6 * v.world_scale * 100);
  // The fingers' channels are the input's exactly.
  for (int f = 0; f < back.num_frames; ++f) {
    for (int finger : v.fingers) {
      EXPECT_EQ(back.rotation(f, finger).coeffs(),
                v.motion.rotation(f, finger).coeffs());
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    Rigs, RigVariantTest,
    ::testing::Values(Case{"CmYUp", {}, Units::kCentimetres, UpAxis::kY},
                      Case{"MetresZUpPrefixed",
                           {.metres_z_up = true, .prefix = "mixamorig:"},
                           Units::kMetres,
                           UpAxis::kZ}),
    [](const ::testing::TestParamInfo<Case>& info) { return info.param.name; });

TEST(RigTest, ARenamedDatasetRigMapsOntoTheModelAsItIs) {
  const Motion bandai = BundledContent();
  const Motion renamed = testing::RenamedToMixamo(bandai);
  absl::StatusOr<RigInfo> info = DescribeRig(renamed.skeleton, {});
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->binding.profile, "mixamo");
  EXPECT_FALSE(info->is_model_rig);
  EXPECT_TRUE(info->model_rest_pose);
  EXPECT_EQ(info->up, UpAxis::kY);
  EXPECT_EQ(info->units, Units::kCentimetres);
  absl::StatusOr<Retargeter> r =
      Retargeter::Create(renamed.skeleton, *info, BandaiReferenceSkeleton(),
                         SomeReference(bandai));
  ASSERT_TRUE(r.ok()) << r.status();
  absl::StatusOr<Motion> model = r->ToModel(renamed);
  ASSERT_TRUE(model.ok()) << model.status();
  // The model joints' rotations are the clip's own (joint_Root, above the
  // Hips, is folded into them).
  double worst = 0;
  for (int f = 0; f < bandai.num_frames; ++f) {
    for (std::string_view name : ModelJointNames()) {
      if (name == "Hips") continue;
      const int a = *bandai.skeleton.Find(name);
      const int b = *model->skeleton.Find(name);
      worst = std::max(
          worst, GeodesicAngle(bandai.rotation(f, a), model->rotation(f, b)));
    }
  }
  EXPECT_LT(worst, 1e-9);
  // A whole skeleton 100 times smaller is in metres.
  std::vector<Joint> small = renamed.skeleton.joints();
  for (Joint& j : small) j.offset /= 100;
  absl::StatusOr<RigInfo> metres = DescribeRig(Skeleton(small), {});
  ASSERT_TRUE(metres.ok()) << metres.status();
  EXPECT_EQ(metres->units, Units::kMetres);
}

TEST(RigTest, ARigWithoutToesHoldsThemAtTheReference) {
  const Motion bandai = BundledContent();
  const testing::RigVariant v =
      testing::MakeRigVariant(bandai, {.drop_toes = true});
  absl::StatusOr<RigInfo> info = DescribeRig(v.motion.skeleton, {});
  ASSERT_TRUE(info.ok()) << info.status();
  const int toes_left = kUpperJoints + 3;
  const int toes_right = kUpperJoints + 7;
  EXPECT_EQ(info->binding.joint[toes_left], -1);
  EXPECT_EQ(info->binding.joint[toes_right], -1);
  const ReferencePose reference = SomeReference(bandai);
  absl::StatusOr<Retargeter> r = Retargeter::Create(
      v.motion.skeleton, *info, BandaiReferenceSkeleton(), reference);
  ASSERT_TRUE(r.ok()) << r.status();
  absl::StatusOr<Motion> model = r->ToModel(v.motion);
  ASSERT_TRUE(model.ok()) << model.status();
  // The toes are at the reference rotation; the feet point where the
  // rig's End Sites (the toes' places) are.
  const int proxy_toes = *model->skeleton.Find("Toes_L");
  const std::vector<Eigen::Vector3d> got = GlobalPositions(*model);
  const std::vector<Eigen::Vector3d> want = GlobalPositions(bandai);
  const int original_toes = *bandai.skeleton.Find("Toes_L");
  double worst_toes = 0;
  for (int f = 0; f < model->num_frames; ++f) {
    EXPECT_LT(GeodesicAngle(model->rotation(f, proxy_toes), reference.lower[3]),
              1e-9);
    worst_toes =
        std::max(worst_toes, (got[f * model->num_joints() + proxy_toes] -
                              want[f * bandai.num_joints() + original_toes])
                                 .norm());
  }
  // The toes' base is where the rig's End Site puts it (the proxy's toes
  // bone has the model's length, scaled by the shins' ratio).
  EXPECT_LT(worst_toes, 1.0);
  absl::StatusOr<Motion> back = r->FromModel(*model, v.motion);
  ASSERT_TRUE(back.ok()) << back.status();
  double worst = 0;
  for (size_t i = 0; i < back->rotations.size(); ++i) {
    worst = std::max(worst,
                     GeodesicAngle(back->rotations[i], v.motion.rotations[i]));
  }
  EXPECT_LT(worst, 1e-6);
}

TEST(RigTest, TheModelsOwnRigIsTheModelRig) {
  absl::StatusOr<RigInfo> info = DescribeRig(BandaiReferenceSkeleton(), {});
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_TRUE(info->is_model_rig);
  EXPECT_EQ(info->binding.profile, "bandai-namco-1");
  EXPECT_EQ(info->units, Units::kCentimetres);
  EXPECT_EQ(info->up, UpAxis::kY);
}

TEST(RigTest, OverridesTakeTheirPlaceOverDetection) {
  const Motion bandai = BundledContent();
  const testing::RigVariant v = testing::MakeRigVariant(bandai);
  RigOptions options;
  options.units = Units::kMetres;
  options.up = UpAxis::kY;
  absl::StatusOr<RigInfo> info = DescribeRig(v.motion.skeleton, options);
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->units, Units::kMetres);
  EXPECT_FALSE(info->units_detected);
  EXPECT_FALSE(info->up_detected);
}

TEST(RigTest, ARestPoseLyingDownNeedsTheUpAxis) {
  const Motion bandai = BundledContent();
  testing::RigVariant v = testing::MakeRigVariant(bandai);
  // Turn the rest pose to lie along X.
  std::vector<Joint> joints = v.motion.skeleton.joints();
  const Eigen::Quaterniond lie(
      Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitZ()));
  for (Joint& j : joints) j.offset = lie * j.offset;
  absl::StatusOr<RigInfo> info = DescribeRig(Skeleton(joints), {});
  EXPECT_EQ(info.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(info.status().message(), HasSubstr("--up y|z"));
  RigOptions options;
  options.up = UpAxis::kY;
  EXPECT_TRUE(DescribeRig(Skeleton(joints), options).ok());
}

}  // namespace
}  // namespace gestyle::motion
