#include "gestyle/motion/representation.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <optional>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/rotation.h"

namespace gestyle::motion {
namespace {

constexpr int kProfileJoints = kUpperJoints + kLowerJoints;

absl::StatusOr<int> FindJoint(const Skeleton& skeleton,
                              const SkeletonProfile& profile,
                              std::string_view name) {
  const std::optional<int> index = skeleton.Find(name);
  if (!index.has_value()) {
    return absl::NotFoundError(absl::StrFormat(
        "skeleton lacks joint \"%s\" of profile \"%s\"", name, profile.name));
  }
  return *index;
}

absl::Status CheckArrays(const Motion& motion, std::string_view what) {
  const size_t expected = static_cast<size_t>(std::max(motion.num_frames, 0)) *
                          static_cast<size_t>(motion.num_joints());
  if (motion.num_frames < 0 || motion.rotations.size() != expected ||
      motion.translations.size() != expected) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: motion holds %d rotations and %d translations, expected %d "
        "frames x %d joints",
        what, motion.rotations.size(), motion.translations.size(),
        motion.num_frames, motion.num_joints()));
  }
  return absl::OkStatus();
}

// Rotation of the Hips' parent in world space (identity for a root Hips).
Eigen::Quaterniond HipsParentRotation(
    const Skeleton& skeleton, int hips,
    absl::Span<const Eigen::Quaterniond> local_rotations) {
  const int parent = skeleton.parent(hips);
  if (parent < 0) return Eigen::Quaterniond::Identity();
  return GlobalRotation(skeleton, local_rotations, parent);
}

// ---- Batched per-frame maths on RepresentationLanes.
//
// The loops below are written so that GCC vectorises them at -O3 without
// -ffast-math: every conditional is a bit-pattern select (with the default
// -ftrapping-math, GCC if-converts no floating-point `?:`), and square roots
// go through Eigen's packet sqrt (a libm call may set errno, which keeps the
// loop scalar). Accuracy is that of libm (a few ulp): the log map's atan and
// the exp map's sin and cos are the Cephes double-precision kernels.
//
// Lanes: 0..12 the upper joints (0 the Hips, whose lane holds its swing),
// 13 the Hips twist, 14..21 the lower joints, 22..23 padding. The first
// kUpperLanes lanes are what the model's encoder reads (plus two lower
// joints, to fill the vectors).

using Lanes = RepresentationLanes;
constexpr int kLanes = Lanes::kCount;
constexpr int kTwistLane = kUpperJoints;
constexpr int kFirstLowerLane = kUpperJoints + 1;
constexpr int kEndLowerLane = kFirstLowerLane + kLowerJoints;
constexpr int kUpperLanes = 16;
static_assert(kEndLowerLane <= kLanes && kLanes % 4 == 0 &&
              kUpperLanes % 4 == 0 && kUpperLanes > kTwistLane);

constexpr double kPi = std::numbers::pi;
constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr uint64_t kSignBit = uint64_t{1} << 63;

// The lanes of the profile joints, in channel order.
constexpr int UpperLane(int i) { return i; }
constexpr int LowerLane(int i) { return kFirstLowerLane + i; }

// c ? a : b.
inline double Select(bool c, double a, double b) {
  const uint64_t mask = -static_cast<uint64_t>(c);
  return std::bit_cast<double>((std::bit_cast<uint64_t>(a) & mask) |
                               (std::bit_cast<uint64_t>(b) & ~mask));
}

// x with its sign bit xor-ed with `sign` (0 or kSignBit).
inline double XorSign(double x, uint64_t sign) {
  return std::bit_cast<double>(std::bit_cast<uint64_t>(x) ^ sign);
}

void SetIdentity(Lanes& q, int lane) {
  q.x[lane] = 0.0;
  q.y[lane] = 0.0;
  q.z[lane] = 0.0;
  q.w[lane] = 1.0;
}

void SetLane(Lanes& q, int lane, const Eigen::Quaterniond& v) {
  q.x[lane] = v.x();
  q.y[lane] = v.y();
  q.z[lane] = v.z();
  q.w[lane] = v.w();
}

