#include "gestyle/wire/joints.h"

#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::wire {
namespace {

using ::testing::ElementsAre;

motion::Skeleton ThreeJoints() {
  std::vector<motion::Joint> joints(3);
  joints[0].name = "Hips";
  joints[1].name = "Spine";
  joints[1].parent = 0;
  joints[2].name = "Head";
  joints[2].parent = 1;
  return motion::Skeleton(joints);
}

google::protobuf::RepeatedPtrField<std::string> Names(
    const std::vector<std::string>& names) {
  google::protobuf::RepeatedPtrField<std::string> out;
  for (const std::string& n : names) *out.Add() = n;
  return out;
}

TEST(MapJointsTest, MapsEachWireJointToItsSkeletonIndex) {
  const motion::Skeleton skeleton = ThreeJoints();
  absl::StatusOr<std::vector<int>> same =
      MapJoints(Names({"Hips", "Spine", "Head"}), skeleton, "f");
  ASSERT_TRUE(same.ok()) << same.status();
  EXPECT_THAT(*same, ElementsAre(0, 1, 2));
  absl::StatusOr<std::vector<int>> shuffled =
      MapJoints(Names({"Head", "Hips", "Spine"}), skeleton, "f");
  ASSERT_TRUE(shuffled.ok()) << shuffled.status();
  EXPECT_THAT(*shuffled, ElementsAre(2, 0, 1));
}

TEST(MapJointsTest, RefusesRepeatedAndUnknownNamesNamingTheIndex) {
  const motion::Skeleton skeleton = ThreeJoints();
  const struct {
    std::vector<std::string> names;
    const char* message;
  } cases[] = {
      {{"Hips", "Hips", "Head"}, "config.joint_names[1]: 'Hips' is repeated"},
      {{"Head", "Spine", "Head"}, "config.joint_names[2]: 'Head' is repeated"},
      {{"Hips", "Spine", "Tail"},
       "config.joint_names[2]: 'Tail' is not in the skeleton"},
      {{"hips", "Spine", "Head"},
       "config.joint_names[0]: 'hips' is not in the skeleton"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.message);
    const absl::StatusOr<std::vector<int>> map =
        MapJoints(Names(c.names), skeleton, "config.joint_names");
    EXPECT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(map.status().message(), c.message);
  }
}

TEST(MapJointsTest, RefusesACountMismatchListingTheSkeleton) {
  const motion::Skeleton skeleton = ThreeJoints();
  const struct {
    std::vector<std::string> names;
    const char* message;
  } cases[] = {
      {{},
       "ready.joint_names: 0 names given, the skeleton has 3: "
       "Hips,Spine,Head"},
      {{"Hips", "Spine"},
       "ready.joint_names: 2 names given, the skeleton has 3: Hips,Spine,Head"},
      {{"Hips", "Spine", "Head", "Tail"},
       "ready.joint_names: 4 names given, the skeleton has 3: "
       "Hips,Spine,Head"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.names.size());
    const absl::StatusOr<std::vector<int>> map =
        MapJoints(Names(c.names), skeleton, "ready.joint_names");
    EXPECT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(map.status().message(), c.message);
  }
}

TEST(IdentityJointMapTest, MapsEachJointToItself) {
  EXPECT_THAT(IdentityJointMap(3), ElementsAre(0, 1, 2));
  EXPECT_TRUE(IdentityJointMap(0).empty());
}

TEST(AppendJointNamesTest, NamesWhatMapJointsMapsBack) {
  const motion::Skeleton skeleton = ThreeJoints();
  const std::vector<int> wire_to_joint = {1, 2, 0};
  google::protobuf::RepeatedPtrField<std::string> names;
  AppendJointNames(skeleton, wire_to_joint, &names);
  EXPECT_THAT(names, ElementsAre("Spine", "Head", "Hips"));
  absl::StatusOr<std::vector<int>> back = MapJoints(names, skeleton, "f");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, wire_to_joint);
}

}  // namespace
}  // namespace gestyle::wire
