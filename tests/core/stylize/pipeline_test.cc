#include "gestyle/stylize/pipeline.h"

#include <cmath>
#include <initializer_list>
#include <limits>
#include <memory>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "gestyle/model/config.h"
#include "gestyle/model/model.h"
#include "gestyle/model/tokens.h"
#include "gestyle/model/transformer.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rotation.h"
#include "gestyle/stylize/style.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::stylize {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

motion::Motion LoadClip(const std::string& name) {
  absl::StatusOr<motion::Motion> m =
      motion::ReadBvhFile(gestyle::testing::BundledClip(name).string());
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? *std::move(m) : motion::Motion();
}

motion::Motion FirstFrames(const motion::Motion& m, int frames) {
  motion::Motion out = m;
  const size_t n = static_cast<size_t>(m.num_joints()) * frames;
  out.num_frames = frames;
  out.rotations.resize(n);
  out.translations.resize(n);
  return out;
}

// Hips yaw per frame as the representation defines it.
std::vector<double> HipsYaws(const motion::Motion& m,
                             const motion::ReferencePose& reference) {
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(m.skeleton);
  EXPECT_TRUE(binding.ok());
  motion::RepresentationEncoder encoder(m.skeleton, *binding, reference);
  std::vector<float> upper(motion::kUpperChannels),
      lower(motion::kLowerChannels);
  std::vector<double> yaws;
  for (int f = 0; f < m.num_frames; ++f) {
    yaws.push_back(encoder.EncodeFrame(motion::FrameRotations(m, f),
                                       absl::MakeSpan(upper),
                                       absl::MakeSpan(lower)));
  }
  return yaws;
}

std::vector<double> LowestFeet(const motion::Motion& m) {
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(m.skeleton);
  EXPECT_TRUE(binding.ok());
  const std::vector<Eigen::Vector3d> positions = motion::GlobalPositions(m);
  const size_t n = static_cast<size_t>(m.num_joints());
  std::vector<double> out;
  for (int f = 0; f < m.num_frames; ++f) {
    out.push_back(motion::LowestHeight(
        absl::MakeConstSpan(positions.data() + f * n, n), binding->feet));
  }
  return out;
}

// `upper` (channels x T) with kEdgePaddingFrames copies of its first column
// before it and of its last after it: what the pipeline feeds the model.
model::Mat EdgePadded(const model::Mat& upper) {
  constexpr int kPad = kEdgePaddingFrames;
  model::Mat padded(upper.rows(), upper.cols() + 2 * kPad);
  padded.leftCols(kPad).colwise() = upper.col(0);
  padded.middleCols(kPad, upper.cols()) = upper;
  padded.rightCols(kPad).colwise() = upper.col(upper.cols() - 1);
  return padded;
}

// The model's upper and lower channels for the content representation
// `upper` as the pipeline composes them from the model's parts: edge
// padding, encoder, tokens, `transfer` of the content tokens (alone, from
// position 0), each padding token a copy of the nearest content token's
// transfer, merge, decoders, padding cropped.
template <typename TransferFn>
std::pair<model::Mat, model::Mat> PaddedModelOutput(const model::Model& m,
                                                    const model::Mat& upper,
                                                    TransferFn transfer) {
  const int64_t frames = upper.cols();
  const model::Mat padded = EdgePadded(upper);
  const model::Mat latents = m.encoder().Forward(padded);
  const model::Mat tokens = model::Tokenize(latents);
  const int64_t first = FirstContentToken(m.geometry());
  const int64_t last = LastContentToken(frames);
  const model::Mat content_tokens = tokens.middleCols(first, last - first + 1);
  const model::Mat done = transfer(content_tokens);
  model::Mat all(model::kTokenDim, tokens.cols());
  for (Eigen::Index n = 0; n < tokens.cols(); ++n) {
    all.col(n) = done.col(EdgeTokenSource(n, last, m.geometry()) - first);
  }
  const model::Mat merged = model::Merge(all, latents.cols(), m.geometry());
  return {m.upper_decoder()
              .Decode(merged, padded.cols())
              .middleCols(kEdgePaddingFrames, frames),
          m.lower_decoder()
              .Decode(merged, padded.cols())
              .middleCols(kEdgePaddingFrames, frames)};
}

