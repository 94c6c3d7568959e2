#include "gestyle/motion/representation.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <new>
#include <numbers>
#include <random>
#include <set>
#include <string>
#include <type_traits>
#include <vector>

#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/rotation.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

// Counts every global operator new in this binary, so that a test can assert
// that a call allocates nothing. All replaceable forms are defined (they
// forward to malloc / aligned_alloc) so that allocation and deallocation
// always pair up, also under AddressSanitizer.
namespace {
std::atomic<long> g_allocations{0};

void* CountedAlloc(std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  void* p = std::malloc(size == 0 ? 1 : size);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
void* CountedAlignedAlloc(std::size_t size, std::align_val_t align) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  const std::size_t a = static_cast<std::size_t>(align);
  const std::size_t rounded = ((size == 0 ? 1 : size) + a - 1) / a * a;
  void* p = std::aligned_alloc(a, rounded);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
}  // namespace

void* operator new(std::size_t size) { return CountedAlloc(size); }
void* operator new[](std::size_t size) { return CountedAlloc(size); }
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  try {
    return CountedAlloc(size);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  try {
    return CountedAlloc(size);
  } catch (...) {
    return nullptr;
  }
}
void* operator new(std::size_t size, std::align_val_t align) {
  return CountedAlignedAlloc(size, align);
}
void* operator new[](std::size_t size, std::align_val_t align) {
  return CountedAlignedAlloc(size, align);
}
void* operator new(std::size_t size, std::align_val_t align,
                   const std::nothrow_t&) noexcept {
  try {
    return CountedAlignedAlloc(size, align);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t size, std::align_val_t align,
                     const std::nothrow_t&) noexcept {
  try {
    return CountedAlignedAlloc(size, align);
  } catch (...) {
    return nullptr;
  }
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t,
                     const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::align_val_t,
                       const std::nothrow_t&) noexcept {
  std::free(p);
}

namespace gestyle::motion {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using ::testing::HasSubstr;

constexpr double kPi = std::numbers::pi;

Quaterniond Turn(double angle, const Vector3d& axis) {
  return Quaterniond(Eigen::AngleAxisd(angle, axis.normalized()));
}

Quaterniond ZxyDeg(double z, double x, double y) {
  constexpr double d = kPi / 180.0;
  return EulerToQuaternion(Vector3d(z * d, x * d, y * d),
                           {Axis::kZ, Axis::kX, Axis::kY});
}

Joint MakeJoint(const std::string& name, int parent, const Vector3d& offset) {
  Joint j;
  j.name = name;
  j.parent = parent;
  j.offset = offset;
  j.channels.has_position = true;
  return j;
}

// The Bandai Namco hierarchy with its bone offsets (cm), optionally
// without one joint (its children then hang from its parent).
Skeleton BandaiLikeSkeleton(const std::string& drop = "") {
  struct Spec {
    const char* name;
    const char* parent;
    Vector3d offset;
  };
  const std::vector<Spec> specs = {
      {"joint_Root", "", Vector3d(0, 0, 0)},
      {"Hips", "joint_Root", Vector3d(0.04, 93.99, 0.06)},
      {"Spine", "Hips", Vector3d(15.74, 0, 0)},
      {"Chest", "Spine", Vector3d(8.98, -0.41, 0)},
      {"Neck", "Chest", Vector3d(16.38, 0, 0)},
      {"Head", "Neck", Vector3d(6.46, 0, 0)},
      {"Shoulder_L", "Chest", Vector3d(12.99, -0.24, 4.98)},
      {"UpperArm_L", "Shoulder_L", Vector3d(5.35, 0, 0)},
      {"LowerArm_L", "UpperArm_L", Vector3d(24.33, 0, 0)},
      {"Hand_L", "LowerArm_L", Vector3d(22.29, 0, 0)},
      {"Shoulder_R", "Chest", Vector3d(12.99, -0.24, -4.98)},
      {"UpperArm_R", "Shoulder_R", Vector3d(-5.35, 0, 0)},
      {"LowerArm_R", "UpperArm_R", Vector3d(-24.33, 0, 0)},
      {"Hand_R", "LowerArm_R", Vector3d(-22.29, 0, 0)},
      {"UpperLeg_L", "Hips", Vector3d(-2.19, -6.47, 0)},
      {"LowerLeg_L", "UpperLeg_L", Vector3d(39.08, 0, 0)},
      {"Foot_L", "LowerLeg_L", Vector3d(40.99, 0, 0)},
      {"Toes_L", "Foot_L", Vector3d(6.0, 0, 10.0)},
      {"UpperLeg_R", "Hips", Vector3d(-2.19, 6.47, 0)},
      {"LowerLeg_R", "UpperLeg_R", Vector3d(-39.08, 0, 0)},
      {"Foot_R", "LowerLeg_R", Vector3d(-40.99, 0, 0)},
      {"Toes_R", "Foot_R", Vector3d(-6.0, 0, -10.0)},
  };
  std::vector<Joint> joints;
  std::vector<std::string> names;
  for (const Spec& s : specs) {
    std::string parent = s.parent;
    if (parent == drop) {
      // Re-parent to the dropped joint's own parent.
      for (const Spec& t : specs) {
        if (t.name == drop) parent = t.parent;
      }
    }
    if (s.name == drop) continue;
    int p = -1;
    for (size_t i = 0; i < names.size(); ++i) {
      if (names[i] == parent) p = static_cast<int>(i);
    }
    joints.push_back(MakeJoint(s.name, p, s.offset));
    names.push_back(s.name);
  }
  return Skeleton(std::move(joints));
}

// Rest rotations like Bandai's: Hips ~90 deg about Z, Spine at the edge of
// ZXY gimbal lock, upper legs ~180 deg.
Quaterniond RestRotation(const std::string& name) {
  if (name == "Hips") return ZxyDeg(90.2, -14.4, 0.2);
  if (name == "Spine") return ZxyDeg(-116.1, 85.9, 118.2);
  if (name == "UpperLeg_L") return ZxyDeg(178.0, 3.0, -175.0);
  if (name == "UpperLeg_R") return ZxyDeg(-179.0, -2.0, 176.0);
  if (name == "Shoulder_L") return ZxyDeg(10.0, -80.0, 20.0);
  return Quaterniond::Identity();
}

// A smooth motion: rest rotation times sums of sinusoids, the root turned
// and tilted, the hips translated and yawing by up to +-170 degrees.
Motion SyntheticMotion(const Skeleton& skeleton, int frames, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Motion m;
  m.skeleton = skeleton;
  m.fps = 30.0;
  m.Resize(frames);
  const int n = skeleton.num_joints();
  struct Wave {
    Vector3d amplitude, frequency, phase;
  };
  std::vector<Wave> waves(n);
  for (Wave& w : waves) {
    w.amplitude = 0.8 * Vector3d(u(rng), u(rng), u(rng));
    w.frequency = 0.2 * Vector3d(u(rng), u(rng), u(rng));
    w.phase = kPi * Vector3d(u(rng), u(rng), u(rng));
  }
  for (int f = 0; f < frames; ++f) {
    for (int j = 0; j < n; ++j) {
      const Wave& w = waves[j];
      const Vector3d v(
          w.amplitude.x() * std::sin(w.frequency.x() * f + w.phase.x()),
          w.amplitude.y() * std::sin(w.frequency.y() * f + w.phase.y()),
          w.amplitude.z() * std::sin(w.frequency.z() * f + w.phase.z()));
      m.rotation(f, j) =
          RestRotation(skeleton.joint(j).name) * RotationVectorToQuaternion(v);
    }
    m.rotation(f, 0) = Turn(0.3, Vector3d(1, 0, 1));  // a tilted root
    const int hips = *skeleton.Find("Hips");
    m.rotation(f, hips) = Turn(2.97 * std::sin(0.05 * f), Vector3d::UnitY()) *
                          m.rotation(f, hips);
    m.translation(f, hips) +=
        Vector3d(20 * std::sin(0.03 * f), 2 * std::cos(0.1 * f),
                 -15 * std::sin(0.02 * f));
  }
  return m;
}

double MaxPositionError(const Motion& a, const Motion& b) {
  const std::vector<Vector3d> pa = GlobalPositions(a);
  const std::vector<Vector3d> pb = GlobalPositions(b);
  double worst = 0.0;
  for (size_t i = 0; i < pa.size(); ++i) {
    worst = std::max(worst, (pa[i] - pb[i]).norm());
  }
  return worst;
}

// The clip with every profile joint's rotation scrambled, as a DecodeClip
// base: whatever the decoder does not write shows up as an error.
Motion ScrambledBase(const Motion& m) {
  Motion base = m;
  const ProfileBinding b = *ProfileBinding::Bind(m.skeleton);
  for (int f = 0; f < m.num_frames; ++f) {
    for (int j : b.upper) base.rotation(f, j) = Turn(1.0, Vector3d(1, 1, 0));
    for (int j : b.lower) base.rotation(f, j) = Turn(1.0, Vector3d(0, 1, 1));
  }
  return base;
}

ReferencePose RandomReference(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  ReferencePose r;
  for (auto& q : r.upper)
    q = Turn(2.0 * n(rng), Vector3d(n(rng), n(rng), n(rng)));
  for (auto& q : r.lower)
    q = Turn(2.0 * n(rng), Vector3d(n(rng), n(rng), n(rng)));
  return r;
}

TEST(BandaiProfileTest, NamesTwentyOneDistinctJoints) {
  const SkeletonProfile& p = BandaiProfile();
  std::set<std::string_view> names(p.upper.begin(), p.upper.end());
  names.insert(p.lower.begin(), p.lower.end());
  EXPECT_EQ(names.size(), 21u);
  EXPECT_EQ(p.upper[0], "Hips");
  EXPECT_EQ(p.upper[8], "Hand_L");
  EXPECT_EQ(p.upper[12], "Hand_R");
  EXPECT_EQ(p.lower[0], "UpperLeg_L");
  EXPECT_EQ(p.lower[7], "Toes_R");
  for (std::string_view foot : p.feet) {
    EXPECT_NE(std::find(p.lower.begin(), p.lower.end(), foot), p.lower.end());
  }
  EXPECT_EQ(p.hand_left, "Hand_L");
  EXPECT_EQ(p.hand_right, "Hand_R");
}

TEST(ProfileBindingTest, LocatesEveryProfileJoint) {
  const Skeleton s = BandaiLikeSkeleton();
  absl::StatusOr<ProfileBinding> b = ProfileBinding::Bind(s);
  ASSERT_TRUE(b.ok()) << b.status();
  const SkeletonProfile& p = BandaiProfile();
  for (int i = 0; i < kUpperJoints; ++i) {
    EXPECT_EQ(s.joint(b->upper[i]).name, p.upper[i]);
  }
  for (int i = 0; i < kLowerJoints; ++i) {
    EXPECT_EQ(s.joint(b->lower[i]).name, p.lower[i]);
  }
  for (int i = 0; i < kFootJoints; ++i) {
    EXPECT_EQ(s.joint(b->feet[i]).name, p.feet[i]);
  }
  EXPECT_EQ(s.joint(b->hips).name, "Hips");
  EXPECT_EQ(s.joint(b->hand_left).name, "Hand_L");
  EXPECT_EQ(s.joint(b->hand_right).name, "Hand_R");
}

TEST(ProfileBindingTest, NamesTheMissingJoint) {
  for (const char* missing :
       {"Hips", "Neck", "Hand_R", "UpperLeg_L", "Toes_R"}) {
    absl::StatusOr<ProfileBinding> b =
        ProfileBinding::Bind(BandaiLikeSkeleton(missing));
    EXPECT_EQ(b.status().code(), absl::StatusCode::kNotFound) << missing;
    EXPECT_THAT(b.status().message(),
                HasSubstr(std::string("\"") + missing + "\""));
  }
}

TEST(ReferencePoseTest, IdentityIsIdentity) {
  const ReferencePose r = ReferencePose::Identity();
  for (const auto& q : r.upper)
    EXPECT_EQ(q.coeffs(), Quaterniond::Identity().coeffs());
  for (const auto& q : r.lower)
    EXPECT_EQ(q.coeffs(), Quaterniond::Identity().coeffs());
}

TEST(MeanReferencePoseTest,
     AveragesSymmetricSamplesToTheirCentreWhateverTheSigns) {
  const Skeleton s = BandaiLikeSkeleton();
  const ProfileBinding b = *ProfileBinding::Bind(s);
  const ReferencePose centre = RandomReference(21);
  std::mt19937_64 rng(22);
  std::normal_distribution<double> n(0.0, 1.0);
  // Two motions; each sample q0 exp(+d) has its mirror q0 exp(-d) in the
  // next frame, and signs are random (including the very first sample's).
  std::vector<Motion> motions(2);
  for (Motion& m : motions) {
    m.skeleton = s;
    m.Resize(20);
    for (int f = 0; f < 20; f += 2) {
      for (int k = 0; k < kUpperJoints + kLowerJoints; ++k) {
        const int j = k < kUpperJoints ? b.upper[k] : b.lower[k - kUpperJoints];
        const Quaterniond q0 =
            k < kUpperJoints ? centre.upper[k] : centre.lower[k - kUpperJoints];
        const Vector3d d = 0.4 * Vector3d(n(rng), n(rng), n(rng));
        m.rotation(f, j) = q0 * RotationVectorToQuaternion(d);
        m.rotation(f + 1, j) = q0 * RotationVectorToQuaternion(-d);
        if (n(rng) < 0) m.rotation(f, j).coeffs() *= -1.0;
        if (n(rng) < 0) m.rotation(f + 1, j).coeffs() *= -1.0;
      }
    }
  }
  const std::vector<const Motion*> ptrs = {&motions[0], &motions[1]};
  const ReferencePose mean = MeanReferencePose(ptrs, b);
  for (int i = 0; i < kUpperJoints; ++i) {
    EXPECT_LT(GeodesicAngle(mean.upper[i], centre.upper[i]), 1e-12) << i;
    EXPECT_NEAR(mean.upper[i].norm(), 1.0, 1e-15);
  }
  for (int i = 0; i < kLowerJoints; ++i) {
    EXPECT_LT(GeodesicAngle(mean.lower[i], centre.lower[i]), 1e-12) << i;
  }
}

TEST(MeanReferencePoseTest, NoSamplesGiveTheIdentity) {
  const ProfileBinding b = *ProfileBinding::Bind(BandaiLikeSkeleton());
  const ReferencePose mean = MeanReferencePose({}, b);
  for (const auto& q : mean.upper)
    EXPECT_EQ(q.coeffs(), Quaterniond::Identity().coeffs());
}

TEST(RepresentationEncoderTest, IsMoveOnly) {
  static_assert(!std::is_copy_constructible_v<RepresentationEncoder>);
  static_assert(!std::is_copy_assignable_v<RepresentationEncoder>);
  static_assert(std::is_move_constructible_v<RepresentationEncoder>);
  SUCCEED();
}

// Joint i of each list is in channels 3i..3i+2 and holds
// log(q_ref^-1 q); the hips' swing relative to its reference likewise.
TEST(RepresentationEncoderTest, WritesEachJointsRotationVectorInItsChannels) {
  const Skeleton s = BandaiLikeSkeleton();
  const ProfileBinding b = *ProfileBinding::Bind(s);
  const ReferencePose ref = RandomReference(31);
  std::mt19937_64 rng(32);
  std::normal_distribution<double> n(0.0, 0.5);
  std::vector<Vector3d> expected_upper(kUpperJoints),
      expected_lower(kLowerJoints);
  std::vector<Quaterniond> local(s.num_joints(), Quaterniond::Identity());
  for (int i = 1; i < kUpperJoints; ++i) {
    expected_upper[i] = Vector3d(n(rng), n(rng), n(rng));
    local[b.upper[i]] =
        ref.upper[i] * RotationVectorToQuaternion(expected_upper[i]);
  }
  for (int i = 0; i < kLowerJoints; ++i) {
    expected_lower[i] = Vector3d(n(rng), n(rng), n(rng));
    local[b.lower[i]] =
        ref.lower[i] * RotationVectorToQuaternion(expected_lower[i]);
  }
  // Hips: world yaw 0.7 after a horizontal-axis swing, under a tilted root.
  const Quaterniond root = Turn(0.4, Vector3d(1, 0, -1));
  local[0] = root;
  expected_upper[0] = Vector3d(0.3, 0.0, -0.2);
  local[b.hips] = root.conjugate() * Turn(0.7, Vector3d::UnitY()) *
                  RotationVectorToQuaternion(expected_upper[0]) * ref.upper[0];

  RepresentationEncoder encoder(s, b, ref);
  std::vector<float> upper(kUpperChannels), lower(kLowerChannels);
  const double yaw =
      encoder.EncodeFrame(local, absl::MakeSpan(upper), absl::MakeSpan(lower));
  EXPECT_NEAR(yaw, 0.7, 1e-12);
  for (int i = 0; i < kUpperJoints; ++i) {
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(upper[3 * i + c], expected_upper[i][c], 1e-6)
          << i << " " << c;
    }
  }
  for (int i = 0; i < kLowerJoints; ++i) {
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(lower[3 * i + c], expected_lower[i][c], 1e-6)
          << i << " " << c;
    }
  }
}

TEST(RepresentationEncoderTest, DecodeFrameInvertsEncodeFrame) {
  const Skeleton s = BandaiLikeSkeleton();
  const ProfileBinding b = *ProfileBinding::Bind(s);
  for (const ReferencePose& ref :
       {ReferencePose::Identity(), RandomReference(41)}) {
    const Motion m = SyntheticMotion(s, 60, 42);
    RepresentationEncoder encoder(s, b, ref);
    std::vector<float> upper(kUpperChannels), lower(kLowerChannels);
    for (int f = 0; f < m.num_frames; ++f) {
      const auto rotations = FrameRotations(m, f);
      const double yaw = encoder.EncodeFrame(rotations, absl::MakeSpan(upper),
                                             absl::MakeSpan(lower));
      std::vector<Quaterniond> decoded(s.num_joints(), Quaterniond::Identity());
      decoded[0] = rotations[0];  // the hips' parent chain
      DecodeFrame(s, b, ref, upper, lower, yaw, absl::MakeSpan(decoded));
      for (int j = 0; j < s.num_joints(); ++j) {
        // float channels: ~1e-7 relative.
        EXPECT_LT(GeodesicAngle(decoded[j], rotations[j]), 2e-6)
            << f << " " << j;
      }
    }
  }
}

TEST(RepresentationEncoderTest,
     StaysContinuousPastAHalfTurnAndIgnoresInputSigns) {
  const Skeleton s = BandaiLikeSkeleton();
  const ProfileBinding b = *ProfileBinding::Bind(s);
  const ReferencePose ref = RandomReference(51);
  const Vector3d axis = Vector3d(1, -2, 1).normalized();
  RepresentationEncoder plain(s, b, ref);
  RepresentationEncoder flipped(s, b, ref);
  std::vector<float> up_a(kUpperChannels), lo_a(kLowerChannels);
  std::vector<float> up_b(kUpperChannels), lo_b(kLowerChannels);
  Vector3d previous = Vector3d::Zero();
  std::mt19937_64 rng(52);
  for (int f = 0; f <= 300; ++f) {
    // Chest (upper[2]) turns 0 -> 0.9 turns relative to its reference; a
    // log of the shorter rotation would jump from pi to -pi half way.
    const double angle = 1.8 * kPi * f / 300.0;
    std::vector<Quaterniond> local(s.num_joints(), Quaterniond::Identity());
    local[b.hips] = ref.upper[0];
    for (int i = 1; i < kUpperJoints; ++i) local[b.upper[i]] = ref.upper[i];
    for (int i = 0; i < kLowerJoints; ++i) local[b.lower[i]] = ref.lower[i];
    local[b.upper[2]] = ref.upper[2] * Turn(angle, axis);
    plain.EncodeFrame(local, absl::MakeSpan(up_a), absl::MakeSpan(lo_a));
    for (auto& q : local) {
      if (rng() % 2) q.coeffs() *= -1.0;
    }
    flipped.EncodeFrame(local, absl::MakeSpan(up_b), absl::MakeSpan(lo_b));
    EXPECT_EQ(up_a, up_b) << f;
    EXPECT_EQ(lo_a, lo_b) << f;
    const Vector3d r(up_a[6], up_a[7], up_a[8]);
    if (f > 0) {
      EXPECT_LT((r - previous).norm(), 0.05) << f;
    }
    previous = r;
  }
  EXPECT_LT((previous - 1.8 * kPi * axis).norm(), 1e-5);
}

TEST(RepresentationEncoderTest, ResetForgetsThePreviousFrame) {
  const Skeleton s = BandaiLikeSkeleton();
  const ProfileBinding b = *ProfileBinding::Bind(s);
  const Motion m = SyntheticMotion(s, 40, 61);
  RepresentationEncoder used(s, b, ReferencePose::Identity());
  std::vector<float> u1(kUpperChannels), l1(kLowerChannels);
  std::vector<float> u2(kUpperChannels), l2(kLowerChannels);
  for (int f = 0; f < 40; ++f) {
    used.EncodeFrame(FrameRotations(m, f), absl::MakeSpan(u1),
                     absl::MakeSpan(l1));
  }
  used.Reset();
  RepresentationEncoder fresh(s, b, ReferencePose::Identity());
  used.EncodeFrame(FrameRotations(m, 0), absl::MakeSpan(u1),
                   absl::MakeSpan(l1));
  fresh.EncodeFrame(FrameRotations(m, 0), absl::MakeSpan(u2),
                    absl::MakeSpan(l2));
  EXPECT_EQ(u1, u2);
  EXPECT_EQ(l1, l2);
  // A first frame takes the hemisphere nearest the reference: angles <= pi.
  for (int i = 0; i < kUpperJoints; ++i) {
    EXPECT_LE(Vector3d(u2[3 * i], u2[3 * i + 1], u2[3 * i + 2]).norm(),
              kPi + 1e-6);
  }
}

// The batched log map against the scalar QuaternionToRotationVector, joint
// by joint, over a sweep of relative angles that crosses every branch of
// its atan reduction (pi/4, pi/2, 3pi/4) and follows the quaternion path
// past a half turn (w < 0) to 1.95 pi; the yaw against SplitSwingTwist over
// a full turn. The channels are floats: agreement to their rounding. (At a
// full turn the axis is rounding noise, so the sweep stops short of it.)
TEST(RepresentationEncoderTest, MatchesTheScalarLogMapOverEveryAngle) {
  const Skeleton s = BandaiLikeSkeleton();
  const ProfileBinding b = *ProfileBinding::Bind(s);
  const ReferencePose ref = RandomReference(131);
  std::mt19937_64 rng(132);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<Vector3d> axes(kUpperJoints + kLowerJoints);
  for (Vector3d& a : axes) a = Vector3d(n(rng), n(rng), n(rng)).normalized();
  axes[3] = Vector3d(0.0, 0.0, 1.0);  // components that are exactly zero
  const Quaterniond root = Turn(0.4, Vector3d(1, 0, -1));
  RepresentationEncoder encoder(s, b, ref);
  std::vector<Quaterniond> previous(kUpperJoints + kLowerJoints,
                                    Quaterniond::Identity());
  std::vector<float> upper(kUpperChannels), lower(kLowerChannels);
  const int frames = 400;
  int past_half_turn = 0;
  for (int f = 0; f < frames; ++f) {
    const double angle = 1.95 * kPi * f / frames;
    std::vector<Quaterniond> local(s.num_joints(), Quaterniond::Identity());
    local[0] = root;
    // Each joint runs its own phase of the sweep.
    auto relative = [&](int k) {
      return Turn(std::fmod(angle + 0.01 * k, 1.95 * kPi), axes[k]);
    };
    for (int i = 1; i < kUpperJoints; ++i) {
      local[b.upper[i]] = ref.upper[i] * relative(i);
    }
    for (int i = 0; i < kLowerJoints; ++i) {
      local[b.lower[i]] = ref.lower[i] * relative(kUpperJoints + i);
    }
    const double yaw_in = 2.0 * kPi * f / frames - kPi;
    local[b.hips] = root.conjugate() * Turn(yaw_in, Vector3d::UnitY()) *
                    Turn(0.5 * angle, axes[0]) * ref.upper[0];
    const double yaw = encoder.EncodeFrame(local, absl::MakeSpan(upper),
                                           absl::MakeSpan(lower));

    const SwingTwist st = SplitSwingTwist(
        root * local[b.hips] * ref.upper[0].conjugate(), Vector3d::UnitY());
    EXPECT_NEAR(yaw, st.twist_angle, 1e-14) << f;
    auto expect = [&](int k, const Quaterniond& rel, const float* got) {
      previous[k] = NearestHemisphere(rel, previous[k]);
      if (previous[k].w() < 0.0) ++past_half_turn;
      const Vector3d r = QuaternionToRotationVector(previous[k]);
      for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(got[c], r[c], 2.5e-7 * r.norm() + 1e-30)
            << "frame " << f << ", joint " << k << ", channel " << c;
      }
    };
    expect(0, st.swing, upper.data());
    for (int i = 1; i < kUpperJoints; ++i) {
      expect(i, ref.upper[i].conjugate() * local[b.upper[i]],
             upper.data() + 3 * i);
    }
    for (int i = 0; i < kLowerJoints; ++i) {
      expect(kUpperJoints + i, ref.lower[i].conjugate() * local[b.lower[i]],
             lower.data() + 3 * i);
    }
  }
  EXPECT_GT(past_half_turn, 1000);
}

