#include "gestyle/stylize/foot_lock.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "gestyle/motion/kinematics.h"

namespace gestyle::stylize {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

// Squared, so that the per-frame tests compare with squared thresholds
// and need no sqrt (nor std::hypot, which costs as much as the rest of a
// frame's contact test).
[[gnu::always_inline]] inline double Horizontal2(const Vector3d& v) {
  return v.x() * v.x() + v.z() * v.z();
}

constexpr double kPi = 3.14159265358979323846;

// A decoded leg standing straighter than kWalkReach is out of reach only
// 6 % beyond its own length (squared).
constexpr double kStraightMargin2 = 1.06 * 1.06;
// A swing's plant is at most this share of the walking reach across the
// floor from the hip.
constexpr double kPlantReach = 0.97;

double SmoothStep(double u) { return u * u * (3.0 - 2.0 * u); }

// Quaternion arithmetic written out in scalars. Eigen's vectorized product
// builds its result in two 128-bit halves that the next 256-bit read (a
// norm, the next product) cannot take from the store buffer: a stall on
// every step of a chain that is nothing but such steps.
[[gnu::always_inline]] inline double Norm2(const Quaterniond& q) {
  return q.w() * q.w() + q.x() * q.x() + q.y() * q.y() + q.z() * q.z();
}

[[gnu::always_inline]] inline Quaterniond Scaled(const Quaterniond& q,
                                                 double s) {
  return Quaterniond(s * q.w(), s * q.x(), s * q.y(), s * q.z());
}

// a b (Hamilton product).
[[gnu::always_inline]] inline Quaterniond Mul(const Quaterniond& a,
                                              const Quaterniond& b) {
  return Quaterniond(
      a.w() * b.w() - a.x() * b.x() - a.y() * b.y() - a.z() * b.z(),
      a.w() * b.x() + a.x() * b.w() + a.y() * b.z() - a.z() * b.y(),
      a.w() * b.y() - a.x() * b.z() + a.y() * b.w() + a.z() * b.x(),
      a.w() * b.z() + a.x() * b.y() - a.y() * b.x() + a.z() * b.w());
}

// a* b: the conjugate's product without forming it.
[[gnu::always_inline]] inline Quaterniond ConjMul(const Quaterniond& a,
                                                  const Quaterniond& b) {
  return Quaterniond(
      a.w() * b.w() + a.x() * b.x() + a.y() * b.y() + a.z() * b.z(),
      a.w() * b.x() - a.x() * b.w() - a.y() * b.z() + a.z() * b.y(),
      a.w() * b.y() + a.x() * b.z() - a.y() * b.w() - a.z() * b.x(),
      a.w() * b.z() - a.x() * b.y() + a.y() * b.x() - a.z() * b.w());
}

// u x v, and q v for a unit q (Eigen's formula), the same way: Eigen's
// versions pass their parts through memory at mixed widths too. (All of
// these always inline: a call returns its vector through memory, the
// same stall.)
[[gnu::always_inline]] inline Vector3d Cross(const Vector3d& u,
                                             const Vector3d& v) {
  return Vector3d(u.y() * v.z() - u.z() * v.y(), u.z() * v.x() - u.x() * v.z(),
                  u.x() * v.y() - u.y() * v.x());
}

[[gnu::always_inline]] inline Vector3d Rotate(const Quaterniond& q,
                                              const Vector3d& v) {
  const Vector3d t = 2.0 * Cross(q.vec(), v);
  return v + q.w() * t + Cross(q.vec(), t);
}

// `q` at unit length. A product of unit rotations is off only by rounding,
// and one Newton step (no sqrt, no division) brings it as close to 1 as
// normalized() would; anything further off gets normalized().
[[gnu::always_inline]] inline Quaterniond Unit(Quaterniond q) {
  const double n2 = Norm2(q);
  if (std::abs(n2 - 1.0) < 1e-8) return Scaled(q, 1.5 - 0.5 * n2);
  return q.normalized();
}

// Eigen's FromTwoVectors out of line: its way for opposite vectors (an
// SVD) would otherwise crowd the solve's registers on every frame.
[[gnu::noinline, gnu::cold]] Quaterniond EigenTurn(const Vector3d& u,
                                                   const Vector3d& v) {
  return Quaterniond::FromTwoVectors(u, v);
}

// The smallest rotation taking u's direction onto v's, as Eigen's
// FromTwoVectors, but not normalized (each product of it is, once, at the
// end) and given n = |u||v|: (n + u.v, u x v). No sqrt or division on the
// way. Near-opposite directions (Eigen's own test) take Eigen's way.
Quaterniond Turn(const Vector3d& u, const Vector3d& v, double n) {
  const double w = n + u.dot(v);
  if (!(w > Eigen::NumTraits<double>::dummy_precision() * n)) [[unlikely]] {
    return EigenTurn(u, v);
  }
  const Vector3d axis = Cross(u, v);
  return Quaterniond(w, axis.x(), axis.y(), axis.z());
}

// q v q* for any q: v turned by q's rotation and scaled by |q|^2 (Eigen's
// q * v takes |q| = 1).
[[gnu::always_inline]] inline Vector3d TurnScaled(const Quaterniond& q,
                                                  const Vector3d& v) {
  const Vector3d uv = Cross(q.vec(), v);
  return Norm2(q) * v + 2.0 * (q.w() * uv + Cross(q.vec(), uv));
}

}  // namespace

