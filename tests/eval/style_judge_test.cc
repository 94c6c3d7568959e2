#include "gestyle/eval/style_judge.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "Eigen/Geometry"
#include "absl/strings/str_cat.h"
#include "gestyle/eval/protocol.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/reference_skeleton.h"
#include "gestyle/motion/resample.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::eval {
namespace {

namespace fs = std::filesystem;
using ::testing::DoubleNear;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Optional;
using ::testing::SizeIs;

constexpr double kDeg = std::numbers::pi / 180.0;

motion::Motion Bundled(const std::string& name) {
  absl::StatusOr<motion::Motion> m =
      motion::ReadBvhFile(testing::BundledClip(name).string());
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? *std::move(m) : motion::Motion{};
}

Eigen::VectorXd Features(const motion::Motion& m) {
  absl::StatusOr<Eigen::VectorXd> f = ComputeStyleFeatures(m);
  EXPECT_TRUE(f.ok()) << f.status();
  return f.ok() ? *std::move(f) : Eigen::VectorXd::Zero(kStyleFeatures);
}

double MaxAbsDifference(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return (a - b).cwiseAbs().maxCoeff();
}

// ------------------------------------------------------------- features

TEST(StyleFeaturesTest, LayoutAndNames) {
  EXPECT_THAT(JudgeJointNames(),
              ElementsAre("Spine", "Chest", "Neck", "Head", "Shoulder_L",
                          "UpperArm_L", "LowerArm_L", "Hand_L", "Shoulder_R",
                          "UpperArm_R", "LowerArm_R", "Hand_R"));
  EXPECT_EQ(StyleFeatureName(0), "Spine posture mean R(0,0)");
  EXPECT_EQ(StyleFeatureName(5), "Spine posture mean R(2,1)");
  EXPECT_EQ(StyleFeatureName(9), "Spine posture std R(0,0)");
  EXPECT_EQ(StyleFeatureName(kPostureValuesPerJoint),
            "Chest posture mean R(0,0)");
  EXPECT_EQ(StyleFeatureName(kPostureFeatures), "Spine speed mean");
  EXPECT_EQ(StyleFeatureName(kStyleFeatures - 2), "Hand_R speed p90");
  EXPECT_EQ(StyleFeatureName(kStyleFeatures - 1), "Hand_R acceleration mean");
  EXPECT_EQ(StyleFeatureName(kStyleFeatures), "?");
}

TEST(StyleFeaturesTest, AStillPoseHasNoSpreadAndTheFloorSpeed) {
  motion::Motion m;
  m.skeleton = motion::BandaiReferenceSkeleton();
  m.fps = 60;
  m.Resize(30);
  const int chest = *m.skeleton.Find("Chest");
  for (int f = 0; f < m.num_frames; ++f) {
    m.rotation(f, chest) = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ());
  }
  const Eigen::VectorXd x = Features(m);
  for (int j = 0; j < kJudgeJoints; ++j) {
    for (int e = 0; e < 9; ++e) {
      EXPECT_NEAR(x[j * kPostureValuesPerJoint + 9 + e], 0, 1e-12);
    }
  }
  // Spine is identity in the body frame (the hips are the reference's); the
  // chest keeps its constant turn: axis 0 is (cos, sin, 0).
  EXPECT_NEAR(x[0], 1, 1e-12);
  const int chest_base = 1 * kPostureValuesPerJoint;
  EXPECT_NEAR(x[chest_base + 0], std::cos(0.3), 1e-12);
  EXPECT_NEAR(x[chest_base + 1], std::sin(0.3), 1e-12);
  for (int d = 0; d < kDynamicsFeatures; ++d) {
    EXPECT_NEAR(x[kPostureFeatures + d], std::log(kDynamicsFloor), 1e-12)
        << StyleFeatureName(kPostureFeatures + d);
  }
}

