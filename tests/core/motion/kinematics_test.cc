#include "gestyle/motion/kinematics.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

#include "gestyle/motion/bvh.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/rotation.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::motion {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kPi = std::numbers::pi;

Joint MakeJoint(const char* name, int parent, const Vector3d& offset) {
  Joint j;
  j.name = name;
  j.parent = parent;
  j.offset = offset;
  return j;
}

Quaterniond Turn(double angle, const Vector3d& axis) {
  return Quaterniond(Eigen::AngleAxisd(angle, axis.normalized()));
}

// root > hips > {spine, leg_l > foot_l, leg_r > foot_r}, depth-first.
Skeleton BranchingSkeleton() {
  return Skeleton({
      MakeJoint("root", -1, Vector3d::Zero()),
      MakeJoint("hips", 0, Vector3d(0, 90, 0)),
      MakeJoint("spine", 1, Vector3d(0, 15, 0)),
      MakeJoint("leg_l", 1, Vector3d(10, -5, 0)),
      MakeJoint("foot_l", 3, Vector3d(0, -40, 2)),
      MakeJoint("leg_r", 1, Vector3d(-10, -5, 0)),
      MakeJoint("foot_r", 5, Vector3d(0, -42, -1)),
  });
}

Motion RandomMotion(const Skeleton& skeleton, int frames, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  Motion m;
  m.skeleton = skeleton;
  m.Resize(frames);
  for (int f = 0; f < frames; ++f) {
    for (int j = 0; j < m.num_joints(); ++j) {
      m.rotation(f, j) = Turn(0.8 * n(rng), Vector3d(n(rng), n(rng), n(rng)));
    }
    m.translation(f, 0) = Vector3d(30 * n(rng), 5 * n(rng), 30 * n(rng));
  }
  return m;
}

TEST(ForwardKinematicsTest, ThreeJointChainMatchesHandComputedPose) {
  const Skeleton chain({
      MakeJoint("a", -1, Vector3d::Zero()),
      MakeJoint("b", 0, Vector3d(10, 0, 0)),
      MakeJoint("c", 1, Vector3d(0, 5, 0)),
  });
  // a: at (1, 2, 3), turned 90 deg about +Z; b: turned 90 deg about +X.
  const std::vector<Quaterniond> local = {Turn(kPi / 2, Vector3d::UnitZ()),
                                          Turn(kPi / 2, Vector3d::UnitX()),
                                          Quaterniond::Identity()};
  const std::vector<Vector3d> translations = {
      Vector3d(1, 2, 3), Vector3d(10, 0, 0), Vector3d(0, 5, 0)};
  std::vector<Vector3d> positions(3);
  std::vector<Quaterniond> rotations(3);
  ForwardKinematics(chain, local, translations, absl::MakeSpan(positions),
                    absl::MakeSpan(rotations));
  // b = a + Rz(90) (10, 0, 0) = (1, 12, 3).
  // c = b + Rz(90) Rx(90) (0, 5, 0) = b + Rz(90) (0, 0, 5) = (1, 12, 8).
  EXPECT_LT((positions[0] - Vector3d(1, 2, 3)).norm(), 1e-12);
  EXPECT_LT((positions[1] - Vector3d(1, 12, 3)).norm(), 1e-12);
  EXPECT_LT((positions[2] - Vector3d(1, 12, 8)).norm(), 1e-12);
  // c's frame: local x -> world y, local y -> world z, local z -> world x.
  EXPECT_LT((rotations[2] * Vector3d::UnitX() - Vector3d::UnitY()).norm(),
            1e-12);
  EXPECT_LT((rotations[2] * Vector3d::UnitY() - Vector3d::UnitZ()).norm(),
            1e-12);
  EXPECT_LT((rotations[2] * Vector3d::UnitZ() - Vector3d::UnitX()).norm(),
            1e-12);

  // Without the optional rotation output the positions are the same.
  std::vector<Vector3d> positions_only(3);
  ForwardKinematics(chain, local, translations, absl::MakeSpan(positions_only));
  for (int j = 0; j < 3; ++j) {
    EXPECT_LT((positions_only[j] - positions[j]).norm(), 1e-15) << j;
  }
}

TEST(ForwardKinematicsTest, RefusesShortSpansWithoutWriting) {
#ifdef NDEBUG
  const Skeleton s = BranchingSkeleton();
  std::vector<Quaterniond> local(s.num_joints() - 1, Quaterniond::Identity());
  std::vector<Vector3d> translations(s.num_joints(), Vector3d::Zero());
  std::vector<Vector3d> positions(s.num_joints(), Vector3d::Constant(7.0));
  ForwardKinematics(s, local, translations, absl::MakeSpan(positions));
  for (const Vector3d& p : positions) EXPECT_EQ(p, Vector3d::Constant(7.0));
#else
  GTEST_SKIP() << "asserts are enabled; the release-mode refusal is not "
                  "reachable";
#endif
}

