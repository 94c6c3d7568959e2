#include "gestyle/motion/resample.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "gestyle/motion/bvh.h"
#include "gestyle/motion/rotation.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::motion {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using ::testing::HasSubstr;

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = 180.0 / kPi;

Joint MakeJoint(const char* name, int parent, const Vector3d& offset) {
  Joint j;
  j.name = name;
  j.parent = parent;
  j.offset = offset;
  return j;
}

Skeleton TwoJoints() {
  return Skeleton({MakeJoint("root", -1, Vector3d::Zero()),
                   MakeJoint("arm", 0, Vector3d(10, 0, 0))});
}

// Joint 1 turns at a constant rate about a fixed axis (slerp is exact on
// such a path) and the root moves linearly: resampling at any rate must
// reproduce the analytic pose at the sample times.
const Vector3d kAxis = Vector3d(1, 2, 3).normalized();
constexpr double kRate = 2.5;  // rad/s
Quaterniond AnalyticRotation(double t) {
  return Quaterniond(Eigen::AngleAxisd(kRate * t, kAxis));
}
Vector3d AnalyticTranslation(double t) {
  return Vector3d(1.0 + 3.0 * t, -2.0 * t, 0.5);
}

Motion AnalyticMotion(int frames, double fps) {
  Motion m;
  m.skeleton = TwoJoints();
  m.fps = fps;
  m.Resize(frames);
  for (int f = 0; f < frames; ++f) {
    m.translation(f, 0) = AnalyticTranslation(f / fps);
    m.rotation(f, 1) = AnalyticRotation(f / fps);
  }
  return m;
}

double MaxAngleDeg(const Motion& a, const Motion& b) {
  double worst = 0.0;
  for (size_t i = 0; i < a.rotations.size(); ++i) {
    worst = std::max(worst, GeodesicAngle(a.rotations[i], b.rotations[i]));
  }
  return worst * kDeg;
}

double MaxTranslationDiff(const Motion& a, const Motion& b) {
  double worst = 0.0;
  for (size_t i = 0; i < a.translations.size(); ++i) {
    worst = std::max(worst, (a.translations[i] - b.translations[i]).norm());
  }
  return worst;
}

TEST(ResampledFrameCountTest, CoversTheInputDuration) {
  EXPECT_EQ(ResampledFrameCount(111, 30, 60), 221);
  EXPECT_EQ(ResampledFrameCount(221, 60, 30), 111);
  EXPECT_EQ(ResampledFrameCount(10, 30, 20), 7);  // 9 * 2/3 = 6 -> 7 frames
  EXPECT_EQ(ResampledFrameCount(11, 30, 20), 7);  // 10 * 2/3 = 6.67
  EXPECT_EQ(ResampledFrameCount(1, 30, 60), 1);
  EXPECT_EQ(ResampledFrameCount(0, 30, 60), 0);
  EXPECT_EQ(ResampledFrameCount(10, 0, 60), 0);
  EXPECT_EQ(ResampledFrameCount(10, 30, -1), 0);
  // A rate read from a rounded BVH frame time keeps every frame.
  EXPECT_EQ(ResampledFrameCount(111, 1.0 / 0.0333333, 60), 221);
  EXPECT_EQ(ResampledFrameCount(221, 60, 1.0 / 0.0333333), 111);
}

TEST(ResampleTest, RefusesBadRatesAndEmptyMotions) {
  const Motion good = AnalyticMotion(10, 30);
  for (double fps : {0.0, -30.0, std::numeric_limits<double>::infinity(),
                     std::numeric_limits<double>::quiet_NaN()}) {
    absl::StatusOr<Motion> r = Resample(good, fps);
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << fps;
    EXPECT_THAT(r.status().message(), HasSubstr("target fps"));
  }
  Motion bad_rate = good;
  bad_rate.fps = 0.0;
  EXPECT_THAT(Resample(bad_rate, 60).status().message(),
              HasSubstr("motion fps"));

  Motion empty;
  empty.skeleton = TwoJoints();
  empty.Resize(0);
  absl::StatusOr<Motion> r = Resample(empty, 60);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("empty"));

  Motion no_joints;
  no_joints.num_frames = 3;
  EXPECT_EQ(Resample(no_joints, 60).status().code(),
            absl::StatusCode::kInvalidArgument);

  Motion short_arrays = good;
  short_arrays.rotations.pop_back();
  r = Resample(short_arrays, 60);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("expected 10 frames"));

  // An absurd rate would need gigabytes: refused, not attempted.
  r = Resample(good, 1e12);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("limit"));
}

