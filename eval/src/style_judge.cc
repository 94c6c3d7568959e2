#include "gestyle/eval/style_judge.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/Geometry"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "gestyle/eval/quality.h"
#include "gestyle/model/config.h"
#include "gestyle/motion/dataset_names.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rotation.h"

namespace gestyle::eval {
namespace {

static_assert(kJudgeFps == model::kModelFps,
              "the judge reads motions as the evaluation loads them");
static_assert(kJudgeJoints == motion::kUpperJoints - 1,
              "every upper joint but the Hips");

constexpr const char* kDynamicsNames[kDynamicsValuesPerJoint] = {
    "speed mean", "speed std", "speed p90", "acceleration mean"};

// Population mean and standard deviation.
std::pair<double, double> MeanStd(absl::Span<const double> v) {
  double sum = 0;
  for (double x : v) sum += x;
  const double mean = sum / static_cast<double>(v.size());
  double sq = 0;
  for (double x : v) sq += (x - mean) * (x - mean);
  return {mean, std::sqrt(sq / static_cast<double>(v.size()))};
}

double LogDynamics(double value) { return std::log(kDynamicsFloor + value); }

// The feature indices `set` reads, as a first index and a count.
std::pair<int, int> FeatureRange(FeatureSet set) {
  return set == FeatureSet::kFull
             ? std::pair<int, int>{0, kStyleFeatures}
             : std::pair<int, int>{kPostureFeatures, kDynamicsFeatures};
}

absl::Status CheckFeatures(const Eigen::VectorXd& features,
                           const std::string& what) {
  if (features.size() != kStyleFeatures) {
    return absl::InvalidArgumentError(absl::StrCat(
        what, ": ", features.size(), " features, expected ", kStyleFeatures));
  }
  if (!features.allFinite()) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, ": a feature is not finite"));
  }
  return absl::OkStatus();
}

// Ledoit-Wolf shrinkage of the covariance of the (already centred) rows of
// `x` towards tr(S)/d I (Ledoit & Wolf 2004, as scikit-learn's
// ledoit_wolf_shrinkage computes it).
double LedoitWolfShrinkage(const Eigen::MatrixXd& x) {
  const double n = static_cast<double>(x.rows());
  const double d = static_cast<double>(x.cols());
  const Eigen::MatrixXd x2 = x.array().square().matrix();
  const double trace = x2.sum() / n;  // tr(S)
  const double mu = trace / d;
  const double beta_sum = (x2.transpose() * x2).sum();
  const double delta_sum = (x.transpose() * x).array().square().sum() / (n * n);
  double beta = (beta_sum / n - delta_sum) / (d * n);
  const double delta = (delta_sum - 2 * mu * trace + d * mu * mu) / d;
  if (!(delta > 0)) return 1.0;
  beta = std::min(beta, delta);
  return beta / delta;
}

}  // namespace

std::array<std::string_view, kJudgeJoints> JudgeJointNames() {
  std::array<std::string_view, kJudgeJoints> names;
  const motion::SkeletonProfile& profile = motion::BandaiProfile();
  for (int j = 0; j < kJudgeJoints; ++j) names[j] = profile.upper[j + 1];
  return names;
}