Eigen::Quaterniond GetLane(const Lanes& q, int lane) {
  return Eigen::Quaterniond(q.w[lane], q.x[lane], q.y[lane], q.z[lane]);
}

// |(x, y, z)| of the first N lanes, in blocks of 4: at that width Eigen's
// packet sqrt is the exact instruction on every ISA (its 8-wide AVX-512 one
// is a fast-math approximation that flushes denormals).
template <int N>
void VectorNorms(const Lanes& v, std::array<double, kLanes>& norm) {
  static_assert(N % 4 == 0 && N <= kLanes);
  using Block = Eigen::Array<double, 4, 1>;
  using ConstMap = Eigen::Map<const Block, Eigen::Aligned32>;
  for (int i = 0; i < N; i += 4) {
    const ConstMap x(v.x.data() + i), y(v.y.data() + i), z(v.z.data() + i);
    Eigen::Map<Block, Eigen::Aligned32>(norm.data() + i) =
        (x.square() + y.square() + z.square()).sqrt();
  }
}

// rel = a b (Hamilton product, as Eigen's operator*) per lane, sign-flipped
// where it is nearer -previous (NearestHemisphere); previous = rel.
template <int N>
void RelativeFollowingHemisphere(const Lanes& a, const Lanes& b, Lanes& rel,
                                 Lanes& previous) {
  for (int i = 0; i < N; ++i) {
    const double w =
        a.w[i] * b.w[i] - a.x[i] * b.x[i] - a.y[i] * b.y[i] - a.z[i] * b.z[i];
    const double x =
        a.w[i] * b.x[i] + a.x[i] * b.w[i] + a.y[i] * b.z[i] - a.z[i] * b.y[i];
    const double y =
        a.w[i] * b.y[i] + a.y[i] * b.w[i] + a.z[i] * b.x[i] - a.x[i] * b.z[i];
    const double z =
        a.w[i] * b.z[i] + a.z[i] * b.w[i] + a.x[i] * b.y[i] - a.y[i] * b.x[i];
    const double dot = x * previous.x[i] + y * previous.y[i] +
                       z * previous.z[i] + w * previous.w[i];
    const uint64_t flip = -static_cast<uint64_t>(dot < 0.0) & kSignBit;
    previous.x[i] = rel.x[i] = XorSign(x, flip);
    previous.y[i] = rel.y[i] = XorSign(y, flip);
    previous.z[i] = rel.z[i] = XorSign(z, flip);
    previous.w[i] = rel.w[i] = XorSign(w, flip);
  }
}

// Cephes atan: atan(t) = t + t z P(z) / Q(z), z = t^2, for |t| <= 0.66.
constexpr std::array<double, 5> kAtanP = {
    -8.750608600031904122785e-1, -1.615753718733365076637e1,
    -7.500855792314704667340e1, -1.228866684490136173410e2,
    -6.485021904942025371773e1};
constexpr std::array<double, 5> kAtanQ = {
    2.485846490142306297962e1, 1.650270098316988542046e2,
    4.328810604912902668951e2, 4.853903996359136964868e2,
    1.945506571482613964425e2};  // Q is monic: z^5 + kAtanQ[0] z^4 + ...

constexpr double kTanPiOver8 = 0.41421356237309504880;