TEST(ResampleTest, ReproducesAConstantRatePathAtAnyRate) {
  const Motion m = AnalyticMotion(31, 30);  // 1 s
  for (double fps : {60.0, 45.0, 24.0, 100.0, 7.0}) {
    absl::StatusOr<Motion> r = Resample(m, fps);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->fps, fps);
    EXPECT_EQ(r->num_frames, ResampledFrameCount(31, 30, fps));
    EXPECT_LE((r->num_frames - 1) / fps, 1.0 + 1e-9);
    EXPECT_GT(r->num_frames / fps, 1.0 - 1e-9);
    for (int k = 0; k < r->num_frames; ++k) {
      const double t = k / fps;
      EXPECT_LT(GeodesicAngle(r->rotation(k, 1), AnalyticRotation(t)), 1e-12)
          << fps << " " << k;
      EXPECT_LT((r->translation(k, 0) - AnalyticTranslation(t)).norm(), 1e-12);
      EXPECT_LT((r->translation(k, 1) - Vector3d(10, 0, 0)).norm(), 1e-12);
      EXPECT_LT(GeodesicAngle(r->rotation(k, 0), Quaterniond::Identity()),
                1e-15);
    }
  }
}

TEST(ResampleTest, TakesTheShortPathWhateverTheQuaternionSigns) {
  Motion m;
  m.skeleton = TwoJoints();
  m.fps = 1.0;
  m.Resize(2);
  m.rotation(0, 1) = Quaterniond(Eigen::AngleAxisd(0.2, Vector3d::UnitY()));
  // -q of a 0.6 rad turn: 0.4 rad away from frame 0 the short way round.
  m.rotation(1, 1).coeffs() =
      -Quaterniond(Eigen::AngleAxisd(0.6, Vector3d::UnitY())).coeffs();
  absl::StatusOr<Motion> r = Resample(m, 2.0);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->num_frames, 3);
  EXPECT_LT(GeodesicAngle(r->rotation(1, 1), Quaterniond(Eigen::AngleAxisd(
                                                 0.4, Vector3d::UnitY()))),
            1e-12);
}

TEST(ResampleTest, TinyStepsStayAccurate) {
  // Frames 1e-9 rad apart: an acos-based slerp loses most digits here.
  Motion m;
  m.skeleton = TwoJoints();
  m.fps = 1.0;
  m.Resize(2);
  m.rotation(1, 1) = Quaterniond(Eigen::AngleAxisd(1e-9, Vector3d::UnitX()));
  absl::StatusOr<Motion> r = Resample(m, 4.0);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->num_frames, 5);
  for (int k = 0; k < 5; ++k) {
    const double angle =
        2.0 * std::atan2(r->rotation(k, 1).vec().norm(), r->rotation(k, 1).w());
    EXPECT_NEAR(angle, 0.25e-9 * k, 1e-22) << k;
  }
}

TEST(ResampleTest, UpAndDownReturnsTheOriginalFrames) {
  Motion m = AnalyticMotion(40, 30);
  // Make the path non-geodesic so that the round trip is not trivially exact.
  for (int f = 0; f < m.num_frames; ++f) {
    m.rotation(f, 0) = Quaterniond(Eigen::AngleAxisd(std::sin(0.7 * f), kAxis));
  }
  absl::StatusOr<Motion> up = Resample(m, 60);
  ASSERT_TRUE(up.ok()) << up.status();
  absl::StatusOr<Motion> down = Resample(*up, 30);
  ASSERT_TRUE(down.ok()) << down.status();
  ASSERT_EQ(down->num_frames, m.num_frames);
  EXPECT_LT(MaxAngleDeg(*down, m), 1e-10);
  EXPECT_LT(MaxTranslationDiff(*down, m), 1e-12);
}

