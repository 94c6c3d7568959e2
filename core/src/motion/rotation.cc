#include "gestyle/motion/rotation.h"

#include <cmath>
#include <numbers>

namespace gestyle::motion {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kTwoPi = 2.0 * std::numbers::pi;

// Below this |cos(middle angle)| the split between the first and last angle
// carries no information (atan2 of rounding noise); the first angle is then
// taken from the hint. Moving along the lock continuum at this distance from
// lock changes the rotation by at most 2*pi*kLockCos, far below 1e-9 rad.
constexpr double kLockCos = 1e-11;

int Index(Axis a) { return static_cast<int>(a); }

Eigen::Quaterniond AxisRotation(Axis axis, double angle) {
  const double h = 0.5 * angle;
  Eigen::Quaterniond q(std::cos(h), 0.0, 0.0, 0.0);
  q.vec()[Index(axis)] = std::sin(h);
  return q;
}

// The angle of `q` about coordinate axis `axis` (its projection onto the
// one-parameter subgroup), in (-pi, pi].
double AngleAbout(const Eigen::Quaterniond& q, Axis axis) {
  double x = q.vec()[Index(axis)];
  double w = q.w();
  if (w < 0.0) {
    x = -x;
    w = -w;
  }
  return 2.0 * std::atan2(x, w);
}

// x + 2*pi*k nearest `target`.
double WrapNear(double x, double target) {
  return x + kTwoPi * std::round((target - x) / kTwoPi);
}

Eigen::Vector3d WrapNear(const Eigen::Vector3d& e,
                         const Eigen::Vector3d& target) {
  return {WrapNear(e[0], target[0]), WrapNear(e[1], target[1]),
          WrapNear(e[2], target[2])};
}

}  // namespace

Eigen::Quaterniond EulerToQuaternion(const Eigen::Vector3d& angles,
                                     const std::array<Axis, 3>& order) {
  return AxisRotation(order[0], angles[0]) * AxisRotation(order[1], angles[1]) *
         AxisRotation(order[2], angles[2]);
}

Eigen::Vector3d QuaternionToEuler(const Eigen::Quaterniond& q_in,
                                  const std::array<Axis, 3>& order,
                                  const Eigen::Vector3d& hint) {
  const Eigen::Quaterniond q = q_in.normalized();
  const Eigen::Matrix3d r = q.toRotationMatrix();
  const int i = Index(order[0]);
  const int j = Index(order[1]);
  const int k = Index(order[2]);
  // For R = R_i(a) R_j(b) R_k(c): R(i,k) = s sin b, R(j,k) = -s sin a cos b,
  // R(k,k) = cos a cos b, R(i,j) = -s cos b sin c, R(i,i) = cos b cos c,
  // with s = +1 for cyclic orders (XYZ, YZX, ZXY) and -1 otherwise.
  const double s = ((j - i + 3) % 3 == 1) ? 1.0 : -1.0;
  // atan2 against the cos b estimate keeps b accurate at lock, where asin
  // of R(i,k) would lose half the digits.
  const double cos_b = std::hypot(r(i, i), r(i, j));
  const double b = std::atan2(s * r(i, k), cos_b);
  const double sa_cb = -s * r(j, k);
  const double ca_cb = r(k, k);
  double a;
  if (std::hypot(sa_cb, ca_cb) < kLockCos) {
    a = hint[0];
  } else {
    a = std::atan2(sa_cb, ca_cb);
  }
  // c from the residual rotation: whatever error a carries near lock, the
  // last angle absorbs it, so the triple reproduces q.
  const Eigen::Quaterniond residual =
      (AxisRotation(order[0], a) * AxisRotation(order[1], b)).conjugate() * q;
  const double c = AngleAbout(residual, order[2]);

  // The other branch: R_i(a+pi) R_j(pi-b) R_k(c+pi) is the same rotation.
  const Eigen::Vector3d first = WrapNear(Eigen::Vector3d(a, b, c), hint);
  const Eigen::Vector3d second =
      WrapNear(Eigen::Vector3d(a + kPi, kPi - b, c + kPi), hint);
  return (first - hint).squaredNorm() <= (second - hint).squaredNorm() ? first
                                                                       : second;
}

Eigen::Vector3d QuaternionToRotationVector(const Eigen::Quaterniond& q) {
  const Eigen::Vector3d v = q.vec();
  const double n = v.norm();
  const double w = q.w();
  if (n < 1e-8) {
    if (w > 0.0) {
      // 2 atan(n / w) / n = (2 / w) (1 - n^2 / (3 w^2) + ...); the next term
      // is below 1e-32 relative here.
      const double x = n / w;
      return v * ((2.0 / w) * (1.0 - x * x / 3.0));
    }
    if (n == 0.0) {
      // q = -1: a full turn, any axis.
      return Eigen::Vector3d(kTwoPi, 0.0, 0.0);
    }
  }
  // Angle in [0, 2*pi]: the sign of w decides which side of pi.
  return v * (2.0 * std::atan2(n, w) / n);
}

Eigen::Quaterniond RotationVectorToQuaternion(const Eigen::Vector3d& v) {
  const double theta = v.norm();
  const double h = 0.5 * theta;
  double sinc_half;  // sin(theta / 2) / theta
  if (theta < 1e-4) {
    const double t2 = theta * theta;
    sinc_half = 0.5 - t2 / 48.0 + t2 * t2 / 3840.0;
  } else {
    sinc_half = std::sin(h) / theta;
  }
  Eigen::Quaterniond q;
  q.w() = std::cos(h);
  q.vec() = v * sinc_half;
  return q;
}

Eigen::Quaterniond NearestHemisphere(const Eigen::Quaterniond& q,
                                     const Eigen::Quaterniond& previous) {
  if (q.dot(previous) < 0.0) return Eigen::Quaterniond(-q.coeffs());
  return q;
}

void MakeHemisphereContinuous(absl::Span<Eigen::Quaterniond> sequence) {
  for (size_t i = 1; i < sequence.size(); ++i) {
    sequence[i] = NearestHemisphere(sequence[i], sequence[i - 1]);
  }
}

SwingTwist SplitSwingTwist(const Eigen::Quaterniond& q,
                           const Eigen::Vector3d& axis) {
  const double p = q.vec().dot(axis);
  double w = q.w();
  double s = p;
  const double norm = std::hypot(w, s);
  SwingTwist out;
  if (norm < 1e-12) {
    // A half turn about an axis perpendicular to `axis`: the twist is not
    // defined, so all of q is swing.
    out.twist = Eigen::Quaterniond::Identity();
    out.twist_angle = 0.0;
    out.swing = q;
    return out;
  }
  w /= norm;
  s /= norm;
  // Canonical twist with w >= 0 so that its angle lies in (-pi, pi].
  if (w < 0.0 || (w == 0.0 && s < 0.0)) {
    w = -w;
    s = -s;
  }
  out.twist.w() = w;
  out.twist.vec() = s * axis;
  out.twist_angle = 2.0 * std::atan2(s, w);
  out.swing = out.twist.conjugate() * q;
  return out;
}

double GeodesicAngle(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  const Eigen::Quaterniond d = a.conjugate() * b;
  return 2.0 * std::atan2(d.vec().norm(), std::abs(d.w()));
}

}  // namespace gestyle::motion