TEST(StyleFeaturesTest, SpeedIsRadiansPerSecondOverTheSpan) {
  // The left upper arm turns at 2 rad/s about z at 30 fps, so every joint
  // below it (the hand, the lower arm) turns with it in the body frame.
  motion::Motion m;
  m.skeleton = motion::BandaiReferenceSkeleton();
  m.fps = 30;
  m.Resize(61);
  const int arm = *m.skeleton.Find("UpperArm_L");
  for (int f = 0; f < m.num_frames; ++f) {
    m.rotation(f, arm) =
        Eigen::AngleAxisd(2.0 * f / 30.0, Eigen::Vector3d::UnitZ());
  }
  const Eigen::VectorXd x = Features(m);
  auto dyn = [&](int joint, int k) {
    return x[kPostureFeatures + joint * kDynamicsValuesPerJoint + k];
  };
  for (int joint : {5, 6, 7}) {  // UpperArm_L, LowerArm_L, Hand_L
    SCOPED_TRACE(JudgeJointNames()[joint]);
    EXPECT_NEAR(dyn(joint, 0), std::log(kDynamicsFloor + 2.0), 1e-6);
    EXPECT_NEAR(dyn(joint, 2), std::log(kDynamicsFloor + 2.0), 1e-6);
    EXPECT_NEAR(dyn(joint, 1), std::log(kDynamicsFloor), 1e-6);
    EXPECT_NEAR(dyn(joint, 3), std::log(kDynamicsFloor), 1e-6);
  }
  EXPECT_NEAR(dyn(4, 0), std::log(kDynamicsFloor), 1e-12);  // Shoulder_L
}

TEST(StyleFeaturesTest, FreeOfBoneLengthsAndTranslations) {
  const motion::Motion m = Bundled("bye_happy_001");
  const Eigen::VectorXd x = Features(m);
  // Every bone a different length, every translation moved with it.
  std::vector<motion::Joint> joints = m.skeleton.joints();
  for (size_t j = 0; j < joints.size(); ++j) {
    joints[j].offset *= 0.5 + 0.13 * static_cast<double>(j);
  }
  motion::Motion scaled = m;
  scaled.skeleton = motion::Skeleton(joints);
  for (int f = 0; f < m.num_frames; ++f) {
    for (int j = 0; j < m.num_joints(); ++j) {
      scaled.translation(f, j) *= 0.5 + 0.13 * static_cast<double>(j);
      if (j == 0) scaled.translation(f, j) += Eigen::Vector3d(300, 20, -40);
    }
  }
  EXPECT_EQ(MaxAbsDifference(x, Features(scaled)), 0.0);
}

TEST(StyleFeaturesTest, FreeOfWhereThePerformerFaces) {
  const motion::Motion m = Bundled("bye_happy_001");
  motion::Motion turned = m;
  const Eigen::Quaterniond yaw(
      Eigen::AngleAxisd(130 * kDeg, Eigen::Vector3d::UnitY()));
  for (int f = 0; f < m.num_frames; ++f) {
    turned.rotation(f, 0) = yaw * m.rotation(f, 0);
  }
  EXPECT_LT(MaxAbsDifference(Features(m), Features(turned)), 1e-9);
}

TEST(StyleFeaturesTest, TakenAtTheModelRate) {
  const motion::Motion m = Bundled("bye_happy_001");  // 30 fps
  ASSERT_NEAR(m.fps, 30, 1e-3);
  absl::StatusOr<motion::Motion> at_60 = motion::Resample(m, kJudgeFps);
  ASSERT_TRUE(at_60.ok());
  EXPECT_EQ(MaxAbsDifference(Features(m), Features(*at_60)), 0.0);
}

