#include "gestyle/motion/rotation.h"

#include <array>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::motion {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kPi = std::numbers::pi;

const std::array<std::array<Axis, 3>, 6>& AllOrders() {
  static const std::array<std::array<Axis, 3>, 6> orders = {{
      {Axis::kX, Axis::kY, Axis::kZ},
      {Axis::kX, Axis::kZ, Axis::kY},
      {Axis::kY, Axis::kX, Axis::kZ},
      {Axis::kY, Axis::kZ, Axis::kX},
      {Axis::kZ, Axis::kX, Axis::kY},
      {Axis::kZ, Axis::kY, Axis::kX},
  }};
  return orders;
}

Vector3d Unit(Axis a) { return Vector3d::Unit(static_cast<int>(a)); }

Quaterniond RandomQuaternion(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Vector4d v(n(rng), n(rng), n(rng), n(rng));
  v.normalize();
  return Quaterniond(v[0], v[1], v[2], v[3]);
}

Vector3d RandomAxis(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Vector3d(n(rng), n(rng), n(rng)).normalized();
}

// Quaternion for an independent check: Eigen's own AngleAxis composition.
Quaterniond ComposeWithEigen(const Vector3d& e,
                             const std::array<Axis, 3>& order) {
  return Quaterniond(Eigen::AngleAxisd(e[0], Unit(order[0])) *
                     Eigen::AngleAxisd(e[1], Unit(order[1])) *
                     Eigen::AngleAxisd(e[2], Unit(order[2])));
}

TEST(EulerToQuaternionTest, MatchesIntrinsicCompositionForEveryOrder) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-kPi, kPi);
  for (const auto& order : AllOrders()) {
    for (int i = 0; i < 50; ++i) {
      const Vector3d e(u(rng), u(rng), u(rng));
      EXPECT_LT(GeodesicAngle(EulerToQuaternion(e, order),
                              ComposeWithEigen(e, order)),
                1e-12);
    }
  }
}

TEST(EulerToQuaternionTest, FirstChannelActsLast) {
  // ZXY with Z = 90 deg, X = 90 deg: the X turn takes +Y to +Z, then the Z
  // turn (about +Z) leaves it there; the other order would give -X.
  const Quaterniond q = EulerToQuaternion(Vector3d(kPi / 2, kPi / 2, 0.0),
                                          {Axis::kZ, Axis::kX, Axis::kY});
  EXPECT_LT((q * Vector3d::UnitY() - Vector3d::UnitZ()).norm(), 1e-12);
  // X alone by 90 deg takes +Y to +Z (right-handed).
  const Quaterniond x = EulerToQuaternion(Vector3d(kPi / 2, 0.0, 0.0),
                                          {Axis::kX, Axis::kY, Axis::kZ});
  EXPECT_LT((x * Vector3d::UnitY() - Vector3d::UnitZ()).norm(), 1e-12);
}

TEST(QuaternionToEulerTest, ReproducesRandomRotationsForEveryOrder) {
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-4.0, 4.0);
  for (const auto& order : AllOrders()) {
    for (int i = 0; i < 500; ++i) {
      const Quaterniond q = RandomQuaternion(rng);
      const Vector3d hint(u(rng), u(rng), u(rng));
      EXPECT_LT(GeodesicAngle(
                    EulerToQuaternion(QuaternionToEuler(q, order), order), q),
                1e-9);
      EXPECT_LT(
          GeodesicAngle(
              EulerToQuaternion(QuaternionToEuler(q, order, hint), order), q),
          1e-9);
    }
  }
}

TEST(QuaternionToEulerTest, ReproducesRotationsNearHalfTurn) {
  std::mt19937_64 rng(3);
  for (const auto& order : AllOrders()) {
    for (double delta : {0.0, 1e-12, 1e-9, 1e-6, 1e-3}) {
      for (int i = 0; i < 50; ++i) {
        const Quaterniond q(Eigen::AngleAxisd(kPi - delta, RandomAxis(rng)));
        EXPECT_LT(GeodesicAngle(
                      EulerToQuaternion(QuaternionToEuler(q, order), order), q),
                  1e-9)
            << "delta " << delta;
      }
    }
  }
}

