#include "gestyle/stylize/anchor.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/rotation.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::stylize {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using ::testing::AllOf;
using ::testing::HasSubstr;

Quaterniond Turn(double angle, const Vector3d& axis) {
  return Quaterniond(Eigen::AngleAxisd(angle, axis.normalized()));
}

motion::Motion Clip() {
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(
      gestyle::testing::BundledClip("bye_normal_001").string());
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? *std::move(m) : motion::Motion();
}

// A reference far from the identity, as the Bandai Hips' is.
const Quaterniond& HipsReference() {
  static const Quaterniond q = Turn(2.9, Vector3d(0.2, 1.0, -0.3));
  return q;
}

// Twist angle about world up of G_parent q_hips q_ref^-1 (the Hips yaw).
double HipsYaw(const motion::Skeleton& s, int hips,
               absl::Span<const Quaterniond> rotations) {
  return motion::SplitSwingTwist(motion::GlobalRotation(s, rotations, hips) *
                                     HipsReference().conjugate(),
                                 Vector3d::UnitY())
      .twist_angle;
}

double LowestFoot(const motion::Skeleton& s, const motion::ProfileBinding& b,
                  absl::Span<const Quaterniond> rotations,
                  absl::Span<const Vector3d> translations) {
  double lowest = std::numeric_limits<double>::infinity();
  for (int foot : b.feet) {
    lowest = std::min(
        lowest, motion::GlobalPosition(s, rotations, translations, foot).y());
  }
  return lowest;
}

double WrapAngle(double a) { return std::remainder(a, 2.0 * std::numbers::pi); }

class ContentAnchorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    clip_ = Clip();
    absl::StatusOr<motion::ProfileBinding> b =
        motion::ProfileBinding::Bind(clip_.skeleton);
    ASSERT_TRUE(b.ok()) << b.status();
    binding_ = *b;
    joints_ = static_cast<size_t>(clip_.num_joints());
  }

  // Frame f of the clip with its profile joints turned at random (a stylized
  // pose), its Hips also turned about world up and lifted, as a decoder's
  // output that has not been anchored.
  void Stylized(int f, uint64_t seed, std::vector<Quaterniond>* rotations,
                std::vector<Vector3d>* translations) const {
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> n(0.0, 1.0);
    const auto q = motion::FrameRotations(clip_, f);
    const auto t = motion::FrameTranslations(clip_, f);
    rotations->assign(q.begin(), q.end());
    translations->assign(t.begin(), t.end());
    auto turn = [&](int j) {
      (*rotations)[static_cast<size_t>(j)] =
          (*rotations)[static_cast<size_t>(j)] *
          Turn(0.4 * n(rng), Vector3d(n(rng), n(rng), n(rng)));
    };
    for (int j : binding_.upper) turn(j);
    for (int j : binding_.lower) turn(j);
    const size_t hips = static_cast<size_t>(binding_.hips);
    const Quaterniond g_parent = motion::GlobalRotation(
        clip_.skeleton, *rotations, clip_.skeleton.parent(binding_.hips));
    (*rotations)[hips] = g_parent.conjugate() *
                         Turn(1.0 + n(rng), Vector3d::UnitY()) * g_parent *
                         (*rotations)[hips];
    (*translations)[hips] += Vector3d(0.0, 7.0, 0.0);
  }

  motion::Motion clip_;
  motion::ProfileBinding binding_;
  size_t joints_ = 0;
};

TEST_F(ContentAnchorTest, AcceptsTheBundledSkeleton) {
  EXPECT_TRUE(ContentAnchor::CheckSkeleton(clip_.skeleton, binding_).ok());
}

TEST_F(ContentAnchorTest, RefusesFeetThatDoNotHangFromTheHips) {
  std::vector<motion::Joint> joints = clip_.skeleton.joints();
  const int root = *clip_.skeleton.Find("joint_Root");
  for (motion::Joint& j : joints) {
    if (j.name == "UpperLeg_L") j.parent = root;
  }
  const motion::Skeleton moved(std::move(joints));
  ASSERT_TRUE(moved.Validate().ok());
  const absl::Status s = ContentAnchor::CheckSkeleton(moved, binding_);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(),
              AllOf(HasSubstr("\"Foot_L\""), HasSubstr("\"Hips\"")));
}