TEST(StyleFeaturesTest, RefusesWhatItCannotRead) {
  motion::Motion m;
  m.skeleton = motion::BandaiReferenceSkeleton();
  m.fps = 60;
  m.Resize(kMinJudgeFrames - 1);
  absl::StatusOr<Eigen::VectorXd> short_clip = ComputeStyleFeatures(m);
  EXPECT_EQ(short_clip.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(short_clip.status().message()),
              HasSubstr("fewer than the 5"));
  m.Resize(kMinJudgeFrames);
  EXPECT_TRUE(ComputeStyleFeatures(m).ok());
  m.rotation(2, 3).coeffs().setConstant(NAN);
  EXPECT_EQ(ComputeStyleFeatures(m).status().code(),
            absl::StatusCode::kInvalidArgument);
  m.Resize(kMinJudgeFrames);
  m.fps = 0;
  EXPECT_EQ(ComputeStyleFeatures(m).status().code(),
            absl::StatusCode::kInvalidArgument);
  m.fps = 60;
  m.rotations.pop_back();
  EXPECT_EQ(ComputeStyleFeatures(m).status().code(),
            absl::StatusCode::kInvalidArgument);
  std::vector<motion::Joint> joints =
      motion::BandaiReferenceSkeleton().joints();
  for (motion::Joint& j : joints) {
    if (j.name == "Neck") j.name = "neck";
  }
  motion::Motion renamed;
  renamed.skeleton = motion::Skeleton(joints);
  renamed.fps = 60;
  renamed.Resize(10);
  absl::StatusOr<Eigen::VectorXd> missing = ComputeStyleFeatures(renamed);
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr("Neck"));
}

// ----------------------------------------------------------- classifier

// Features class k shifts in each block.
constexpr int kSignalDims = 8;

// `per_class` samples of each class (named "a", "b"...), interleaved: class
// k shifts posture features [8k, 8k + 8) and dynamics features
// kPostureFeatures + [8k, 8k + 8) by `separation` over unit Gaussian noise.
std::vector<LabelledFeatures> Synthetic(int classes, int per_class,
                                        double separation, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<LabelledFeatures> out;
  for (int i = 0; i < per_class; ++i) {
    for (int k = 0; k < classes; ++k) {
      LabelledFeatures s;
      s.style = std::string(1, static_cast<char>('a' + k));
      s.features.resize(kStyleFeatures);
      for (int f = 0; f < kStyleFeatures; ++f) s.features[f] = noise(rng);
      for (int f = 0; f < kSignalDims; ++f) {
        s.features[kSignalDims * k + f] += separation;
        s.features[kPostureFeatures + kSignalDims * k + f] += separation;
      }
      out.push_back(std::move(s));
    }
  }
  return out;
}

int Correct(const StyleClassifier& c,
            const std::vector<LabelledFeatures>& samples) {
  int correct = 0;
  for (const LabelledFeatures& s : samples) {
    absl::StatusOr<StylePrediction> p = c.Predict(s.features);
    EXPECT_TRUE(p.ok()) << p.status();
    if (p.ok() && c.classes()[p->predicted] == s.style) ++correct;
  }
  return correct;
}

TEST(StyleClassifierTest, RecognisesSeparableClasses) {
  const std::vector<LabelledFeatures> train = Synthetic(4, 20, 6.0, 1);
  const std::vector<LabelledFeatures> test = Synthetic(4, 25, 6.0, 2);
  for (FeatureSet set : {FeatureSet::kFull, FeatureSet::kDynamics}) {
    SCOPED_TRACE(FeatureSetName(set));
    absl::StatusOr<StyleClassifier> c = StyleClassifier::Fit(train, set);
    ASSERT_TRUE(c.ok()) << c.status();
    EXPECT_THAT(c->classes(), ElementsAre("a", "b", "c", "d"));
    EXPECT_EQ(c->training_samples(), 80);
    EXPECT_GE(c->shrinkage(), kMinShrinkage);
    EXPECT_LE(c->shrinkage(), 1.0);
    EXPECT_GE(Correct(*c, test), 98);  // of 100
    absl::StatusOr<StylePrediction> p = c->Predict(test[0].features);
    ASSERT_TRUE(p.ok());
    double sum = 0;
    for (double v : p->posterior) sum += v;
    EXPECT_NEAR(sum, 1.0, 1e-12);
  }
  // Without separation, chance.
  const std::vector<LabelledFeatures> mixed = Synthetic(4, 25, 0.0, 3);
  absl::StatusOr<StyleClassifier> blind =
      StyleClassifier::Fit(Synthetic(4, 20, 0.0, 1), FeatureSet::kFull);
  ASSERT_TRUE(blind.ok());
  EXPECT_LE(Correct(*blind, mixed), 45);
}