FootLock::FootLock(const motion::Skeleton& skeleton,
                   const motion::ProfileBinding& binding, double fps)
    : skeleton_(&skeleton),
      hips_(binding.hips),
      hips_parent_chain_(ChainOf(skeleton.parent(binding.hips))),
      fps_(fps) {
  static_assert(motion::kLowerJoints == 8);
  double length = 0;
  int solvable = 0;
  for (int side = 0; side < 2; ++side) {
    Leg& leg = legs_[static_cast<size_t>(side)];
    leg.hip = binding.lower[static_cast<size_t>(4 * side)];
    leg.knee = binding.lower[static_cast<size_t>(4 * side + 1)];
    leg.ankle = binding.lower[static_cast<size_t>(4 * side + 2)];
    leg.toe = binding.lower[static_cast<size_t>(4 * side + 3)];
    leg.solvable = skeleton.parent(leg.knee) == leg.hip &&
                   skeleton.parent(leg.ankle) == leg.knee &&
                   skeleton.parent(leg.toe) == leg.ankle;
    if (!leg.solvable) continue;
    leg.parent_chain = ChainOf(skeleton.parent(leg.hip));
    length += skeleton.joint(leg.knee).offset.norm() +
              skeleton.joint(leg.ankle).offset.norm();
    ++solvable;
  }
  leg_length_ = solvable > 0 ? length / solvable : 0.0;
  if (!(leg_length_ > 0)) {
    for (Leg& leg : legs_) leg.solvable = false;
  }
  const double rate = std::isfinite(fps) && fps > 0 ? fps : 60.0;
  fps_ = rate;
  min_contact_frames_ =
      std::max(1, static_cast<int>(std::lround(kMinContactSeconds * rate)));
  blend_frames_ =
      std::max(1, static_cast<int>(std::lround(kBlendSeconds * rate)));
  step_frames_ =
      std::max(1, static_cast<int>(std::lround(kStepSeconds * rate)));
  contact_height_ = kContactHeight * leg_length_;
  release_height_ = kReleaseHeight * leg_length_;
  contact_speed2_ = kContactSpeed * kContactSpeed;
  release_speed2_ = kReleaseSpeed * kReleaseSpeed;
  const double radius = kReleaseRadius * leg_length_;
  release_radius2_ = radius * radius;
  const double scale = leg_length_ > 0 ? rate / leg_length_ : 0.0;
  speed_scale2_ = scale * scale;
  swing_frames_ =
      std::max(1, static_cast<int>(std::lround(kSwingSeconds * rate)));
  hips_alpha_ = 1.0 - std::exp(-1.0 / (kHipsSmoothingSeconds * rate));
  weight_step_ = 1.0 / std::max(1.0, kSoftRampSeconds * rate);
  walk_speed2_ = kWalkSpeed * kWalkSpeed * leg_length_ * leg_length_;
  stand_speed2_ = kStandSpeed * kStandSpeed * leg_length_ * leg_length_;
}

void FootLock::Reset() {
  for (Leg& leg : legs_) {
    leg.phase = Phase::kFree;
    leg.frames_in_phase = 0;
    leg.has_last = false;
    leg.swing = false;
  }
  has_hips_ = false;
  walking_ = false;
  hips_velocity_ = Vector3d::Zero();
  walk_weight_ = 0;
}

bool FootLock::held(int side) const {
  return legs_[static_cast<size_t>(side & 1)].phase != Phase::kFree;
}

FootLock::Chain FootLock::ChainOf(int joint) const {
  Chain chain;
  chain.joint = joint;
  for (int k = joint; k >= 0; k = skeleton_->parent(k)) {
    if (chain.length == static_cast<int>(chain.joints.size())) {
      chain.length = -1;
      return chain;
    }
    chain.joints[static_cast<size_t>(chain.length++)] = k;
  }
  std::reverse(chain.joints.begin(), chain.joints.begin() + chain.length);
  return chain;
}