TEST(QuaternionToEulerTest, ReproducesRotationsAtAndNearGimbalLock) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(-kPi, kPi);
  for (const auto& order : AllOrders()) {
    for (double sign : {1.0, -1.0}) {
      for (double delta : {0.0, 1e-14, 1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-2}) {
        for (int i = 0; i < 40; ++i) {
          const Vector3d e(u(rng), sign * (kPi / 2 - delta), u(rng));
          const Quaterniond q = EulerToQuaternion(e, order);
          const Vector3d hint(u(rng), u(rng), u(rng));
          for (const Vector3d& h : {Vector3d(Vector3d::Zero()), hint, e}) {
            const Vector3d back = QuaternionToEuler(q, order, h);
            EXPECT_LT(GeodesicAngle(EulerToQuaternion(back, order), q), 1e-9)
                << "delta " << delta << " e " << e.transpose();
          }
        }
      }
    }
  }
}

// With the original angles as hint, conversion returns them, up to the
// conditioning of the problem: near lock the split between the first and
// last angle is only known to ~1e-16 / cos(middle).
TEST(QuaternionToEulerTest, ReturnsOriginalAnglesWithOriginalAsHint) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-kPi, kPi);
  std::uniform_real_distribution<double> mid(-kPi / 2, kPi / 2);
  for (const auto& order : AllOrders()) {
    std::vector<Vector3d> cases;
    for (int i = 0; i < 300; ++i) cases.emplace_back(u(rng), mid(rng), u(rng));
    for (double delta : {1e-10, 1e-8, 1e-6, 1e-4}) {
      for (int i = 0; i < 20; ++i) {
        cases.emplace_back(u(rng), kPi / 2 - delta, u(rng));
        cases.emplace_back(u(rng), -kPi / 2 + delta, u(rng));
      }
    }
    // Far outside the principal ranges, and on the second branch.
    for (int i = 0; i < 50; ++i) {
      cases.emplace_back(u(rng) + 4 * kPi, u(rng) - 2 * kPi, u(rng) + 6 * kPi);
      cases.emplace_back(u(rng), kPi - mid(rng), u(rng));
    }
    for (const Vector3d& e : cases) {
      const double cos_mid = std::abs(std::cos(e[1]));
      const double tol = 1e-9 + 1e-15 / cos_mid;
      const Vector3d back =
          QuaternionToEuler(EulerToQuaternion(e, order), order, e);
      EXPECT_LT((back - e).cwiseAbs().maxCoeff(), tol)
          << "e " << e.transpose() << " back " << back.transpose();
    }
  }
}

TEST(QuaternionToEulerTest, PicksTheBranchAndWrapNearestTheHint) {
  const std::array<Axis, 3> zxy = {Axis::kZ, Axis::kX, Axis::kY};
  const Vector3d e(0.3, 0.4, -0.5);
  const Quaterniond q = EulerToQuaternion(e, zxy);
  const Vector3d other(e[0] + kPi, kPi - e[1], e[2] + kPi);
  EXPECT_LT((QuaternionToEuler(q, zxy) - e).norm(), 1e-12);
  EXPECT_LT(
      (QuaternionToEuler(q, zxy, other + Vector3d(0.1, -0.1, 0.1)) - other)
          .norm(),
      1e-12);
  const Vector3d wrapped = e + 2 * kPi * Vector3d(1, -1, 2);
  EXPECT_LT(
      (QuaternionToEuler(q, zxy, wrapped + Vector3d(0.2, 0.2, -0.2)) - wrapped)
          .norm(),
      1e-12);
}

TEST(QuaternionToEulerTest, StaysContinuousAlongAPathThroughGimbalLock) {
  // The middle angle sweeps across +90 deg while the others move; feeding
  // the previous answer as hint must give small steps throughout.
  const std::array<Axis, 3> zxy = {Axis::kZ, Axis::kX, Axis::kY};
  Vector3d prev = Vector3d::Zero();
  bool first = true;
  for (int i = 0; i <= 2000; ++i) {
    const double t = i / 2000.0;
    const Vector3d e(0.5 + 2.0 * t, kPi / 2 - 0.2 + 0.4 * t, -1.0 + 3.0 * t);
    const Quaterniond q = EulerToQuaternion(e, zxy);
    const Vector3d back = QuaternionToEuler(q, zxy, first ? e : prev);
    EXPECT_LT(GeodesicAngle(EulerToQuaternion(back, zxy), q), 1e-9);
    if (!first) {
      // A step of the path is ~2e-3 rad in every angle (>20x smaller than
      // any wrap or branch switch would produce away from lock).
      EXPECT_LT((back - prev).cwiseAbs().maxCoeff(), 0.05) << "step " << i;
    }
    prev = back;
    first = false;
  }
}