// Log map of the first N lanes (QuaternionToRotationVector, sign kept, angle
// in [0, 2 pi]) into (r.x, r.y, r.z). With n = |v|, a = |w|, lo = min(n, a)
// and hi = max(n, a): atan2(lo, hi) = atan(lo / hi), or pi/4 +
// atan((lo - hi) / (lo + hi)) above tan(pi/8), so that the atan argument t
// has |t| <= tan(pi/8); then atan2(n, a) is that or pi/2 minus it, and
// atan2(n, w) = pi - atan2(n, a) for w < 0. The half angle is therefore
// c0 + s (base + atan(t)) with c0 in {0, pi/2, pi} and s = +-1, and with
// atan(t) = t (Q + z P) / Q the rotation vector's scale 2 half / n needs
// one division, as t does: the divider (shared with sqrt) is what bounds
// this loop.
template <int N>
void LogMap(const Lanes& q, Lanes& r) {
  alignas(32) std::array<double, kLanes> vnorm;
  VectorNorms<N>(q, vnorm);
  for (int i = 0; i < N; ++i) {
    const double n = vnorm[i];
    const double w = q.w[i];
    const double a = std::abs(w);
    const double lo = std::min(n, a);
    const double hi = std::max(n, a);
    const bool reduce = lo > kTanPiOver8 * hi;
    const double num = Select(reduce, lo - hi, lo);
    const double den = Select(reduce, lo + hi, hi);  // 0 for a zero quaternion
    const double t = num / Select(den > 0.0, den, 1.0);
    const double base = Select(reduce, 0.25 * kPi, 0.0);
    const double z = t * t;
    const double p =
        (((kAtanP[0] * z + kAtanP[1]) * z + kAtanP[2]) * z + kAtanP[3]) * z +
        kAtanP[4];
    const double d =
        ((((z + kAtanQ[0]) * z + kAtanQ[1]) * z + kAtanQ[2]) * z + kAtanQ[3]) *
            z +
        kAtanQ[4];
    // (c0, s) by the case: n <= a, w >= 0: (0, +); n > a, w >= 0: (pi/2, -);
    // n <= a, w < 0: (pi, -); n > a, w < 0: (pi/2, +).
    const bool small = n <= a;
    const bool positive = w >= 0.0;
    const double c0 = Select(small, Select(positive, 0.0, kPi), 0.5 * kPi);
    const uint64_t negative =
        -static_cast<uint64_t>(small != positive) & kSignBit;
    // half = (c0 + s base) + s t (d + z p) / d.
    const double numerator =
        (c0 + XorSign(base, negative)) * d + XorSign(t, negative) * (d + z * p);
    // At n = 0 the vector is zero (w > 0) or, for q = -1, a full turn about
    // x; below, well conditioned down to the smallest n (~2 n / w).
    const double scale = 2.0 * numerator / (d * Select(n > 0.0, n, 1.0));
    const bool full_turn = (n == 0.0) & !(w > 0.0);
    r.x[i] = Select(full_turn, kTwoPi, q.x[i] * scale);
    r.y[i] = Select(full_turn, 0.0, q.y[i] * scale);
    r.z[i] = Select(full_turn, 0.0, q.z[i] * scale);
  }
}

// Cephes sin and cos on [-pi/4, pi/4]; the reduction subtracts j pi/2 in
// three parts (pi/2 = kPio2[0] + kPio2[1] + kPio2[2], the first two short
// enough that j kPio2[k] is exact for j < 2^29).
constexpr std::array<double, 6> kSin = {
    1.58962301576546568060e-10, -2.50507477628578072866e-8,
    2.75573136213857245213e-6,  -1.98412698295895385996e-4,
    8.33333333332211858878e-3,  -1.66666666666666307295e-1};
constexpr std::array<double, 6> kCos = {
    -1.13585365213876817300e-11, 2.08757008419747316778e-9,
    -2.75573141792967388112e-7,  2.48015872888517045348e-5,
    -1.38888888888730564116e-3,  4.16666666666665929218e-2};
constexpr std::array<double, 3> kPio2 = {1.57079625129699707031e+0,
                                         7.54978941586159635336e-8,
                                         5.39030285815811905290e-15};
// Adding 1.5 * 2^52 rounds to an integer, which the low mantissa bits hold.
constexpr double kRoundingShift = 6755399441055744.0;
// Half angles up to here take the reduction above; larger ones (or NaN)
// take libm.
constexpr double kMaxReducedHalfAngle = 1e8;