TEST(StyleClassifierTest, APostureOffsetMovesTheFullJudgeOnly) {
  const std::vector<LabelledFeatures> train = Synthetic(2, 30, 6.0, 4);
  absl::StatusOr<StyleClassifier> full =
      StyleClassifier::Fit(train, FeatureSet::kFull);
  absl::StatusOr<StyleClassifier> dynamics =
      StyleClassifier::Fit(train, FeatureSet::kDynamics);
  ASSERT_TRUE(full.ok() && dynamics.ok());
  // A sample of class a, given class b's posture shift (twice over) and
  // none of its dynamics.
  LabelledFeatures a = Synthetic(2, 1, 6.0, 5)[0];
  ASSERT_EQ(a.style, "a");
  Eigen::VectorXd offset = a.features;
  for (int f = 0; f < kSignalDims; ++f) {
    offset[f] -= 12.0;
    offset[kSignalDims + f] += 12.0;
  }
  absl::StatusOr<StylePrediction> full_before = full->Predict(a.features);
  absl::StatusOr<StylePrediction> full_after = full->Predict(offset);
  absl::StatusOr<StylePrediction> dyn_before = dynamics->Predict(a.features);
  absl::StatusOr<StylePrediction> dyn_after = dynamics->Predict(offset);
  ASSERT_TRUE(full_before.ok() && full_after.ok() && dyn_before.ok() &&
              dyn_after.ok());
  EXPECT_EQ(full->classes()[full_before->predicted], "a");
  EXPECT_EQ(full->classes()[full_after->predicted], "b");
  EXPECT_EQ(dynamics->classes()[dyn_before->predicted], "a");
  EXPECT_EQ(dyn_after->predicted, dyn_before->predicted);
  EXPECT_EQ(dyn_after->posterior, dyn_before->posterior);
}

TEST(StyleClassifierTest, Deterministic) {
  const std::vector<LabelledFeatures> train = Synthetic(5, 6, 1.0, 6);
  const std::vector<LabelledFeatures> test = Synthetic(5, 3, 1.0, 7);
  absl::StatusOr<StyleClassifier> a =
      StyleClassifier::Fit(train, FeatureSet::kFull);
  absl::StatusOr<StyleClassifier> b =
      StyleClassifier::Fit(train, FeatureSet::kFull);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->shrinkage(), b->shrinkage());
  for (const LabelledFeatures& s : test) {
    EXPECT_EQ(a->Predict(s.features)->posterior,
              b->Predict(s.features)->posterior);
  }
  const motion::Motion m = Bundled("guide_tired_001");
  EXPECT_EQ(MaxAbsDifference(Features(m), Features(m)), 0.0);
}

TEST(StyleClassifierTest, OneSamplePerClassIsNearestMean) {
  std::vector<LabelledFeatures> train = Synthetic(3, 1, 4.0, 8);
  absl::StatusOr<StyleClassifier> c =
      StyleClassifier::Fit(train, FeatureSet::kFull);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->shrinkage(), 1.0);
  EXPECT_EQ(Correct(*c, train), 3);
}