TEST(RotationVectorTest, MatchesAngleAxis) {
  const Vector3d axis = Vector3d(1, 2, -2).normalized();
  for (double angle : {1e-3, 0.5, 2.0, 3.0, kPi - 1e-9}) {
    const Quaterniond q(Eigen::AngleAxisd(angle, axis));
    EXPECT_LT((QuaternionToRotationVector(q) - angle * axis).norm(), 1e-12)
        << angle;
  }
}

TEST(RotationVectorTest, KeepsTheQuaternionSign) {
  // -q is the same rotation; its log turns 2*pi - theta the other way round
  // the axis, and exp returns -q, not q.
  const Vector3d axis = Vector3d(0, 1, 1).normalized();
  const Quaterniond q(Eigen::AngleAxisd(0.7, axis));
  const Quaterniond neg(-q.coeffs());
  const Vector3d v = QuaternionToRotationVector(neg);
  EXPECT_NEAR(v.norm(), 2 * kPi - 0.7, 1e-12);
  EXPECT_LT((v.normalized() + axis).norm(), 1e-12);
  EXPECT_LT((RotationVectorToQuaternion(v).coeffs() - neg.coeffs()).norm(),
            1e-14);
}

TEST(RotationVectorTest, ExpOfLogIsIdentityIncludingSign) {
  std::mt19937_64 rng(6);
  std::vector<Quaterniond> qs;
  for (int i = 0; i < 1000; ++i) qs.push_back(RandomQuaternion(rng));
  for (double angle : {0.0, 1e-300, 1e-20, 1e-14, 1e-9, 1e-6, 1e-4, kPi,
                       2 * kPi - 1e-4, 2 * kPi - 1e-9, 2 * kPi - 1e-14}) {
    qs.push_back(RotationVectorToQuaternion(angle * RandomAxis(rng)));
    Eigen::AngleAxisd aa(angle, RandomAxis(rng));
    qs.push_back(Quaterniond(aa));
  }
  qs.push_back(Quaterniond(-1, 0, 0, 0));
  for (const Quaterniond& q : qs) {
    const Quaterniond back =
        RotationVectorToQuaternion(QuaternionToRotationVector(q));
    EXPECT_LT((back.coeffs() - q.coeffs()).norm(), 1e-14)
        << q.coeffs().transpose();
  }
}

TEST(RotationVectorTest, LogOfExpIsIdentityBelowFullTurn) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> angle(0.0, 2 * kPi - 1e-6);
  std::vector<Vector3d> vs;
  for (int i = 0; i < 1000; ++i) vs.push_back(angle(rng) * RandomAxis(rng));
  for (double a : {0.0, 1e-15, 1e-10, 1e-5, 1e-4, 2e-4}) {
    vs.push_back(a * RandomAxis(rng));
  }
  for (const Vector3d& v : vs) {
    const Vector3d back =
        QuaternionToRotationVector(RotationVectorToQuaternion(v));
    // Relative accuracy near zero (series), absolute elsewhere; log near a
    // full turn is ill-conditioned in direction, so stop 1e-6 short of it.
    EXPECT_LT((back - v).norm(), 1e-9 * std::max(1e-6, v.norm()))
        << v.transpose();
  }
}

TEST(RotationVectorTest, SmallAnglesKeepRelativeAccuracy) {
  const Vector3d axis = Vector3d(3, -1, 2).normalized();
  for (double angle : {1e-15, 1e-11, 1e-9, 1e-7}) {
    const Quaterniond q(std::cos(angle / 2), std::sin(angle / 2) * axis.x(),
                        std::sin(angle / 2) * axis.y(),
                        std::sin(angle / 2) * axis.z());
    const Vector3d v = QuaternionToRotationVector(q);
    EXPECT_LT((v - angle * axis).norm(), 1e-14 * angle) << angle;
  }
}

TEST(HemisphereTest, NearestHemispherePicksNonNegativeDot) {
  const Quaterniond a(Eigen::AngleAxisd(0.3, Vector3d::UnitX()));
  const Quaterniond b(Eigen::AngleAxisd(0.4, Vector3d::UnitX()));
  const Quaterniond neg_b(-b.coeffs());
  EXPECT_EQ(NearestHemisphere(neg_b, a).coeffs(), b.coeffs());
  EXPECT_EQ(NearestHemisphere(b, a).coeffs(), b.coeffs());
}