// These (and Track) inline into Apply, their only caller (a call would pass the
// poses through memory).
[[gnu::always_inline]] inline void FootLock::ParentFrame(
    const Chain& chain, absl::Span<const Quaterniond> rotations,
    absl::Span<const Vector3d> translations, Quaterniond* g,
    Vector3d* p) const {
  if (chain.length < 0) {  // too deep to keep: kinematics.h's walk
    *g = motion::GlobalRotation(*skeleton_, rotations, chain.joint);
    *p = motion::GlobalPosition(*skeleton_, rotations, translations,
                                chain.joint);
    return;
  }
  if (chain.length == 0) {
    *g = Quaterniond::Identity();
    *p = Vector3d::Zero();
    return;
  }
  // The root's frame is its own local one (what the identity times it is).
  const size_t root = static_cast<size_t>(chain.joints[0]);
  *p = translations[root];
  *g = rotations[root];
  for (int i = 1; i < chain.length; ++i) {
    const size_t k = static_cast<size_t>(chain.joints[static_cast<size_t>(i)]);
    *p += Rotate(*g, translations[k]);
    *g = Mul(*g, rotations[k]);
  }
}

[[gnu::always_inline]] inline void FootLock::UpdateLengths(
    Leg& leg, absl::Span<const Vector3d> translations) {
  const Vector3d& thigh = translations[static_cast<size_t>(leg.knee)];
  if (thigh != leg.thigh_offset) {
    leg.thigh_offset = thigh;
    leg.thigh = thigh.norm();
  }
  const Vector3d& shin = translations[static_cast<size_t>(leg.ankle)];
  if (shin != leg.shin_offset) {
    leg.shin_offset = shin;
    leg.shin = shin.norm();
  }
}

[[gnu::always_inline]] inline void FootLock::Pose(
    const Leg& leg, absl::Span<const Quaterniond> rotations,
    absl::Span<const Vector3d> translations, const Quaterniond& g_parent,
    const Vector3d& p_parent, LegPose& p) const {
  const auto at = [&](int j) { return static_cast<size_t>(j); };
  const Vector3d p_hip = p_parent + Rotate(g_parent, translations[at(leg.hip)]);
  const Quaterniond g_hip = Mul(g_parent, rotations[at(leg.hip)]);
  const Vector3d p_knee = p_hip + Rotate(g_hip, translations[at(leg.knee)]);
  const Quaterniond g_knee = Mul(g_hip, rotations[at(leg.knee)]);
  const Vector3d p_ankle = p_knee + Rotate(g_knee, translations[at(leg.ankle)]);
  const Quaterniond g_ankle = Mul(g_knee, rotations[at(leg.ankle)]);
  p.g_parent = g_parent;
  p.g_hip = g_hip;
  p.g_knee = g_knee;
  p.g_ankle = g_ankle;
  p.g_toe = Mul(g_ankle, rotations[at(leg.toe)]);
  p.p_hip = p_hip;
  p.p_knee = p_knee;
  p.p_ankle = p_ankle;
  p.p_toe = p_ankle + Rotate(g_ankle, translations[at(leg.toe)]);
}

[[gnu::always_inline]] inline void FootLock::Measure(Leg& leg,
                                                     const LegPose& pose,
                                                     double floor) const {
  const double ankle_height = pose.p_ankle.y() - floor;
  const double toe_height = pose.p_toe.y() - floor;
  leg.speed2 = 0;
  if (!leg.has_last) {
    leg.ankle_base = ankle_height;
    leg.toe_base = toe_height;
    leg.has_last = true;
  } else {
    leg.ankle_base = std::min(leg.ankle_base, ankle_height);
    leg.toe_base = std::min(leg.toe_base, toe_height);
    leg.speed2 = Horizontal2(pose.p_ankle - leg.last_ankle) * speed_scale2_;
  }
  leg.last_ankle = pose.p_ankle;
}

void FootLock::MeasureHips(const Vector3d& hips) {
  if (has_hips_) {
    const Vector3d step = (hips - last_hips_) * fps_;
    hips_velocity_ +=
        hips_alpha_ * (Vector3d(step.x(), 0.0, step.z()) - hips_velocity_);
  }
  last_hips_ = hips;
  has_hips_ = true;
  const double speed2 = Horizontal2(hips_velocity_);
  walking_ = speed2 > (walking_ ? stand_speed2_ : walk_speed2_);
  walk_weight_ = walking_ ? std::min(1.0, walk_weight_ + weight_step_)
                          : std::max(0.0, walk_weight_ - weight_step_);
  if (!walking_) return;
  const double speed = std::sqrt(speed2);
  // A plant kPlantLead release radii ahead: the foot is held from that far
  // ahead of its place to kReleaseRadius behind it.
  lead_seconds_ = kPlantLead * kReleaseRadius * leg_length_ / speed;
  hips_direction_ = hips_velocity_ / speed;
}