absl::StatusOr<Eigen::VectorXd> ComputeStyleFeatures(
    const motion::Motion& motion) {
  motion::Motion resampled;
  absl::StatusOr<ClipAtRate> prepared =
      PrepareClip(motion, kJudgeFps, "style features", &resampled);
  if (!prepared.ok()) return prepared.status();
  const motion::Motion* m = prepared->motion;
  const motion::ProfileBinding* binding = &prepared->binding;
  const int frames = m->num_frames;
  if (frames < kMinJudgeFrames) {
    return absl::InvalidArgumentError(absl::StrCat(
        "style features: ", frames, " frames at ", kJudgeFps,
        " fps, fewer than the ", kMinJudgeFrames, " an acceleration needs"));
  }
  for (const Eigen::Quaterniond& q : m->rotations) {
    if (!q.coeffs().allFinite()) {
      return absl::InvalidArgumentError(
          "style features: a rotation is not finite");
    }
  }

  // Body-frame rotations, frame-major: body[f * kJudgeJoints + j].
  const int joints = m->num_joints();
  std::vector<Eigen::Quaterniond> global(joints);
  std::vector<Eigen::Vector3d> positions(joints);
  std::vector<Eigen::Quaterniond> body(static_cast<size_t>(frames) *
                                       kJudgeJoints);
  for (int f = 0; f < frames; ++f) {
    motion::ForwardKinematics(m->skeleton, motion::FrameRotations(*m, f),
                              motion::FrameTranslations(*m, f),
                              absl::MakeSpan(positions),
                              absl::MakeSpan(global));
    const Eigen::Quaterniond heading_inverse =
        motion::SplitSwingTwist(global[binding->hips].normalized())
            .twist.conjugate();
    for (int j = 0; j < kJudgeJoints; ++j) {
      body[static_cast<size_t>(f) * kJudgeJoints + j] =
          (heading_inverse * global[binding->upper[j + 1]]).normalized();
    }
  }

  Eigen::VectorXd out(kStyleFeatures);
  std::vector<double> values(frames);
  std::vector<Eigen::Matrix3d> matrices(frames);
  const double span_seconds = static_cast<double>(kDynamicsStepFrames) / m->fps;
  const int velocities = frames - kDynamicsStepFrames;
  std::vector<Eigen::Vector3d> omega(velocities);
  std::vector<double> speed(velocities);
  std::vector<double> acceleration(velocities - kDynamicsStepFrames);
  for (int j = 0; j < kJudgeJoints; ++j) {
    auto at = [&](int f) -> const Eigen::Quaterniond& {
      return body[static_cast<size_t>(f) * kJudgeJoints + j];
    };
    for (int f = 0; f < frames; ++f) matrices[f] = at(f).toRotationMatrix();
    double* posture = out.data() + j * kPostureValuesPerJoint;
    for (int e = 0; e < 9; ++e) {
      // Column-major: entry (e % 3, e / 3), component e % 3 of axis e / 3.
      for (int f = 0; f < frames; ++f) values[f] = matrices[f].data()[e];
      const auto [mean, std] = MeanStd(values);
      posture[e] = mean;
      posture[9 + e] = std;
    }
    for (int t = 0; t < velocities; ++t) {
      Eigen::Quaterniond step = at(t + kDynamicsStepFrames) * at(t).conjugate();
      if (step.w() < 0) step.coeffs() = -step.coeffs();
      omega[t] = motion::QuaternionToRotationVector(step) / span_seconds;
      speed[t] = omega[t].norm();
    }
    for (size_t t = 0; t < acceleration.size(); ++t) {
      acceleration[t] =
          (omega[t + kDynamicsStepFrames] - omega[t]).norm() / span_seconds;
    }
    const auto [speed_mean, speed_std] = MeanStd(speed);
    double* dynamics =
        out.data() + kPostureFeatures + j * kDynamicsValuesPerJoint;
    dynamics[0] = LogDynamics(speed_mean);
    dynamics[1] = LogDynamics(speed_std);
    dynamics[2] = LogDynamics(*NearestRankPercentile(speed, kSpeedPercentile));
    dynamics[3] = LogDynamics(MeanStd(acceleration).first);
  }
  return out;
}

std::string StyleFeatureName(int index) {
  if (index < 0 || index >= kStyleFeatures) return "?";
  const auto names = JudgeJointNames();
  if (index < kPostureFeatures) {
    const int joint = index / kPostureValuesPerJoint;
    const int k = index % kPostureValuesPerJoint;
    const int e = k % 9;
    return absl::StrCat(std::string(names[joint]), " posture ",
                        k < 9 ? "mean" : "std", " R(", e % 3, ",", e / 3, ")");
  }
  const int d = index - kPostureFeatures;
  return absl::StrCat(std::string(names[d / kDynamicsValuesPerJoint]), " ",
                      kDynamicsNames[d % kDynamicsValuesPerJoint]);
}

std::string_view FeatureSetName(FeatureSet set) {
  return set == FeatureSet::kFull ? "full" : "dynamics";
}

absl::StatusOr<StyleClassifier> StyleClassifier::Fit(
    absl::Span<const LabelledFeatures> samples, FeatureSet set) {
  std::set<std::string> styles;
  for (size_t i = 0; i < samples.size(); ++i) {
    if (absl::Status s = CheckFeatures(
            samples[i].features, absl::StrCat("style classifier: sample ", i,
                                              " (", samples[i].style, ")"));
        !s.ok()) {
      return s;
    }
    styles.insert(samples[i].style);
  }
  if (styles.size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "style classifier: ", samples.size(), " samples of ", styles.size(),
        " style(s); two styles at least are needed"));
  }
  StyleClassifier c;
  c.set_ = set;
  c.classes_.assign(styles.begin(), styles.end());
  c.samples_ = static_cast<int>(samples.size());
  const auto [first, d] = FeatureRange(set);
  const int n = static_cast<int>(samples.size());
  const int k_classes = static_cast<int>(c.classes_.size());

  Eigen::MatrixXd x(n, d);
  std::vector<int> label(n);
  for (int i = 0; i < n; ++i) {
    x.row(i) = samples[i].features.segment(first, d).transpose();
    label[i] =
        static_cast<int>(std::lower_bound(c.classes_.begin(), c.classes_.end(),
                                          samples[i].style) -
                         c.classes_.begin());
  }
  c.mean_ = x.colwise().mean().transpose();
  x.rowwise() -= c.mean_.transpose();
  c.scale_ = (x.array().square().colwise().sum() / n).sqrt().transpose();
  for (int f = 0; f < d; ++f) {
    if (!(c.scale_[f] > 1e-12)) c.scale_[f] = 1.0;
  }
  x.array().rowwise() /= c.scale_.transpose().array();

  Eigen::MatrixXd means = Eigen::MatrixXd::Zero(d, k_classes);
  Eigen::VectorXd counts = Eigen::VectorXd::Zero(k_classes);
  for (int i = 0; i < n; ++i) {
    means.col(label[i]) += x.row(i).transpose();
    counts[label[i]] += 1;
  }
  for (int k = 0; k < k_classes; ++k) means.col(k) /= counts[k];
  Eigen::MatrixXd residual(n, d);
  for (int i = 0; i < n; ++i) {
    residual.row(i) = x.row(i) - means.col(label[i]).transpose();
  }
  const Eigen::MatrixXd scatter = residual.transpose() * residual / n;
  const double nu = scatter.trace() / d;
  Eigen::MatrixXd covariance = Eigen::MatrixXd::Identity(d, d);
  if (nu > 1e-12) {
    c.shrinkage_ =
        std::clamp(LedoitWolfShrinkage(residual), kMinShrinkage, 1.0);
    covariance = (1 - c.shrinkage_) * scatter;
    covariance.diagonal().array() += c.shrinkage_ * nu;
  } else {
    c.shrinkage_ = 1.0;  // every sample is its class mean
  }
  const Eigen::LLT<Eigen::MatrixXd> llt(covariance);
  assert(llt.info() == Eigen::Success && "shrunk covariance is positive");
  c.weights_ = llt.solve(means);
  c.bias_ = -0.5 * (means.array() * c.weights_.array()).colwise().sum();
  return c;
}