// The log map's exact corners: no rotation is a zero vector, and the
// identity reached from past a half turn (q = -1 on the quaternion path) is
// a full turn about x, as QuaternionToRotationVector has it.
TEST(RepresentationEncoderTest, ExactZeroAndFullTurn) {
  const Skeleton s = BandaiLikeSkeleton();
  const ProfileBinding b = *ProfileBinding::Bind(s);
  RepresentationEncoder encoder(s, b, ReferencePose::Identity());
  std::vector<float> upper(kUpperChannels), lower(kLowerChannels);
  std::vector<Quaterniond> local(s.num_joints(), Quaterniond::Identity());
  EXPECT_EQ(
      encoder.EncodeFrame(local, absl::MakeSpan(upper), absl::MakeSpan(lower)),
      0.0);
  EXPECT_THAT(upper, ::testing::Each(0.0f));
  EXPECT_THAT(lower, ::testing::Each(0.0f));
  const int chest = 2;
  for (double angle : {2.0, 3.0, 3.5, 4.5}) {
    local[b.upper[chest]] = Turn(angle, Vector3d::UnitZ());
    encoder.EncodeFrame(local, absl::MakeSpan(upper), absl::MakeSpan(lower));
    EXPECT_NEAR(upper[3 * chest + 2], angle, 1e-6);
  }
  local[b.upper[chest]] = Quaterniond::Identity();
  encoder.EncodeFrame(local, absl::MakeSpan(upper), absl::MakeSpan(lower));
  EXPECT_EQ(upper[3 * chest + 0], static_cast<float>(2.0 * kPi));
  EXPECT_EQ(upper[3 * chest + 1], 0.0f);
  EXPECT_EQ(upper[3 * chest + 2], 0.0f);
}