[[gnu::always_inline]] inline double FootLock::WalkReach2(
    const LegPose& pose) const {
  const double reach = kWalkReach * leg_length_;
  return std::max(reach * reach,
                  kStraightMargin2 * (pose.p_ankle - pose.p_hip).squaredNorm());
}

// Where the foot belongs this frame. Its own step: the hold's release test
// and the swing's plant both start from it, standing or walking. Walking,
// that is beside its hip, not where the decoded foot shuffles: the decoded
// ankle without its offset along the Hips' travel.
[[gnu::always_inline]] inline Vector3d FootLock::Neutral(
    const LegPose& pose) const {
  Vector3d neutral = pose.p_ankle;
  if (walking_) {
    const Vector3d rel = pose.p_ankle - pose.p_hip;
    const double along = kNeutralShare * (rel.x() * hips_direction_.x() +
                                          rel.z() * hips_direction_.z());
    neutral.x() -= along * hips_direction_.x();
    neutral.z() -= along * hips_direction_.z();
  }
  return neutral;
}

// Whether a held foot lets go this frame (`drifted`: because its place has
// moved on, or the leg cannot reach it). Its own step: the one decision
// whose rules differ walking and standing.
[[gnu::always_inline]] inline bool FootLock::Releases(
    const Leg& leg, const LegPose& pose, double height, double speed2,
    const Vector3d& neutral, bool other_swinging, bool* drifted) const {
  const double drift2 = Horizontal2(neutral - leg.lock_position);
  bool contact_ended;
  if (walking_) {
    // A foot the leg can no longer reach steps whatever the other does
    // (a run has both feet up at times); otherwise one foot at a time.
    // (Out of reach: beyond kWalkReach of the leg, or of a decoded leg
    // standing straighter than that.)
    const Vector3d to(leg.lock_position.x() - pose.p_hip.x(),
                      pose.p_ankle.y() - pose.p_hip.y(),
                      leg.lock_position.z() - pose.p_hip.z());
    *drifted = to.squaredNorm() > WalkReach2(pose) ||
               (drift2 > release_radius2_ &&
                (!other_swinging ||
                 drift2 > kWaitRadius * kWaitRadius * release_radius2_));
    contact_ended =
        leg.frames_in_phase >= min_contact_frames_ && height > release_height_;
  } else {
    *drifted = drift2 > release_radius2_;
    contact_ended = leg.frames_in_phase >= min_contact_frames_ &&
                    (height > release_height_ || speed2 > release_speed2_);
  }
  return *drifted || contact_ended;
}

// A held foot's release begun: a walking swing, a step or a blend back,
// and how long it takes. Its own step: the one place the way's length
// sets a release's.
[[gnu::always_inline]] inline void FootLock::StartRelease(Leg& leg,
                                                          const LegPose& pose,
                                                          bool drifted) {
  // The way back takes kBlendSeconds, longer for a long way (at most
  // kStepSpeed), so that no joint turns faster than a step does; a
  // walking swing kSwingSeconds, longer at most kSwingSpeed.
  const double way = (pose.p_ankle - leg.lock_position).norm() / leg_length_;
  leg.phase = Phase::kReleasing;
  leg.frames_in_phase = 0;
  leg.swing = walking_ && drifted;
  if (leg.swing) {
    // The way to the plant: the drift, the lead, and the body's travel
    // while the foot is up.
    const double speed = std::sqrt(Horizontal2(hips_velocity_));
    const double travel =
        way + speed * (lead_seconds_ + kSwingSeconds) / leg_length_;
    leg.release_frames =
        std::max(swing_frames_,
                 static_cast<int>(std::ceil(travel / kSwingSpeed * fps_)));
    leg.lift = kSwingLift;
  } else {
    const bool step = drifted;
    leg.release_frames =
        std::max(step ? step_frames_ : blend_frames_,
                 static_cast<int>(std::ceil(way / kStepSpeed * fps_)));
    leg.lift = step ? kStepLift : 0.0;
  }
}

