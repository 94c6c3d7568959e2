#include "gestyle/wire/poses.h"

#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::wire {
namespace {

using ::testing::ElementsAre;
using ::testing::FloatEq;
using ::testing::Pointwise;

// Distinct unit rotations, one per joint.
std::vector<Eigen::Quaterniond> Rotations(int joints, double phase) {
  std::vector<Eigen::Quaterniond> out;
  for (int j = 0; j < joints; ++j) {
    out.push_back(Eigen::Quaterniond(1 + j, 0.25 * j + phase, -0.5, 0.125 * j)
                      .normalized());
  }
  return out;
}

// Equal to float precision: the wire carries floats.
void ExpectSameRotations(const std::vector<Eigen::Quaterniond>& a,
                         const std::vector<Eigen::Quaterniond>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t j = 0; j < a.size(); ++j) {
    EXPECT_TRUE(a[j].coeffs().isApprox(b[j].coeffs(), 1e-6)) << "joint " << j;
  }
}

TEST(PackRotationsTest, WritesWxyzOfEachWireJointsSkeletonJoint) {
  const std::vector<Eigen::Quaterniond> rotations = {
      Eigen::Quaterniond(0.5, 0.1, 0.2, 0.3),
      Eigen::Quaterniond(0.6, 0.4, 0.5, 0.7)};
  const std::vector<int> wire_to_joint = {1, 0};
  std::vector<float> out(8);
  PackRotations(rotations, wire_to_joint, absl::MakeSpan(out));
  EXPECT_THAT(
      out, Pointwise(FloatEq(), std::vector<float>{0.6f, 0.4f, 0.5f, 0.7f,  //
                                                   0.5f, 0.1f, 0.2f, 0.3f}));
}

TEST(PackRotationsTest, UnpackRotationsRoundTripsThroughAPermutation) {
  const std::vector<Eigen::Quaterniond> rotations = Rotations(4, 0.1);
  const std::vector<int> wire_to_joint = {2, 0, 3, 1};
  std::vector<float> packed(kRotationFloats * wire_to_joint.size());
  PackRotations(rotations, wire_to_joint, absl::MakeSpan(packed));
  std::vector<Eigen::Quaterniond> back(4, Eigen::Quaterniond::Identity());
  UnpackRotations(packed, wire_to_joint, absl::MakeSpan(back));
  ExpectSameRotations(back, rotations);
}

TEST(UnpackRotationsTest, KeepsTheValuesAsSent) {
  const std::vector<float> in = {2, 0, 0, 0};  // not a unit quaternion
  std::vector<Eigen::Quaterniond> out(2, Eigen::Quaterniond::Identity());
  UnpackRotations(in, std::vector<int>{1}, absl::MakeSpan(out));
  EXPECT_EQ(out[1].w(), 2);
  EXPECT_TRUE(out[0].coeffs().isApprox(
      Eigen::Quaterniond::Identity().coeffs()));  // not in the map: untouched
}

TEST(PackTranslationTest, RoundTripsXyz) {
  std::vector<float> out(kTranslationFloats);
  PackTranslation(Eigen::Vector3d(1.5, -2.25, 3), absl::MakeSpan(out));
  EXPECT_THAT(out, ElementsAre(1.5f, -2.25f, 3.0f));
  EXPECT_EQ(UnpackTranslation(out), Eigen::Vector3d(1.5, -2.25, 3));
}

TEST(AppendFrameTest, ReadFrameRoundTripsEveryFrame) {
  const std::vector<int> wire_to_joint = {2, 0, 1};
  const std::vector<std::vector<Eigen::Quaterniond>> frames = {
      Rotations(3, 0.0), Rotations(3, 0.3)};
  const std::vector<Eigen::Vector3d> hips = {Eigen::Vector3d(1, 2, 3),
                                             Eigen::Vector3d(-4, 5.5, 0.25)};
  v1::PoseBlock block;
  block.set_first_frame(7);
  for (size_t f = 0; f < frames.size(); ++f) {
    AppendFrame(frames[f], hips[f], wire_to_joint, &block);
  }
  EXPECT_EQ(block.first_frame(), 7u);
  EXPECT_EQ(block.frame_count(), 2u);
  ASSERT_TRUE(CheckPoseBlockSizes(block, 3, "frames").ok());
  // Wire joint 0 of frame 1 is skeleton joint 2, w first.
  EXPECT_FLOAT_EQ(block.rotations(12), static_cast<float>(frames[1][2].w()));
  EXPECT_FLOAT_EQ(block.rotations(13), static_cast<float>(frames[1][2].x()));
  for (size_t f = 0; f < frames.size(); ++f) {
    SCOPED_TRACE(f);
    std::vector<Eigen::Quaterniond> rotations(3);
    const Eigen::Vector3d t =
        ReadFrame(block, static_cast<int64_t>(f), wire_to_joint,
                  absl::MakeSpan(rotations));
    ExpectSameRotations(rotations, frames[f]);
    EXPECT_TRUE(t.isApprox(hips[f], 1e-6));
  }
}

// After ReserveFrames, appending that many frames (and their time codes)
// moves no field: nothing regrows.
TEST(ReserveFramesTest, AppendingTheReservedFramesReallocatesNothing) {
  const std::vector<int> wire_to_joint = {2, 0, 1};
  v1::PoseBlock block;
  AppendFrame(Rotations(3, 0.0), Eigen::Vector3d(1, 2, 3), wire_to_joint,
              &block);
  block.add_time_codes(0.0);
  ReserveFrames(5, 3, &block);
  const float* rotations = block.rotations().data();
  const float* hips = block.hips_translations().data();
  const double* time_codes = block.time_codes().data();
  for (int f = 1; f <= 5; ++f) {
    AppendFrame(Rotations(3, 0.1 * f), Eigen::Vector3d(f, 0, 0), wire_to_joint,
                &block);
    block.add_time_codes(f / 60.0);
  }
  EXPECT_EQ(block.frame_count(), 6u);
  EXPECT_EQ(block.rotations().data(), rotations);
  EXPECT_EQ(block.hips_translations().data(), hips);
  EXPECT_EQ(block.time_codes().data(), time_codes);
}