// The batched exp map against the scalar RotationVectorToQuaternion, for
// channel magnitudes from 0 through the series range and the reduced range
// of its sin and cos to past the reduction's limit (libm takes over), and
// yaws likewise.
TEST(RepresentationDecoderTest, MatchesTheScalarExpMap) {
  const Skeleton s = BandaiLikeSkeleton();
  const ProfileBinding b = *ProfileBinding::Bind(s);
  const ReferencePose ref = RandomReference(141);
  const RepresentationDecoder decoder(s, b, ref);
  std::mt19937_64 rng(142);
  std::normal_distribution<double> n(0.0, 1.0);
  const double magnitudes[] = {0.0, 1e-30, 1e-10, 1e-5, 0.3, 1.5, 3.1,  kPi,
                               4.0, 6.2,   30.,   1e3,  1e7, 3e8, 1e12, 1e30};
  const double yaws[] = {0.0, 1e-9, 0.5, -3.0, kPi, -kPi, 100.0, 1e9};
  const Quaterniond root = Turn(-0.6, Vector3d(0.2, 1, 0.5));
  int frame = 0;
  for (double magnitude : magnitudes) {
    for (double yaw : yaws) {
      std::vector<float> upper(kUpperChannels), lower(kLowerChannels);
      for (float& c : upper) c = static_cast<float>(magnitude * n(rng));
      for (float& c : lower) c = static_cast<float>(magnitude * n(rng));
      std::vector<Quaterniond> local(s.num_joints(), Quaterniond::Identity());
      local[0] = root;
      decoder.DecodeFrame(upper, lower, yaw, absl::MakeSpan(local));
      auto channel = [](const std::vector<float>& v, int i) {
        return Vector3d(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
      };
      auto expect = [&](const Quaterniond& got, const Quaterniond& want,
                        int joint) {
        EXPECT_LT((got.coeffs() - want.coeffs()).cwiseAbs().maxCoeff(), 1e-14)
            << "|r| ~ " << magnitude << ", yaw " << yaw << ", joint " << joint;
      };
      for (int i = 1; i < kUpperJoints; ++i) {
        expect(local[b.upper[i]],
               ref.upper[i] * RotationVectorToQuaternion(channel(upper, i)),
               b.upper[i]);
      }
      for (int i = 0; i < kLowerJoints; ++i) {
        expect(local[b.lower[i]],
               ref.lower[i] * RotationVectorToQuaternion(channel(lower, i)),
               b.lower[i]);
      }
      expect(local[b.hips],
             root.conjugate() *
                 Quaterniond(Eigen::AngleAxisd(yaw, Vector3d::UnitY())) *
                 RotationVectorToQuaternion(channel(upper, 0)) * ref.upper[0],
             b.hips);
      ++frame;
    }
  }
  EXPECT_EQ(frame, 16 * 8);
}

// EncodeUpperFrame is EncodeFrame's upper half, to the bit, frame after
// frame (hemisphere continuity included).
TEST(RepresentationEncoderTest, EncodeUpperFrameIsEncodeFramesUpperHalf) {
  const Skeleton s = BandaiLikeSkeleton();
  const ProfileBinding b = *ProfileBinding::Bind(s);
  const ReferencePose ref = RandomReference(151);
  const Motion m = SyntheticMotion(s, 120, 152);
  RepresentationEncoder full(s, b, ref);
  RepresentationEncoder upper_only(s, b, ref);
  std::vector<float> u1(kUpperChannels), l1(kLowerChannels);
  std::vector<float> u2(kUpperChannels);
  for (int f = 0; f < m.num_frames; ++f) {
    const double y1 = full.EncodeFrame(FrameRotations(m, f), absl::MakeSpan(u1),
                                       absl::MakeSpan(l1));
    const double y2 =
        upper_only.EncodeUpperFrame(FrameRotations(m, f), absl::MakeSpan(u2));
    EXPECT_EQ(u1, u2) << f;
    EXPECT_EQ(y1, y2) << f;
  }
}

TEST(RepresentationEncoderTest, EncodeAndDecodeFrameDoNotAllocate) {
  const Skeleton s = BandaiLikeSkeleton();
  const ProfileBinding b = *ProfileBinding::Bind(s);
  const ReferencePose ref = RandomReference(71);
  const Motion m = SyntheticMotion(s, 30, 72);
  RepresentationEncoder encoder(s, b, ref);
  std::vector<float> upper(kUpperChannels), lower(kLowerChannels);
  std::vector<Quaterniond> decoded(m.rotations.begin(),
                                   m.rotations.begin() + s.num_joints());
  const long before = g_allocations.load();
  for (int f = 0; f < m.num_frames; ++f) {
    const double yaw = encoder.EncodeFrame(
        FrameRotations(m, f), absl::MakeSpan(upper), absl::MakeSpan(lower));
    DecodeFrame(s, b, ref, upper, lower, yaw, absl::MakeSpan(decoded));
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  // The counter works: a vector allocates.
  auto probe = std::make_unique<std::vector<int>>(10);
  EXPECT_GT(g_allocations.load() - before, 0);
}

TEST(ClipTest, RoundTripsASyntheticClipWithIdentityAndMeanReference) {
  const Skeleton s = BandaiLikeSkeleton();
  const ProfileBinding b = *ProfileBinding::Bind(s);
  const Motion m = SyntheticMotion(s, 200, 81);
  const Motion* one[] = {&m};
  for (const ReferencePose& ref :
       {ReferencePose::Identity(), MeanReferencePose(one, b)}) {
    absl::StatusOr<ModelClip> clip = EncodeClip(m, ref);
    ASSERT_TRUE(clip.ok()) << clip.status();
    EXPECT_EQ(clip->num_frames(), 200);
    EXPECT_EQ(clip->upper.rows(), kUpperChannels);
    EXPECT_EQ(clip->lower.rows(), kLowerChannels);
    absl::StatusOr<Motion> back = DecodeClip(*clip, ScrambledBase(m), ref);
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_LT(MaxPositionError(*back, m), 1e-3);  // cm
    EXPECT_EQ(back->translations, m.translations);
  }
}

TEST(ClipTest, EncodeClipRefusesIncompleteSkeletonsAndArrays) {
  Motion m = SyntheticMotion(BandaiLikeSkeleton("LowerArm_L"), 5, 91);
  absl::StatusOr<ModelClip> clip = EncodeClip(m, ReferencePose::Identity());
  EXPECT_EQ(clip.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(clip.status().message(), HasSubstr("LowerArm_L"));

  Motion short_arrays = SyntheticMotion(BandaiLikeSkeleton(), 5, 92);
  short_arrays.rotations.resize(3);
  EXPECT_EQ(EncodeClip(short_arrays, ReferencePose::Identity()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ClipTest, DecodeClipRefusesMismatchedInputs) {
  const Motion m = SyntheticMotion(BandaiLikeSkeleton(), 10, 101);
  const ModelClip clip = *EncodeClip(m, ReferencePose::Identity());
  const ReferencePose id = ReferencePose::Identity();

  Motion longer = SyntheticMotion(BandaiLikeSkeleton(), 11, 101);
  absl::StatusOr<Motion> r = DecodeClip(clip, longer, id);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("base motion 11"));

  ModelClip short_yaw = clip;
  short_yaw.hips_yaw.pop_back();
  EXPECT_THAT(DecodeClip(short_yaw, m, id).status().message(),
              HasSubstr("hips_yaw 9"));

  ModelClip short_lower = clip;
  short_lower.lower.conservativeResize(kLowerChannels, 9);
  EXPECT_THAT(DecodeClip(short_lower, m, id).status().message(),
              HasSubstr("lower 9"));

  ModelClip bad_rows = clip;
  bad_rows.upper.conservativeResize(kUpperChannels - 3, 10);
  EXPECT_THAT(DecodeClip(bad_rows, m, id).status().message(),
              HasSubstr("channels"));

  const Motion no_head = SyntheticMotion(BandaiLikeSkeleton("Head"), 10, 102);
  r = DecodeClip(clip, no_head, id);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(r.status().message(), HasSubstr("Head"));
}

// Turns the whole motion by `yaw` about world up and shifts it by
// `shift` (horizontal), through the Hips' local transform: its parent's
// frame converts the world change into local terms.
Motion TurnAndShift(const Motion& m, double yaw, const Vector3d& shift) {
  Motion out = m;
  const int hips = *m.skeleton.Find("Hips");
  const int parent = m.skeleton.parent(hips);
  const Quaterniond turn = Turn(yaw, Vector3d::UnitY());
  for (int f = 0; f < m.num_frames; ++f) {
    const auto rotations = FrameRotations(m, f);
    const auto translations = FrameTranslations(m, f);
    const Quaterniond gp = GlobalRotation(m.skeleton, rotations, parent);
    const Vector3d pp =
        GlobalPosition(m.skeleton, rotations, translations, parent);
    const Vector3d hips_pos =
        GlobalPosition(m.skeleton, rotations, translations, hips);
    out.rotation(f, hips) = gp.conjugate() * turn * gp * m.rotation(f, hips);
    out.translation(f, hips) = gp.conjugate() * (turn * hips_pos + shift - pp);
  }
  return out;
}

void ExpectHandsInvariant(const Motion& m) {
  absl::StatusOr<Eigen::Matrix<double, Eigen::Dynamic, 6>> base =
      HandTrajectories(m);
  ASSERT_TRUE(base.ok()) << base.status();
  ASSERT_EQ(base->rows(), m.num_frames);
  for (double yaw : {0.5, -2.0, 3.1}) {
    const Motion moved = TurnAndShift(m, yaw, Vector3d(120.0, 0.0, -75.0));
    // The world positions really moved.
    EXPECT_GT(MaxPositionError(moved, m), 50.0);
    absl::StatusOr<Eigen::Matrix<double, Eigen::Dynamic, 6>> hands =
        HandTrajectories(moved);
    ASSERT_TRUE(hands.ok()) << hands.status();
    EXPECT_LT((*hands - *base).cwiseAbs().maxCoeff(), 1e-9) << yaw;  // metres
  }
}

TEST(HandTrajectoriesTest, InvariantToGlobalYawAndHorizontalShift) {
  ExpectHandsInvariant(SyntheticMotion(BandaiLikeSkeleton(), 50, 111));
}

TEST(HandTrajectoriesTest, MeasuresFromTheHipsGroundPointInMetres) {
  // Only the hips turn (yaw 0.6) and move; everything else at identity, so
  // in the hips' ground frame each hand sits at the hips height plus the sum
  // of the bone offsets from the hips down to it.
  const Skeleton s = BandaiLikeSkeleton();
  Motion m;
  m.skeleton = s;
  m.Resize(1);
  const int hips = *s.Find("Hips");
  m.rotation(0, hips) = Turn(0.6, Vector3d::UnitY());
  m.translation(0, hips) = Vector3d(50.0, 90.0, -30.0);
  Vector3d left = Vector3d(0, 90.0, 0), right = Vector3d(0, 90.0, 0);
  for (const char* j :
       {"Spine", "Chest", "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L"}) {
    left += s.joint(*s.Find(j)).offset;
  }
  for (const char* j :
       {"Spine", "Chest", "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R"}) {
    right += s.joint(*s.Find(j)).offset;
  }
  absl::StatusOr<Eigen::Matrix<double, Eigen::Dynamic, 6>> hands =
      HandTrajectories(m);
  ASSERT_TRUE(hands.ok()) << hands.status();
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR((*hands)(0, c), 0.01 * left[c], 1e-12) << c;
    EXPECT_NEAR((*hands)(0, 3 + c), 0.01 * right[c], 1e-12) << c;
  }
}

TEST(HandTrajectoriesTest, RefusesSkeletonsWithoutHands) {
  const Motion m = SyntheticMotion(BandaiLikeSkeleton("Hand_L"), 3, 121);
  EXPECT_EQ(HandTrajectories(m).status().code(), absl::StatusCode::kNotFound);
}

// Real clips. The mean reference is taken over the clips under test, as the
// trainer takes it over its training set.
struct RealStats {
  double max_error_identity_cm = 0.0;
  double max_error_mean_cm = 0.0;
  double max_step_rad = 0.0;
  int clips = 0;
};

std::vector<Motion> LoadAll(const std::vector<std::filesystem::path>& paths) {
  std::vector<Motion> out;
  for (const auto& p : paths) {
    absl::StatusOr<Motion> m = ReadBvhFile(p.string());
    EXPECT_TRUE(m.ok()) << m.status();
    if (m.ok()) out.push_back(*std::move(m));
  }
  return out;
}

// Largest change of one rotation-vector channel between consecutive
// frames; also checks that every joint's step is accounted for by the
// joint's own rotation between the frames (the log map stretches by at most
// pi/2 below a half turn), so a hemisphere flip or 2 pi wrap cannot pass as
// fast motion.
double MaxStepAndCheckContinuity(const Motion& m, const ModelClip& clip,
                                 const ProfileBinding& b) {
  double worst = 0.0;
  for (int t = 1; t < clip.num_frames(); ++t) {
    worst = std::max(
        worst,
        static_cast<double>(
            (clip.upper.col(t) - clip.upper.col(t - 1)).cwiseAbs().maxCoeff()));
    worst = std::max(
        worst,
        static_cast<double>(
            (clip.lower.col(t) - clip.lower.col(t - 1)).cwiseAbs().maxCoeff()));
    for (int k = 0; k < kUpperJoints + kLowerJoints; ++k) {
      const bool upper = k < kUpperJoints;
      const int i = upper ? k : k - kUpperJoints;
      const Eigen::MatrixXf& channels = upper ? clip.upper : clip.lower;
      const double step =
          (channels.block<3, 1>(3 * i, t) - channels.block<3, 1>(3 * i, t - 1))
              .norm();
      const int joint = upper ? b.upper[i] : b.lower[i];
      // For the Hips, the global change bounds the swing's (the root is
      // static in this data, so local == global up to a constant).
      const double turned =
          GeodesicAngle(m.rotation(t - 1, joint), m.rotation(t, joint));
      EXPECT_LE(step, 2.0 * turned + 1e-4)
          << m.skeleton.joint(joint).name << " frame " << t;
    }
  }
  return worst;
}

RealStats CheckRealClips(const std::vector<Motion>& motions) {
  RealStats stats;
  if (motions.empty()) return stats;
  const ProfileBinding b = *ProfileBinding::Bind(motions[0].skeleton);
  std::vector<const Motion*> ptrs;
  for (const Motion& m : motions) ptrs.push_back(&m);
  const ReferencePose mean = MeanReferencePose(ptrs, b);
  for (const Motion& m : motions) {
    for (int which = 0; which < 2; ++which) {
      const ReferencePose& ref = which == 0 ? ReferencePose::Identity() : mean;
      absl::StatusOr<ModelClip> clip = EncodeClip(m, ref);
      EXPECT_TRUE(clip.ok()) << clip.status();
      if (!clip.ok()) continue;
      absl::StatusOr<Motion> back = DecodeClip(*clip, ScrambledBase(m), ref);
      EXPECT_TRUE(back.ok()) << back.status();
      if (!back.ok()) continue;
      const double err = MaxPositionError(*back, m);
      double& slot =
          which == 0 ? stats.max_error_identity_cm : stats.max_error_mean_cm;
      slot = std::max(slot, err);
      if (which == 1) {
        stats.max_step_rad = std::max(stats.max_step_rad,
                                      MaxStepAndCheckContinuity(m, *clip, b));
      }
    }
    ++stats.clips;
  }
  EXPECT_LT(stats.max_error_identity_cm, 1e-3);
  EXPECT_LT(stats.max_error_mean_cm, 1e-3);
  return stats;
}

std::vector<std::filesystem::path> BundledPaths() {
  std::vector<std::filesystem::path> out;
  for (const char* name : {"bye_normal_001", "bye_happy_001", "bye_old_001",
                           "guide_normal_001", "guide_tired_001"}) {
    out.push_back(testing::BundledClip(name));
  }
  return out;
}

void Report(const char* what, const RealStats& s) {
  std::printf(
      "%s: %d clips, max FK error %.3g cm (identity ref) / %.3g cm (mean ref), "
      "max channel step %.3g rad (mean ref)\n",
      what, s.clips, s.max_error_identity_cm, s.max_error_mean_cm,
      s.max_step_rad);
  ::testing::Test::RecordProperty("max_error_identity_cm",
                                  std::to_string(s.max_error_identity_cm));
  ::testing::Test::RecordProperty("max_error_mean_cm",
                                  std::to_string(s.max_error_mean_cm));
  ::testing::Test::RecordProperty("max_step_rad",
                                  std::to_string(s.max_step_rad));
}

TEST(RealClipTest, BundledClipsRoundTripAndStayContinuous) {
  const std::vector<Motion> motions = LoadAll(BundledPaths());
  ASSERT_EQ(motions.size(), 5u);
  const RealStats stats = CheckRealClips(motions);
  // These gestures are slow enough that no channel moves 1 rad in a frame.
  EXPECT_LT(stats.max_step_rad, 1.0);
  Report("bundled", stats);
}

TEST(RealClipTest, AllFullClipsRoundTripAndStayContinuous) {
  GESTYLE_REQUIRE_FULL_DATA();
  const auto paths = testing::FullDataClips();
  ASSERT_FALSE(paths.empty());
  const std::vector<Motion> motions = LoadAll(paths);
  ASSERT_EQ(motions.size(), paths.size());
  // Punches and dashes turn a joint by more than 1 rad in a frame (30 fps),
  // so the step size itself is only reported; continuity is checked per
  // joint against its own motion.
  Report("full", CheckRealClips(motions));
}

TEST(RealClipTest, HandTrajectoriesOfABundledClipAreInvariant) {
  absl::StatusOr<Motion> m =
      ReadBvhFile(testing::BundledClip("guide_normal_001").string());
  ASSERT_TRUE(m.ok()) << m.status();
  ExpectHandsInvariant(*m);
  // And under a root that is not the identity.
  for (int f = 0; f < m->num_frames; ++f) {
    m->rotation(f, 0) = Turn(0.2, Vector3d(1, 0, 0));
  }
  ExpectHandsInvariant(*m);
}

}  // namespace
}  // namespace gestyle::motion
