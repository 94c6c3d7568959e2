// Feet on the ground: the estimated legs' contacts found and held, frame by
// frame and causally, after the anchoring (anchor.h) in both pipelines
// (pipeline.h, stream_session.h), so streaming stays equal to offline and
// the stated latency does not change (no future frame is read).
//
// The lower decoder gives leg rotations that do not follow the content's
// Hips translation: the feet slide while the body sways or walks. Per leg
// (UpperLeg, LowerLeg, Foot, Toes of the profile), as a game engine's
// foot-locking solver does:
// - contact: the foot (the lower of its Foot and Toes joints) is near the
//   floor and slow. Height is measured against the frame's lowest foot joint
//   (where the anchoring put the content's floor) minus the lowest height
//   that joint (of either foot) has had so far (a foot standing flat has its
//   ankle above its toe),
//   speed is the decoded ankle's horizontal speed. Hysteresis: contact starts
//   below kContactHeight and kContactSpeed and ends above kReleaseHeight or
//   kReleaseSpeed, once it has lasted kMinContactSeconds;
// - lock: at contact start the ankle's horizontal place and the foot's and
//   toe's world rotations are kept (its height stays the decoded one, on the
//   content's floor); while locked the leg is solved onto them
//   by two-bone IK (hip-knee-ankle; the knee bends the way the decoded knee
//   points, or for a straight leg the way the foot points), the toe level as
//   it was;
// - release: when contact ends, or at once when the decoded ankle has drifted
//   more than kReleaseRadius from the lock (the body has moved on: a step),
//   the foot blends back to the decoded one over kBlendSeconds; a drift
//   release is a step instead of a slide: over kStepSeconds the foot rises
//   by kStepLift, moves across while it is up, and comes down. Either takes
//   longer for a long way (kStepSpeed at most), so that no joint turns
//   faster than a step does;
// - reach: when a locked ankle is beyond its leg's reach, the Hips are
//   lowered (a vertical world shift) until it is within reach, but never so
//   far that a free foot goes below the floor. Last, the Hips move
//   vertically so that a held foot's lowest joint is on the floor the
//   anchoring set (its toe turns with the held foot), and no foot joint
//   below it.
// - walking (the Hips' smoothed horizontal speed above kWalkSpeed, until
//   below kStandSpeed): the decoded legs shuffle, so the lock makes the
//   steps, as a game engine's locomotion foot placement does. A foot's
//   place is beside its hip: the decoded ankle with only kNeutralShare of
//   its offset along the travel. Contact starts and ends by height alone.
//   A held foot is released when its place is more than kReleaseRadius
//   past it and the other foot is not in the air (unless kWaitRadius
//   release radii past), or at once when the leg cannot reach it
//   (kWalkReach); it then swings in kSwingSeconds (longer at most
//   kSwingSpeed), rising kSwingLift in one arch, to a plant kPlantLead
//   release radii ahead of where its place will be when it lands
//   (predicted from the Hips' velocity, within the leg's reach), and is
//   held there. The legs straighten softly (the
//   last kSoftReach of their length eased, the ankle short of the target
//   straight up, eased in and out over kSoftRampSeconds): near full
//   length a knee's angle changes without bound for a steady change of the
//   hip-ankle distance. The Hips are neither lowered for reach nor onto a
//   held foot while walking; they still never let a foot below the floor.
// Lengths are fractions of the leg (thigh + shin), so any unit works.
#ifndef GESTYLE_STYLIZE_FOOT_LOCK_H_
#define GESTYLE_STYLIZE_FOOT_LOCK_H_

#include <array>
#include <limits>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/types/span.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/skeleton.h"

namespace gestyle::stylize {

// In leg lengths (thigh + shin) and seconds.
inline constexpr double kContactHeight = 0.04;
inline constexpr double kReleaseHeight = 0.08;
inline constexpr double kContactSpeed = 1.5;  // leg lengths per second
inline constexpr double kReleaseSpeed = 2.5;
inline constexpr double kReleaseRadius = 0.25;
inline constexpr double kMinContactSeconds = 0.1;
inline constexpr double kBlendSeconds = 0.1;
inline constexpr double kStepSeconds = 0.4;
inline constexpr double kStepSpeed = 1.0;  // leg lengths per second
inline constexpr double kStepLift = 0.06;
// Walking: the Hips travel faster than kWalkSpeed (until slower than
// kStandSpeed), their horizontal velocity smoothed over
// kHipsSmoothingSeconds. See the class comment.
inline constexpr double kWalkSpeed = 0.5;   // leg lengths per second
inline constexpr double kStandSpeed = 0.3;  // leg lengths per second
inline constexpr double kHipsSmoothingSeconds = 0.1;
inline constexpr double kSwingSeconds = 0.4;
inline constexpr double kSwingSpeed = 6.0;  // leg lengths per second
inline constexpr double kSwingLift = 0.1;
// How far ahead of its place a swing plants the foot, in release radii.
inline constexpr double kPlantLead = 0.5;
// A foot waits for the other to land unless it is this many release radii
// from its place.
inline constexpr double kWaitRadius = 1.5;
inline constexpr double kWalkReach = 0.96;
inline constexpr double kSoftReach = 0.2;
inline constexpr double kSoftRampSeconds = 0.3;
// How much of the decoded ankle's offset along the travel its place keeps.
inline constexpr double kNeutralShare = 0.5;
// How much the foot's direction weighs in the knee's (in thigh lengths of
// the decoded knee's offset from its hip-ankle line).
inline constexpr double kStraightLegPole = 0.1;

class FootLock {
 public:
  // `skeleton` must outlive the lock; `binding` from
  // motion::ProfileBinding::Bind(skeleton); `fps` the rate frames come at.
  // A leg whose profile joints are not a parent chain (UpperLeg, LowerLeg,
  // Foot, Toes) is left as decoded.
  FootLock(const motion::Skeleton& skeleton,
           const motion::ProfileBinding& binding, double fps);

