#include "gestyle/eval/metrics.h"

#include <cmath>
#include <functional>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "gestyle/motion/bvh.h"
#include "gestyle/motion/reference_skeleton.h"
#include "gestyle/motion/resample.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::eval {
namespace {

using ::testing::DoubleNear;
using ::testing::Each;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Optional;
using ::testing::Pointwise;
using ::testing::SizeIs;
using ::testing::StartsWith;

// A clip of the Bandai skeleton at 60 fps with identity rotations: every
// joint sits at the sum of its chain's offsets, so moving a joint's local
// translation (in cm) moves it and its descendants by exactly that.
motion::Motion Still(int frames) {
  motion::Motion m;
  m.skeleton = motion::BandaiReferenceSkeleton();
  m.fps = 60;
  m.Resize(frames);
  return m;
}

void Move(motion::Motion& m, const char* joint,
          const std::function<Eigen::Vector3d(int)>& cm) {
  const int j = *m.skeleton.Find(joint);
  for (int f = 0; f < m.num_frames; ++f) m.translation(f, j) += cm(f);
}

// The left arm sweeps along x at 1 cm per frame.
motion::Motion Sweep(int frames) {
  motion::Motion m = Still(frames);
  Move(m, "Shoulder_L", [](int f) { return Eigen::Vector3d(f, 0, 0); });
  return m;
}

// Sweep with the left arm (and so the left hand) 10 cm higher.
motion::Motion RaisedSweep(int frames) {
  motion::Motion m = Sweep(frames);
  Move(m, "Shoulder_L", [](int) { return Eigen::Vector3d(0, 10, 0); });
  return m;
}

Metrics Score(const motion::Motion& content, const motion::Motion& style,
              const motion::Motion& result, MetricOptions options = {}) {
  absl::StatusOr<Metrics> m = ComputeMetrics(content, style, result, options);
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? *m : Metrics{};
}

MetricOptions Options(Definition definition,
                      std::optional<int> trim = std::nullopt) {
  MetricOptions options;
  options.definition = definition;
  options.trim = trim;
  return options;
}

MetricOptions PaperText() { return Options(Definition::kPaperText); }

TEST(SummarizeTest, MeanWorstAndWorstQuarter) {
  const std::vector<double> errors = {3, 8, 1, 6, 2, 7, 4, 5};
  const Summary s = Summarize(errors);
  EXPECT_EQ(s.count, 8);
  EXPECT_THAT(s.mean, Optional(4.5));
  EXPECT_THAT(s.worst, Optional(8.0));
  EXPECT_THAT(s.w25, Optional(7.5));  // mean of the 2 largest: 8 and 7
}

TEST(SummarizeTest, WorstQuarterRoundsDown) {
  const std::vector<double> errors = {5, 1, 4, 2, 3, 0.5, 9};  // floor(7/4)=1
  const Summary s = Summarize(errors);
  EXPECT_THAT(s.w25, Optional(9.0));
  EXPECT_THAT(s.mean, Optional(DoubleNear(24.5 / 7, 1e-12)));
}

TEST(SummarizeTest, WorstQuarterIsUndefinedUnderFourErrors) {
  const std::vector<double> errors = {3, 1, 2};
  const Summary s = Summarize(errors);
  EXPECT_EQ(s.count, 3);
  EXPECT_THAT(s.mean, Optional(2.0));
  EXPECT_THAT(s.worst, Optional(3.0));
  EXPECT_EQ(s.w25, std::nullopt);
}

TEST(SummarizeTest, NoErrorsDefineNothing) {
  const Summary s = Summarize({});
  EXPECT_EQ(s.count, 0);
  EXPECT_EQ(s.mean, std::nullopt);
  EXPECT_EQ(s.worst, std::nullopt);
  EXPECT_EQ(s.w25, std::nullopt);
}

TEST(WindowStartsTest, StartsBelowTheLastFullWindowExclusive) {
  EXPECT_THAT(WindowStarts(0), ElementsAre());
  EXPECT_THAT(WindowStarts(128), ElementsAre());
  EXPECT_THAT(WindowStarts(129), ElementsAre(0));
  EXPECT_THAT(WindowStarts(192), ElementsAre(0));
  EXPECT_THAT(WindowStarts(193), ElementsAre(0, 64));
  EXPECT_THAT(WindowStarts(400), ElementsAre(0, 64, 128, 192, 256));
}

TEST(ReferenceMetricsTest, ContentErrorIsTheHandOffsetPerAlignedPair) {
  // The hands differ by 0.1 m in y in every frame and move 1 cm per frame in
  // x, so the diagonal is the only optimal alignment: frames 60..239 of
  // each, 180 pairs of 0.1.
  const Metrics m = Score(Sweep(300), Still(300), RaisedSweep(300));
  EXPECT_EQ(m.definition, Definition::kReference);
  EXPECT_EQ(m.trim, 60);
  EXPECT_EQ(m.content_frames, 180);
  EXPECT_THAT(m.content_errors, SizeIs(180));
  EXPECT_THAT(m.content_errors, Each(DoubleNear(0.1, 1e-12)));
  EXPECT_THAT(m.content.mean, Optional(DoubleNear(0.1, 1e-12)));
  EXPECT_THAT(m.content.worst, Optional(DoubleNear(0.1, 1e-12)));
  EXPECT_THAT(m.content.w25, Optional(DoubleNear(0.1, 1e-12)));
}

TEST(ReferenceMetricsTest, CutsContentAndResultToTheSameLength) {
  // Result 250 frames -> 130 after the trims; the content's frames 60..189.
  const Metrics m = Score(Sweep(300), Still(300), RaisedSweep(250));
  EXPECT_EQ(m.content_frames, 130);
  EXPECT_EQ(m.result_frames, 130);
  EXPECT_THAT(m.content_errors, SizeIs(130));
  EXPECT_THAT(m.content_errors, Each(DoubleNear(0.1, 1e-12)));
}

TEST(ReferenceMetricsTest, ALongerResultIsCutToTheContentLengthForContent) {
  // Content 221 frames (bye_normal's 111 at 30 fps), result 281: for the
  // content error the result is cut to 221 before the trims, so both sides
  // pair 101 frames (not 281 - 120 = 161); the style error reads all 161.
  struct Case {
    int content, result, scored;
  };
  for (const Case& c :
       {Case{221, 281, 101}, Case{221, 221, 101}, Case{300, 250, 130}}) {
    SCOPED_TRACE(c.result);
    const Metrics m =
        Score(Sweep(c.content), Still(400), RaisedSweep(c.result));
    EXPECT_EQ(m.content_frames, c.scored);
    EXPECT_EQ(m.result_frames, c.result - 120);
    EXPECT_EQ(m.result_clip_frames, c.result);
    EXPECT_THAT(m.content_errors, SizeIs(c.scored));
    EXPECT_THAT(m.content_errors, Each(DoubleNear(0.1, 1e-12)));
  }
}

TEST(ReferenceMetricsTest, StyleWindowsDoNotDependOnTheContentLength) {
  // A 400-frame result keeps 280 frames, 279 velocities: windows at 0, 64,
  // 128, whether its content has 400, 300 or 200 frames (issue 28 item 4:
  // cut to the content, a 300-frame content left it one window).
  const Metrics full = Score(Sweep(400), Still(400), RaisedSweep(400));
  EXPECT_EQ(full.result_windows, 3);
  for (int content : {300, 200}) {
    SCOPED_TRACE(content);
    const Metrics m = Score(Sweep(content), Still(400), RaisedSweep(400));
    EXPECT_EQ(m.result_windows, 3);
    EXPECT_EQ(m.style_errors, full.style_errors);
  }
  // paper-text has no cut.
  const Metrics paper =
      Score(Sweep(221), Still(400), RaisedSweep(281), PaperText());
  EXPECT_EQ(paper.result_frames, 281);
}

TEST(ContentErrorsTest, AreTheContentErrorsOfScoreSignals) {
  for (const Definition d : {Definition::kReference, Definition::kPaperText}) {
    absl::StatusOr<Signals> content = ExtractSignals(Sweep(300), d);
    absl::StatusOr<Signals> result = ExtractSignals(RaisedSweep(350), d);
    ASSERT_TRUE(content.ok() && result.ok());
    MetricOptions options;
    options.definition = d;
    absl::StatusOr<Metrics> m =
        ScoreSignals(*content, *content, *result, options);
    absl::StatusOr<std::vector<double>> errors =
        ContentErrors(*content, *result, options);
    ASSERT_TRUE(m.ok() && errors.ok());
    EXPECT_EQ(*errors, m->content_errors);
  }
}

TEST(ReferenceMetricsTest, TrimIsAnOption) {
  const Metrics m = Score(Sweep(300), Still(300), RaisedSweep(300),
                          Options(Definition::kReference, 0));
  EXPECT_EQ(m.trim, 0);
  EXPECT_THAT(m.content_errors, SizeIs(300));
}

TEST(ReferenceMetricsTest, IgnoresHipsAndRootMotion) {
  motion::Motion moved = RaisedSweep(300);
  const int hips = *moved.skeleton.Find("Hips");
  for (int f = 0; f < moved.num_frames; ++f) {
    moved.rotation(f, 0) =
        Eigen::AngleAxisd(0.01 * f, Eigen::Vector3d::UnitY());
    moved.translation(f, 0) = Eigen::Vector3d(3.0 * f, 0, -2.0 * f);
    moved.rotation(f, hips) =
        Eigen::AngleAxisd(0.5, Eigen::Vector3d(1, 0.3, 0).normalized());
    moved.translation(f, hips) +=
        Eigen::Vector3d(0, 5.0 * std::sin(0.1 * f), 0);
  }
  const Metrics still = Score(Sweep(300), Still(300), RaisedSweep(300));
  const Metrics m = Score(Sweep(300), Still(300), moved);
  EXPECT_THAT(m.content_errors,
              Pointwise(DoubleNear(1e-12), still.content_errors));
}

TEST(ReferenceMetricsTest, StyleErrorComparesMeanArmVelocities) {
  // Style: left arm at 1 cm/frame = 0.6 m/s; result: 2 cm/frame = 1.2 m/s;
  // the right arm is still. Each of the 4 left-arm joints differs by 0.6 m/s
  // in its window mean and not at all in its std: 2.4 per window.
  motion::Motion style = Still(300);
  Move(style, "Shoulder_L", [](int f) { return Eigen::Vector3d(f, 0, 0); });
  motion::Motion result = Still(400);
  Move(result, "Shoulder_L",
       [](int f) { return Eigen::Vector3d(2 * f, 0, 0); });
  const Metrics m = Score(result, style, result);
  // Result: 400 - 120 = 280 positions, 279 velocities: starts 0, 64, 128.
  // Style: 180 positions, 179 velocities: start 0.
  EXPECT_EQ(m.result_windows, 3);
  EXPECT_EQ(m.style_windows, 1);
  EXPECT_THAT(m.style_errors,
              ElementsAre(DoubleNear(2.4, 1e-9), DoubleNear(2.4, 1e-9),
                          DoubleNear(2.4, 1e-9)));
  EXPECT_THAT(m.style.mean, Optional(DoubleNear(2.4, 1e-9)));
  EXPECT_EQ(m.style.w25, std::nullopt);  // 3 windows
}

TEST(ReferenceMetricsTest, StyleErrorComparesArmVelocitySpread) {
  // The left arm jitters by 1 cm every other frame: velocities +-0.6 m/s in
  // x, window mean 0 and population std 0.6; against a still style that is
  // 4 joints x 0.6 = 2.4.
  motion::Motion result = Still(400);
  Move(result, "Shoulder_L",
       [](int f) { return Eigen::Vector3d(f % 2, 0, 0); });
  const Metrics m = Score(result, Still(300), result);
  EXPECT_THAT(m.style_errors, SizeIs(3));
  EXPECT_THAT(m.style_errors, Each(DoubleNear(2.4, 1e-9)));
}

TEST(ReferenceMetricsTest, StyleErrorTakesTheBestMatchingStyleWindow) {
  // The style has a still half and a moving half; a still result matches the
  // still windows exactly.
  motion::Motion style = Still(500);
  Move(style, "Shoulder_L", [](int f) {
    return Eigen::Vector3d(f < 250 ? 0.0 : 2.0 * (f - 250), 0, 0);
  });
  const Metrics m = Score(Still(400), style, Still(400));
  EXPECT_EQ(m.style_windows, 4);
  EXPECT_THAT(m.style_errors, SizeIs(3));
  EXPECT_THAT(m.style_errors, Each(DoubleNear(0.0, 1e-12)));
}

TEST(ReferenceMetricsTest, ShortClipsHaveNoStyleError) {
  // 200 frames -> 80 after the trims: no 128-frame window.
  const Metrics m = Score(Sweep(200), Sweep(400), Sweep(200));
  EXPECT_EQ(m.result_windows, 0);
  EXPECT_GT(m.style_windows, 0);
  EXPECT_TRUE(m.style_errors.empty());
  EXPECT_EQ(m.style.count, 0);
  EXPECT_EQ(m.style.mean, std::nullopt);
  EXPECT_EQ(m.style.worst, std::nullopt);
  // Content errors still exist.
  EXPECT_THAT(m.content.mean, Optional(DoubleNear(0.0, 1e-12)));
}

TEST(MetricsTest, MinStyleFramesIsTheShortestClipWithAStyleWindow) {
  for (const Definition d : {Definition::kReference, Definition::kPaperText}) {
    SCOPED_TRACE(DefinitionName(d));
    const int n = MinStyleFrames(d);
    const Metrics enough =
        Score(Sweep(n), Sweep(n), Sweep(n), Options(d, /*trim=*/0));
    EXPECT_EQ(enough.result_windows, 1);
    EXPECT_EQ(enough.style_windows, 1);
    EXPECT_THAT(enough.style.mean, Optional(DoubleNear(0.0, 1e-9)));
    const Metrics short_result =
        Score(Sweep(n), Sweep(n), Sweep(n - 1), Options(d, /*trim=*/0));
    EXPECT_EQ(short_result.result_windows, 0);
    EXPECT_EQ(short_result.style.mean, std::nullopt);
    const Metrics short_style =
        Score(Sweep(n), Sweep(n - 1), Sweep(n), Options(d, /*trim=*/0));
    EXPECT_EQ(short_style.style_windows, 0);
    EXPECT_EQ(short_style.style.mean, std::nullopt);
  }
  EXPECT_EQ(MinStyleFrames(Definition::kReference), kStyleWindow + 2);
  EXPECT_EQ(MinStyleFrames(Definition::kPaperText), kStyleWindow + 1);
}

TEST(MetricsTest, LargestStyleTrimIsTheLastTrimThatScoresStyle) {
  // 200 frames: none at the default trim 60, (200 - 130) / 2 = 35 at most.
  const Metrics by_default = Score(Sweep(200), Sweep(400), Sweep(200));
  EXPECT_EQ(by_default.result_clip_frames, 200);
  EXPECT_EQ(by_default.style_clip_frames, 400);
  EXPECT_EQ(by_default.style.mean, std::nullopt);
  ASSERT_THAT(LargestStyleTrim(by_default), Optional(35));
  const Metrics at_largest =
      Score(Sweep(200), Sweep(400), Sweep(200),
            Options(Definition::kReference, /*trim=*/35));
  EXPECT_EQ(at_largest.result_windows, 1);
  EXPECT_NE(at_largest.style.mean, std::nullopt);
  const Metrics one_more = Score(Sweep(200), Sweep(400), Sweep(200),
                                 Options(Definition::kReference, /*trim=*/36));
  EXPECT_EQ(one_more.result_windows, 0);
  // The shorter of result and style decides, whatever the content's length.
  EXPECT_THAT(LargestStyleTrim(Score(Sweep(300), Sweep(140), Sweep(300))),
              Optional(5));
  EXPECT_THAT(LargestStyleTrim(Score(Sweep(150), Sweep(400), Sweep(300))),
              Optional(85));
  EXPECT_EQ(LargestStyleTrim(Score(Sweep(129), Sweep(400), Sweep(129))),
            std::nullopt);
  EXPECT_THAT(
      LargestStyleTrim(Score(Sweep(129), Sweep(400), Sweep(129), PaperText())),
      Optional(0));
}

TEST(MetricsTest, ErrorsHaveUnits) {
  EXPECT_EQ(kContentErrorUnit, "m");
  EXPECT_EQ(StyleErrorUnit(Definition::kReference), "m/s");
  EXPECT_EQ(StyleErrorUnit(Definition::kPaperText), "m");
}

TEST(PaperTextMetricsTest, ContentErrorUsesEveryFrame) {
  const Metrics m =
      Score(Sweep(300), Still(300), RaisedSweep(300), PaperText());
  EXPECT_EQ(m.definition, Definition::kPaperText);
  EXPECT_EQ(m.trim, 0);
  EXPECT_THAT(m.content_errors, SizeIs(300));
  EXPECT_THAT(m.content_errors, Each(DoubleNear(0.1, 1e-12)));
}

TEST(PaperTextMetricsTest, InvariantToYawAndGroundPositionOnly) {
  motion::Motion turned = RaisedSweep(300);
  for (int f = 0; f < turned.num_frames; ++f) {
    turned.rotation(f, 0) =
        Eigen::AngleAxisd(0.02 * f, Eigen::Vector3d::UnitY());
    turned.translation(f, 0) = Eigen::Vector3d(4.0 * f, 0, 1.0 * f);
  }
  const Metrics m = Score(Sweep(300), Still(300), turned, PaperText());
  EXPECT_THAT(m.content_errors, Each(DoubleNear(0.1, 1e-9)));

  // A tilted Hips (1 rad about z, no yaw) swings the upper body, which lies
  // along the Hips' x axis here: the left hand, 0.9 m or more out, rises by
  // at least 0.9 sin(1) = 0.75 m, which no alignment along the x sweep
  // undoes. The
  // paper-text positions see it; the root-local ones of the reference
  // definition do not.
  motion::Motion tilted = RaisedSweep(300);
  const int hips = *tilted.skeleton.Find("Hips");
  for (int f = 0; f < tilted.num_frames; ++f) {
    tilted.rotation(f, hips) = Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitZ());
  }
  EXPECT_GT(*Score(Sweep(300), Still(300), tilted, PaperText()).content.mean,
            0.3);
  EXPECT_THAT(*Score(Sweep(300), Still(300), tilted).content.mean,
              DoubleNear(0.1, 1e-9));
}

