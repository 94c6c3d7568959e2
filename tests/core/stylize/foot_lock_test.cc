#include "gestyle/stylize/foot_lock.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <utility>
#include <vector>

#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/representation.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::stylize {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

// The bundled clip's first frame, standing, as the pose every frame of a
// synthetic sequence starts from; only the Hips translation changes, so the
// raw feet slide exactly as the Hips move.
class FootLockTest : public ::testing::Test {
 protected:
  static constexpr double kFps = 30.0;

  void SetUp() override {
    absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(
        gestyle::testing::BundledClip("bye_normal_001").string());
    ASSERT_TRUE(m.ok()) << m.status();
    clip_ = *std::move(m);
    absl::StatusOr<motion::ProfileBinding> b =
        motion::ProfileBinding::Bind(clip_.skeleton);
    ASSERT_TRUE(b.ok()) << b.status();
    binding_ = *b;
    const auto q = motion::FrameRotations(clip_, 0);
    const auto t = motion::FrameTranslations(clip_, 0);
    rest_rotations_.assign(q.begin(), q.end());
    rest_translations_.assign(t.begin(), t.end());
    leg_ = clip_.skeleton.joint(binding_.lower[1]).offset.norm() +
           clip_.skeleton.joint(binding_.lower[2]).offset.norm();
  }

  // Runs `frames` frames whose Hips translation is the first frame's plus
  // hips_offset(f) through a FootLock (or none), returning each frame's
  // world positions of every joint.
  template <typename Offset>
  std::vector<std::vector<Vector3d>> Run(
      int frames, Offset hips_offset, bool lock,
      std::vector<Vector3d>* hips_out = nullptr) {
    FootLock foot_lock(clip_.skeleton, binding_, kFps);
    std::vector<std::vector<Vector3d>> out;
    const size_t hips = static_cast<size_t>(binding_.hips);
    for (int f = 0; f < frames; ++f) {
      std::vector<Quaterniond> q = rest_rotations_;
      std::vector<Vector3d> t = rest_translations_;
      t[hips] += hips_offset(f);
      if (lock) foot_lock.Apply(absl::MakeSpan(q), absl::MakeSpan(t));
      if (hips_out != nullptr) hips_out->push_back(t[hips]);
      std::vector<Vector3d> p(q.size());
      motion::ForwardKinematics(clip_.skeleton, q, t, absl::MakeSpan(p));
      out.push_back(std::move(p));
    }
    return out;
  }

  int ankle(int side) const { return binding_.lower[4 * side + 2]; }
  int toe(int side) const { return binding_.lower[4 * side + 3]; }

  motion::Motion clip_;
  motion::ProfileBinding binding_;
  std::vector<Quaterniond> rest_rotations_;
  std::vector<Vector3d> rest_translations_;
  double leg_ = 0;
};

TEST_F(FootLockTest, HoldsPlantedFeetWhileTheBodySways) {
  // A 4 cm sideways and 2 cm forward sway at 1 Hz, well inside the release
  // radius: the feet slide with it unless they are held.
  const auto sway = [](int f) {
    const double a = 2.0 * std::numbers::pi * f / kFps;
    return Vector3d(4.0 * std::sin(a), 0.0, 2.0 * std::sin(2.0 * a));
  };
  const auto raw = Run(90, sway, false);
  const auto held = Run(90, sway, true);
  double raw_slide = 0, held_slide = 0;
  for (int f = 0; f < 90; ++f) {
    for (int side = 0; side < 2; ++side) {
      for (int j : {ankle(side), toe(side)}) {
        const size_t k = static_cast<size_t>(j);
        raw_slide = std::max(raw_slide, (raw[f][k] - raw[0][k]).norm());
        held_slide = std::max(held_slide, (held[f][k] - held[0][k]).norm());
      }
    }
  }
  EXPECT_GT(raw_slide, 3.0);  // the premise: without the lock they slide
  EXPECT_LT(held_slide, 0.01) << "cm";
  // The legs keep their lengths (IK moves rotations only) and the knees
  // stay in front of the hip-ankle line as decoded.
  for (int f = 0; f < 90; ++f) {
    for (int side = 0; side < 2; ++side) {
      const Vector3d hip = held[f][binding_.lower[4 * side]];
      const Vector3d knee = held[f][binding_.lower[4 * side + 1]];
      const Vector3d ank = held[f][ankle(side)];
      EXPECT_NEAR((knee - hip).norm() + (ank - knee).norm(), leg_, 1e-6);
    }
  }
}