// out = a exp(v) per lane (RotationVectorToQuaternion of (v.x, v.y, v.z);
// v.w is ignored).
void ExpMapTimes(const Lanes& a, const Lanes& v, Lanes& out) {
  alignas(32) std::array<double, kLanes> theta;
  VectorNorms<kLanes>(v, theta);
  uint64_t unreduced = 0;  // an integer: a bool reduction stays scalar
  for (int i = 0; i < kLanes; ++i) {
    const double h = 0.5 * theta[i];
    unreduced |= static_cast<uint64_t>(!(h <= kMaxReducedHalfAngle));
    const double shifted = h * (2.0 / kPi) + kRoundingShift;
    const uint64_t quadrant = std::bit_cast<uint64_t>(shifted);
    const double j = shifted - kRoundingShift;
    const double rr = ((h - j * kPio2[0]) - j * kPio2[1]) - j * kPio2[2];
    const double z = rr * rr;
    const double s =
        rr + rr * z *
                 (((((kSin[0] * z + kSin[1]) * z + kSin[2]) * z + kSin[3]) * z +
                   kSin[4]) *
                      z +
                  kSin[5]);
    const double c =
        1.0 - 0.5 * z +
        z * z *
            (((((kCos[0] * z + kCos[1]) * z + kCos[2]) * z + kCos[3]) * z +
              kCos[4]) *
                 z +
             kCos[5]);
    // sin(h), cos(h) for h = j pi/2 + rr by the quadrant j mod 4.
    const bool odd = (quadrant & 1) != 0;
    const double sin_h = XorSign(Select(odd, c, s), (quadrant & 2) << 62);
    const double cos_h = XorSign(Select(odd, s, c), ((quadrant + 1) & 2) << 62);
    // sin(theta / 2) / theta, -> 1/2 at theta = 0.
    const double sinc_half = Select(
        theta[i] > 0.0, sin_h / Select(theta[i] > 0.0, theta[i], 1.0), 0.5);
    const double bw = cos_h;
    const double bx = v.x[i] * sinc_half;
    const double by = v.y[i] * sinc_half;
    const double bz = v.z[i] * sinc_half;
    out.w[i] = a.w[i] * bw - a.x[i] * bx - a.y[i] * by - a.z[i] * bz;
    out.x[i] = a.w[i] * bx + a.x[i] * bw + a.y[i] * bz - a.z[i] * by;
    out.y[i] = a.w[i] * by + a.y[i] * bw + a.z[i] * bx - a.x[i] * bz;
    out.z[i] = a.w[i] * bz + a.z[i] * bw + a.x[i] * by - a.y[i] * bx;
  }
  if (unreduced == 0) return;
  for (int i = 0; i < kLanes; ++i) {
    const double h = 0.5 * theta[i];
    if (h <= kMaxReducedHalfAngle) continue;
    const double sinc_half = std::sin(h) / theta[i];
    const Eigen::Quaterniond e(std::cos(h), v.x[i] * sinc_half,
                               v.y[i] * sinc_half, v.z[i] * sinc_half);
    SetLane(out, i, GetLane(a, i) * e);
  }
}

// The skeleton joint of each lane, -1 for the twist lane and padding.
std::array<int, kLanes> LaneJoints(const ProfileBinding& binding) {
  std::array<int, kLanes> joints;
  joints.fill(-1);
  for (int i = 0; i < kUpperJoints; ++i)
    joints[UpperLane(i)] = binding.upper[i];
  for (int i = 0; i < kLowerJoints; ++i)
    joints[LowerLane(i)] = binding.lower[i];
  return joints;
}

// Channels 3i..3i+2 of `channels` are lane first_lane + i of (x, y, z),
// for i < joints.
void WriteChannels(const Lanes& r, int first_lane, int joints,
                   absl::Span<float> channels) {
  for (int i = 0; i < joints; ++i) {
    channels[3 * i + 0] = static_cast<float>(r.x[first_lane + i]);
    channels[3 * i + 1] = static_cast<float>(r.y[first_lane + i]);
    channels[3 * i + 2] = static_cast<float>(r.z[first_lane + i]);
  }
}
void ReadChannels(absl::Span<const float> channels, int first_lane, int joints,
                  Lanes& v) {
  for (int i = 0; i < joints; ++i) {
    v.x[first_lane + i] = channels[3 * i + 0];
    v.y[first_lane + i] = channels[3 * i + 1];
    v.z[first_lane + i] = channels[3 * i + 2];
  }
}