TEST(PaperTextMetricsTest, StyleErrorComparesHandPositionMeans) {
  // The left hand sits 3 cm + 4 cm away: 0.05 m per window; 200 frames give
  // windows at 0 and 64.
  motion::Motion style = Still(200);
  Move(style, "Hand_L", [](int) { return Eigen::Vector3d(3, 4, 0); });
  const Metrics m = Score(Still(200), style, Still(200), PaperText());
  EXPECT_EQ(m.result_windows, 2);
  EXPECT_EQ(m.style_windows, 2);
  EXPECT_THAT(m.style_errors,
              ElementsAre(DoubleNear(0.05, 1e-12), DoubleNear(0.05, 1e-12)));
}

TEST(PaperTextMetricsTest, StyleErrorComparesHandPositionSpread) {
  // The left hand alternates between x = 0 and x = 2 cm: window mean 1 cm,
  // population std 1 cm; against a still style 0.01 + 0.01 m.
  motion::Motion result = Still(200);
  Move(result, "Hand_L",
       [](int f) { return Eigen::Vector3d(2.0 * (f % 2), 0, 0); });
  const Metrics m = Score(result, Still(200), result, PaperText());
  EXPECT_THAT(m.style_errors, SizeIs(2));
  EXPECT_THAT(m.style_errors, Each(DoubleNear(0.02, 1e-12)));
}