double WrappedDifference(double a, double b) {
  return std::remainder(a - b, 2 * M_PI);
}

class PipelineTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    model_ = new model::Model(model::Model::RandomInit(1));
    absl::StatusOr<std::shared_ptr<const Style>> style =
        BuildStyle(*model_, LoadClip("bye_happy_001"));
    ASSERT_TRUE(style.ok()) << style.status();
    style_ = new std::shared_ptr<const Style>(*std::move(style));
    content_ = new motion::Motion(LoadClip("bye_normal_001"));
  }
  static void TearDownTestSuite() {
    delete model_;
    delete style_;
    delete content_;
  }
  static const model::Model& model() { return *model_; }
  static const Style& style() { return **style_; }
  static const motion::Motion& content() { return *content_; }

  // The contract every stylized clip meets against its content.
  static void ExpectAnchoredToContent(const motion::Motion& out,
                                      const motion::Motion& in) {
    ASSERT_EQ(out.num_frames, in.num_frames);
    EXPECT_DOUBLE_EQ(out.fps, in.fps);
    ASSERT_TRUE(out.skeleton.SameStructure(in.skeleton, 0.0));
    ASSERT_EQ(out.rotations.size(), in.rotations.size());
    ASSERT_EQ(out.translations.size(), in.translations.size());
    for (size_t i = 0; i < out.rotations.size(); ++i) {
      ASSERT_TRUE(out.rotations[i].coeffs().allFinite()) << i;
      ASSERT_TRUE(out.translations[i].allFinite()) << i;
      EXPECT_NEAR(out.rotations[i].norm(), 1.0, 1e-9) << i;
    }
    const std::vector<double> yaw_out = HipsYaws(out, model().reference());
    const std::vector<double> yaw_in = HipsYaws(in, model().reference());
    const std::vector<double> feet_out = LowestFeet(out);
    const std::vector<double> feet_in = LowestFeet(in);
    const int hips = *in.skeleton.Find("Hips");
    for (int f = 0; f < in.num_frames; ++f) {
      EXPECT_NEAR(WrappedDifference(yaw_out[f], yaw_in[f]), 0.0, 1e-9)
          << "frame " << f;
      EXPECT_NEAR(feet_out[f], feet_in[f], 1e-6) << "frame " << f;
      for (int j = 0; j < in.num_joints(); ++j) {
        if (j == hips) continue;
        ASSERT_EQ(out.translation(f, j), in.translation(f, j))
            << "frame " << f << " joint " << j;
      }
      // The Hips keep the content's horizontal place in the world.
      const Eigen::Vector3d p_out =
          motion::GlobalPosition(out.skeleton, motion::FrameRotations(out, f),
                                 motion::FrameTranslations(out, f), hips);
      const Eigen::Vector3d p_in =
          motion::GlobalPosition(in.skeleton, motion::FrameRotations(in, f),
                                 motion::FrameTranslations(in, f), hips);
      EXPECT_NEAR(p_out.x(), p_in.x(), 1e-9);
      EXPECT_NEAR(p_out.z(), p_in.z(), 1e-9);
    }
  }

 private:
  static model::Model* model_;
  static std::shared_ptr<const Style>* style_;
  static motion::Motion* content_;
};
model::Model* PipelineTest::model_ = nullptr;
std::shared_ptr<const Style>* PipelineTest::style_ = nullptr;
motion::Motion* PipelineTest::content_ = nullptr;

class PipelineMethodTest
    : public PipelineTest,
      public ::testing::WithParamInterface<std::tuple<Method, int>> {};