TEST(StyleClassifierTest, RefusesBadSamples) {
  std::vector<LabelledFeatures> one_style = Synthetic(1, 5, 1.0, 9);
  absl::StatusOr<StyleClassifier> c =
      StyleClassifier::Fit(one_style, FeatureSet::kFull);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(c.status().message()), HasSubstr("two styles"));
  EXPECT_FALSE(StyleClassifier::Fit({}, FeatureSet::kFull).ok());
  std::vector<LabelledFeatures> samples = Synthetic(2, 3, 1.0, 10);
  samples[4].features[7] = INFINITY;
  c = StyleClassifier::Fit(samples, FeatureSet::kFull);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(c.status().message()), HasSubstr("sample 4 (a)"));
  samples[4].features.resize(10);
  EXPECT_THAT(
      std::string(
          StyleClassifier::Fit(samples, FeatureSet::kFull).status().message()),
      HasSubstr("10 features, expected 264"));
  absl::StatusOr<StyleClassifier> good =
      StyleClassifier::Fit(Synthetic(2, 3, 1.0, 11), FeatureSet::kFull);
  ASSERT_TRUE(good.ok());
  EXPECT_EQ(good->Predict(Eigen::VectorXd::Zero(3)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// ---------------------------------------------------------------- judge

TEST(StyleJudgeTest, LeavesTheContentOut) {
  // Content x's takes carry the opposite labels, so a judge that saw them
  // would be confused on x; styles a and b of contents y and z are clear.
  std::vector<JudgeSample> samples;
  const std::vector<LabelledFeatures> clear = Synthetic(2, 4, 8.0, 12);
  for (size_t i = 0; i < clear.size(); ++i) {
    samples.push_back(JudgeSample{absl::StrCat("take", i),
                                  i % 4 < 2 ? "y" : "z", clear[i].style,
                                  clear[i].features});
  }
  for (const LabelledFeatures& s : Synthetic(2, 2, 8.0, 13)) {
    samples.push_back(
        JudgeSample{"x", "x", s.style == "a" ? "b" : "a", s.features});
  }
  samples.push_back(JudgeSample{"neutral", "y", std::string(kNeutralStyle),
                                Eigen::VectorXd::Zero(kStyleFeatures)});
  StyleJudge judge(samples);
  EXPECT_THAT(judge.styles(), ElementsAre("a", "b"));
  EXPECT_EQ(judge.samples(), 12);  // not the neutral one
  absl::StatusOr<const HeldOutClassifiers*> x = judge.ForContent("x");
  ASSERT_TRUE(x.ok()) << x.status();
  EXPECT_EQ((*x)->full.training_samples(), 8);
  EXPECT_EQ((*x)->dynamics.feature_set(), FeatureSet::kDynamics);
  absl::StatusOr<const HeldOutClassifiers*> again = judge.ForContent("x");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(*again, *x);  // cached
  // x's own takes (labelled against the truth) are judged by what they show.
  for (const LabelledFeatures& s : Synthetic(2, 2, 8.0, 13)) {
    absl::StatusOr<StyleJudgement> j = judge.Judge("x", s.features);
    ASSERT_TRUE(j.ok()) << j.status();
    EXPECT_TRUE(j->full.Recognises(s.style));
    EXPECT_TRUE(j->dynamics.Recognises(s.style));
    EXPECT_THAT(j->full.ScoreOf(s.style), Optional(::testing::Gt(0.5)));
    EXPECT_EQ(j->full.ScoreOf("normal"), std::nullopt);
  }
  absl::StatusOr<const HeldOutClassifiers*> all = judge.ForContent("w");
  ASSERT_TRUE(all.ok());
  EXPECT_EQ((*all)->full.training_samples(), 12);
}

TEST(StyleJudgeTest, NeedsTwoStylesOutsideTheContent) {
  std::vector<JudgeSample> samples;
  for (const LabelledFeatures& s : Synthetic(2, 2, 1.0, 14)) {
    samples.push_back(
        JudgeSample{"t", s.style == "a" ? "x" : "y", s.style, s.features});
  }
  StyleJudge judge(samples);
  absl::StatusOr<const HeldOutClassifiers*> x = judge.ForContent("x");
  EXPECT_EQ(x.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(x.status().message()),
              HasSubstr("other than 'x' hold 1 style(s) [b]"));
  EXPECT_EQ(judge.Judge("x", samples[0].features).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(judge.ForContent("z").ok());
}

// ------------------------------------------------------------ real data

struct RealScores {
  int styles = 0;
  Recognition full, dynamics;              // real takes of the contents
  Recognition floor_full, floor_dynamics;  // normal takes x every style
};

// Every real take of `contents` judged by the classifiers that left its
// content out, and every normal take of them against every target style,
// as the library protocol counts them.
RealScores ScoreRealTakes(const fs::path& dir,
                          const std::set<std::string>& contents) {
  RealScores out;
  absl::StatusOr<DataSet> data = ScanDataDir(dir.string());
  EXPECT_TRUE(data.ok()) << data.status();
  if (!data.ok()) return out;
  const std::vector<ClipGroup> groups = GroupClips(data->clips, false);
  absl::StatusOr<std::vector<JudgeSample>> samples = LoadJudgeSamples(groups);
  EXPECT_TRUE(samples.ok()) << samples.status();
  if (!samples.ok()) return out;
  StyleJudge judge(*samples);
  out.styles = static_cast<int>(judge.styles().size());
  auto count = [](Recognition& r, bool hit) {
    ++r.judged;
    if (hit) ++r.recognised;
  };
  for (const JudgeSample& s : *samples) {
    if (!contents.contains(s.content)) continue;
    absl::StatusOr<StyleJudgement> j = judge.Judge(s.content, s.features);
    EXPECT_TRUE(j.ok()) << j.status();
    if (!j.ok()) continue;
    count(out.full, j->full.Recognises(s.style));
    count(out.dynamics, j->dynamics.Recognises(s.style));
  }
  for (const ClipGroup& g : groups) {
    if (g.style != kNeutralStyle || !contents.contains(g.content)) continue;
    absl::StatusOr<motion::Motion> m =
        motion::ReadBvhFile(g.clips.front().path);
    EXPECT_TRUE(m.ok()) << m.status();
    if (!m.ok()) continue;
    absl::StatusOr<StyleJudgement> j = judge.Judge(g.content, Features(*m));
    EXPECT_TRUE(j.ok()) << j.status();
    if (!j.ok()) continue;
    for (const std::string& style : judge.styles()) {
      count(out.floor_full, j->full.Recognises(style));
      count(out.floor_dynamics, j->dynamics.Recognises(style));
    }
  }
  return out;
}

void Print(const char* data, const RealScores& r) {
  std::printf(
      "[ judge    ] %s: %d styles; real takes full %d/%d, dynamics %d/%d; "
      "unchanged content full %d/%d, dynamics %d/%d\n",
      data, r.styles, r.full.recognised, r.full.judged, r.dynamics.recognised,
      r.dynamics.judged, r.floor_full.recognised, r.floor_full.judged,
      r.floor_dynamics.recognised, r.floor_dynamics.judged);
}

// Dataset 1 has "expression variety per style" (its README): one take per
// content and style, each style played differently from content to
// content, so the judge recognises its held-out takes well above chance
// (1/14) but far from always: measured 28/56 (full) and 13/56 (dynamics).
// The bounds sit a few takes below, so that a regression shows.
TEST(StyleJudgeRealDataTest, Dataset1RealTakesWellAboveChance) {
  GESTYLE_REQUIRE_FULL_DATA();
  const RealScores r =
      ScoreRealTakes(testing::FullDataDir(), {"bow", "bye", "byebye", "guide"});
  Print("dataset 1 gestures", r);
  ASSERT_EQ(r.styles, 14);
  ASSERT_EQ(r.full.judged, 4 * 14);
  EXPECT_GE(*r.full.Fraction(), 0.45);     // >= 26/56, chance 4/56
  EXPECT_GE(*r.dynamics.Fraction(), 0.2);  // >= 12/56
  ASSERT_GT(r.floor_full.judged, 0);
  EXPECT_LE(*r.floor_full.Fraction(), 0.4);
  EXPECT_LE(*r.floor_dynamics.Fraction(), 0.4);
}

TEST(StyleJudgeRealDataTest, Dataset2LocomotionRealTakesWellAboveChance) {
  if (testing::Dataset2LocomotionDir().empty()) {
    GTEST_SKIP()
        << "dataset-2 locomotion subset not found under " GESTYLE_DATA_DIR
           "/bandai-namco-2-locomotion/data";
  }
  const RealScores r =
      ScoreRealTakes(testing::Dataset2LocomotionDir(),
                     {"walk", "walk-turn-left", "walk-turn-right", "run"});
  Print("dataset 2 locomotion", r);
  ASSERT_EQ(r.styles, 4);
  ASSERT_EQ(r.full.judged, 4 * 4 * 5);
  // Measured 75/80 and 64/80 (chance 20/80).
  EXPECT_GE(*r.full.Fraction(), 0.85);
  EXPECT_GE(*r.dynamics.Fraction(), 0.7);
  EXPECT_LE(*r.floor_full.Fraction(), 0.4);
  EXPECT_LE(*r.floor_dynamics.Fraction(), 0.4);
}

}  // namespace
}  // namespace gestyle::eval