TEST(PackRotationsTest, XyzwPutsWLast) {
  const std::vector<Eigen::Quaterniond> rotations = {
      Eigen::Quaterniond(0.5, 0.1, 0.2, 0.3),
      Eigen::Quaterniond(0.6, 0.4, 0.5, 0.7)};
  std::vector<float> out(8);
  PackRotations(rotations, std::vector<int>{1, 0}, absl::MakeSpan(out),
                v1::QUATERNION_ORDER_XYZW);
  EXPECT_THAT(
      out, Pointwise(FloatEq(), std::vector<float>{0.4f, 0.5f, 0.7f, 0.6f,  //
                                                   0.1f, 0.2f, 0.3f, 0.5f}));
  // Read back in the other order, the floats mean another rotation.
  std::vector<Eigen::Quaterniond> misread(2);
  UnpackRotations(out, std::vector<int>{1, 0}, absl::MakeSpan(misread),
                  v1::QUATERNION_ORDER_WXYZ);
  EXPECT_FLOAT_EQ(static_cast<float>(misread[1].w()), 0.4f);
}

TEST(AppendFrameTest, XyzwRoundTripsAndReordersTheWxyzBlock) {
  const std::vector<int> wire_to_joint = {2, 0, 1};
  const std::vector<std::vector<Eigen::Quaterniond>> frames = {
      Rotations(3, 0.0), Rotations(3, 0.3)};
  const std::vector<Eigen::Vector3d> hips = {Eigen::Vector3d(1, 2, 3),
                                             Eigen::Vector3d(-4, 5.5, 0.25)};
  v1::PoseBlock wxyz;
  v1::PoseBlock xyzw;
  for (size_t f = 0; f < frames.size(); ++f) {
    AppendFrame(frames[f], hips[f], wire_to_joint, &wxyz);
    AppendFrame(frames[f], hips[f], wire_to_joint, &xyzw,
                v1::QUATERNION_ORDER_XYZW);
  }
  ASSERT_EQ(xyzw.rotations_size(), wxyz.rotations_size());
  // The same floats, each group of four rotated left by one.
  for (int i = 0; i < wxyz.rotations_size(); i += 4) {
    EXPECT_EQ(xyzw.rotations(i + 3), wxyz.rotations(i)) << i;
    for (int a = 0; a < 3; ++a) {
      EXPECT_EQ(xyzw.rotations(i + a), wxyz.rotations(i + 1 + a)) << i;
    }
  }
  EXPECT_THAT(xyzw.hips_translations(),
              Pointwise(FloatEq(), wxyz.hips_translations()));
  for (size_t f = 0; f < frames.size(); ++f) {
    SCOPED_TRACE(f);
    std::vector<Eigen::Quaterniond> rotations(3);
    const Eigen::Vector3d t =
        ReadFrame(xyzw, static_cast<int64_t>(f), wire_to_joint,
                  absl::MakeSpan(rotations), v1::QUATERNION_ORDER_XYZW);
    ExpectSameRotations(rotations, frames[f]);
    EXPECT_TRUE(t.isApprox(hips[f], 1e-6));
  }
}

TEST(CheckPoseBlockSizesTest, AcceptsMatchingSizesAndTheEmptyBlock) {
  v1::PoseBlock block;
  EXPECT_TRUE(CheckPoseBlockSizes(block, 3, "poses").ok());
  block.set_frame_count(2);
  block.mutable_rotations()->Resize(2 * 3 * 4, 0.0f);
  block.mutable_hips_translations()->Resize(2 * 3, 0.0f);
  EXPECT_TRUE(CheckPoseBlockSizes(block, 3, "poses").ok());
}

TEST(CheckPoseBlockSizesTest, RefusesEachMisSizedArrayNamingIt) {
  v1::PoseBlock good;
  good.set_frame_count(2);
  good.mutable_rotations()->Resize(24, 0.0f);
  good.mutable_hips_translations()->Resize(6, 0.0f);
  const struct {
    const char* name;
    void (*mutate)(v1::PoseBlock*);
    const char* message;
  } cases[] = {
      {"rotation short",
       [](v1::PoseBlock* b) { b->mutable_rotations()->RemoveLast(); },
       "poses.rotations: 23 floats for 2 frames of 3 joints, expected 24"},
      {"rotation extra", [](v1::PoseBlock* b) { b->add_rotations(0); },
       "poses.rotations: 25 floats for 2 frames of 3 joints, expected 24"},
      {"translation extra",
       [](v1::PoseBlock* b) { b->add_hips_translations(0); },
       "poses.hips_translations: 7 floats for 2 frames, expected 6"},
      {"translation short",
       [](v1::PoseBlock* b) { b->mutable_hips_translations()->RemoveLast(); },
       "poses.hips_translations: 5 floats for 2 frames, expected 6"},
      {"frame count", [](v1::PoseBlock* b) { b->set_frame_count(3); },
       "poses.rotations: 24 floats for 3 frames of 3 joints, expected 36"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    v1::PoseBlock block = good;
    c.mutate(&block);
    const absl::Status s = CheckPoseBlockSizes(block, 3, "poses");
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(s.message(), c.message);
  }
}

}  // namespace
}  // namespace gestyle::wire