TEST_P(PipelineMethodTest, StylizesABundledClip) {
  const auto [method, lookahead] = GetParam();
  absl::StatusOr<motion::Motion> out = StylizeOffline(
      model(), style(), content(),
      StylizeOptions{.method = method, .lookahead_tokens = lookahead});
  ASSERT_TRUE(out.ok()) << out.status();
  ExpectAnchoredToContent(*out, content());

  // The model changed the upper body.
  const int hand = *content().skeleton.Find("LowerArm_R");
  double largest = 0;
  for (int f = 0; f < content().num_frames; ++f) {
    largest =
        std::max(largest, motion::GeodesicAngle(out->rotation(f, hand),
                                                content().rotation(f, hand)));
  }
  EXPECT_GT(largest, 1e-2);

  // A valid BVH of the content's frame count and rate.
  const std::string text = motion::WriteBvh(*out);
  absl::StatusOr<motion::Motion> parsed = motion::ParseBvh(text, "<stylized>");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(parsed->num_frames, content().num_frames);
  EXPECT_NEAR(parsed->fps, content().fps, 1e-3);
  EXPECT_TRUE(parsed->skeleton.SameStructure(content().skeleton));
}

INSTANTIATE_TEST_SUITE_P(
    AllMethods, PipelineMethodTest,
    ::testing::Combine(::testing::Values(Method::kSoft, Method::kHard,
                                         Method::kAvatarNet, Method::kAdaIN),
                       ::testing::Values(0, 20)),
    [](const ::testing::TestParamInfo<std::tuple<Method, int>>& info) {
      return std::string(MethodName(std::get<0>(info.param))) + "_f" +
             std::to_string(std::get<1>(info.param));
    });

TEST_F(PipelineTest, MethodsAndLookaheadsGiveDifferentResults) {
  std::vector<motion::Motion> outs;
  for (Method m :
       {Method::kSoft, Method::kHard, Method::kAvatarNet, Method::kAdaIN}) {
    absl::StatusOr<motion::Motion> out =
        StylizeOffline(model(), style(), content(), {.method = m});
    ASSERT_TRUE(out.ok()) << out.status();
    outs.push_back(*std::move(out));
  }
  absl::StatusOr<motion::Motion> soft0 =
      StylizeOffline(model(), style(), content(),
                     {.method = Method::kSoft, .lookahead_tokens = 0});
  ASSERT_TRUE(soft0.ok());
  outs.push_back(*std::move(soft0));
  for (size_t a = 0; a < outs.size(); ++a) {
    for (size_t b = a + 1; b < outs.size(); ++b) {
      EXPECT_NE(outs[a].rotations, outs[b].rotations) << a << " vs " << b;
    }
  }
}

// Strength 0 is the content itself in the upper body (UpperBlend: not its
// auto-encoder reconstruction, whose error showed as a torso wobble), and
// the content's own latent decoded in the estimated legs, whatever the style
// and the method.
TEST_F(PipelineTest, StrengthZeroIsTheContentsUpperBody) {
  absl::StatusOr<motion::Motion> at60 =
      motion::Resample(content(), model::kModelFps);
  ASSERT_TRUE(at60.ok());
  absl::StatusOr<motion::ModelClip> clip =
      motion::EncodeClip(*at60, model().reference());
  ASSERT_TRUE(clip.ok());
  const auto [upper, lower] = PaddedModelOutput(
      model(), clip->upper, [](const model::Mat& tokens) { return tokens; });
  const motion::ProfileBinding binding =
      *motion::ProfileBinding::Bind(at60->skeleton);
  const motion::ReferencePose& ref = model().reference();
  for (Method method : {Method::kSoft, Method::kHard, Method::kAdaIN}) {
    SCOPED_TRACE(MethodName(method));
    absl::StatusOr<motion::Motion> out = StylizeOffline(model(), style(), *at60,
                                                        {.method = method,
                                                         .lookahead_tokens = 3,
                                                         .strength = 0.f,
                                                         .foot_lock = false});
    ASSERT_TRUE(out.ok()) << out.status();
    double worst_upper = 0, worst_lower = 0;
    for (int f = 0; f < at60->num_frames; ++f) {
      for (int i = 1; i < motion::kUpperJoints; ++i) {
        const int j = binding.upper[i];
        worst_upper = std::max(
            worst_upper,
            motion::GeodesicAngle(at60->rotation(f, j), out->rotation(f, j)));
      }
      for (int i = 0; i < motion::kLowerJoints; ++i) {
        const Eigen::Quaterniond q =
            ref.lower[i] * motion::RotationVectorToQuaternion(
                               lower.col(f).segment<3>(3 * i).cast<double>());
        worst_lower = std::max(
            worst_lower,
            motion::GeodesicAngle(q, out->rotation(f, binding.lower[i])));
      }
    }
    // The representation's round trip in float: ~1e-6 rad.
    EXPECT_LT(worst_upper, 1e-4);
    EXPECT_LT(worst_lower, 1e-6);
  }
  // Strength 1 is not the reconstruction: the blend really moves.
  absl::StatusOr<motion::Motion> full = StylizeOffline(
      model(), style(), *at60,
      {.method = Method::kSoft, .lookahead_tokens = 3, .strength = 1.f});
  ASSERT_TRUE(full.ok());
  const int j = binding.upper[5];
  double moved = 0;
  for (int f = 0; f < at60->num_frames; ++f) {
    const Eigen::Quaterniond q =
        ref.upper[5] * motion::RotationVectorToQuaternion(
                           upper.col(f).segment<3>(15).cast<double>());
    moved = std::max(moved, motion::GeodesicAngle(q, full->rotation(f, j)));
  }
  EXPECT_GT(moved, 1e-3);
}

