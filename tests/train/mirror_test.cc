#include "train/mirror.h"

#include <cmath>
#include <string>
#include <vector>

#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/rotation.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::train {
namespace {

using ::testing::HasSubstr;

class MirrorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    for (const auto& path : gestyle::testing::BundledClips()) {
      absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(path.string());
      ASSERT_TRUE(m.ok()) << m.status();
      motions_.push_back(*std::move(m));
    }
    for (const motion::Motion& m : motions_) pointers_.push_back(&m);
    mean_ = MeanLocalRotations(pointers_);
  }
  const motion::Motion& clip() const { return motions_[0]; }
  int Joint(const std::string& name) const {
    return *clip().skeleton.Find(name);
  }

  std::vector<motion::Motion> motions_;
  std::vector<const motion::Motion*> pointers_;
  std::vector<Eigen::Quaterniond> mean_;
};

TEST_F(MirrorTest, SwapsSidesAndPutsEveryJointAtItsMirrorImage) {
  absl::StatusOr<Mirror> mirror = Mirror::Build(clip().skeleton, mean_);
  ASSERT_TRUE(mirror.ok()) << mirror.status();
  EXPECT_EQ(mirror->counterpart(Joint("Hand_L")), Joint("Hand_R"));
  EXPECT_EQ(mirror->counterpart(Joint("UpperLeg_R")), Joint("UpperLeg_L"));
  EXPECT_EQ(mirror->counterpart(Joint("Spine")), Joint("Spine"));
  // A reflection across a vertical plane.
  EXPECT_NEAR(mirror->world().determinant(), -1.0, 1e-12);
  EXPECT_NEAR(mirror->world()(1, 1), 1.0, 1e-12);

  const motion::Motion mirrored = mirror->Apply(clip());
  const std::vector<Eigen::Vector3d> p = motion::GlobalPositions(clip());
  const std::vector<Eigen::Vector3d> q = motion::GlobalPositions(mirrored);
  const int n = clip().num_joints();
  for (int f = 0; f < clip().num_frames; f += 7) {
    for (int j = 0; j < n; ++j) {
      const Eigen::Vector3d expected = mirror->world() * p[f * n + j];
      EXPECT_LT((q[f * n + mirror->counterpart(j)] - expected).norm(), 1e-6)
          << "frame " << f << " joint " << clip().skeleton.joint(j).name;
    }
  }
  // The mirrored motion fits the same skeleton: constant bone offsets stay
  // those of the skeleton (the Hips carry the root motion).
  const int hips = Joint("Hips");
  for (int f = 0; f < clip().num_frames; f += 13) {
    for (int j = 0; j < n; ++j) {
      if (clip().skeleton.parent(j) < 0 || j == hips) continue;
      EXPECT_LT(
          (mirrored.translation(f, j) - clip().skeleton.joint(j).offset).norm(),
          0.01)
          << clip().skeleton.joint(j).name;
    }
  }
}

TEST_F(MirrorTest, MirroringTwiceIsTheIdentity) {
  const Mirror mirror = *Mirror::Build(clip().skeleton, mean_);
  const motion::Motion twice = mirror.Apply(mirror.Apply(clip()));
  for (size_t i = 0; i < clip().rotations.size(); ++i) {
    EXPECT_NEAR(std::abs(twice.rotations[i].dot(clip().rotations[i])), 1.0,
                1e-9);
    EXPECT_LT((twice.translations[i] - clip().translations[i]).norm(), 1e-9);
  }
}

TEST_F(MirrorTest, ANeutralStandingPoseIsNearlyItsOwnMirrorImage) {
  // The content clips start standing at rest, nearly symmetric. A wrong turn
  // about a bone (90 or 180 degrees) would put the mirrored joint far from
  // the original one. joint_Root and Hips carry the heading, which the
  // reflection reverses, so they are left out.
  const Mirror mirror = *Mirror::Build(clip().skeleton, mean_);
  for (const char* name : {"bye_normal_001", "guide_normal_001"}) {
    const motion::Motion m =
        *motion::ReadBvhFile(gestyle::testing::BundledClip(name).string());
    motion::Motion pose = m;
    pose.Resize(1);
    for (int j = 0; j < m.num_joints(); ++j) {
      pose.rotation(0, j) = m.rotation(0, j);
    }
    const motion::Motion mirrored = mirror.Apply(pose);
    for (int j = 0; j < m.num_joints(); ++j) {
      const std::string& joint = m.skeleton.joint(j).name;
      if (joint == "joint_Root" || joint == "Hips") continue;
      EXPECT_LT(
          motion::GeodesicAngle(mirrored.rotation(0, j), pose.rotation(0, j)),
          0.6)  // 34 degrees
          << name << " " << joint;
    }
  }
  // And the mirrored clip still encodes.
  EXPECT_TRUE(motion::EncodeClip(mirror.Apply(clip()),
                                 motion::ReferencePose::Identity())
                  .ok());
}

TEST_F(MirrorTest, RefusesAnAsymmetricSkeleton) {
  std::vector<motion::Joint> joints = clip().skeleton.joints();
  joints[Joint("LowerArm_R")].offset *= 1.5;
  const motion::Skeleton skewed(std::move(joints));
  absl::StatusOr<Mirror> mirror = Mirror::Build(skewed, mean_);
  EXPECT_EQ(mirror.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(mirror.status().message(), HasSubstr("UpperArm"));
  EXPECT_EQ(Mirror::Build(clip().skeleton, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace gestyle::train