TEST_F(FootLockTest, ABodyThatMovesOnMakesTheFeetStepNotSlide) {
  // The Hips walk forward 1 m in 2 s: past the release radius the feet
  // cannot stay; they step, lifted, and land again.
  const auto walk = [](int f) { return Vector3d(0.0, 0.0, 50.0 * f / kFps); };
  const auto held = Run(60, walk, true);
  for (int side = 0; side < 2; ++side) {
    const size_t k = static_cast<size_t>(ankle(side));
    double floor = held[0][k].y(), highest = floor, fastest = 0;
    int still = 0;
    for (int f = 1; f < 60; ++f) {
      const Vector3d step = held[f][k] - held[f - 1][k];
      fastest = std::max(fastest, std::hypot(step.x(), step.z()) * kFps);
      highest = std::max(highest, held[f][k].y());
      if (std::hypot(step.x(), step.z()) < 1e-6) ++still;
    }
    EXPECT_GT(held[59][k].z() - held[0][k].z(), 50.0) << "the foot followed";
    EXPECT_GT(highest - floor, 0.5 * kStepLift * leg_) << "it was lifted";
    EXPECT_GT(still, 20) << "it was held between steps";
    // The body walks (50 cm/s is above kWalkSpeed): no faster than a
    // walking swing's speed limit plus the body's own motion (smoothstep
    // peaks at 1.5 times its mean).
    ASSERT_GT(50.0, kWalkSpeed * leg_) << "the premise: the body walks";
    EXPECT_LT(fastest, 1.5 * (kSwingSpeed * leg_ + 50.0) + 1.0);
  }
}

// A walk as a game engine places the feet: each step lands ahead of where
// the foot stands under the body, so that the body then passes over it
// (a lock that puts the foot back under the body makes the walk a
// shuffle), and the walking legs straighten without a knee snapping.
TEST_F(FootLockTest, WalkingFeetLandAheadOfTheBody) {
  const double speed = 1.0 * leg_;  // per second, twice kWalkSpeed
  const auto walk = [speed](int f) {
    return Vector3d(0.0, 0.0, speed * f / kFps);
  };
  constexpr int kFrames = 120;
  std::vector<Vector3d> hips;
  const auto raw = Run(kFrames, walk, false);
  const auto held = Run(kFrames, walk, true, &hips);
  const size_t h = static_cast<size_t>(binding_.hips);
  int landings = 0;
  for (int side = 0; side < 2; ++side) {
    const size_t k = static_cast<size_t>(ankle(side));
    // Where the foot stands under the body: its place in the pose as given.
    const double under = raw[0][k].z() - raw[0][h].z();
    for (int f = 2; f < kFrames; ++f) {
      const Vector3d before = held[f - 1][k] - held[f - 2][k];
      const Vector3d now = held[f][k] - held[f - 1][k];
      const bool moved = std::hypot(before.x(), before.z()) > 1e-6;
      const bool still = std::hypot(now.x(), now.z()) < 1e-6;
      if (!moved || !still || f < kFps / 2) continue;
      ++landings;
      const double ahead = held[f][k].z() - held[f][h].z() - under;
      EXPECT_GT(ahead, 0.5 * kPlantLead * kReleaseRadius * leg_)
          << "side " << side << " frame " << f;
    }
  }
  EXPECT_GE(landings, 4) << "the feet stepped";
  // The knees: no turn of more than 20 degrees from one frame to the next
  // (at 30 fps), though the straight standing legs are stretched at
  // every plant.
  for (int f = 1; f < kFrames; ++f) {
    for (int side = 0; side < 2; ++side) {
      const size_t hip = static_cast<size_t>(binding_.lower[4 * side]);
      const size_t knee = static_cast<size_t>(binding_.lower[4 * side + 1]);
      const size_t ank = static_cast<size_t>(ankle(side));
      const auto bend = [&](int g) {
        const Vector3d a = held[g][knee] - held[g][hip];
        const Vector3d b = held[g][ank] - held[g][knee];
        return std::acos(
                   std::clamp(a.dot(b) / (a.norm() * b.norm()), -1.0, 1.0)) *
               180.0 / std::numbers::pi;
      };
      EXPECT_LT(std::abs(bend(f) - bend(f - 1)), 20.0)
          << "side " << side << " frame " << f;
    }
  }
}

TEST_F(FootLockTest, LowersTheHipsOnlyWhenALegCannotReach) {
  // The standing legs are straight: the Hips moving 0.2 leg lengths forward
  // (inside the release radius) take the held feet out of reach, so the
  // Hips come down until the legs reach them, and never go up.
  const double ahead = 0.2 * leg_;
  const auto lean = [ahead](int f) {
    return Vector3d(0.0, 0.0, ahead * std::min(1.0, f / kFps));
  };
  std::vector<Vector3d> hips;
  const auto held = Run(45, lean, true, &hips);
  const double rest = rest_translations_[binding_.hips].y();
  for (int side = 0; side < 2; ++side) {
    const size_t k = static_cast<size_t>(ankle(side));
    EXPECT_LT(std::hypot(held[44][k].x() - held[0][k].x(),
                         held[44][k].z() - held[0][k].z()),
              0.05);
  }
  // About leg (1 - cos(asin 0.2)) = 2 % of the leg.
  EXPECT_LT(hips[44].y(), rest - 0.01 * leg_) << "the Hips came down";
  EXPECT_GT(hips[44].y(), rest - 0.05 * leg_) << "no more than needed";
  for (const Vector3d& h : hips) EXPECT_LE(h.y(), rest + 1e-9);
}