TEST_F(ContentAnchorTest, CopyContentTakesTranslationsAndNonProfileJoints) {
  std::vector<Quaterniond> rotations;
  std::vector<Vector3d> translations;
  Stylized(10, 1, &rotations, &translations);
  const std::vector<Quaterniond> stylized = rotations;
  for (Vector3d& t : translations) t += Vector3d(1.0, 2.0, 3.0);
  ContentAnchor anchor(clip_.skeleton, binding_, HipsReference());
  anchor.CopyContent(motion::FrameRotations(clip_, 40),
                     motion::FrameTranslations(clip_, 40),
                     absl::MakeSpan(rotations), absl::MakeSpan(translations));
  std::vector<bool> profile(joints_, false);
  for (int j : binding_.upper) profile[static_cast<size_t>(j)] = true;
  for (int j : binding_.lower) profile[static_cast<size_t>(j)] = true;
  int copied = 0;
  for (size_t j = 0; j < joints_; ++j) {
    EXPECT_EQ(translations[j], clip_.translation(40, static_cast<int>(j)));
    const Quaterniond& expected =
        profile[j] ? stylized[j] : clip_.rotation(40, static_cast<int>(j));
    EXPECT_EQ(rotations[j].coeffs(), expected.coeffs()) << j;
    copied += profile[j] ? 0 : 1;
  }
  EXPECT_GT(copied, 0);
}

// The anchored pose has the content's Hips yaw and lowest foot height, keeps
// its Hips swing and every other joint, and the Hips moves only vertically
// in world space; also under a turned root, so that "world up" is tested
// against the Hips' parent frame.
TEST_F(ContentAnchorTest, SetsTheContentsYawAndFloorAndNothingElse) {
  const int root = *clip_.skeleton.Find("joint_Root");
  const int hips = binding_.hips;
  const size_t h = static_cast<size_t>(hips);
  ContentAnchor anchor(clip_.skeleton, binding_, HipsReference());
  for (const Quaterniond& root_turn :
       {Quaterniond::Identity(), Turn(0.7, Vector3d(1.0, 0.5, -0.2))}) {
    for (int f : {0, 37, clip_.num_frames - 1}) {
      SCOPED_TRACE(::testing::Message() << "frame " << f);
      motion::Motion content = clip_;
      content.rotation(f, root) = root_turn * content.rotation(f, root);
      std::vector<Quaterniond> rotations;
      std::vector<Vector3d> translations;
      Stylized(f, 100 + f, &rotations, &translations);
      rotations[static_cast<size_t>(root)] = content.rotation(f, root);
      const std::vector<Quaterniond> before_r = rotations;
      const std::vector<Vector3d> before_t = translations;
      const auto cq = motion::FrameRotations(content, f);
      const auto ct = motion::FrameTranslations(content, f);
      anchor.Anchor(cq, ct, absl::MakeSpan(rotations),
                    absl::MakeSpan(translations));

      const motion::Skeleton& s = clip_.skeleton;
      EXPECT_NEAR(WrapAngle(HipsYaw(s, hips, rotations) - HipsYaw(s, hips, cq)),
                  0.0, 1e-9);
      EXPECT_NEAR(LowestFoot(s, binding_, rotations, translations),
                  LowestFoot(s, binding_, cq, ct), 1e-9);
      // Swing kept: the global rotations differ by a turn about world up.
      const Quaterniond g_after = motion::GlobalRotation(s, rotations, hips);
      const Quaterniond g_before = motion::GlobalRotation(s, before_r, hips);
      const Quaterniond d = g_after * g_before.conjugate();
      EXPECT_NEAR(Vector3d(d.x(), 0.0, d.z()).norm(), 0.0, 1e-12);
      // The Hips moved vertically in world space, nothing else moved.
      const Vector3d world_move =
          motion::GlobalRotation(s, rotations, s.parent(hips)) *
          (translations[h] - before_t[h]);
      EXPECT_NEAR(world_move.x(), 0.0, 1e-9);
      EXPECT_NEAR(world_move.z(), 0.0, 1e-9);
      EXPECT_GT(std::abs(world_move.y()), 1.0);
      for (size_t j = 0; j < joints_; ++j) {
        if (j == h) continue;
        EXPECT_EQ(rotations[j].coeffs(), before_r[j].coeffs()) << j;
        EXPECT_EQ(translations[j], before_t[j]) << j;
      }
    }
  }
}

TEST_F(ContentAnchorTest, AnchoringTheContentToItselfKeepsIt) {
  ContentAnchor anchor(clip_.skeleton, binding_, HipsReference());
  const size_t h = static_cast<size_t>(binding_.hips);
  for (int f = 0; f < clip_.num_frames; f += 13) {
    const auto cq = motion::FrameRotations(clip_, f);
    const auto ct = motion::FrameTranslations(clip_, f);
    std::vector<Quaterniond> rotations(cq.begin(), cq.end());
    std::vector<Vector3d> translations(ct.begin(), ct.end());
    anchor.Anchor(cq, ct, absl::MakeSpan(rotations),
                  absl::MakeSpan(translations));
    EXPECT_LT(motion::GeodesicAngle(rotations[h], cq[h]), 1e-12) << f;
    EXPECT_LT((translations[h] - ct[h]).norm(), 1e-9) << f;
  }
}

}  // namespace
}  // namespace gestyle::stylize