// `reference` (or its inverse) in lanes, identity in the Hips lane, the
// twist lane and padding.
Lanes ReferenceLanes(const ReferencePose& reference, bool inverse) {
  Lanes out;
  for (int i = 0; i < kLanes; ++i) SetIdentity(out, i);
  auto set = [&](int lane, const Eigen::Quaterniond& q) {
    SetLane(out, lane, inverse ? q.conjugate() : q);
  };
  for (int i = 1; i < kUpperJoints; ++i) set(UpperLane(i), reference.upper[i]);
  for (int i = 0; i < kLowerJoints; ++i) set(LowerLane(i), reference.lower[i]);
  return out;
}

}  // namespace

const SkeletonProfile& BandaiProfile() {
  static const SkeletonProfile profile = {
      .name = "bandai-namco-1",
      .upper = {"Hips", "Spine", "Chest", "Neck", "Head", "Shoulder_L",
                "UpperArm_L", "LowerArm_L", "Hand_L", "Shoulder_R",
                "UpperArm_R", "LowerArm_R", "Hand_R"},
      .lower = {"UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L", "UpperLeg_R",
                "LowerLeg_R", "Foot_R", "Toes_R"},
      .feet = {"Foot_L", "Toes_L", "Foot_R", "Toes_R"},
      .hand_left = "Hand_L",
      .hand_right = "Hand_R",
  };
  return profile;
}

absl::StatusOr<ProfileBinding> ProfileBinding::Bind(
    const Skeleton& skeleton, const SkeletonProfile& profile) {
  ProfileBinding b;
  for (int i = 0; i < kUpperJoints; ++i) {
    absl::StatusOr<int> j = FindJoint(skeleton, profile, profile.upper[i]);
    if (!j.ok()) return j.status();
    b.upper[i] = *j;
  }
  for (int i = 0; i < kLowerJoints; ++i) {
    absl::StatusOr<int> j = FindJoint(skeleton, profile, profile.lower[i]);
    if (!j.ok()) return j.status();
    b.lower[i] = *j;
  }
  for (int i = 0; i < kFootJoints; ++i) {
    absl::StatusOr<int> j = FindJoint(skeleton, profile, profile.feet[i]);
    if (!j.ok()) return j.status();
    b.feet[i] = *j;
  }
  absl::StatusOr<int> left = FindJoint(skeleton, profile, profile.hand_left);
  if (!left.ok()) return left.status();
  absl::StatusOr<int> right = FindJoint(skeleton, profile, profile.hand_right);
  if (!right.ok()) return right.status();
  b.hips = b.upper[0];
  b.hand_left = *left;
  b.hand_right = *right;
  return b;
}

ReferencePose ReferencePose::Identity() {
  ReferencePose r;
  r.upper.fill(Eigen::Quaterniond::Identity());
  r.lower.fill(Eigen::Quaterniond::Identity());
  return r;
}

ReferencePose MeanReferencePose(absl::Span<const Motion* const> motions,
                                const ProfileBinding& binding) {
  std::array<int, kProfileJoints> joints;
  std::copy(binding.upper.begin(), binding.upper.end(), joints.begin());
  std::copy(binding.lower.begin(), binding.lower.end(),
            joints.begin() + kUpperJoints);
  int max_joint = 0;
  for (int j : joints) max_joint = std::max(max_joint, j);

  std::array<Eigen::Vector4d, kProfileJoints> sum;
  std::array<Eigen::Vector4d, kProfileJoints> first;
  sum.fill(Eigen::Vector4d::Zero());
  bool have_first = false;
  for (const Motion* motion : motions) {
    if (motion == nullptr || motion->num_joints() <= max_joint ||
        !CheckArrays(*motion, "MeanReferencePose").ok()) {
      continue;
    }
    for (int f = 0; f < motion->num_frames; ++f) {
      for (int k = 0; k < kProfileJoints; ++k) {
        const Eigen::Vector4d q = motion->rotation(f, joints[k]).coeffs();
        if (!have_first) first[k] = q;
        sum[k] += q.dot(first[k]) < 0.0 ? -q : q;
      }
      have_first = true;
    }
  }
  ReferencePose out = ReferencePose::Identity();
  for (int k = 0; k < kProfileJoints; ++k) {
    const double norm = sum[k].norm();
    if (!have_first || !(norm > 1e-12)) continue;
    Eigen::Quaterniond mean;
    mean.coeffs() = sum[k] / norm;
    if (k < kUpperJoints) {
      out.upper[k] = mean;
    } else {
      out.lower[k - kUpperJoints] = mean;
    }
  }
  return out;
}

