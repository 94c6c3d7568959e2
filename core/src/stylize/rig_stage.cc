#include "rig_stage.h"

#include <cmath>
#include <cstdint>
#include <vector>

#include "absl/strings/str_format.h"

namespace gestyle::stylize {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

// A span of quaternions as the columns of their coefficients (Quaterniond is
// its four coefficients, contiguous).
using QuaternionColumns =
    Eigen::Map<const Eigen::Matrix<double, 4, Eigen::Dynamic>>;
using QuaternionColumnsOut =
    Eigen::Map<Eigen::Matrix<double, 4, Eigen::Dynamic>>;
static_assert(sizeof(Quaterniond) == 4 * sizeof(double));

// A quaternion a little off unit length (float rounding, half-precision or
// compressed transport: 1.002 ended streams before, issue 29 item 14) is
// normalised; one further off is not a rotation and refused.
constexpr double kUnitTolerance = 0.1;

}  // namespace

absl::Status CheckInputFrame(const motion::Skeleton& skeleton, int64_t index,
                             absl::Span<const Quaterniond> rotations,
                             const Vector3d& hips_translation,
                             absl::Span<double> norms_out) {
  const int input_joints = skeleton.num_joints();
  if (rotations.size() != static_cast<size_t>(input_joints)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "stream session: input frame %d has %d rotations, the skeleton has "
        "%d joints",
        index, rotations.size(), input_joints));
  }
  // All joints at once (the coefficients of the span as one 4 x joints
  // matrix), then, only for a refused frame, the joint to name.
  const QuaternionColumns q(rotations.data()->coeffs().data(), 4, input_joints);
  // The square roots over the whole row at once (the same bits as
  // colwise().norm(), whose roots are one at a time), and no separate
  // finiteness pass: a non-finite coefficient makes its norm inf or NaN,
  // which fails the tolerance.
  auto norms = Eigen::Map<Eigen::RowVectorXd>(norms_out.data(), input_joints);
  norms = q.colwise().squaredNorm();
  norms = norms.array().sqrt();
  if (!((norms.array() - 1.0).abs() < kUnitTolerance).all()) {
    for (int j = 0; j < input_joints; ++j) {
      if (!q.col(j).allFinite()) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "stream session: input frame %d: joint '%s': quaternion is not "
            "finite",
            index, skeleton.joint(j).name));
      }
      const double norm = q.col(j).norm();
      if (!(std::abs(norm - 1.0) < kUnitTolerance)) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "stream session: input frame %d: joint '%s': quaternion norm %g "
            "is not a rotation (|norm - 1| must be below %g; smaller drift "
            "is normalised)",
            index, skeleton.joint(j).name, norm, kUnitTolerance));
      }
    }
  }
  if (!hips_translation.allFinite()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "stream session: input frame %d: Hips translation is not finite",
        index));
  }
  return absl::OkStatus();
}

void NormalizeInputFrame(absl::Span<const Quaterniond> rotations,
                         absl::Span<const double> norms, Quaterniond* out) {
  const auto n = static_cast<Eigen::Index>(rotations.size());
  const QuaternionColumns q(rotations.data()->coeffs().data(), 4, n);
  const auto norm_row = Eigen::Map<const Eigen::RowVectorXd>(norms.data(), n);
  QuaternionColumnsOut(out->coeffs().data(), 4, n) =
      q.array().rowwise() / norm_row.array();
}

void RigStage::Allocate(int64_t max_pending) {
  const motion::Skeleton& rig = retargeter.rig();
  joints = rig.num_joints();
  hips = retargeter.info().binding.joint[0];
  capacity = max_pending + 1;
  content.assign(static_cast<size_t>(capacity * joints),
                 Quaterniond::Identity());
  content_hips.assign(static_cast<size_t>(capacity), Vector3d::Zero());
  translations.resize(joints);
  for (int j = 0; j < joints; ++j) translations[j] = rig.joint(j).offset;
  const int proxy_joints = retargeter.proxy().num_joints();
  model_translations.resize(proxy_joints);
  for (int j = 0; j < proxy_joints; ++j) {
    model_translations[j] = retargeter.proxy().joint(j).offset;
  }
  const motion::Skeleton& out_rig = retargeter.output_rig();
  out_joints = out_rig.num_joints();
  out_hips = retargeter.output_joint_of_rig()[hips];
  out_rotations.assign(out_joints, Quaterniond::Identity());
  out_translations.resize(out_joints);
  for (int j = 0; j < out_joints; ++j) {
    out_translations[j] = out_rig.joint(j).offset;
  }
}

std::vector<int64_t> RigStage::Capacities() const {
  return {static_cast<int64_t>(content.capacity()),
          static_cast<int64_t>(content_hips.capacity()),
          static_cast<int64_t>(translations.capacity()),
          static_cast<int64_t>(model_translations.capacity()),
          static_cast<int64_t>(out_rotations.capacity()),
          static_cast<int64_t>(out_translations.capacity())};
}

Vector3d RigStage::ToModel(int64_t index,
                           absl::Span<const Quaterniond> rotations,
                           absl::Span<const double> norms,
                           const Vector3d& hips_translation,
                           absl::Span<Quaterniond> model_rotations) {
  Quaterniond* in = Content(index);
  NormalizeInputFrame(rotations, norms, in);
  content_hips[static_cast<size_t>(index % capacity)] = hips_translation;
  translations[hips] = hips_translation;
  retargeter.ToModel(absl::MakeConstSpan(in, joints), translations,
                     model_rotations, absl::MakeSpan(model_translations));
  return model_translations[retargeter.proxy_hips()];
}

void RigStage::FromModel(OutputFrame* frame) {
  const int64_t n = frame->index;
  model_translations[retargeter.proxy_hips()] = frame->hips_translation;
  translations[hips] = content_hips[static_cast<size_t>(n % capacity)];
  retargeter.FromModel(frame->rotations, model_translations,
                       absl::MakeConstSpan(Content(n), joints), translations,
                       absl::MakeSpan(out_rotations),
                       absl::MakeSpan(out_translations));
  frame->rotations = out_rotations;
  frame->hips_translation = out_translations[out_hips];
}

}  // namespace gestyle::stylize