absl::StatusOr<StylePrediction> StyleClassifier::Predict(
    const Eigen::VectorXd& features) const {
  if (absl::Status s = CheckFeatures(features, "style classifier"); !s.ok()) {
    return s;
  }
  const auto [first, d] = FeatureRange(set_);
  const Eigen::VectorXd z =
      ((features.segment(first, d) - mean_).array() / scale_.array()).matrix();
  const Eigen::VectorXd scores = weights_.transpose() * z + bias_;
  StylePrediction out;
  Eigen::Index best = 0;
  const double top = scores.maxCoeff(&best);
  out.predicted = static_cast<int>(best);
  out.posterior.resize(scores.size());
  double sum = 0;
  for (Eigen::Index k = 0; k < scores.size(); ++k) {
    out.posterior[k] = std::exp(scores[k] - top);
    sum += out.posterior[k];
  }
  for (double& p : out.posterior) p /= sum;
  return out;
}

std::optional<double> JudgeVerdict::ScoreOf(std::string_view style) const {
  for (size_t k = 0; k < classes.size(); ++k) {
    if (classes[k] == style) return scores[k];
  }
  return std::nullopt;
}

StyleJudge::StyleJudge(std::vector<JudgeSample> samples) {
  std::set<std::string> styles;
  for (JudgeSample& s : samples) {
    if (s.style == motion::kNeutralStyle) continue;
    styles.insert(s.style);
    samples_.push_back(std::move(s));
  }
  styles_.assign(styles.begin(), styles.end());
}

absl::StatusOr<const HeldOutClassifiers*> StyleJudge::ForContent(
    const std::string& held_out_content) {
  auto it = fitted_.find(held_out_content);
  if (it == fitted_.end()) {
    std::vector<LabelledFeatures> training;
    std::set<std::string> styles;
    for (const JudgeSample& s : samples_) {
      if (s.content == held_out_content) continue;
      training.push_back(LabelledFeatures{s.style, s.features});
      styles.insert(s.style);
    }
    absl::StatusOr<HeldOutClassifiers> fitted;
    if (styles.size() < 2) {
      fitted = absl::FailedPreconditionError(absl::StrCat(
          "style judge: the real takes of contents other than '",
          held_out_content, "' hold ", styles.size(), " style(s) [",
          absl::StrJoin(styles, ", "), "]; two styles at least are needed"));
    } else {
      absl::StatusOr<StyleClassifier> full =
          StyleClassifier::Fit(training, FeatureSet::kFull);
      absl::StatusOr<StyleClassifier> dynamics =
          StyleClassifier::Fit(training, FeatureSet::kDynamics);
      if (!full.ok()) {
        fitted = full.status();
      } else if (!dynamics.ok()) {
        fitted = dynamics.status();
      } else {
        fitted = HeldOutClassifiers{*std::move(full), *std::move(dynamics)};
      }
    }
    it = fitted_.emplace(held_out_content, std::move(fitted)).first;
  }
  if (!it->second.ok()) return it->second.status();
  return &*it->second;
}

absl::StatusOr<StyleJudgement> StyleJudge::Judge(
    const std::string& held_out_content, const Eigen::VectorXd& features) {
  absl::StatusOr<const HeldOutClassifiers*> fitted =
      ForContent(held_out_content);
  if (!fitted.ok()) return fitted.status();
  StyleJudgement out;
  for (FeatureSet set : {FeatureSet::kFull, FeatureSet::kDynamics}) {
    const StyleClassifier& c =
        set == FeatureSet::kFull ? (*fitted)->full : (*fitted)->dynamics;
    absl::StatusOr<StylePrediction> p = c.Predict(features);
    if (!p.ok()) return p.status();
    JudgeVerdict& v = set == FeatureSet::kFull ? out.full : out.dynamics;
    v.classes = c.classes();
    v.scores = std::move(p->posterior);
    v.predicted = p->predicted;
  }
  return out;
}

}  // namespace gestyle::eval