RepresentationEncoder::RepresentationEncoder(const Skeleton& skeleton,
                                             const ProfileBinding& binding,
                                             const ReferencePose& reference)
    : skeleton_(&skeleton),
      binding_(binding),
      lane_joints_(LaneJoints(binding)),
      hips_reference_inverse_(reference.upper[0].conjugate()),
      reference_inverse_(ReferenceLanes(reference, /*inverse=*/true)) {
  Reset();
}

void RepresentationEncoder::Reset() {
  for (int i = 0; i < kLanes; ++i) SetIdentity(previous_, i);
}

template <int N>
double RepresentationEncoder::EncodeLanes(
    absl::Span<const Eigen::Quaterniond> local_rotations, Lanes& r) {
  // The Hips: SplitSwingTwist of h about world up, with the twist angle left
  // to the log map of the twist lane (2 atan2(s, w) for w >= 0).
  const Eigen::Quaterniond h =
      HipsParentRotation(*skeleton_, binding_.hips, local_rotations) *
      local_rotations[binding_.hips] * hips_reference_inverse_;
  double tw = h.w();
  double ts = h.y();
  const double norm = std::sqrt(tw * tw + ts * ts);
  Lanes q;
  if (norm < 1e-12) {
    // A half turn about a horizontal axis: no twist, all swing.
    tw = 1.0;
    ts = 0.0;
    SetLane(q, 0, h);
  } else {
    tw /= norm;
    ts /= norm;
    if (tw < 0.0 || (tw == 0.0 && ts < 0.0)) {
      tw = -tw;
      ts = -ts;
    }
    SetLane(q, 0, Eigen::Quaterniond(tw, 0.0, -ts, 0.0) * h);
  }
  for (int i = 1; i < N; ++i) {
    const int joint = lane_joints_[i];
    if (joint >= 0) {
      SetLane(q, i, local_rotations[joint]);
    } else {
      SetIdentity(q, i);
    }
  }
  q.x[kTwistLane] = ts;
  q.y[kTwistLane] = 0.0;
  q.z[kTwistLane] = 0.0;
  q.w[kTwistLane] = tw;

  Lanes rel;
  RelativeFollowingHemisphere<N>(reference_inverse_, q, rel, previous_);
  // The twist is canonical (w >= 0) frame by frame, never continued.
  SetIdentity(previous_, kTwistLane);
  LogMap<N>(rel, r);
  return r.x[kTwistLane];
}

double RepresentationEncoder::EncodeFrame(
    absl::Span<const Eigen::Quaterniond> local_rotations,
    absl::Span<float> upper, absl::Span<float> lower) {
  const bool sizes_ok =
      local_rotations.size() == static_cast<size_t>(skeleton_->num_joints()) &&
      upper.size() == static_cast<size_t>(kUpperChannels) &&
      lower.size() == static_cast<size_t>(kLowerChannels);
  assert(sizes_ok && "EncodeFrame: span sizes do not match");
  if (!sizes_ok) return std::numeric_limits<double>::quiet_NaN();
  Lanes r;
  const double yaw = EncodeLanes<kLanes>(local_rotations, r);
  WriteChannels(r, UpperLane(0), kUpperJoints, upper);
  WriteChannels(r, LowerLane(0), kLowerJoints, lower);
  return yaw;
}