// 30 -> 60 -> 30, as the stylizer does around the 60 fps model: every second
// 60 fps frame is an input frame, so the way back must land on the input.
// The clips are 30 fps; their Frame Time is printed as 0.0333333, which
// reads as 30.00003 fps, and at that rate the 60 fps frames drift off the
// input frames along the clip, so the test states the nominal rate.
void CheckRoundTrip(const std::string& path, double* worst_deg) {
  absl::StatusOr<Motion> m = ReadBvhFile(path);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_NEAR(m->fps, 30.0, 1e-3) << path;
  m->fps = 30.0;
  absl::StatusOr<Motion> up = Resample(*m, 60.0);
  ASSERT_TRUE(up.ok()) << up.status();
  ASSERT_EQ(up->num_frames, 2 * m->num_frames - 1) << path;
  absl::StatusOr<Motion> down = Resample(*up, 30.0);
  ASSERT_TRUE(down.ok()) << down.status();
  ASSERT_EQ(down->num_frames, m->num_frames) << path;
  const double deg = MaxAngleDeg(*down, *m);
  EXPECT_LT(deg, 1e-3) << path;
  EXPECT_LT(MaxTranslationDiff(*down, *m), 1e-6) << path;  // cm
  *worst_deg = std::max(*worst_deg, deg);
}

void Report(const char* what, size_t clips, double worst_deg) {
  ::testing::Test::RecordProperty("max_round_trip_deg",
                                  std::to_string(worst_deg));
  std::printf("30->60->30 over %zu %s clips: max error %.3g deg\n", clips, what,
              worst_deg);
}

TEST(ResampleTest, BundledClipsSurvive30To60To30) {
  double worst = 0.0;
  const std::vector<const char*> names = {"bye_normal_001", "bye_happy_001",
                                          "bye_old_001", "guide_normal_001",
                                          "guide_tired_001"};
  for (const char* name : names) {
    CheckRoundTrip(testing::BundledClip(name).string(), &worst);
  }
  Report("bundled", names.size(), worst);
}

TEST(ResampleTest, AllFullClipsSurvive30To60To30) {
  GESTYLE_REQUIRE_FULL_DATA();
  const auto clips = testing::FullDataClips();
  ASSERT_FALSE(clips.empty());
  double worst = 0.0;
  for (const auto& path : clips) CheckRoundTrip(path.string(), &worst);
  Report("full", clips.size(), worst);
}

// The streaming latency behind a two-way resampling, against the formula
// for rates whose samples fall on whole model frames or half frames.
TEST(ResampledLatencyTest, ConstantLagAtHalfAndDoubleTheModelRate) {
  for (int64_t lag : {0, 1, 5, 21}) {
    const auto constant = [lag](int64_t) { return lag; };
    // 30 fps input, 60 model: output n samples model frame 2n exactly and
    // needs model input 2n + lag, input frame ceil((2n + lag) / 2).
    EXPECT_EQ(ResampledLatency(constant, 8, 60, 30), (lag + 1) / 2) << lag;
    // 120 fps: output n samples model time n / 2, needs model frame
    // ceil(n / 2) + lag, input frame 2 (ceil(n / 2) + lag): n odd is worst.
    EXPECT_EQ(ResampledLatency(constant, 8, 60, 120), 2 * lag + 1) << lag;
  }
  // A periodic lag: the worst phase counts.
  const auto periodic = [](int64_t t) { return t % 8 == 2 ? int64_t{21} : 15; };
  EXPECT_EQ(ResampledLatency(periodic, 8, 60, 30), 11);
}

}  // namespace
}  // namespace gestyle::motion