// LowerBody::kContent: the content's own Hips (rotation and translation)
// and legs, bit for bit, at the model rate and through resampling; the body
// above the Hips is still stylized.
TEST_F(PipelineTest, LowerBodyContentKeepsTheContentsHipsAndLegs) {
  absl::StatusOr<motion::Motion> at60 =
      motion::Resample(content(), model::kModelFps);
  ASSERT_TRUE(at60.ok());
  const motion::ProfileBinding binding =
      *motion::ProfileBinding::Bind(content().skeleton);
  for (const motion::Motion* in :
       std::initializer_list<const motion::Motion*>{&content(), &*at60}) {
    SCOPED_TRACE(::testing::Message() << in->fps << " fps");
    absl::StatusOr<motion::Motion> out =
        StylizeOffline(model(), style(), *in,
                       {.method = Method::kSoft,
                        .lookahead_tokens = 4,
                        .strength = 1.f,
                        .lower_body = LowerBody::kContent});
    ASSERT_TRUE(out.ok()) << out.status();
    ASSERT_EQ(out->num_frames, in->num_frames);
    double moved = 0;
    for (int f = 0; f < in->num_frames; ++f) {
      ASSERT_EQ(out->translation(f, binding.hips),
                in->translation(f, binding.hips))
          << "frame " << f;
      ASSERT_EQ(out->rotation(f, binding.hips).coeffs(),
                in->rotation(f, binding.hips).coeffs())
          << "frame " << f;
      for (int j : binding.lower) {
        ASSERT_EQ(out->rotation(f, j).coeffs(), in->rotation(f, j).coeffs())
            << "frame " << f << " joint " << j;
      }
      for (int i = 1; i < motion::kUpperJoints; ++i) {
        moved = std::max(
            moved, motion::GeodesicAngle(out->rotation(f, binding.upper[i]),
                                         in->rotation(f, binding.upper[i])));
      }
    }
    EXPECT_GT(moved, 1e-3) << "the upper body is stylized";
  }
  EXPECT_EQ(ParseLowerBody("content").value(), LowerBody::kContent);
  EXPECT_EQ(LowerBodyName(LowerBody::kEstimated), "estimated");
  EXPECT_THAT(ParseLowerBody("legs").status().message(),
              HasSubstr("expected estimated or content"));
}