// A walking swing's frame at `u` of its way (and at its end the foot held
// where it landed). Its own step: its plant is found anew each frame, as
// it moves with the body. `foot` and `toe` stay as they are on landing.
[[gnu::always_inline]] inline void FootLock::Swing(
    Leg& leg, const LegPose& pose, const Vector3d& neutral, double u,
    Vector3d* target, Quaterniond* foot, Quaterniond* toe) const {
  // Planted kPlantLead release radii ahead of the foot's place where it
  // will be when the foot lands, at the Hips' velocity: the swing's end
  // moves with the body.
  const double remaining =
      (1.0 - std::min(u, 1.0)) * leg.release_frames / fps_ + lead_seconds_;
  Vector3d plant = neutral + remaining * hips_velocity_;
  // Not beyond kPlantReach of what the leg reaches across the floor
  // (else the foot would be out of reach, and step again, as it lands):
  // pulled towards the hip.
  const double dy = pose.p_ankle.y() - pose.p_hip.y();
  const double allowed2 =
      kPlantReach * kPlantReach * (WalkReach2(pose) - dy * dy);
  const Vector3d out(plant.x() - pose.p_hip.x(), 0.0,
                     plant.z() - pose.p_hip.z());
  const double out2 = Horizontal2(out);
  if (out2 > allowed2 && allowed2 > 0) {
    plant = pose.p_hip + std::sqrt(allowed2 / out2) * out;
  }
  const double s = SmoothStep(std::min(u, 1.0));
  Vector3d at = leg.lock_position + s * (plant - leg.lock_position);
  if (u >= 1.0) {
    leg.swing = false;
    leg.phase = Phase::kLocked;
    leg.frames_in_phase = 0;
    leg.lock_position = at;
    leg.lock_foot = pose.g_ankle;
    leg.lock_toe = pose.g_toe;
    *target = Vector3d(at.x(), pose.p_ankle.y(), at.z());
    return;
  }
  at.y() = pose.p_ankle.y() + leg.lift * leg_length_ * std::sin(kPi * u);
  *target = at;
  *foot = pose.g_ankle.slerp(1.0 - s, leg.lock_foot);
  *toe = pose.g_toe.slerp(1.0 - s, leg.lock_toe);
}

[[gnu::always_inline]] inline void FootLock::Track(
    Leg& leg, const LegPose& pose, double floor, double ankle_base,
    double toe_base, bool other_swinging, Vector3d* target, Quaterniond* foot,
    Quaterniond* toe) {
  // Both in the skeleton's units (height) or squared (speed), as the
  // thresholds are.
  const double speed2 = leg.speed2;
  const double height = std::min(pose.p_ankle.y() - floor - ankle_base,
                                 pose.p_toe.y() - floor - toe_base);

  *target = pose.p_ankle;
  *foot = pose.g_ankle;
  *toe = pose.g_toe;
  const Vector3d neutral = Neutral(pose);
  if (leg.phase == Phase::kLocked) {
    ++leg.frames_in_phase;
    bool drifted;
    if (Releases(leg, pose, height, speed2, neutral, other_swinging,
                 &drifted)) {
      StartRelease(leg, pose, drifted);
    } else {
      // Held across the floor; its height is the decoded one, which the
      // anchoring set on the content's floor. (Made whole: a height set
      // on its own would stall the solve's read of the target.)
      *target = Vector3d(leg.lock_position.x(), pose.p_ankle.y(),
                         leg.lock_position.z());
      *foot = leg.lock_foot;
      *toe = leg.lock_toe;
      return;
    }
  }
  if (leg.phase == Phase::kReleasing) {
    ++leg.frames_in_phase;
    const double u =
        static_cast<double>(leg.frames_in_phase) / leg.release_frames;
    if (leg.swing) {
      Swing(leg, pose, neutral, u, target, foot, toe);
      return;
    }
    if (u < 1.0) {
      // A step rises and comes down as one smooth arch while it moves
      // across.
      const double w = 1.0 - SmoothStep(u);
      const double across = w;
      *target = pose.p_ankle + across * (leg.lock_position - pose.p_ankle);
      target->y() =
          pose.p_ankle.y() + leg.lift * leg_length_ * std::sin(kPi * u);
      *foot = pose.g_ankle.slerp(w, leg.lock_foot);
      *toe = pose.g_toe.slerp(w, leg.lock_toe);
      return;
    }
    leg.phase = Phase::kFree;
  }
  // Free: a contact starts where the decoded foot is now, so locking moves
  // nothing on its first frame.
  if (height < contact_height_ && (walking_ || speed2 < contact_speed2_)) {
    leg.phase = Phase::kLocked;
    leg.frames_in_phase = 0;
    leg.lock_position = pose.p_ankle;
    leg.lock_foot = pose.g_ankle;
    leg.lock_toe = pose.g_toe;
  }
}