TEST(MetricsTest, AClipAgainstItselfScoresZero) {
  absl::StatusOr<motion::Motion> clip =
      motion::ReadBvhFile(testing::BundledClip("bye_happy_001").string());
  ASSERT_TRUE(clip.ok()) << clip.status();
  for (Definition d : {Definition::kReference, Definition::kPaperText}) {
    const Metrics m = Score(*clip, *clip, *clip, Options(d));
    SCOPED_TRACE(std::string(DefinitionName(d)));
    EXPECT_GT(m.content.count, 0);
    EXPECT_THAT(m.content.mean, Optional(0.0));
    EXPECT_THAT(m.content.worst, Optional(0.0));
    EXPECT_GT(m.style.count, 0);
    EXPECT_THAT(m.style.worst, Optional(DoubleNear(0.0, 1e-12)));
  }
}

TEST(MetricsTest, ResamplesToSixtyFramesPerSecondFirst) {
  absl::StatusOr<motion::Motion> content =
      motion::ReadBvhFile(testing::BundledClip("bye_normal_001").string());
  absl::StatusOr<motion::Motion> style =
      motion::ReadBvhFile(testing::BundledClip("bye_happy_001").string());
  ASSERT_TRUE(content.ok() && style.ok());
  ASSERT_NEAR(content->fps, 30, 1e-3);
  absl::StatusOr<motion::Motion> content60 = motion::Resample(*content, 60);
  absl::StatusOr<motion::Motion> style60 = motion::Resample(*style, 60);
  ASSERT_TRUE(content60.ok() && style60.ok());
  const Metrics a = Score(*content, *style, *style);
  const Metrics b = Score(*content60, *style60, *style60);
  EXPECT_EQ(a.content_errors, b.content_errors);
  EXPECT_EQ(a.style_errors, b.style_errors);
  // For the content error the result (445 frames at 60 fps) is cut to the
  // content's 221 frames, 101 after the trims; the style error reads its
  // 325.
  EXPECT_EQ(content60->num_frames, 221);
  EXPECT_EQ(a.content_frames, content60->num_frames - 120);
  EXPECT_EQ(a.result_frames, style60->num_frames - 120);
  EXPECT_GT(a.content.mean.value_or(0), 0.0);
}