TEST_F(PipelineTest, StrengthOutsideZeroToOneIsRefused) {
  for (float bad : {-0.01f, 1.01f, std::numeric_limits<float>::quiet_NaN(),
                    std::numeric_limits<float>::infinity()}) {
    absl::StatusOr<motion::Motion> out =
        StylizeOffline(model(), style(), content(),
                       {.method = Method::kSoft, .strength = bad});
    ASSERT_FALSE(out.ok()) << bad;
    EXPECT_EQ(out.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(out.status().message(), HasSubstr("strength"));
  }
}

TEST_F(PipelineTest, AtTheModelRateMatchesModelTransfer) {
  // A 60 fps clip goes through without resampling, so the output's profile
  // joints are exactly the decoded representation of the model's parts
  // composed as the pipeline composes them (PaddedModelOutput); the foot
  // lock, which changes the legs after that, is off.
  absl::StatusOr<motion::Motion> at60 =
      motion::Resample(content(), model::kModelFps);
  ASSERT_TRUE(at60.ok());
  absl::StatusOr<motion::Motion> out = StylizeOffline(model(), style(), *at60,
                                                      {.method = Method::kSoft,
                                                       .lookahead_tokens = 6,
                                                       .strength = 1.f,
                                                       .foot_lock = false});
  ASSERT_TRUE(out.ok()) << out.status();
  ExpectAnchoredToContent(*out, *at60);

  absl::StatusOr<motion::ModelClip> clip =
      motion::EncodeClip(*at60, model().reference());
  ASSERT_TRUE(clip.ok());
  absl::Status transfer_status;
  const auto [expected_upper, expected_lower] =
      PaddedModelOutput(model(), clip->upper, [&](const model::Mat& tokens) {
        model::Mat out(model::kTokenDim, tokens.cols());
        transfer_status = SwapClipTokens(model().transformer(), *style().bank,
                                         Method::kSoft, tokens, 6, out);
        return out;
      });
  ASSERT_TRUE(transfer_status.ok()) << transfer_status;
  const motion::ProfileBinding binding =
      *motion::ProfileBinding::Bind(at60->skeleton);
  const motion::ReferencePose& ref = model().reference();
  for (int f = 0; f < at60->num_frames; ++f) {
    for (int i = 1; i < motion::kUpperJoints; ++i) {
      const Eigen::Vector3d r =
          expected_upper.col(f).segment<3>(3 * i).cast<double>();
      const Eigen::Quaterniond q =
          ref.upper[i] * motion::RotationVectorToQuaternion(r);
      EXPECT_LT(motion::GeodesicAngle(q, out->rotation(f, binding.upper[i])),
                1e-6)
          << "frame " << f << " upper joint " << i;
    }
    for (int i = 0; i < motion::kLowerJoints; ++i) {
      const Eigen::Vector3d r =
          expected_lower.col(f).segment<3>(3 * i).cast<double>();
      const Eigen::Quaterniond q =
          ref.lower[i] * motion::RotationVectorToQuaternion(r);
      EXPECT_LT(motion::GeodesicAngle(q, out->rotation(f, binding.lower[i])),
                1e-6)
          << "frame " << f << " lower joint " << i;
    }
  }
}

TEST_F(PipelineTest, KeepsTheFrameCountAtAnyInputRate) {
  // 24 fps -> 60 fps -> 24 fps would drop the last frame without care.
  for (double fps : {24.0, 25.0, 50.0, 120.0}) {
    absl::StatusOr<motion::Motion> in = motion::Resample(content(), fps);
    ASSERT_TRUE(in.ok());
    absl::StatusOr<motion::Motion> out =
        StylizeOffline(model(), style(), *in, {.method = Method::kAdaIN});
    ASSERT_TRUE(out.ok()) << fps << ": " << out.status();
    ExpectAnchoredToContent(*out, *in);
  }
}

TEST_F(PipelineTest, RefusesAContentSkeletonWithoutTheModelJoints) {
  // An upper arm named as a finger: no profile fits, and the automatic
  // mapping (motion/rig_automap.h) finds no left arm. (Renamed as an arm,
  // "LeftArm", it would be mapped.)
  std::vector<motion::Joint> joints = content().skeleton.joints();
  for (motion::Joint& j : joints) {
    if (j.name == "UpperArm_L") j.name = "Thumb_L";
  }
  motion::Motion renamed = content();
  renamed.skeleton = motion::Skeleton(std::move(joints));
  absl::StatusOr<motion::Motion> out =
      StylizeOffline(model(), style(), renamed, {});
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(out.status().message(),
              AllOf(HasSubstr("content clip"), HasSubstr("UpperArm_L")));
}

TEST_F(PipelineTest, RefusesFeetThatDoNotHangFromTheHips) {
  std::vector<motion::Joint> joints = content().skeleton.joints();
  const int root = *content().skeleton.Find("joint_Root");
  for (motion::Joint& j : joints) {
    if (j.name == "UpperLeg_R") j.parent = root;
  }
  motion::Motion moved = content();
  moved.skeleton = motion::Skeleton(std::move(joints));
  ASSERT_TRUE(moved.skeleton.Validate().ok());
  absl::StatusOr<motion::Motion> out =
      StylizeOffline(model(), style(), moved, {});
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(out.status().message(),
              AllOf(HasSubstr("UpperLeg_R"), HasSubstr("Hips")));
}

TEST_F(PipelineTest, ContentShorterThanOneTokenPassesThrough) {
  // 1, 5 and 15 frames at 30 fps (1, 9 and 29 at the model rate) and at 60
  // fps: fewer than model::kMinFrames for all but 15 at 30 fps, each padded
  // inside and given back with as many frames as it has.
  const absl::StatusOr<motion::Motion> at60 =
      motion::Resample(content(), model::kModelFps);
  ASSERT_TRUE(at60.ok()) << at60.status();
  for (const motion::Motion* clip : {&content(), &*at60}) {
    for (int frames : {1, 5, 15}) {
      SCOPED_TRACE(::testing::Message()
                   << frames << " frames at " << clip->fps << " fps");
      const motion::Motion in = FirstFrames(*clip, frames);
      absl::StatusOr<motion::Motion> out =
          StylizeOffline(model(), style(), in, {});
      ASSERT_TRUE(out.ok()) << out.status();
      EXPECT_EQ(out->num_frames, frames);
      EXPECT_EQ(out->fps, in.fps);
      ExpectAnchoredToContent(*out, in);
    }
  }
  // An empty clip is still refused.
  absl::StatusOr<motion::Motion> empty =
      StylizeOffline(model(), style(), FirstFrames(content(), 0), {});
  EXPECT_EQ(empty.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(PipelineTest, RefusesAStyleOfAnotherModel) {
  const model::Model other = model::Model::RandomInit(2);
  absl::StatusOr<std::shared_ptr<const Style>> foreign =
      BuildStyle(other, LoadClip("bye_old_001"));
  ASSERT_TRUE(foreign.ok());
  for (Method m : {Method::kSoft, Method::kAdaIN}) {
    absl::StatusOr<motion::Motion> out =
        StylizeOffline(model(), **foreign, content(), {.method = m});
    ASSERT_FALSE(out.ok());
    EXPECT_EQ(out.status().code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_THAT(out.status().message(),
                AllOf(HasSubstr(other.id()), HasSubstr(model().id())));
  }
}

TEST_F(PipelineTest, RefusesALookaheadOutOfRange) {
  for (int f : {-1, model::kMaxLookahead + 1}) {
    absl::StatusOr<motion::Motion> out =
        StylizeOffline(model(), style(), content(), {.lookahead_tokens = f});
    ASSERT_FALSE(out.ok());
    EXPECT_EQ(out.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(out.status().message(), HasSubstr("lookahead"));
  }
}

TEST_F(PipelineTest, RefusesNonFiniteContentNamingTheFrame) {
  motion::Motion bad = content();
  bad.rotation(17, 3).coeffs().setConstant(std::nan(""));
  absl::StatusOr<motion::Motion> out =
      StylizeOffline(model(), style(), bad, {});
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(out.status().message(), HasSubstr("frame 17"));
}

}  // namespace
}  // namespace gestyle::stylize