// The solved ankle's distance along `to` (clamped to what the leg can make,
// eased near full length while walking): `scale` = d / |to| and `d2` = d^2,
// or `to` itself shortened (then `to2` too). Its own step: the only one of
// the solve with a branch on the target, and the only one that may change
// `to`. The lengths are positive, `to2` not near zero.
[[gnu::always_inline]] inline void FootLock::Reach(double l1, double l2,
                                                   Vector3d* to, double* to2,
                                                   double* scale, double* d2,
                                                   bool* clamped) const {
  const double sum = l1 + l2;
  const double shortest = std::abs(l1 - l2) + 1e-6 * sum;
  const double longest = (1.0 - 1e-6) * sum;
  *scale = 1.0;
  *d2 = *to2;
  *clamped = false;
  // While walking the leg straightens softly: near full length the knee's
  // angle changes without bound for a steady change of the hip-ankle
  // distance (a knee that snaps straight and back as the body passes over
  // the foot), so the last `soft` of the way is eased (Nicholas' soft IK),
  // the ankle a little short of the target: straight up where it can, as
  // a heel rises, so that a held foot keeps its place across the floor.
  const double soft = walk_weight_ * kSoftReach * sum;
  const double soft_from = longest - soft;
  if (*to2 < shortest * shortest || *to2 > soft_from * soft_from) {
    const double distance = std::sqrt(*to2);
    double d = distance < shortest  ? shortest
               : longest < distance ? longest
                                    : distance;
    if (soft > 0 && distance > soft_from) {
      d = soft_from + soft * (1.0 - std::exp(-(distance - soft_from) / soft));
    }
    const double level2 = Horizontal2(*to);
    if (soft > 0 && distance > soft_from && d * d > level2) {
      to->y() = (to->y() < 0 ? -1.0 : 1.0) * std::sqrt(d * d - level2);
      *to2 = d * d;
      *d2 = *to2;
    } else {
      *scale = d / distance;
      *d2 = d * d;
      *clamped = true;
    }
  }
}

// The way the knee bends, square to `to` (zero: no way). Its own step: it
// reads only the decoded pose, none of the reach's clamping. The knee's
// direction: where the decoded knee points off its hip-ankle line, and the
// foot's direction, which alone decides for a straight leg (the two add up
// so that the choice is continuous); off `to`.
[[gnu::always_inline]] inline Vector3d FootLock::KneePole(
    const LegPose& pose, const Vector3d& raw_knee, double l1,
    const Vector3d& to, double inverse_to2) {
  const Vector3d raw_line = pose.p_ankle - pose.p_hip;
  const double line2 = raw_line.squaredNorm();
  const double off_line = line2 > 0 ? raw_knee.dot(raw_line) / line2 : 0.0;
  // The foot's level direction in scalars: a vector with a component set
  // on its own goes through memory, and the read after it stalls.
  const double ahead_x = pose.p_toe.x() - pose.p_ankle.x();
  const double ahead_z = pose.p_toe.z() - pose.p_ankle.z();
  const double ahead2 = ahead_x * ahead_x + ahead_z * ahead_z;
  const double ahead =
      ahead2 > 0 ? kStraightLegPole * l1 / std::sqrt(ahead2) : 0.0;
  const Vector3d bent = raw_knee - off_line * raw_line;
  Vector3d pole(bent.x() + ahead * ahead_x, bent.y(),
                bent.z() + ahead * ahead_z);
  pole -= (pole.dot(to) * inverse_to2) * to;
  return pole;
}

// The leg's joints' local rotations written for the solved thigh and shin
// (each l1 and l2 long), the foot and the toe. Its own step: the only one
// that writes the pose, and where the turns become unit rotations.
[[gnu::always_inline]] inline void FootLock::SetRotations(
    const Leg& leg, const LegPose& pose, const Vector3d& raw_knee,
    const Vector3d& raw_shin, const Vector3d& thigh, const Vector3d& shin,
    const Quaterniond& foot, const Quaterniond& toe,
    absl::Span<Quaterniond> rotations) {
  const double l1 = leg.thigh;
  const double l2 = leg.shin;
  // Thigh, then shin, each by the smallest rotation onto its new line
  // (the new lines are l1 and l2 long).
  const Quaterniond thigh_turn =
      Turn(raw_knee, thigh, std::sqrt(raw_knee.squaredNorm()) * l1);
  const Quaterniond shin_turn =
      Turn(TurnScaled(thigh_turn, raw_shin), shin,
           Norm2(thigh_turn) * std::sqrt(raw_shin.squaredNorm()) * l2);
  const auto at = [](int j) { return static_cast<size_t>(j); };
  const Quaterniond g_hip = Mul(thigh_turn, pose.g_hip);
  const Quaterniond g_knee = Mul(shin_turn, Mul(thigh_turn, pose.g_knee));
  // As each joint's new local rotation: q' = G_parent^-1 G', normalized
  // (the turns' lengths drop out).
  const Quaterniond hip = ConjMul(pose.g_parent, g_hip);
  const Quaterniond knee = ConjMul(g_hip, g_knee);
  const Quaterniond ankle_turn = ConjMul(g_knee, foot);
  rotations[at(leg.hip)] = Scaled(hip, 1.0 / std::sqrt(Norm2(hip)));
  rotations[at(leg.knee)] = Scaled(knee, 1.0 / std::sqrt(Norm2(knee)));
  rotations[at(leg.ankle)] =
      Scaled(ankle_turn, 1.0 / std::sqrt(Norm2(ankle_turn)));
  rotations[at(leg.toe)] = Unit(ConjMul(foot, toe));
}

