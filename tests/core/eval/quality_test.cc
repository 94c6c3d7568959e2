#include "gestyle/eval/quality.h"

#include <cmath>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/reference_skeleton.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::eval {
namespace {

using ::testing::DoubleNear;
using ::testing::HasSubstr;
using ::testing::Optional;

constexpr double kDeg = std::numbers::pi / 180.0;

motion::Motion Still(int frames, double fps = 60) {
  motion::Motion m;
  m.skeleton = motion::BandaiReferenceSkeleton();
  m.fps = fps;
  m.Resize(frames);
  return m;
}

// The left upper arm turns 2 degrees a frame about z, except `pops` steps
// of 40 degrees.
motion::Motion Turning(int frames, int pops) {
  motion::Motion m = Still(frames);
  const int arm = *m.skeleton.Find("UpperArm_L");
  double angle = 0;
  for (int f = 0; f < frames; ++f) {
    if (f > 0) angle += (f <= pops ? 40.0 : 2.0) * kDeg;
    m.rotation(f, arm) = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ());
  }
  return m;
}

TEST(NearestRankPercentileTest, TakesTheCeilRankSmallest) {
  const std::vector<double> v = {5, 1, 4, 2, 3};
  EXPECT_THAT(NearestRankPercentile(v, 0.2), Optional(1.0));
  EXPECT_THAT(NearestRankPercentile(v, 0.5), Optional(3.0));
  EXPECT_THAT(NearestRankPercentile(v, 0.99), Optional(5.0));
  EXPECT_THAT(NearestRankPercentile(v, 1.0), Optional(5.0));
  EXPECT_EQ(NearestRankPercentile({}, 0.5), std::nullopt);
  EXPECT_EQ(NearestRankPercentile(v, 0.0), std::nullopt);
}

TEST(MotionQualityTest, RotationStepIsTheP99OfTheLargestJointStep) {
  // 200 steps: p99 is the 198th smallest, so two pops stay above it and a
  // third reaches it.
  struct Case {
    int pops;
    double p99;
  };
  for (const Case& c : {Case{0, 2.0}, Case{2, 2.0}, Case{3, 40.0}}) {
    SCOPED_TRACE(c.pops);
    absl::StatusOr<MotionQuality> q = MeasureQuality(Turning(201, c.pops));
    ASSERT_TRUE(q.ok()) << q.status();
    EXPECT_EQ(q->frames, 201);
    EXPECT_THAT(q->rotation_step_p99_deg, Optional(DoubleNear(c.p99, 1e-6)));
  }
  absl::StatusOr<MotionQuality> still = MeasureQuality(Still(10));
  ASSERT_TRUE(still.ok());
  EXPECT_THAT(still->rotation_step_p99_deg, Optional(DoubleNear(0, 1e-9)));
  absl::StatusOr<MotionQuality> one = MeasureQuality(Still(1));
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->rotation_step_p99_deg, std::nullopt);
}

TEST(MotionQualityTest, RotationStepIsPerMetricFrame) {
  // The same turn at 30 fps moves 4 degrees a frame, 2 per 60-fps frame.
  motion::Motion m = Still(101, 30);
  const int arm = *m.skeleton.Find("UpperArm_L");
  for (int f = 0; f < m.num_frames; ++f) {
    m.rotation(f, arm) =
        Eigen::AngleAxisd(4.0 * kDeg * f, Eigen::Vector3d::UnitZ());
  }
  absl::StatusOr<MotionQuality> q = MeasureQuality(m);
  ASSERT_TRUE(q.ok()) << q.status();
  EXPECT_THAT(q->rotation_step_p99_deg, Optional(DoubleNear(2.0, 1e-6)));
}

// `joint` slides 1 cm a frame along x; from frame `lift_from` on it is
// also 10 cm higher.
motion::Motion Sliding(const char* joint, int lift_from = 1 << 30) {
  motion::Motion m = Still(201);
  const int j = *m.skeleton.Find(joint);
  for (int f = 0; f < m.num_frames; ++f) {
    m.translation(f, j) += Eigen::Vector3d(f, f >= lift_from ? 10 : 0, 0);
  }
  return m;
}

TEST(MotionQualityTest, FootSkateIsTheHorizontalSpeedInContact) {
  // With identity rotations the Bandai legs lie sideways, the left one
  // 12.9 cm lower: Foot_L and Toes_L are on the floor, the right foot is
  // above the contact band. 200 steps x 2 joints in contact.
  {
    const motion::Motion still = Still(1);
    const std::vector<Eigen::Vector3d> p = motion::GlobalPositions(still);
    auto y = [&](const char* name) {
      return p[*still.skeleton.Find(name)].y();
    };
    ASSERT_NEAR(y("Foot_L"), y("Toes_L"), 1e-9);
    ASSERT_GT(y("Toes_R") - y("Toes_L"), 2 * kContactHeightCm);
  }
  struct Case {
    const char* what;
    motion::Motion clip;
    int contact_steps;
    double skate;
  };
  const Case cases[] = {
      {"still", Still(201), 400, 0},
      {"the body slides", Sliding("Hips"), 400, 60},
      {"the left leg slides", Sliding("UpperLeg_L"), 400, 60},
      // Only Toes_L of the two joints in contact moves.
      {"the left toes slide", Sliding("Toes_L"), 400, 30},
      // The right foot slides in the air.
      {"the right leg slides", Sliding("UpperLeg_R"), 400, 0},
      // Lifted at frame 100, the sliding foot is in contact over steps
      // 0..98 only.
      {"the left leg slides, then lifts", Sliding("UpperLeg_L", 100), 198, 60},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    absl::StatusOr<MotionQuality> q = MeasureQuality(c.clip);
    ASSERT_TRUE(q.ok()) << q.status();
    EXPECT_EQ(q->contact_steps, c.contact_steps);
    EXPECT_THAT(q->foot_skate_cm_per_s, Optional(DoubleNear(c.skate, 1e-6)));
  }
  absl::StatusOr<MotionQuality> one = MeasureQuality(Still(1));
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->foot_skate_cm_per_s, std::nullopt);
}

TEST(MotionQualityTest, RefusesBadInput) {
  motion::Motion no_frames = Still(0);
  EXPECT_THAT(std::string(MeasureQuality(no_frames).status().message()),
              HasSubstr("0 frames"));
  motion::Motion bad_fps = Still(10);
  bad_fps.fps = 0;
  EXPECT_THAT(std::string(MeasureQuality(bad_fps).status().message()),
              HasSubstr("frame rate"));
  motion::Motion short_arrays = Still(10);
  short_arrays.rotations.pop_back();
  EXPECT_EQ(MeasureQuality(short_arrays).status().code(),
            absl::StatusCode::kInvalidArgument);
  motion::Motion other;
  motion::Joint root;
  root.name = "Root";
  other.skeleton = motion::Skeleton({root});
  other.fps = 60;
  other.Resize(3);
  EXPECT_EQ(MeasureQuality(other).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace gestyle::eval