double RepresentationEncoder::EncodeUpperFrame(
    absl::Span<const Eigen::Quaterniond> local_rotations,
    absl::Span<float> upper) {
  const bool sizes_ok =
      local_rotations.size() == static_cast<size_t>(skeleton_->num_joints()) &&
      upper.size() == static_cast<size_t>(kUpperChannels);
  assert(sizes_ok && "EncodeUpperFrame: span sizes do not match");
  if (!sizes_ok) return std::numeric_limits<double>::quiet_NaN();
  Lanes r;
  const double yaw = EncodeLanes<kUpperLanes>(local_rotations, r);
  WriteChannels(r, UpperLane(0), kUpperJoints, upper);
  return yaw;
}

RepresentationDecoder::RepresentationDecoder(const Skeleton& skeleton,
                                             const ProfileBinding& binding,
                                             const ReferencePose& reference)
    : skeleton_(&skeleton),
      binding_(binding),
      lane_joints_(LaneJoints(binding)),
      hips_reference_(reference.upper[0]),
      reference_(ReferenceLanes(reference, /*inverse=*/false)) {}

void RepresentationDecoder::DecodeFrame(
    absl::Span<const float> upper, absl::Span<const float> lower,
    double hips_yaw, absl::Span<Eigen::Quaterniond> local_rotations) const {
  const bool sizes_ok =
      local_rotations.size() == static_cast<size_t>(skeleton_->num_joints()) &&
      upper.size() == static_cast<size_t>(kUpperChannels) &&
      lower.size() == static_cast<size_t>(kLowerChannels);
  assert(sizes_ok && "DecodeFrame: span sizes do not match");
  if (!sizes_ok) return;

  Lanes v;
  ReadChannels(upper, UpperLane(0), kUpperJoints, v);
  ReadChannels(lower, LowerLane(0), kLowerJoints, v);
  // exp((yaw, 0, 0)) = (cos(yaw / 2), sin(yaw / 2), 0, 0): the twist's
  // components about its own axis.
  v.x[kTwistLane] = hips_yaw;
  v.y[kTwistLane] = 0.0;
  v.z[kTwistLane] = 0.0;
  for (int i = kEndLowerLane; i < kLanes; ++i) {
    v.x[i] = 0.0;
    v.y[i] = 0.0;
    v.z[i] = 0.0;
  }
  // q_ref exp(r) per lane; the Hips and twist lanes have an identity
  // reference, so they hold exp(r_hips) and the twist.
  Lanes q;
  ExpMapTimes(reference_, v, q);

  // The Hips last, so that G_parent is read after every profile joint is
  // final even on a skeleton where one of them is an ancestor of the Hips.
  for (int i = 1; i < kLanes; ++i) {
    const int joint = lane_joints_[i];
    if (joint >= 0) local_rotations[joint] = GetLane(q, i);
  }
  const Eigen::Quaterniond parent = HipsParentRotation(
      *skeleton_, binding_.hips, absl::MakeConstSpan(local_rotations));
  const Eigen::Quaterniond twist(q.w[kTwistLane], 0.0, q.x[kTwistLane], 0.0);
  local_rotations[binding_.hips] =
      parent.conjugate() * twist * GetLane(q, 0) * hips_reference_;
}

void DecodeFrame(const Skeleton& skeleton, const ProfileBinding& binding,
                 const ReferencePose& reference, absl::Span<const float> upper,
                 absl::Span<const float> lower, double hips_yaw,
                 absl::Span<Eigen::Quaterniond> local_rotations) {
  RepresentationDecoder(skeleton, binding, reference)
      .DecodeFrame(upper, lower, hips_yaw, local_rotations);
}

absl::StatusOr<ModelClip> EncodeClip(const Motion& motion,
                                     const ReferencePose& reference) {
  absl::StatusOr<ProfileBinding> binding =
      ProfileBinding::Bind(motion.skeleton);
  if (!binding.ok()) return binding.status();
  if (absl::Status s = CheckArrays(motion, "EncodeClip"); !s.ok()) return s;

  ModelClip clip;
  clip.upper.resize(kUpperChannels, motion.num_frames);
  clip.lower.resize(kLowerChannels, motion.num_frames);
  clip.hips_yaw.resize(motion.num_frames);
  RepresentationEncoder encoder(motion.skeleton, *binding, reference);
  for (int f = 0; f < motion.num_frames; ++f) {
    clip.hips_yaw[f] = encoder.EncodeFrame(
        FrameRotations(motion, f),
        absl::MakeSpan(clip.upper.col(f).data(), kUpperChannels),
        absl::MakeSpan(clip.lower.col(f).data(), kLowerChannels));
  }
  return clip;
}