TEST_F(FootLockTest, RaisedFeetAreNotHeld) {
  // The left knee bent about whichever of its axes lifts the ankle most:
  // that foot is free from the first frame on and moves with the body,
  // while the right one, on the floor, is held.
  const size_t knee = static_cast<size_t>(binding_.lower[1]);
  const size_t hips = static_cast<size_t>(binding_.hips);
  Quaterniond bend = Quaterniond::Identity();
  double lift = 0;
  for (const Vector3d axis :
       {Vector3d::UnitX(), Vector3d::UnitY(), Vector3d::UnitZ()}) {
    for (double angle : {-1.2, 1.2}) {
      std::vector<Quaterniond> q = rest_rotations_;
      const Quaterniond turn(Eigen::AngleAxisd(angle, axis));
      q[knee] = q[knee] * turn;
      const double y = motion::GlobalPosition(clip_.skeleton, q,
                                              rest_translations_, ankle(0))
                           .y();
      if (y > lift) lift = y, bend = turn;
    }
  }
  const double standing =
      motion::GlobalPosition(clip_.skeleton, rest_rotations_,
                             rest_translations_, ankle(0))
          .y();
  ASSERT_GT(lift - standing, 0.2 * leg_) << "the premise: the foot is up";
  FootLock foot_lock(clip_.skeleton, binding_, kFps);
  for (int f = 0; f < 20; ++f) {
    std::vector<Quaterniond> q = rest_rotations_;
    std::vector<Vector3d> t = rest_translations_;
    q[knee] = q[knee] * bend;
    t[hips] += Vector3d(0.0, 0.0, 0.5 * f);
    foot_lock.Apply(absl::MakeSpan(q), absl::MakeSpan(t));
    EXPECT_FALSE(foot_lock.held(0)) << "frame " << f;
    EXPECT_TRUE(foot_lock.held(1)) << "frame " << f;
  }
}

// The one grounded foot stepping while the other swings high: the body must
// not sink to the swinging foot (it did once, 31 cm through the floor on a
// walk); no foot joint goes below the floor, and the stepping foot rises.
TEST_F(FootLockTest, AStepNeverPullsTheBodyThroughTheFloor) {
  const size_t knee = static_cast<size_t>(binding_.lower[1]);
  const size_t hips = static_cast<size_t>(binding_.hips);
  Quaterniond bend = Quaterniond::Identity();
  double lift = -1e300;
  for (const Vector3d axis :
       {Vector3d::UnitX(), Vector3d::UnitY(), Vector3d::UnitZ()}) {
    for (double angle : {-1.2, 1.2}) {
      std::vector<Quaterniond> q = rest_rotations_;
      const Quaterniond turn(Eigen::AngleAxisd(angle, axis));
      q[knee] = q[knee] * turn;
      const double y = motion::GlobalPosition(clip_.skeleton, q,
                                              rest_translations_, ankle(0))
                           .y();
      if (y > lift) lift = y, bend = turn;
    }
  }
  FootLock foot_lock(clip_.skeleton, binding_, kFps);
  double highest_step = -1e300, start = 0;
  for (int f = 0; f < 60; ++f) {
    std::vector<Quaterniond> q = rest_rotations_;
    std::vector<Vector3d> t = rest_translations_;
    q[knee] = q[knee] * bend;
    t[hips] += Vector3d(0.0, 0.0, 50.0 * f / kFps);
    std::vector<Vector3d> before(q.size());
    motion::ForwardKinematics(clip_.skeleton, q, t, absl::MakeSpan(before));
    double floor = 1e300;
    for (int j : binding_.feet) floor = std::min(floor, before[j].y());
    foot_lock.Apply(absl::MakeSpan(q), absl::MakeSpan(t));
    std::vector<Vector3d> after(q.size());
    motion::ForwardKinematics(clip_.skeleton, q, t, absl::MakeSpan(after));
    for (int j : binding_.feet) {
      EXPECT_GE(after[j].y(), floor - 1e-6) << "frame " << f << " joint " << j;
    }
    if (f == 0) start = after[ankle(1)].y();
    highest_step = std::max(highest_step, after[ankle(1)].y());
  }
  EXPECT_GT(highest_step - start, 0.5 * kStepLift * leg_) << "it stepped";
}

}  // namespace
}  // namespace gestyle::stylize
