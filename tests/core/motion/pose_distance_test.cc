#include "gestyle/motion/pose_distance.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::motion {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using ::testing::DoubleNear;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr double kPi = std::numbers::pi;

Joint MakeJoint(const char* name, int parent, const Vector3d& offset) {
  Joint j;
  j.name = name;
  j.parent = parent;
  j.offset = offset;
  return j;
}

// root > arm (one unit along x), frame 0 at rest.
Motion TwoJointMotion(int frames) {
  Motion m;
  m.skeleton = Skeleton({MakeJoint("root", -1, Vector3d::Zero()),
                         MakeJoint("arm", 0, Vector3d(1, 0, 0))});
  m.Resize(frames);
  return m;
}

TEST(PoseDistanceTest, TranslationMovesEveryJointByTheSameAmount) {
  Motion m = TwoJointMotion(3);
  m.translation(1, 0) = Vector3d(3, 4, 0);
  m.translation(2, 0) = Vector3d(0, 0, -2);
  auto pos = DistanceFromFirstPose(m, PoseDistanceKind::kJointPosition);
  ASSERT_TRUE(pos.ok()) << pos.status();
  EXPECT_THAT(*pos,
              ElementsAre(0.0, DoubleNear(5.0, 1e-12), DoubleNear(2.0, 1e-12)));
  // Rotations are untouched, so the angular distance stays zero.
  auto rot = DistanceFromFirstPose(m, PoseDistanceKind::kJointRotation);
  ASSERT_TRUE(rot.ok()) << rot.status();
  EXPECT_THAT(*rot, ElementsAre(0.0, 0.0, 0.0));
}

TEST(PoseDistanceTest, RootRotationSwingsTheChildAlongAChord) {
  const double angle = 0.7;
  Motion m = TwoJointMotion(2);
  m.rotation(1, 0) = Quaterniond(Eigen::AngleAxisd(angle, Vector3d::UnitY()));
  // The root stays put; the arm tip moves along a chord of the unit circle.
  const double chord = 2.0 * std::sin(angle / 2.0);
  auto pos = DistanceFromFirstPose(m, PoseDistanceKind::kJointPosition);
  ASSERT_TRUE(pos.ok()) << pos.status();
  EXPECT_THAT(*pos, ElementsAre(0.0, DoubleNear(chord / 2.0, 1e-12)));
  auto rot = DistanceFromFirstPose(m, PoseDistanceKind::kJointRotation);
  ASSERT_TRUE(rot.ok()) << rot.status();
  // Local rotations: the root turned by `angle`, the arm not at all.
  EXPECT_THAT(*rot, ElementsAre(0.0, DoubleNear(angle / 2.0, 1e-12)));

  const int arm_only[] = {1};
  auto arm =
      DistanceFromFirstPose(m, PoseDistanceKind::kJointPosition, arm_only);
  ASSERT_TRUE(arm.ok()) << arm.status();
  EXPECT_THAT(*arm, ElementsAre(0.0, DoubleNear(chord, 1e-12)));
}

TEST(PoseDistanceTest, RotationDistanceIsTheGeodesicAngleNotTheQuaternionSign) {
  Motion m = TwoJointMotion(2);
  // -q is the same rotation as q: the negated identity is no turn at all,
  // and a half-turn is pi away from the identity whatever its sign.
  m.rotation(1, 0) = Quaterniond(-1, 0, 0, 0);
  m.rotation(1, 1) = Quaterniond(0, 0, 0, -1);
  auto rot = DistanceFromFirstPose(m, PoseDistanceKind::kJointRotation);
  ASSERT_TRUE(rot.ok()) << rot.status();
  EXPECT_THAT(*rot, ElementsAre(0.0, DoubleNear(kPi / 2.0, 1e-12)));
}

TEST(PoseDistanceTest, EmptyClipGivesNoValues) {
  Motion m = TwoJointMotion(0);
  auto pos = DistanceFromFirstPose(m, PoseDistanceKind::kJointPosition);
  ASSERT_TRUE(pos.ok()) << pos.status();
  EXPECT_TRUE(pos->empty());
}

TEST(PoseDistanceTest, RefusesInconsistentInput) {
  {
    Motion m;
    auto d = DistanceFromFirstPose(m, PoseDistanceKind::kJointPosition);
    EXPECT_EQ(d.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(d.status().message(), HasSubstr("no joints"));
  }
  {
    Motion m = TwoJointMotion(3);
    m.rotations.pop_back();
    auto d = DistanceFromFirstPose(m, PoseDistanceKind::kJointRotation);
    EXPECT_EQ(d.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(d.status().message(), HasSubstr("5 rotations"));
  }
  {
    Motion m = TwoJointMotion(3);
    m.num_frames = 4;
    auto d = DistanceFromFirstPose(m, PoseDistanceKind::kJointPosition);
    EXPECT_EQ(d.status().code(), absl::StatusCode::kInvalidArgument);
  }
  {
    Motion m = TwoJointMotion(3);
    const int bad[] = {0, 2};
    auto d = DistanceFromFirstPose(m, PoseDistanceKind::kJointPosition, bad);
    EXPECT_EQ(d.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(d.status().message(), HasSubstr("joint index 2 at 1"));
  }
  {
    Motion m = TwoJointMotion(3);
    const int bad[] = {-1};
    auto d = DistanceFromFirstPose(m, PoseDistanceKind::kJointRotation, bad);
    EXPECT_EQ(d.status().code(), absl::StatusCode::kInvalidArgument);
  }
}

// On real data the position curve agrees with the mean joint displacement
// computed from the whole-clip forward kinematics.
TEST(PoseDistanceTest, MatchesWholeClipKinematicsOnBundledClip) {
  auto m = ReadBvhFile(testing::BundledClip("bye_happy_001").string());
  ASSERT_TRUE(m.ok()) << m.status();
  auto pos = DistanceFromFirstPose(*m, PoseDistanceKind::kJointPosition);
  ASSERT_TRUE(pos.ok()) << pos.status();
  ASSERT_EQ(static_cast<int>(pos->size()), m->num_frames);
  const std::vector<Vector3d> global = GlobalPositions(*m);
  const int n = m->num_joints();
  double peak = 0.0;
  for (int f = 0; f < m->num_frames; ++f) {
    double sum = 0.0;
    for (int j = 0; j < n; ++j) {
      sum += (global[f * n + j] - global[j]).norm();
    }
    ASSERT_NEAR((*pos)[f], sum / n, 1e-9) << "frame " << f;
    peak = std::max(peak, (*pos)[f]);
  }
  // A waving gesture moves the body by centimetres, not by nothing.
  EXPECT_GT(peak, 1.0);

  auto rot = DistanceFromFirstPose(*m, PoseDistanceKind::kJointRotation);
  ASSERT_TRUE(rot.ok()) << rot.status();
  ASSERT_EQ(rot->size(), pos->size());
  EXPECT_EQ((*rot)[0], 0.0);
  for (double a : *rot) {
    EXPECT_GE(a, 0.0);
    EXPECT_LE(a, kPi);
  }
}

}  // namespace
}  // namespace gestyle::motion