  // The next frame's pose, anchored: leg rotations (and the Hips' local
  // translation where a leg cannot reach) changed in place. Frames must come
  // in order; the lock carries state from one to the next. Spans num_joints
  // long, others are left alone. No allocation.
  void Apply(absl::Span<Eigen::Quaterniond> rotations,
             absl::Span<Eigen::Vector3d> translations);

  // Forgets every frame seen: the next Apply starts a new clip.
  void Reset();

  // Whether the left (0) / right (1) foot was held (locked or blending back)
  // on the last frame: for tests and the viewer's contact marks.
  bool held(int side) const;

 private:
  enum class Phase { kFree, kLocked, kReleasing };
  // A joint's ancestors and the joint, root first, found once: the per-frame
  // walk then reads no parent links. length -1: deeper than `joints` holds
  // (kinematics.h's walk serves).
  struct Chain {
    int joint = -1;
    std::array<int, 64> joints{};
    int length = 0;
  };
  struct Leg {
    // Joints: UpperLeg (hip), LowerLeg (knee), Foot (ankle), Toes.
    int hip = -1, knee = -1, ankle = -1, toe = -1;
    bool solvable = false;
    Chain parent_chain;  // of the hip's parent
    Phase phase = Phase::kFree;
    int frames_in_phase = 0;
    int release_frames = 1;  // the length of the current release
    double lift = 0;         // how high it lifts the foot, in leg lengths
    // A walking swing: from `lock_position` to a plant ahead, then locked.
    bool swing = false;
    // The held ankle position and foot / toe world rotations.
    Eigen::Vector3d lock_position = Eigen::Vector3d::Zero();
    Eigen::Quaterniond lock_foot = Eigen::Quaterniond::Identity();
    Eigen::Quaterniond lock_toe = Eigen::Quaterniond::Identity();
    Eigen::Vector3d last_ankle = Eigen::Vector3d::Zero();
    bool has_last = false;
    // The decoded ankle's horizontal speed squared, in (leg lengths per
    // second)^2: compared with squared thresholds, no sqrt.
    double speed2 = 0;
    // Lowest height above the frame's lowest foot joint each of the ankle
    // and the toe has had so far.
    double ankle_base = 0, toe_base = 0;
    // The thigh's and shin's lengths (of the knee's and ankle's local
    // translations), kept while those translations stay the same: the
    // solve and the reach test need them every held frame.
    Eigen::Vector3d thigh_offset =
        Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
    Eigen::Vector3d shin_offset = thigh_offset;
    double thigh = 0, shin = 0;
  };
  struct LegPose {  // world frames of one leg in one pose
    Eigen::Quaterniond g_parent, g_hip, g_knee, g_ankle, g_toe;
    Eigen::Vector3d p_hip, p_knee, p_ankle, p_toe;
  };

