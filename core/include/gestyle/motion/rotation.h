// Rotation conversions. All maths on rotations is done on quaternions;
// Euler angles exist only at the BVH boundary.
#ifndef GESTYLE_MOTION_ROTATION_H_
#define GESTYLE_MOTION_ROTATION_H_

#include <array>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/types/span.h"
#include "gestyle/motion/skeleton.h"

namespace gestyle::motion {

// Intrinsic Euler angles (radians) in `order`: q = R_a0(e0) R_a1(e1) R_a2(e2),
// the BVH convention for channels listed a0 a1 a2.
Eigen::Quaterniond EulerToQuaternion(const Eigen::Vector3d& angles,
                                     const std::array<Axis, 3>& order);

// Inverse of EulerToQuaternion. Of the equivalent angle triples (the two
// branches and their 2*pi wraps) returns the one nearest `hint` (radians,
// same order), so consecutive frames stay continuous. Exact at and near
// gimbal lock: the result always reproduces `q` as a rotation. At lock
// (|cos| of the middle angle below 1e-11, where only the sum or difference
// of the outer angles is defined) the first angle is taken from `hint`.
Eigen::Vector3d QuaternionToEuler(
    const Eigen::Quaterniond& q, const std::array<Axis, 3>& order,
    const Eigen::Vector3d& hint = Eigen::Vector3d::Zero());

// Log map: rotation vector (axis * angle). The quaternion's sign is kept,
// so angles run over [0, 2*pi): pass quaternions made continuous by
// MakeHemisphereContinuous to get a continuous rotation-vector curve.
Eigen::Vector3d QuaternionToRotationVector(const Eigen::Quaterniond& q);
// Exp map, exact inverse of the above (including the sign).
Eigen::Quaterniond RotationVectorToQuaternion(const Eigen::Vector3d& v);

// Returns q or -q, whichever is nearer `previous` (non-negative dot product).
Eigen::Quaterniond NearestHemisphere(const Eigen::Quaterniond& q,
                                     const Eigen::Quaterniond& previous);
// Flips signs in place so that consecutive quaternions have dot >= 0.
void MakeHemisphereContinuous(absl::Span<Eigen::Quaterniond> sequence);

// Swing-twist split about `axis` (unit): q = twist * swing, where twist is a
// rotation about `axis` and swing is the remainder (q applied as
// v' = q v q^-1, so the twist acts last, in the parent's frame).
struct SwingTwist {
  Eigen::Quaterniond swing;
  Eigen::Quaterniond twist;
  double twist_angle;  // signed, radians, in (-pi, pi]
};
SwingTwist SplitSwingTwist(
    const Eigen::Quaterniond& q,
    const Eigen::Vector3d& axis = Eigen::Vector3d::UnitY());

// Geodesic angle between two rotations, in [0, pi] radians.
double GeodesicAngle(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b);

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_ROTATION_H_
