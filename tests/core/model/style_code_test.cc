#include "gestyle/model/style_code.h"

#include <cmath>
#include <vector>

#include "Eigen/Core"
#include "gestyle/model/model.h"
#include "gtest/gtest.h"

namespace gestyle::model {
namespace {

constexpr int kChannels = motion::kUpperChannels;

// A clip whose channel c is offset[c] + amplitude sin(t / 10 + c).
Eigen::MatrixXf Wave(float offset, float amplitude, int frames) {
  Eigen::MatrixXf m(kChannels, frames);
  for (int t = 0; t < frames; ++t) {
    for (int c = 0; c < kChannels; ++c) {
      m(c, t) = offset + amplitude * std::sin(0.1f * t + c);
    }
  }
  return m;
}

TEST(StyleCodeTest, StatisticsPoolFramesAndSpeedsWithinClips) {
  const Eigen::MatrixXf a = Eigen::MatrixXf::Constant(kChannels, 10, 1.f);
  const Eigen::MatrixXf b = Eigen::MatrixXf::Constant(kChannels, 30, 3.f);
  const std::vector<const Eigen::MatrixXf*> clips = {&a, &b};
  absl::StatusOr<UpperStatistics> s = PoolUpperStatistics(clips, 60);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->frames, 40);
  EXPECT_EQ(s->transitions, 38);  // not the jump from a's end to b's start
  EXPECT_FLOAT_EQ(s->mean[0], (10 * 1.f + 30 * 3.f) / 40);
  EXPECT_FLOAT_EQ(s->speed[0], 0.f);
}

TEST(StyleCodeTest, BadClipsAreRefused) {
  const Eigen::MatrixXf wrong = Eigen::MatrixXf::Zero(12, 10);
  Eigen::MatrixXf nan = Eigen::MatrixXf::Zero(kChannels, 10);
  nan(3, 4) = NAN;
  const Eigen::MatrixXf empty(kChannels, 0);
  for (const Eigen::MatrixXf* bad :
       std::vector<const Eigen::MatrixXf*>{&wrong, &nan, &empty}) {
    const std::vector<const Eigen::MatrixXf*> clips = {bad};
    EXPECT_FALSE(PoolUpperStatistics(clips, 60).ok());
  }
  const Eigen::MatrixXf ok = Wave(0, 1, 10);
  const std::vector<const Eigen::MatrixXf*> clips = {&ok};
  EXPECT_FALSE(PoolUpperStatistics(clips, 0).ok());
}

// The code moves the content's posture to the library's and scales its
// motion about its own slow track by the speed ratio; strength 0 returns the
// content bit for bit, whatever the decoder's frame.
TEST(StyleCodeTest, PostureAndGainFollowTheLibraryAndStrengthZeroIsTheContent) {
  const Eigen::MatrixXf neutral_clip = Wave(0.f, 0.1f, 600);
  const Eigen::MatrixXf style_clip = Wave(0.2f, 0.2f, 600);
  const std::vector<const Eigen::MatrixXf*> n = {&neutral_clip};
  const std::vector<const Eigen::MatrixXf*> st = {&style_clip};
  const UpperStatistics neutral = *PoolUpperStatistics(n, 60);
  const UpperStatistics style = *PoolUpperStatistics(st, 60);
  const StyleCode code(neutral.speed, style);
  for (int j = 0; j < motion::kUpperJoints; ++j) {
    EXPECT_NEAR(code.gain()[j], 2.f, 1e-3) << j;
  }
  EXPECT_NEAR(code.mean()[5], 0.2f, 1e-2);

  // The content: the neutral wave. At strength 1, with the decoder giving
  // back the content, the output's mean over its second half approaches
  // the library's posture and its swing doubles.
  const Eigen::MatrixXf content = Wave(0.f, 0.1f, 1200);
  StyleCode::State at_zero, at_one;
  Eigen::MatrixXf out(kChannels, content.cols());
  for (int t = 0; t < content.cols(); ++t) {
    const auto c = absl::MakeConstSpan(content.col(t).data(), kChannels);
    std::vector<float> decoded(kChannels, 0.5f);  // anything finite
    code.Apply(c, 0.f, at_zero, absl::MakeSpan(decoded));
    for (int k = 0; k < kChannels; ++k) ASSERT_EQ(decoded[k], c[k]);
    std::copy(c.begin(), c.end(), out.col(t).data());
    code.Apply(c, 1.f, at_one, absl::MakeSpan(out.col(t).data(), kChannels));
  }
  const Eigen::MatrixXf late = out.rightCols(600);
  const Eigen::MatrixXf late_content = content.rightCols(600);
  EXPECT_NEAR(late.row(5).mean(), 0.2f, 0.03f);
  const float swing = late.row(5).maxCoeff() - late.row(5).minCoeff();
  const float content_swing =
      late_content.row(5).maxCoeff() - late_content.row(5).minCoeff();
  EXPECT_GT(swing, 1.6f * content_swing);
}

TEST(StyleCodeTest, PostureIsClampedPerJoint) {
  const Eigen::MatrixXf neutral_clip = Wave(0.f, 0.1f, 100);
  const Eigen::MatrixXf style_clip = Wave(5.f, 0.1f, 100);
  const std::vector<const Eigen::MatrixXf*> n = {&neutral_clip};
  const std::vector<const Eigen::MatrixXf*> st = {&style_clip};
  const StyleCode code(PoolUpperStatistics(n, 60)->speed,
                       *PoolUpperStatistics(st, 60));
  // A still content at 0 with the decoder giving it back: the output is
  // the clamped posture alone.
  const std::vector<float> still(kChannels, 0.f);
  std::vector<float> out(kChannels, 0.f);
  StyleCode::State state;
  code.Apply(still, 1.f, state, absl::MakeSpan(out));
  for (int j = 0; j < motion::kUpperJoints; ++j) {
    const Eigen::Map<const Eigen::Vector3f> v(out.data() + 3 * j);
    EXPECT_NEAR(v.norm(), kMaxPostureRadians, 1e-5) << j;
  }
}

// The library's segments: one-second windows at half-window hops, a clip
// shorter than a window one segment of its own, thinned evenly to the cap.
TEST(StyleCodeTest, SegmentsAreTheLibrarysWindowsUpToTheCap) {
  const Eigen::MatrixXf shorter = Eigen::MatrixXf::Constant(kChannels, 20, 1.f);
  const Eigen::MatrixXf longer = Wave(0.f, 0.1f, 150);
  const std::vector<const Eigen::MatrixXf*> clips = {&shorter, &longer};
  const UpperStatistics s = *PoolUpperStatistics(clips, 60);
  // 20 frames: one; 150 frames: windows at 0, 30, 60, 90.
  ASSERT_EQ(s.segments.cols(), 5);
  EXPECT_FLOAT_EQ(s.segments(3, 0), 1.f);
  EXPECT_NEAR(s.segments(3, 2), longer.row(3).segment(30, 60).mean(), 1e-6);

  const Eigen::MatrixXf hour = Wave(0.f, 0.1f, 60 * (kMaxPostureSegments + 50));
  const std::vector<const Eigen::MatrixXf*> long_library = {&hour};
  EXPECT_EQ(PoolUpperStatistics(long_library, 60)->segments.cols(),
            kMaxPostureSegments);
}

// Each joint moves to the posture the library holds nearest the content's,
// not to the library's mean: a library with the arms now raised (+0.4) and
// now lowered (-0.4) takes a content held at -0.3 to -0.4, where the mean
// (0) would have moved it the other way.
TEST(StyleCodeTest, EachJointMovesToTheLibrarysNearestPosture) {
  const Eigen::MatrixXf raised = Eigen::MatrixXf::Constant(kChannels, 120, .4f);
  const Eigen::MatrixXf lowered =
      Eigen::MatrixXf::Constant(kChannels, 120, -.4f);
  const std::vector<const Eigen::MatrixXf*> library = {&raised, &lowered};
  const UpperStatistics style = *PoolUpperStatistics(library, 60);
  EXPECT_NEAR(style.mean[0], 0.f, 1e-6);
  const StyleCode code(Eigen::VectorXf::Ones(motion::kUpperJoints), style);
  const std::vector<float> held(kChannels, -.3f);
  StyleCode::State state;
  for (int t = 0; t < 3 * kPostureRefreshFrames; ++t) {
    std::vector<float> out = held;  // the decoder gives the content back
    code.Apply(held, 1.f, state, absl::MakeSpan(out));
    for (int c = 0; c < kChannels; ++c) {
      // posture -0.1 on each channel; the swap's residual and the motion
      // about the still track are zero.
      ASSERT_NEAR(out[c], -.4f, 1e-4) << "frame " << t << ", channel " << c;
    }
  }
}

// The neutral speeds travel in the model file and survive a round trip; a
// file without them has no style code; negative speeds are refused.
TEST(StyleCodeTest, NeutralSpeedsRoundTripThroughTheModelFile) {
  const Model base = Model::RandomInit(5);
  EXPECT_FALSE(base.neutral_speed().has_value());
  const Eigen::MatrixXf clip = Wave(0.1f, 0.3f, 200);
  const std::vector<const Eigen::MatrixXf*> clips = {&clip};
  const UpperStatistics neutral = *PoolUpperStatistics(clips, 60);
  absl::StatusOr<Model> with = base.WithNeutralSpeed(neutral.speed, "test");
  ASSERT_TRUE(with.ok()) << with.status();
  ASSERT_TRUE(with->neutral_speed().has_value());
  EXPECT_NE(with->id(), base.id());
  absl::StatusOr<Model> back =
      Model::FromTensorFile(with->ToTensorFile(), "again");
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_TRUE(back->neutral_speed().has_value());
  EXPECT_EQ(*back->neutral_speed(), neutral.speed);
  Eigen::VectorXf negative = neutral.speed;
  negative[2] = -1.f;
  absl::StatusOr<Model> refused = base.WithNeutralSpeed(negative, "bad");
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("style_code.neutral_speed"),
            std::string::npos);
  TensorFile wrong_shape = with->ToTensorFile();
  wrong_shape.tensors["style_code.neutral_speed"].shape = {12};
  EXPECT_FALSE(Model::FromTensorFile(wrong_shape, "shape").ok());
}

}  // namespace
}  // namespace gestyle::model
