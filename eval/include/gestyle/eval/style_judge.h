// The style-recognition judge (DESIGN.md "Decisions after the second
// evaluation": two judges, both against real takes). A classifier fitted on
// real takes only tells which style a motion shows; a stylized result passes
// when it is recognised as its target style. The real takes of a content
// (never seen by the classifier that judges them) are the ceiling, the
// unchanged content the floor.
//
// Features (ComputeStyleFeatures), free of bone lengths and positions: for
// each of the kJudgeJoints upper-body joints (Spine, Chest, Neck, Head, then
// Shoulder, UpperArm, LowerArm, Hand _L and _R, as BandaiProfile names them)
// its global rotation in the body's frame, B_j = H^-1 G_j, where G_j is the
// joint's global rotation (forward kinematics of the local rotations only)
// and H the Hips' heading: the twist of G_hips about world up
// (motion::SplitSwingTwist). B_j keeps the pelvis's lean and drops where
// the performer faces and turns, so walking in a curve and walking straight
// compare. Per joint:
// - posture (kPostureValuesPerJoint): the mean over frames of the 9 entries
//   of B_j's rotation matrix (column c is the joint's c-th axis in the body
//   frame; entry (r, c) at index 3 c + r), then their population standard
//   deviations;
// - dynamics (kDynamicsValuesPerJoint), from differences spanning
//   kDynamicsStepFrames frames at kJudgeFps (1/30 s): the angular velocity
//   w(t) = log(B_j(t + k) B_j(t)^-1) / (k / fps) (rad/s, body frame), its
//   speed |w(t)|: mean, population std and kSpeedPercentile quantile
//   (nearest rank); and the mean angular acceleration |w(t + k) - w(t)| /
//   (k / fps) (rad/s^2). Each is stored as ln(kDynamicsFloor + value): speed
//   ratios (a style moving at half or twice the neutral speed) matter, not
//   speed differences.
// The posture block comes first (joint-major), then the dynamics block
// (joint-major): kPostureFeatures + kDynamicsFeatures = kStyleFeatures.
// A motion is resampled to kJudgeFps first, so the features of a 30 fps
// take and of a 60 fps result compare. The 1/30 s span is the frame
// interval of the data's takes: the judge reads no frequency a real take
// cannot have, so a result's frame-to-frame jitter does not pass for
// energetic dynamics. The joint frames are the skeleton's own: features
// compare motions of one rig family (the data's); another rig is retargeted
// onto it first.
//
// Classifier (StyleClassifier): z-scores each feature with the mean and
// population std of the training samples (a constant feature gets scale 1),
// then linear discriminant analysis with equal class priors on the pooled
// within-class covariance, shrunk towards a multiple of the identity:
// S' = (1 - a) S + a (tr S / d) I with the Ledoit-Wolf estimate of a
// (clamped to [kMinShrinkage, 1]; a = 1 is nearest class mean in z-score
// space). Score of class k: z' S'^-1 m_k - m_k' S'^-1 m_k / 2; the
// posteriors are the softmax of the scores. Fitting and prediction are
// deterministic (classes sorted by name, samples in the order given, no
// randomness) and take milliseconds.
//
// Leave one content out (StyleJudge): a motion whose content is X is judged
// by the classifier fitted on every real take of every content but X,
// whatever its kind (gesture or locomotion: the data's clips, not only the
// protocol's contents), in every style but kNeutralStyle: the classes are
// the styles a transfer can target, chance is 1 / K. The dynamics-only
// variant (FeatureSet::kDynamics) is fitted on the dynamics block alone, so
// that a constant posture offset cannot pass for style.
#ifndef GESTYLE_EVAL_STYLE_JUDGE_H_
#define GESTYLE_EVAL_STYLE_JUDGE_H_

#include <array>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/motion/motion.h"