  // `joint`'s chain (empty for -1).
  Chain ChainOf(int joint) const;
  // World rotation and position of the chain's last joint (identity and zero
  // for an empty chain).
  void ParentFrame(const Chain& chain,
                   absl::Span<const Eigen::Quaterniond> rotations,
                   absl::Span<const Eigen::Vector3d> translations,
                   Eigen::Quaterniond* g, Eigen::Vector3d* p) const;
  // The leg's thigh and shin lengths brought up to date with `translations`.
  static void UpdateLengths(Leg& leg,
                            absl::Span<const Eigen::Vector3d> translations);
  // The leg's world frames, from its hip's parent's, into `p` (in place: a
  // returned pose's copy would read back halves of what was just stored).
  void Pose(const Leg& leg, absl::Span<const Eigen::Quaterniond> rotations,
            absl::Span<const Eigen::Vector3d> translations,
            const Eigen::Quaterniond& g_parent, const Eigen::Vector3d& p_parent,
            LegPose& p) const;
  // The leg's speed and lowest heights updated with this frame's pose;
  // `floor` is the frame's lowest foot joint height.
  void Measure(Leg& leg, const LegPose& pose, double floor) const;
  // Where the leg's ankle and foot should be this frame, and its phase
  // advanced; the bases are both feet's lowest heights so far.
  void Track(Leg& leg, const LegPose& pose, double floor, double ankle_base,
             double toe_base, bool other_swinging, Eigen::Vector3d* target,
             Eigen::Quaterniond* foot, Eigen::Quaterniond* toe);
  // Track's steps: where the foot belongs; whether a held foot lets go
  // (`drifted`: its place moved on or out of reach); its release begun; a
  // walking swing's frame at `u` of its way.
  Eigen::Vector3d Neutral(const LegPose& pose) const;
  bool Releases(const Leg& leg, const LegPose& pose, double height,
                double speed2, const Eigen::Vector3d& neutral,
                bool other_swinging, bool* drifted) const;
  void StartRelease(Leg& leg, const LegPose& pose, bool drifted);
  void Swing(Leg& leg, const LegPose& pose, const Eigen::Vector3d& neutral,
             double u, Eigen::Vector3d* target, Eigen::Quaterniond* foot,
             Eigen::Quaterniond* toe) const;
  // How far (squared) a walking leg reaches: kWalkReach of the leg, or 6 %
  // beyond the decoded leg's hip-ankle distance where that is longer.
  double WalkReach2(const LegPose& pose) const;
  // The Hips' smoothed velocity, whether the body walks, and the swing's
  // lead, from this frame's Hips position.
  void MeasureHips(const Eigen::Vector3d& hips);
  // The leg's rotations solved onto the target, and `pose`'s ankle and toe
  // moved to where they now are. The leg's lengths must be up to date.
  void Solve(const Leg& leg, const Eigen::Vector3d& target,
             const Eigen::Quaterniond& foot, const Eigen::Quaterniond& toe,
             absl::Span<Eigen::Quaterniond> rotations,
             absl::Span<const Eigen::Vector3d> translations,
             LegPose& pose) const;

  // Solve's steps: the solved ankle's distance along `to`; the way the knee
  // bends; the leg's local rotations written.
  void Reach(double l1, double l2, Eigen::Vector3d* to, double* to2,
             double* scale, double* d2, bool* clamped) const;
  static Eigen::Vector3d KneePole(const LegPose& pose,
                                  const Eigen::Vector3d& raw_knee, double l1,
                                  const Eigen::Vector3d& to,
                                  double inverse_to2);
  static void SetRotations(
      const Leg& leg, const LegPose& pose, const Eigen::Vector3d& raw_knee,
      const Eigen::Vector3d& raw_shin, const Eigen::Vector3d& thigh,
      const Eigen::Vector3d& shin, const Eigen::Quaterniond& foot,
      const Eigen::Quaterniond& toe, absl::Span<Eigen::Quaterniond> rotations);

  // The world's up in the Hips' parent's frame: a Hips translation along
  // it moves them vertically.
  Eigen::Vector3d HipsUp(absl::Span<const Eigen::Quaterniond> rotations) const;

  const motion::Skeleton* skeleton_;
  int hips_;
  Chain hips_parent_chain_;
  double fps_;
  double leg_length_ = 0;
  // The thresholds in the skeleton's units (squared where the measure is):
  // the per-frame tests then need no sqrt or division.
  double contact_height_ = 0, release_height_ = 0;
  double contact_speed2_ = 0, release_speed2_ = 0;
  double release_radius2_ = 0;
  double speed_scale2_ = 0;  // (fps / leg length)^2
  int min_contact_frames_ = 1;
  int blend_frames_ = 1;
  int step_frames_ = 1;
  int swing_frames_ = 1;
  double hips_alpha_ = 1;  // the velocity's smoothing weight per frame
  double walk_speed2_ = 0, stand_speed2_ = 0;  // (skeleton units / s)^2
  // The Hips' last position and smoothed horizontal velocity (units / s).
  Eigen::Vector3d last_hips_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d hips_velocity_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d hips_direction_ = Eigen::Vector3d::Zero();  // unit, walking
  bool has_hips_ = false;
  bool walking_ = false;
  // How much of kSoftReach the legs use (0 standing, 1 walking), eased in
  // and out over kSoftRampSeconds so that the knees do not jump.
  double walk_weight_ = 0;
  double weight_step_ = 1;
  // While walking: how long ahead of the foot's place, at the Hips'
  // velocity, a swing plants it.
  double lead_seconds_ = 0;
  std::array<Leg, 2> legs_;
};

}  // namespace gestyle::stylize

#endif  // GESTYLE_STYLIZE_FOOT_LOCK_H_