absl::StatusOr<Motion> DecodeClip(const ModelClip& clip, const Motion& base,
                                  const ReferencePose& reference) {
  absl::StatusOr<ProfileBinding> binding = ProfileBinding::Bind(base.skeleton);
  if (!binding.ok()) return binding.status();
  if (absl::Status s = CheckArrays(base, "DecodeClip"); !s.ok()) return s;
  if (clip.upper.rows() != kUpperChannels ||
      clip.lower.rows() != kLowerChannels) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "DecodeClip: clip has %d upper and %d lower channels, expected %d and "
        "%d",
        clip.upper.rows(), clip.lower.rows(), kUpperChannels, kLowerChannels));
  }
  const int frames = clip.num_frames();
  if (clip.lower.cols() != frames ||
      clip.hips_yaw.size() != static_cast<size_t>(frames) ||
      base.num_frames != frames) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "DecodeClip: frame counts disagree: upper %d, lower %d, hips_yaw %d, "
        "base motion %d",
        frames, clip.lower.cols(), clip.hips_yaw.size(), base.num_frames));
  }
  // Frame by frame, copy then decode, so that each frame is written once
  // while it is in cache.
  Motion out;
  out.skeleton = base.skeleton;
  out.fps = base.fps;
  out.num_frames = frames;
  out.translations = base.translations;
  out.rotations.resize(base.rotations.size());
  const size_t n = static_cast<size_t>(out.num_joints());
  const RepresentationDecoder decoder(out.skeleton, *binding, reference);
  for (int f = 0; f < frames; ++f) {
    const size_t first = static_cast<size_t>(f) * n;
    std::copy_n(base.rotations.begin() + first, n,
                out.rotations.begin() + first);
    decoder.DecodeFrame(
        absl::MakeConstSpan(clip.upper.col(f).data(), kUpperChannels),
        absl::MakeConstSpan(clip.lower.col(f).data(), kLowerChannels),
        clip.hips_yaw[f], absl::MakeSpan(out.rotations.data() + first, n));
  }
  return out;
}

absl::StatusOr<Eigen::Matrix<double, Eigen::Dynamic, 6>> HandTrajectories(
    const Motion& motion) {
  absl::StatusOr<ProfileBinding> binding =
      ProfileBinding::Bind(motion.skeleton);
  if (!binding.ok()) return binding.status();
  if (absl::Status s = CheckArrays(motion, "HandTrajectories"); !s.ok()) {
    return s;
  }
  constexpr double kMetresPerCm = 0.01;
  const Skeleton& skeleton = motion.skeleton;
  Eigen::Matrix<double, Eigen::Dynamic, 6> out(motion.num_frames, 6);
  for (int f = 0; f < motion.num_frames; ++f) {
    const auto rotations = FrameRotations(motion, f);
    const auto translations = FrameTranslations(motion, f);
    const Eigen::Vector3d hips =
        GlobalPosition(skeleton, rotations, translations, binding->hips);
    const double yaw =
        SplitSwingTwist(GlobalRotation(skeleton, rotations, binding->hips),
                        Eigen::Vector3d::UnitY())
            .twist_angle;
    const Eigen::Quaterniond unyaw(
        Eigen::AngleAxisd(-yaw, Eigen::Vector3d::UnitY()));
    const Eigen::Vector3d ground(hips.x(), 0.0, hips.z());
    const Eigen::Vector3d left =
        unyaw *
        (GlobalPosition(skeleton, rotations, translations, binding->hand_left) -
         ground);
    const Eigen::Vector3d right =
        unyaw * (GlobalPosition(skeleton, rotations, translations,
                                binding->hand_right) -
                 ground);
    out.row(f).head<3>() = kMetresPerCm * left.transpose();
    out.row(f).tail<3>() = kMetresPerCm * right.transpose();
  }
  return out;
}

}  // namespace gestyle::motion
