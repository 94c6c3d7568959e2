// Stylizing clips on rigs no built-in profile knows (issue 31): the
// automatic mapping takes them with no flags, and a rig whose rest pose is
// the model's gives the direct result whatever its units and up axis.
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "gestyle/model/model.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/stylize/style.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"
#include "testing/rig_families.h"
#include "testing/rig_variants.h"
#include "testing/shipped.h"

namespace gestyle::stylize {
namespace {

// The shared ones (testing/shipped.h) under this file's short names.
inline constexpr auto Clip = &testing::ShippedClip;
inline constexpr auto HappyStyle = &testing::ShippedHappyStyle;
using testing::ShippedModel;

// `m` in metres and Z up: every rotation conjugated by the turn, every
// offset and translation turned and scaled.
const Eigen::Quaterniond kZUp(Eigen::AngleAxisd(M_PI / 2,
                                                Eigen::Vector3d::UnitX()));
motion::Motion InMetresZUp(const motion::Motion& m) {
  std::vector<motion::Joint> joints = m.skeleton.joints();
  for (motion::Joint& j : joints) {
    j.offset = 0.01 * (kZUp * j.offset);
    if (j.end_site.has_value()) *j.end_site = 0.01 * (kZUp * *j.end_site);
  }
  motion::Motion out = m;
  out.skeleton = motion::Skeleton(std::move(joints));
  for (Eigen::Quaterniond& q : out.rotations) q = kZUp * q * kZUp.conjugate();
  for (Eigen::Vector3d& t : out.translations) t = 0.01 * (kZUp * t);
  return out;
}

struct Distance {
  double mean = 0;
  double max = 0;
};

// Joint positions of `got` (in metres and Z up when `moved`), joint for
// joint by name, against `want`'s (cm, Y up).
Distance PositionDistance(const motion::Motion& want, const motion::Motion& got,
                          bool moved) {
  const std::vector<Eigen::Vector3d> pw = motion::GlobalPositions(want);
  const std::vector<Eigen::Vector3d> pg = motion::GlobalPositions(got);
  Distance d;
  int count = 0;
  for (int j = 0; j < want.num_joints(); ++j) {
    const int g = j;  // the same hierarchy, renamed
    for (int f = 0; f < want.num_frames; ++f) {
      Eigen::Vector3d p = pg[static_cast<size_t>(f) * got.num_joints() + g];
      if (moved) p = kZUp.conjugate() * p / 0.01;
      const double e =
          (p - pw[static_cast<size_t>(f) * want.num_joints() + j]).norm();
      d.mean += e;
      d.max = std::max(d.max, e);
      ++count;
    }
  }
  d.mean /= std::max(count, 1);
  return d;
}

// Issue 31 item 3: the dataset's rest pose under Mixamo's names, in metres
// and Z up, detected or given, stylizes as the clip itself (it was 12.5 cm
// mean and 51 cm max off before the rest pose was compared in the rig's
// own world).
TEST(RigAutoMapStylizeTest, TheModelsRestPoseInMetresZUpGivesTheDirectResult) {
  const motion::Motion original = Clip("bye_normal_001");
  absl::StatusOr<motion::Motion> want =
      StylizeOffline(*ShippedModel(), *HappyStyle(), original, {});
  ASSERT_TRUE(want.ok()) << want.status();
  const motion::Motion renamed = testing::RenamedToMixamo(original);
  struct Case {
    const char* name;
    motion::Motion clip;
    bool moved;
    bool given;
  };
  const Case cases[] = {
      {"renamed, cm, y up", renamed, false, false},
      {"renamed, m, z up", InMetresZUp(renamed), true, false},
      {"renamed, m, z up, given", InMetresZUp(renamed), true, true},
      {"the model's own rig, m, z up", InMetresZUp(original), true, false},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    StylizeOptions options;
    if (c.given) {
      options.rig.units = motion::Units::kMetres;
      options.rig.up = motion::UpAxis::kZ;
    }
    absl::StatusOr<motion::Motion> got =
        StylizeOffline(*ShippedModel(), *HappyStyle(), c.clip, options);
    ASSERT_TRUE(got.ok()) << got.status();
    ASSERT_TRUE(got->skeleton.SameStructure(c.clip.skeleton));
    const Distance d = PositionDistance(*want, *got, c.moved);
    RecordProperty(std::string(c.name) + " mean_cm", std::to_string(d.mean));
    RecordProperty(std::string(c.name) + " max_cm", std::to_string(d.max));
    EXPECT_LE(d.mean, 0.5) << "max " << d.max;
    EXPECT_LE(d.max, 3.0) << "mean " << d.mean;
  }
}

// Each family's clip stylizes with no flags, offline and streamed (the path
// the server's StreamConfig.skeleton_bvh takes), keeping its hierarchy and
// the joints the model does not drive.
class RigFamilyStylizeTest
    : public ::testing::TestWithParam<testing::RigFamily> {};

TEST_P(RigFamilyStylizeTest, StylizesWithNoFlags) {
  const motion::Motion original = Clip("bye_normal_001");
  const testing::RigVariant v = testing::MakeFamilyRig(original, GetParam());
  absl::StatusOr<motion::Motion> clip =
      motion::ParseBvh(motion::WriteBvh(v.motion), "family.bvh");
  ASSERT_TRUE(clip.ok()) << clip.status();
  absl::StatusOr<motion::Motion> got =
      StylizeOffline(*ShippedModel(), *HappyStyle(), *clip, {});
  ASSERT_TRUE(got.ok()) << got.status();
  ASSERT_TRUE(got->skeleton.SameStructure(clip->skeleton));
  for (int f = 0; f < got->num_frames; ++f) {
    for (int finger : v.fingers) {
      ASSERT_EQ(got->rotation(f, finger).coeffs(),
                clip->rotation(f, finger).coeffs());
    }
  }
  // Against the clip stylized on the model's own rig: the rest pose is a
  // T- or A-pose here, so the twist about each lone bone is the model's
  // reference pose's (rig.h); what it reaches is recorded and bounded.
  absl::StatusOr<motion::Motion> want =
      StylizeOffline(*ShippedModel(), *HappyStyle(), original, {});
  ASSERT_TRUE(want.ok()) << want.status();
  const std::vector<Eigen::Vector3d> pw = motion::GlobalPositions(*want);
  const std::vector<Eigen::Vector3d> pg =
      testing::PositionsInOriginalWorld(v, *got);
  double mean = 0, max = 0;
  int count = 0;
  for (int f = 0; f < want->num_frames; ++f) {
    for (int j = 0; j < want->num_joints(); ++j) {
      const int vj = v.joint_of_original[j];
      if (vj < 0) continue;
      const double e = (pg[static_cast<size_t>(f) * got->num_joints() + vj] -
                        pw[static_cast<size_t>(f) * want->num_joints() + j])
                           .norm();
      mean += e;
      max = std::max(max, e);
      ++count;
    }
  }
  mean /= std::max(count, 1);
  RecordProperty("mean_cm", std::to_string(mean));
  RecordProperty("max_cm", std::to_string(max));
  EXPECT_LE(mean, 5.0) << "max " << max;

  StreamOptions options;
  options.input_fps = clip->fps;
  absl::StatusOr<StreamSession> session = StreamSession::Create(
      ShippedModel(), HappyStyle(), clip->skeleton, options);
  ASSERT_TRUE(session.ok()) << session.status();
  EXPECT_EQ(session->rig().binding.profile,
            motion::DescribeRig(clip->skeleton, {})->binding.profile);
}

INSTANTIATE_TEST_SUITE_P(
    Families, RigFamilyStylizeTest, ::testing::ValuesIn(testing::RigFamilies()),
    [](const ::testing::TestParamInfo<testing::RigFamily>& info) {
      return info.param.name;
    });

}  // namespace
}  // namespace gestyle::stylize