void FootLock::Solve(const Leg& leg, const Vector3d& target,
                     const Quaterniond& foot, const Quaterniond& toe,
                     absl::Span<Quaterniond> rotations,
                     absl::Span<const Vector3d> translations,
                     LegPose& pose) const {
  // A sqrt or a division costs as much as a dozen multiply-adds and the
  // solve is one chain of steps each waiting for the last, so the chain has
  // as few as the geometry allows: lengths come from the leg, the knee's
  // place is found as fractions of the hip-target line without its length,
  // the turns are not normalized until the rotations they make. (The steps
  // inline: a call would pass their vectors through memory.)
  const double l1 = leg.thigh;
  const double l2 = leg.shin;
  if (!(l1 > 0) || !(l2 > 0)) return;
  Vector3d to = target - pose.p_hip;
  double to2 = to.squaredNorm();
  const double sum = l1 + l2;
  if (to2 <= 1e-18 * sum * sum) return;
  // The solved ankle at d along `to` (its length, clamped to what the leg
  // can make): d / |to| and d^2.
  double scale, d2;
  bool clamped;
  Reach(l1, l2, &to, &to2, &scale, &d2, &clamped);
  const Vector3d raw_knee = pose.p_knee - pose.p_hip;
  const Vector3d raw_shin = pose.p_ankle - pose.p_knee;
  // One division for both uses of 1 / |to|^2 (an unclamped d^2 is |to|^2).
  const double inverse_to2 = 1.0 / to2;
  const Vector3d pole = KneePole(pose, raw_knee, l1, to, inverse_to2);
  const double pole2 = pole.squaredNorm();
  if (pole2 <= 1e-18 * l1 * l1) return;  // no direction to bend in
  // The knee on the circle of points l1 from the hip and l2 from the
  // ankle (law of cosines: a along the line, r off it on the pole's side).
  const double a_scale = clamped ? (l1 * l1 - l2 * l2 + d2) / (2.0 * d2) * scale
                                 : 0.5 * (l1 * l1 - l2 * l2 + d2) * inverse_to2;
  const double r2 = l1 * l1 - a_scale * a_scale * to2;
  const Vector3d thigh =
      a_scale * to + std::sqrt(std::max(0.0, r2) / pole2) * pole;
  const Vector3d shin = scale * to - thigh;
  SetRotations(leg, pose, raw_knee, raw_shin, thigh, shin, foot, toe,
               rotations);
  const Vector3d ankle = pose.p_hip + scale * to;
  pose.p_ankle = ankle;
  pose.p_toe = ankle + Rotate(foot, translations[static_cast<size_t>(leg.toe)]);
}