TEST(HemisphereTest, MakeHemisphereContinuousFlipsOnlySigns) {
  std::vector<Quaterniond> original;
  for (int i = 0; i < 100; ++i) {
    original.emplace_back(Eigen::AngleAxisd(0.1 * i, Vector3d::UnitY()));
    if (i % 3 == 0) original.back().coeffs() *= -1.0;
  }
  std::vector<Quaterniond> seq = original;
  MakeHemisphereContinuous(absl::MakeSpan(seq));
  // The continuous curve is +-AngleAxis(0.1 i) with one sign throughout,
  // the sign of the first element (which is kept).
  EXPECT_EQ(seq[0].coeffs(), original[0].coeffs());
  const double sign = seq[0].w() < 0.0 ? -1.0 : 1.0;
  for (size_t i = 0; i < seq.size(); ++i) {
    const Quaterniond smooth(Eigen::AngleAxisd(0.1 * i, Vector3d::UnitY()));
    EXPECT_LT((seq[i].coeffs() - sign * smooth.coeffs()).norm(), 1e-15) << i;
    if (i > 0) {
      EXPECT_GE(seq[i].dot(seq[i - 1]), 0.0) << i;
    }
  }
}

TEST(SwingTwistTest, RecomposesAndSeparatesTheAxis) {
  std::mt19937_64 rng(8);
  for (int i = 0; i < 1000; ++i) {
    const Quaterniond q = RandomQuaternion(rng);
    const Vector3d axis = i % 2 ? Vector3d::UnitY() : RandomAxis(rng);
    const SwingTwist st = SplitSwingTwist(q, axis);
    EXPECT_LT(((st.twist * st.swing).coeffs() - q.coeffs()).norm(), 1e-14);
    // The twist turns about the axis only; the swing has no component
    // along it.
    EXPECT_LT((st.twist.vec() - st.twist.vec().dot(axis) * axis).norm(), 1e-14);
    EXPECT_LT(std::abs(st.swing.vec().dot(axis)), 1e-14);
    EXPECT_GT(st.twist_angle, -kPi);
    EXPECT_LE(st.twist_angle, kPi);
    const Quaterniond from_angle(Eigen::AngleAxisd(st.twist_angle, axis));
    EXPECT_LT(GeodesicAngle(from_angle, st.twist), 1e-12);
  }
}

TEST(SwingTwistTest, YawThenTiltSplitsIntoItsFactors) {
  for (double yaw : {-3.0, -1.0, 0.0, 0.5, 2.5, kPi}) {
    const Quaterniond twist(Eigen::AngleAxisd(yaw, Vector3d::UnitY()));
    const Quaterniond swing(
        Eigen::AngleAxisd(0.8, Vector3d(1, 0, 2).normalized()));
    const SwingTwist st = SplitSwingTwist(twist * swing);
    EXPECT_NEAR(st.twist_angle, yaw, 1e-12);
    EXPECT_LT(GeodesicAngle(st.swing, swing), 1e-12);
  }
}

TEST(SwingTwistTest, HalfTurnPerpendicularToAxisIsAllSwing) {
  const Quaterniond q(Eigen::AngleAxisd(kPi, Vector3d::UnitX()));
  const SwingTwist st = SplitSwingTwist(q);
  EXPECT_EQ(st.twist_angle, 0.0);
  EXPECT_LT(GeodesicAngle(st.swing, q), 1e-15);
}

TEST(GeodesicAngleTest, IsTheRelativeRotationAngle) {
  const Vector3d axis = Vector3d(1, 1, 0).normalized();
  const Quaterniond base(Eigen::AngleAxisd(1.0, Vector3d::UnitZ()));
  for (double angle : {0.0, 1e-10, 0.5, 3.0, kPi}) {
    const Quaterniond other =
        base * Quaterniond(Eigen::AngleAxisd(angle, axis));
    EXPECT_NEAR(GeodesicAngle(base, other), angle, 1e-12);
    EXPECT_NEAR(GeodesicAngle(base, Quaterniond(-other.coeffs())), angle,
                1e-12);
  }
  // Beyond a half turn the shorter way round is reported.
  EXPECT_NEAR(GeodesicAngle(Quaterniond::Identity(),
                            Quaterniond(Eigen::AngleAxisd(4.0, axis))),
              2 * kPi - 4.0, 1e-12);
}

}  // namespace
}  // namespace gestyle::motion
