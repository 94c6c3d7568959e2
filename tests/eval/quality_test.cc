#include "gestyle/eval/quality.h"

#include <algorithm>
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
  // 12.9 cm lower; each foot joint's contact band is its own (its 5th
  // percentile height + 3 cm), so a still joint is in contact on every
  // frame, wherever it is: 200 steps x 4 joints.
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
    double skate;  // the mean over the four joints of each one's mean
  };
  const Case cases[] = {
      {"still", Still(201), 800, 0},
      {"the body slides", Sliding("Hips"), 800, 60},
      {"the left leg slides", Sliding("UpperLeg_L"), 800, 30},
      // Only Toes_L of the four moves.
      {"the left toes slide", Sliding("Toes_L"), 800, 15},
      // Lifted 10 cm at frame 100 (of 201), the sliding foot is in its band
      // over steps 0..98 only; the right foot, still, over all 200.
      {"the left leg slides, then lifts", Sliding("UpperLeg_L", 100),
       2 * 99 + 2 * 200, 30},
      // Lifted at frame 10, the foot is up on 95 % of the frames: its 5th
      // percentile, and so its band, is the lifted height, and the lower
      // frames are below it: in contact throughout, sliding.
      {"the left leg lifts early and slides", Sliding("UpperLeg_L", 10), 800,
       30},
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

// The lowest foot joint's height in a clip, computed here from the
// forward kinematics, frame by frame.
double LowestFootHeight(const motion::Motion& m) {
  const std::vector<Eigen::Vector3d> p = motion::GlobalPositions(m);
  double lowest = 1e300;
  for (int f = 0; f < m.num_frames; ++f) {
    for (const char* name : {"Foot_L", "Toes_L", "Foot_R", "Toes_R"}) {
      lowest = std::min(
          lowest,
          p[static_cast<size_t>(f) * m.num_joints() + *m.skeleton.Find(name)]
              .y());
    }
  }
  return lowest;
}

TEST(MotionQualityTest, FootContactShareIsPerFootPerFrame) {
  // Still, each foot is in its own band on every frame (see
  // FootSkateIsTheHorizontalSpeedInContact).
  absl::StatusOr<MotionQuality> still = MeasureQuality(Still(200));
  ASSERT_TRUE(still.ok()) << still.status();
  EXPECT_DOUBLE_EQ(still->contact_share_left, 1.0);
  EXPECT_DOUBLE_EQ(still->contact_share_right, 1.0);
  EXPECT_NEAR(still->floor_cm, LowestFootHeight(Still(1)), 1e-9);
  // The left foot lifted 10 cm from frame 150 of 201 (Sliding lifts
  // UpperLeg_L): in contact on frames 0..149.
  absl::StatusOr<MotionQuality> lifted =
      MeasureQuality(Sliding("UpperLeg_L", 150));
  ASSERT_TRUE(lifted.ok()) << lifted.status();
  EXPECT_NEAR(lifted->contact_share_left, 150.0 / 201.0, 1e-12);
  EXPECT_DOUBLE_EQ(lifted->contact_share_right, 1.0);
  // The right foot lifted from frame 60: in contact on frames 0..59.
  absl::StatusOr<MotionQuality> right =
      MeasureQuality(Sliding("UpperLeg_R", 60));
  ASSERT_TRUE(right.ok()) << right.status();
  EXPECT_DOUBLE_EQ(right->contact_share_left, 1.0);
  EXPECT_NEAR(right->contact_share_right, 60.0 / 201.0, 1e-12);
}

TEST(CompareQualityTest, PenetrationIsTheWorstFramesDepthBelowTheContent) {
  const motion::Motion content = Still(120);
  // The result sinks its left leg 3 cm on frames 40..41 only, and 1 cm on
  // frame 80.
  motion::Motion result = Still(120);
  const int leg = *result.skeleton.Find("UpperLeg_L");
  result.translation(40, leg).y() -= 3.0;
  result.translation(41, leg).y() -= 3.0;
  result.translation(80, leg).y() -= 1.0;
  absl::StatusOr<MotionQuality> c = MeasureQuality(content);
  absl::StatusOr<MotionQuality> r = MeasureQuality(result);
  ASSERT_TRUE(c.ok() && r.ok());
  const double expected = LowestFootHeight(content) - LowestFootHeight(result);
  ASSERT_NEAR(expected, 3.0, 1e-9);
  EXPECT_NEAR(CompareQuality(*r, *c).penetration_cm, expected, 1e-9);
  // Above the content's floor is no penetration; the content is none of
  // its own.
  EXPECT_DOUBLE_EQ(CompareQuality(*c, *r).penetration_cm, 0.0);
  EXPECT_DOUBLE_EQ(CompareQuality(*c, *c).penetration_cm, 0.0);
}

TEST(CompareQualityTest, PopsAreTheRotationStepOverTheContents) {
  // 100 steps of 2 degrees; the result adds a 2-frame pop: the arm jumps
  // 30 degrees on frames 50 and 51 and back, steps of 30 + 2, 2 and 30 - 2.
  // Two steps of the 100 above 2 degrees put the p99 (the 99th smallest)
  // at the smaller of them, 28.
  const motion::Motion content = Turning(101, 0);
  motion::Motion result = content;
  const int arm = *result.skeleton.Find("UpperArm_L");
  for (int f : {50, 51}) {
    result.rotation(f, arm) =
        Eigen::AngleAxisd(30.0 * kDeg, Eigen::Vector3d::UnitZ()) *
        result.rotation(f, arm);
  }
  absl::StatusOr<MotionQuality> c = MeasureQuality(content);
  absl::StatusOr<MotionQuality> r = MeasureQuality(result);
  ASSERT_TRUE(c.ok() && r.ok());
  EXPECT_THAT(r->rotation_step_p99_deg, Optional(DoubleNear(28.0, 1e-6)));
  EXPECT_THAT(CompareQuality(*r, *c).rotation_step_ratio,
              Optional(DoubleNear(28.0 / 2.0, 1e-6)));
  EXPECT_THAT(CompareQuality(*c, *c).rotation_step_ratio,
              Optional(DoubleNear(1.0, 1e-12)));
  // No ratio to a content that never turns.
  absl::StatusOr<MotionQuality> still = MeasureQuality(Still(101));
  ASSERT_TRUE(still.ok());
  EXPECT_EQ(CompareQuality(*r, *still).rotation_step_ratio, std::nullopt);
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