// Issue 28 item 4: triples of dataset 1 on which the authors' evaluator's
// figures are known.
TEST(ReferenceMetricsTest, AgreesWithTheAuthorsEvaluatorOnDataset1) {
  GESTYLE_REQUIRE_FULL_DATA();
  auto clip = [](const std::string& name) {
    absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(
        (testing::FullDataDir() / ("dataset-1_" + name + "_001.bvh")).string());
    EXPECT_TRUE(m.ok()) << name << ": " << m.status();
    return m.ok() ? *std::move(m) : motion::Motion();
  };
  // The result (guide_feminine, 599 frames at 60 fps) is longer than the
  // content (bye_sad, 505): the evaluator's style mean is 0.4478 m/s.
  const Metrics longer =
      Score(clip("bye_sad"), clip("bye_feminine"), clip("guide_feminine"));
  EXPECT_EQ(longer.result_windows, 6);
  ASSERT_TRUE(longer.style.mean.has_value());
  EXPECT_NEAR(*longer.style.mean / 0.4478, 1.0, 0.02);
  // bye_happy (445 frames) scored against bye_normal (221): the evaluator
  // has a w25, which needs 4 result windows.
  const Metrics w25 =
      Score(clip("bye_normal"), clip("bow_happy"), clip("bye_happy"));
  EXPECT_EQ(w25.result_windows, 4);
  EXPECT_NE(w25.style.w25, std::nullopt);
}

