#include "gestyle/motion/skeleton.h"

#include <string>
#include <utility>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::motion {
namespace {

using ::testing::HasSubstr;

Joint MakeJoint(std::string name, int parent, Eigen::Vector3d offset,
                bool has_position) {
  Joint j;
  j.name = std::move(name);
  j.parent = parent;
  j.offset = offset;
  j.channels.has_position = has_position;
  return j;
}

// Hips (6 channels) > Spine (3) > Head (3); Hips > Leg (6).
std::vector<Joint> SmallBody() {
  return {MakeJoint("Hips", -1, {0, 90, 0}, true),
          MakeJoint("Spine", 0, {0, 10, 0}, false),
          MakeJoint("Head", 1, {0, 20, 0}, false),
          MakeJoint("Leg", 0, {10, -5, 0}, true)};
}

TEST(SkeletonTest, FindReturnsIndexOfNamedJoint) {
  const Skeleton s(SmallBody());
  EXPECT_EQ(s.Find("Hips"), 0);
  EXPECT_EQ(s.Find("Head"), 2);
  EXPECT_EQ(s.Find("Leg"), 3);
}

TEST(SkeletonTest, FindReturnsNulloptForUnknownOrPartialNames) {
  const Skeleton s(SmallBody());
  EXPECT_EQ(s.Find("Tail"), std::nullopt);
  EXPECT_EQ(s.Find("Hip"), std::nullopt);
  EXPECT_EQ(s.Find("hips"), std::nullopt);
  EXPECT_EQ(s.Find(""), std::nullopt);
}

TEST(SkeletonTest, ChannelOffsetsFollowEachJointsChannelCount) {
  const Skeleton s(SmallBody());
  EXPECT_EQ(s.num_joints(), 4);
  EXPECT_EQ(s.num_channels(), 6 + 3 + 3 + 6);
  EXPECT_EQ(s.channel_offset(0), 0);
  EXPECT_EQ(s.channel_offset(1), 6);
  EXPECT_EQ(s.channel_offset(2), 9);
  EXPECT_EQ(s.channel_offset(3), 12);
}

TEST(SkeletonTest, EmptySkeletonHasNoChannels) {
  const Skeleton s;
  EXPECT_EQ(s.num_joints(), 0);
  EXPECT_EQ(s.num_channels(), 0);
}

TEST(SkeletonTest, ParentAccessorMatchesJoints) {
  const Skeleton s(SmallBody());
  EXPECT_EQ(s.parent(0), -1);
  EXPECT_EQ(s.parent(2), 1);
  EXPECT_EQ(s.parent(3), 0);
  EXPECT_EQ(s.joint(3).name, "Leg");
}

TEST(SkeletonTest, ValidateAcceptsDepthFirstSkeleton) {
  EXPECT_TRUE(Skeleton(SmallBody()).Validate().ok());
}

struct InvalidCase {
  std::string name;
  std::vector<Joint> joints;
  std::string message_part;
};

class SkeletonValidateTest : public ::testing::TestWithParam<InvalidCase> {};

TEST_P(SkeletonValidateTest, RefusesWithReason) {
  const absl::Status s = Skeleton(GetParam().joints).Validate();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr(GetParam().message_part));
}

std::vector<InvalidCase> InvalidCases() {
  std::vector<InvalidCase> cases;
  cases.push_back({"Empty", {}, "no joints"});
  {
    std::vector<Joint> j = SmallBody();
    j[0].parent = 2;
    cases.push_back({"RootWithParent", j, "joint 0 'Hips' must be the root"});
  }
  {
    std::vector<Joint> j = SmallBody();
    j[2].parent = 3;  // a later joint
    cases.push_back({"ParentAfterChild", j, "joint 2 'Head' has parent 3"});
  }
  {
    std::vector<Joint> j = SmallBody();
    j[1].parent = 1;  // itself
    cases.push_back({"ParentIsSelf", j, "joint 1 'Spine' has parent 1"});
  }
  {
    std::vector<Joint> j = SmallBody();
    j[3].parent = -1;  // a second root
    cases.push_back({"SecondRoot", j, "joint 3 'Leg' has parent -1"});
  }
  {
    std::vector<Joint> j = SmallBody();
    j[3].parent = 7;  // out of range
    cases.push_back({"ParentOutOfRange", j, "joint 3 'Leg' has parent 7"});
  }
  {
    std::vector<Joint> j = SmallBody();
    j[3].name = "Spine";
    cases.push_back(
        {"DuplicateName", j, "joint 3: duplicate joint name 'Spine'"});
  }
  return cases;
}

INSTANTIATE_TEST_SUITE_P(Cases, SkeletonValidateTest,
                         ::testing::ValuesIn(InvalidCases()),
                         [](const ::testing::TestParamInfo<InvalidCase>& info) {
                           return info.param.name;
                         });

TEST(SkeletonTest, SameStructureHoldsForIdenticalSkeletons) {
  EXPECT_TRUE(Skeleton(SmallBody()).SameStructure(Skeleton(SmallBody())));
}

TEST(SkeletonTest, SameStructureToleratesOffsetsWithinTolerance) {
  std::vector<Joint> j = SmallBody();
  j[2].offset.y() += 5e-5;
  EXPECT_TRUE(Skeleton(SmallBody()).SameStructure(Skeleton(j)));
  EXPECT_FALSE(Skeleton(SmallBody()).SameStructure(Skeleton(j), 1e-5));
}

TEST(SkeletonTest, SameStructureDetectsEachDifference) {
  const Skeleton base(SmallBody());
  {
    std::vector<Joint> j = SmallBody();
    j[2].name = "Skull";
    EXPECT_FALSE(base.SameStructure(Skeleton(j))) << "name";
  }
  {
    std::vector<Joint> j = SmallBody();
    j[3].parent = 1;
    EXPECT_FALSE(base.SameStructure(Skeleton(j))) << "parent";
  }
  {
    std::vector<Joint> j = SmallBody();
    j[3].offset.x() = -10;
    EXPECT_FALSE(base.SameStructure(Skeleton(j))) << "offset";
  }
  {
    std::vector<Joint> j = SmallBody();
    j.pop_back();
    EXPECT_FALSE(base.SameStructure(Skeleton(j))) << "joint count";
    EXPECT_FALSE(Skeleton(j).SameStructure(base)) << "joint count, reversed";
  }
  {
    std::vector<Joint> j = SmallBody();
    std::swap(j[1], j[3]);  // same joints, other order
    j[2].parent = 3;
    EXPECT_FALSE(base.SameStructure(Skeleton(j))) << "order";
  }
}

}  // namespace
}  // namespace gestyle::motion