namespace gestyle::eval {

inline constexpr int kJudgeJoints = 12;
inline constexpr int kPostureValuesPerJoint = 18;  // 9 means, 9 stds
inline constexpr int kDynamicsValuesPerJoint = 4;  // speed x3, accel
inline constexpr int kPostureFeatures = kJudgeJoints * kPostureValuesPerJoint;
inline constexpr int kDynamicsFeatures = kJudgeJoints * kDynamicsValuesPerJoint;
inline constexpr int kStyleFeatures = kPostureFeatures + kDynamicsFeatures;
static_assert(kStyleFeatures == 264);

// The rate the features are taken at (the model's), and the span of the
// finite differences in frames at that rate (1/30 s).
inline constexpr int kJudgeFps = 60;
inline constexpr int kDynamicsStepFrames = 2;
// Frames (at kJudgeFps) that define an acceleration: two velocity spans.
inline constexpr int kMinJudgeFrames = 2 * kDynamicsStepFrames + 1;
inline constexpr double kSpeedPercentile = 0.9;
// Added before the logarithm of every dynamics value (rad/s, rad/s^2):
// about a degree per second, below any joint of a performer standing still.
inline constexpr double kDynamicsFloor = 0.02;
inline constexpr double kMinShrinkage = 1e-3;

// The judged joints in feature order (BandaiProfile().upper[1..12]).
std::array<std::string_view, kJudgeJoints> JudgeJointNames();

// The feature vector (kStyleFeatures values) of `motion`. NotFound naming
// the joint when the skeleton lacks one of the profile's upper joints;
// InvalidArgument for an invalid frame rate, frame arrays that do not match
// num_frames, fewer than kMinJudgeFrames frames at kJudgeFps, or a rotation
// that is not finite.
absl::StatusOr<Eigen::VectorXd> ComputeStyleFeatures(
    const motion::Motion& motion);

// "Spine posture mean R(1,0)", "Hand_R speed p90"...; index in
// [0, kStyleFeatures).
std::string StyleFeatureName(int index);

enum class FeatureSet {
  kFull,      // posture and dynamics: every feature
  kDynamics,  // the dynamics block only
};
// "full", "dynamics".
std::string_view FeatureSetName(FeatureSet set);

struct LabelledFeatures {
  std::string style;
  Eigen::VectorXd features;  // kStyleFeatures values
};

struct StylePrediction {
  int predicted = -1;             // index into the classifier's classes()
  std::vector<double> posterior;  // per class, sums to 1
};

class StyleClassifier {
 public:
  // Fits on `samples`, reading the features of `set`. The classes are the
  // samples' styles, sorted. InvalidArgument for fewer than two classes, a
  // feature vector that is not kStyleFeatures long, or a value that is not
  // finite (naming the sample).
  static absl::StatusOr<StyleClassifier> Fit(
      absl::Span<const LabelledFeatures> samples, FeatureSet set);

  // InvalidArgument for a feature vector that is not kStyleFeatures long
  // or holds a value that is not finite.
  absl::StatusOr<StylePrediction> Predict(
      const Eigen::VectorXd& features) const;

  const std::vector<std::string>& classes() const { return classes_; }
  FeatureSet feature_set() const { return set_; }
  int training_samples() const { return samples_; }
  double shrinkage() const { return shrinkage_; }  // a, in [kMinShrinkage, 1]

 private:
  StyleClassifier() = default;

  FeatureSet set_ = FeatureSet::kFull;
  std::vector<std::string> classes_;
  int samples_ = 0;
  double shrinkage_ = 1;
  Eigen::VectorXd mean_;  // z-score, per feature of the set
  Eigen::VectorXd scale_;
  Eigen::MatrixXd weights_;  // d x K: S'^-1 m_k
  Eigen::VectorXd bias_;     // K: -m_k' S'^-1 m_k / 2
};

// One real take the judge learns from.
struct JudgeSample {
  std::string name;  // for errors ("bye_happy_001")
  std::string content;
  std::string style;
  Eigen::VectorXd features;  // kStyleFeatures values
};

// One feature set's verdict on a motion.
struct JudgeVerdict {
  std::vector<std::string> classes;  // sorted
  std::vector<double> scores;        // posterior per class
  int predicted = -1;
  const std::string& predicted_style() const { return classes[predicted]; }
  // The posterior of `style`; absent when it is no class.
  std::optional<double> ScoreOf(std::string_view style) const;
  bool Recognises(std::string_view style) const {
    return predicted >= 0 && classes[predicted] == style;
  }
};

struct StyleJudgement {
  JudgeVerdict full;
  JudgeVerdict dynamics;
  const JudgeVerdict& verdict(FeatureSet set) const {
    return set == FeatureSet::kFull ? full : dynamics;
  }
};

// The two classifiers that judge motions of one held-out content.
struct HeldOutClassifiers {
  StyleClassifier full;
  StyleClassifier dynamics;
};

// Leave-one-content-out judge over the real takes of a data set. Fits
// lazily and caches one pair of classifiers per held-out content (its
// failure too), so it is meant for one thread.
class StyleJudge {
 public:
  // Samples in kNeutralStyle are dropped: they are no class.
  explicit StyleJudge(std::vector<JudgeSample> samples);

  // Every style of the samples, sorted: the classes when no content is
  // held out.
  const std::vector<std::string>& styles() const { return styles_; }
  int samples() const { return static_cast<int>(samples_.size()); }

  // The classifiers fitted on every sample whose content is not
  // `held_out_content`. FailedPrecondition when those samples hold fewer
  // than two styles (saying which); StyleClassifier::Fit's errors.
  absl::StatusOr<const HeldOutClassifiers*> ForContent(
      const std::string& held_out_content);

  // Both verdicts on `features` of a motion of `held_out_content`.
  // ForContent's errors and Predict's.
  absl::StatusOr<StyleJudgement> Judge(const std::string& held_out_content,
                                       const Eigen::VectorXd& features);

 private:
  std::vector<JudgeSample> samples_;
  std::vector<std::string> styles_;
  std::map<std::string, absl::StatusOr<HeldOutClassifiers>> fitted_;
};

}  // namespace gestyle::eval

#endif  // GESTYLE_EVAL_STYLE_JUDGE_H_