TEST(ForwardKinematicsTest, SingleJointHelpersAgreeWithTheFullLoop) {
  const Skeleton s = BranchingSkeleton();
  const Motion m = RandomMotion(s, 20, 11);
  const std::vector<Vector3d> all = GlobalPositions(m);
  ASSERT_EQ(all.size(), static_cast<size_t>(20 * s.num_joints()));
  std::vector<Vector3d> positions(s.num_joints());
  std::vector<Quaterniond> rotations(s.num_joints());
  for (int f = 0; f < m.num_frames; ++f) {
    ForwardKinematics(s, FrameRotations(m, f), FrameTranslations(m, f),
                      absl::MakeSpan(positions), absl::MakeSpan(rotations));
    for (int j = 0; j < s.num_joints(); ++j) {
      EXPECT_LT((all[f * s.num_joints() + j] - positions[j]).norm(), 1e-12);
      EXPECT_LT(
          (GlobalPosition(s, FrameRotations(m, f), FrameTranslations(m, f), j) -
           positions[j])
              .norm(),
          1e-10);
      EXPECT_LT(GeodesicAngle(GlobalRotation(s, FrameRotations(m, f), j),
                              rotations[j]),
                1e-12);
    }
    // A child's position is its parent's plus the parent's rotation applied
    // to its own translation.
    for (int j = 1; j < s.num_joints(); ++j) {
      const int p = s.parent(j);
      EXPECT_LT(
          (positions[j] - (positions[p] + rotations[p] * m.translation(f, j)))
              .norm(),
          1e-10);
    }
  }
}

TEST(LowestHeightTest, ConsidersOnlyTheListedJoints) {
  const std::vector<Vector3d> p = {Vector3d(0, -5, 0), Vector3d(0, 3, 0),
                                   Vector3d(0, 1, 0), Vector3d(0, 2, 0)};
  const std::vector<int> joints = {1, 2, 3};
  EXPECT_EQ(LowestHeight(p, joints), 1.0);
  EXPECT_EQ(LowestHeight(p, std::vector<int>{0, 3}), -5.0);
  EXPECT_EQ(LowestHeight(p, {}), std::numeric_limits<double>::infinity());
}

TEST(PlaceOnFloorTest, PutsTheLowestFootAtTheTargetUnderARotatedParent) {
  const Skeleton s = BranchingSkeleton();
  Motion m = RandomMotion(s, 30, 12);
  const std::vector<int> feet = {4, 6};
  const std::vector<Vector3d> before = GlobalPositions(m);
  for (int f = 0; f < m.num_frames; ++f) {
    const double target = 0.5 * f - 3.0;
    PlaceOnFloor(m, f, /*hips=*/1, feet, target);
  }
  const std::vector<Vector3d> after = GlobalPositions(m);
  const int n = s.num_joints();
  for (int f = 0; f < m.num_frames; ++f) {
    const double target = 0.5 * f - 3.0;
    const absl::Span<const Vector3d> pose(after.data() + f * n, n);
    EXPECT_NEAR(LowestHeight(pose, feet), target, 1e-10) << "frame " << f;
    // Hips and everything below moved straight up or down by one amount; the
    // root stayed.
    const double dy = after[f * n + 1].y() - before[f * n + 1].y();
    EXPECT_EQ(after[f * n + 0], before[f * n + 0]);
    for (int j = 1; j < n; ++j) {
      const Vector3d d = after[f * n + j] - before[f * n + j];
      EXPECT_LT((d - Vector3d(0, dy, 0)).norm(), 1e-10) << f << " " << j;
    }
  }
}

TEST(PlaceOnFloorTest, TouchesOnlyTheHipsTranslationOfThatFrame) {
  const Skeleton s = BranchingSkeleton();
  const Motion original = RandomMotion(s, 5, 13);
  Motion m = original;
  PlaceOnFloor(m, 2, 1, std::vector<int>{4, 6}, 0.0);
  EXPECT_EQ(m.rotations, original.rotations);
  for (int f = 0; f < m.num_frames; ++f) {
    for (int j = 0; j < s.num_joints(); ++j) {
      if (f == 2 && j == 1) continue;
      EXPECT_EQ(m.translation(f, j), original.translation(f, j));
    }
  }
  EXPECT_NE(m.translation(2, 1), original.translation(2, 1));
}

TEST(PlaceOnFloorTest, PlacesEveryFrameOfABundledClip) {
  absl::StatusOr<Motion> m =
      ReadBvhFile(testing::BundledClip("bye_normal_001").string());
  ASSERT_TRUE(m.ok()) << m.status();
  absl::StatusOr<ProfileBinding> b = ProfileBinding::Bind(m->skeleton);
  ASSERT_TRUE(b.ok()) << b.status();
  for (int f = 0; f < m->num_frames; ++f) {
    PlaceOnFloor(*m, f, b->hips, b->feet, 1.25);
  }
  const std::vector<Vector3d> p = GlobalPositions(*m);
  const int n = m->num_joints();
  for (int f = 0; f < m->num_frames; ++f) {
    EXPECT_NEAR(LowestHeight(absl::MakeConstSpan(p.data() + f * n, n), b->feet),
                1.25, 1e-9)
        << f;
  }
}

}  // namespace
}  // namespace gestyle::motion