void FootLock::Apply(absl::Span<Quaterniond> rotations,
                     absl::Span<Vector3d> translations) {
  const size_t n = static_cast<size_t>(skeleton_->num_joints());
  if (rotations.size() != n || translations.size() != n) return;
  std::array<LegPose, 2> poses;
  double floor = std::numeric_limits<double>::infinity();
  const Chain* parent_of = nullptr;  // the chain whose frame is in g_parent
  Quaterniond g_parent;
  Vector3d p_parent;
  for (size_t i = 0; i < 2; ++i) {
    if (!legs_[i].solvable) continue;
    const Chain& parent = legs_[i].parent_chain;
    // Both legs hang from the Hips, as a rule: one walk serves both.
    if (parent_of == nullptr || parent.joint != parent_of->joint) {
      ParentFrame(parent, rotations, translations, &g_parent, &p_parent);
      parent_of = &parent;
    }
    Pose(legs_[i], rotations, translations, g_parent, p_parent, poses[i]);
    floor = std::min({floor, poses[i].p_ankle.y(), poses[i].p_toe.y()});
  }
  if (parent_of != nullptr) MeasureHips(p_parent);
  // Both feet's lowest heights so far stand for either: the two feet are
  // alike, and a foot raised from the first frame on is not taken for one
  // standing.
  double ankle_base = std::numeric_limits<double>::infinity();
  double toe_base = ankle_base;
  for (size_t i = 0; i < 2; ++i) {
    if (!legs_[i].solvable) continue;
    Measure(legs_[i], poses[i], floor);
    ankle_base = std::min(ankle_base, legs_[i].ankle_base);
    toe_base = std::min(toe_base, legs_[i].toe_base);
  }
  std::array<Vector3d, 2> target;
  std::array<Quaterniond, 2> foot, toe;
  double drop = 0;
  for (size_t i = 0; i < 2; ++i) {
    Leg& leg = legs_[i];
    if (!leg.solvable) continue;
    const Leg& other = legs_[1 - i];
    Track(leg, poses[i], floor, ankle_base, toe_base,
          other.phase == Phase::kReleasing && other.swing, &target[i], &foot[i],
          &toe[i]);
    if (leg.phase == Phase::kFree) continue;
    UpdateLengths(leg, translations);
    // Walking, a foot out of reach steps (Track) instead of pulling the body
    // down to it.
    if (walking_) continue;
    // How far the Hips must come down for the ankle to be within reach.
    const double reach = 0.999 * (leg.thigh + leg.shin);
    const double reach2 = reach * reach;
    const Vector3d to = target[i] - poses[i].p_hip;
    if (to.squaredNorm() <= reach2) continue;
    const double h2 = Horizontal2(to);
    if (h2 < reach2) {
      drop = std::max(drop, -std::sqrt(reach2 - h2) - to.y());
    }
  }
  // Never so far that a free foot goes through the floor.
  for (size_t i = 0; i < 2 && drop > 0; ++i) {
    if (!legs_[i].solvable || legs_[i].phase != Phase::kFree) continue;
    drop = std::min(drop,
                    std::min(poses[i].p_ankle.y(), poses[i].p_toe.y()) - floor);
  }
  // The Hips move vertically in world space, through their parent's
  // rotation, which the solve leaves alone: one serves both moves.
  Vector3d& hips = translations[static_cast<size_t>(hips_)];
  Vector3d hips_up = Vector3d::Zero();
  bool has_hips_up = false;
  if (drop > 0) {
    hips_up = HipsUp(rotations);
    has_hips_up = true;
    hips -= drop * hips_up;
    for (LegPose& p : poses) {
      p.p_hip.y() -= drop;
      p.p_knee.y() -= drop;
      p.p_ankle.y() -= drop;
      p.p_toe.y() -= drop;
    }
  }
  bool solved = false;
  for (size_t i = 0; i < 2; ++i) {
    if (!legs_[i].solvable || legs_[i].phase == Phase::kFree) continue;
    Solve(legs_[i], target[i], foot[i], toe[i], rotations, translations,
          poses[i]);
    solved = true;
  }
  if (!solved) return;
  // A held foot keeps its decoded height, but its toe turns with the held
  // foot: a held foot's lowest joint goes back onto the anchoring's floor,
  // and no foot joint may end up below it. (Only a held foot: with the only
  // grounded foot stepping, the lowest joint left may be a swinging foot's,
  // and the body must not sink to it.)
  double lowest = std::numeric_limits<double>::infinity();
  double lowest_held = lowest;
  for (size_t i = 0; i < 2; ++i) {
    if (!legs_[i].solvable) continue;
    const double low = std::min(poses[i].p_ankle.y(), poses[i].p_toe.y());
    lowest = std::min(lowest, low);
    if (legs_[i].phase == Phase::kLocked)
      lowest_held = std::min(lowest_held, low);
  }
  // (Walking, a held foot short of its target by the soft reach stays
  // so: lowering the body onto it would bob the Hips every step.)
  double up =
      std::isfinite(lowest_held) && !walking_ ? floor - lowest_held : 0.0;
  up = std::max(up, floor - lowest);
  if (up != 0) hips += up * (has_hips_up ? hips_up : HipsUp(rotations));
}

Vector3d FootLock::HipsUp(absl::Span<const Quaterniond> rotations) const {
  const Chain& chain = hips_parent_chain_;
  if (chain.length == 0) return Vector3d::UnitY();
  Quaterniond g;
  if (chain.length < 0) {
    g = motion::GlobalRotation(*skeleton_, rotations, chain.joint);
  } else {
    g = rotations[static_cast<size_t>(chain.joints[0])];
    for (int i = 1; i < chain.length; ++i) {
      g = Mul(
          g,
          rotations[static_cast<size_t>(chain.joints[static_cast<size_t>(i)])]);
    }
  }
  return Rotate(g.conjugate(), Vector3d::UnitY());
}

}  // namespace gestyle::stylize