TEST(MetricsTest, RefusesBadInput) {
  const motion::Motion ok = Still(200);
  absl::StatusOr<Metrics> m =
      ComputeMetrics(ok, ok, ok, Options(Definition::kReference, -1));
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), HasSubstr("trim"));

  // A skeleton without the profile's hands.
  motion::Motion handless;
  motion::Joint hips;
  hips.name = "Hips";
  handless.skeleton = motion::Skeleton({hips});
  handless.fps = 60;
  handless.Resize(10);
  m = ComputeMetrics(ok, ok, handless);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(m.status().message()), StartsWith("result: "));

  motion::Motion empty = Still(0);
  m = ComputeMetrics(empty, ok, ok);
  ASSERT_FALSE(m.ok());
  EXPECT_THAT(std::string(m.status().message()), StartsWith("content: "));

  motion::Motion broken = Still(200);
  broken.translations.pop_back();
  EXPECT_FALSE(ComputeMetrics(ok, broken, ok).ok());

  // Signals of the other definition.
  absl::StatusOr<Signals> paper = ExtractSignals(ok, Definition::kPaperText);
  ASSERT_TRUE(paper.ok());
  absl::StatusOr<Metrics> mixed = ScoreSignals(*paper, *paper, *paper, {});
  ASSERT_FALSE(mixed.ok());
  EXPECT_THAT(mixed.status().message(), HasSubstr("'reference'"));
}

TEST(MetricsTest, DefinitionNamesRoundTrip) {
  for (Definition d : {Definition::kReference, Definition::kPaperText}) {
    absl::StatusOr<Definition> parsed = ParseDefinition(DefinitionName(d));
    ASSERT_TRUE(parsed.ok());
    EXPECT_EQ(*parsed, d);
  }
  EXPECT_FALSE(ParseDefinition("paper").ok());
}

}  // namespace
}  // namespace gestyle::eval
