#include "wire.h"

#include <string>

#include "gestyle/motion/bvh.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::client {
namespace {

using ::testing::HasSubstr;

motion::Motion Bundled(const std::string& name) {
  absl::StatusOr<motion::Motion> m =
      motion::ReadBvhFile(testing::BundledClip(name).string());
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? *std::move(m) : motion::Motion();
}

TEST(SkeletonHeaderTest, ParsesToTheSameSkeletonWithNoFrames) {
  const std::string path = testing::BundledClip("bye_normal_001").string();
  absl::StatusOr<std::string> text = ReadFileText(path, 1 << 24);
  ASSERT_TRUE(text.ok()) << text.status();
  absl::StatusOr<std::string> header = SkeletonHeader(*text, path);
  ASSERT_TRUE(header.ok()) << header.status();
  EXPECT_LT(header->size(), text->size() / 10);

  absl::StatusOr<motion::Motion> skeleton = motion::ParseBvh(*header, "header");
  ASSERT_TRUE(skeleton.ok()) << skeleton.status();
  const motion::Motion clip = Bundled("bye_normal_001");
  EXPECT_EQ(skeleton->num_frames, 0);
  EXPECT_TRUE(skeleton->skeleton.SameStructure(clip.skeleton));
  EXPECT_DOUBLE_EQ(skeleton->fps, clip.fps);
}

TEST(SkeletonHeaderTest, AcceptsCrlfAndSplitLabels) {
  const std::string text =
      "HIERARCHY\r\nROOT Hips\r\n{\r\n  OFFSET 0 0 0\r\n  CHANNELS 6 Xposition "
      "Yposition Zposition Zrotation Xrotation Yrotation\r\n  End Site\r\n  "
      "{\r\n    OFFSET 0 1 0\r\n  }\r\n}\r\nMotion\r\nFrames:\t1\r\nFrame\t"
      "Time: 0.04\r\n0 0 0 0 0 0\r\n";
  absl::StatusOr<std::string> header = SkeletonHeader(text, "t");
  ASSERT_TRUE(header.ok()) << header.status();
  absl::StatusOr<motion::Motion> m = motion::ParseBvh(*header, "header");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_frames, 0);
  EXPECT_NEAR(m->fps, 25, 1e-9);
}

TEST(SkeletonHeaderTest, RefusesTextWithoutMotionOrFrameTime) {
  const absl::StatusOr<std::string> none =
      SkeletonHeader("HIERARCHY\n", "a.bvh");
  EXPECT_EQ(none.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(none.status().message(), HasSubstr("a.bvh: no MOTION"));
  const absl::StatusOr<std::string> no_time =
      SkeletonHeader("HIERARCHY\nMOTION\nFrames: 0\n", "b.bvh");
  EXPECT_THAT(no_time.status().message(), HasSubstr("b.bvh: no Frame Time"));
}

TEST(ReadFileTextTest, RefusesMissingAndOversizedFiles) {
  EXPECT_EQ(ReadFileText("/nonexistent/x.bvh", 100).status().code(),
            absl::StatusCode::kNotFound);
  const std::string path = testing::BundledClip("bye_normal_001").string();
  const absl::StatusOr<std::string> big = ReadFileText(path, 100);
  EXPECT_EQ(big.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(big.status().message(), HasSubstr(path));
}

TEST(ToWireTest, PacksRotationsAndHipsTranslationPerFrame) {
  const motion::Motion clip = Bundled("bye_normal_001");
  absl::StatusOr<WireClip> wire = ToWire(clip);
  ASSERT_TRUE(wire.ok()) << wire.status();
  const int joints = clip.num_joints();
  ASSERT_EQ(wire->rotations.size(), size_t{4} * joints * clip.num_frames);
  ASSERT_EQ(wire->hips_translations.size(), size_t{3} * clip.num_frames);
  const int hips = *clip.skeleton.Find("Hips");
  const int f = clip.num_frames / 2;
  const Eigen::Quaterniond& q = clip.rotation(f, 5);
  const float* r = &wire->rotations[(f * joints + 5) * 4];
  // Same rotation (either sign of the quaternion).
  EXPECT_NEAR(
      std::abs(q.w() * r[0] + q.x() * r[1] + q.y() * r[2] + q.z() * r[3]), 1.0,
      1e-6);
  EXPECT_NEAR(wire->hips_translations[f * 3 + 1], clip.translation(f, hips).y(),
              1e-4);
}

TEST(ToWireTest, RefusesClipsWithoutHipsOrFrames) {
  motion::Motion clip = Bundled("bye_normal_001");
  motion::Motion empty = clip;
  empty.Resize(0);
  EXPECT_THAT(ToWire(empty).status().message(), HasSubstr("no frames"));
  std::vector<motion::Joint> joints = clip.skeleton.joints();
  for (motion::Joint& j : joints) {
    if (j.name == "Hips") j.name = "Pelvis";
  }
  clip.skeleton = motion::Skeleton(joints);
  EXPECT_THAT(ToWire(clip).status().message(), HasSubstr("Hips"));
}

// A stream in xyzw whose Hips is another joint than one named Hips: what
// ToWire packs, Assemble puts back.
TEST(ToWireTest, XyzwAndAnotherHipsJointRoundTripThroughAssemble) {
  motion::Motion clip = Bundled("bye_normal_001");
  std::vector<motion::Joint> joints = clip.skeleton.joints();
  for (motion::Joint& j : joints) {
    if (j.name == "Hips") j.name = "mixamorig:Hips";
  }
  clip.skeleton = motion::Skeleton(joints);
  const int hips = *clip.skeleton.Find("mixamorig:Hips");
  const WireLayout layout = {.hips = hips,
                             .quaternion_order = v1::QUATERNION_ORDER_XYZW};
  absl::StatusOr<WireClip> wire = ToWire(clip, layout);
  ASSERT_TRUE(wire.ok()) << wire.status();
  const int n = clip.num_joints();
  const int f = clip.num_frames / 2;
  const Eigen::Quaterniond q = clip.rotation(f, 5).normalized();
  const float* r = &wire->rotations[(f * n + 5) * 4];
  EXPECT_FLOAT_EQ(r[0], static_cast<float>(q.x()));
  EXPECT_FLOAT_EQ(r[3], static_cast<float>(q.w()));
  EXPECT_FLOAT_EQ(wire->hips_translations[f * 3 + 1],
                  static_cast<float>(clip.translation(f, hips).y()));

  // The output, sent back as it was packed.
  v1::PoseBlock block;
  AppendFrames(*wire, 0, clip.num_frames, &block);
  OutputCollector c(n, clip.num_frames);
  ASSERT_TRUE(c.Add(block).ok());
  std::vector<int> identity(n);
  for (int j = 0; j < n; ++j) identity[j] = j;
  absl::StatusOr<motion::Motion> out = c.Assemble(clip, identity, layout);
  ASSERT_TRUE(out.ok()) << out.status();
  for (int g = 0; g < clip.num_frames; g += 11) {
    for (int j = 0; j < n; ++j) {
      ASSERT_LT(out->rotation(g, j).angularDistance(clip.rotation(g, j)), 1e-6)
          << g << " " << j;
    }
    ASSERT_TRUE(
        out->translation(g, hips).isApprox(clip.translation(g, hips), 1e-6));
  }
  // Read as wxyz, the same floats are other rotations.
  absl::StatusOr<motion::Motion> misread =
      c.Assemble(clip, identity, {.hips = hips});
  ASSERT_TRUE(misread.ok()) << misread.status();
  EXPECT_GT(misread->rotation(f, 5).angularDistance(clip.rotation(f, 5)), 1e-3);

  EXPECT_THAT(ToWire(clip, {.hips = n}).status().message(),
              HasSubstr("no joint"));
}

TEST(AppendFramesTest, LoopsTheClip) {
  const motion::Motion clip = Bundled("bye_normal_001");
  absl::StatusOr<WireClip> wire = ToWire(clip);
  ASSERT_TRUE(wire.ok());
  v1::PoseBlock block;
  const int64_t first = wire->num_frames - 1;  // last clip frame, then frame 0
  AppendFrames(*wire, first, 2, &block);
  EXPECT_EQ(block.frame_count(), 2u);
  const size_t per = static_cast<size_t>(wire->num_joints) * 4;
  ASSERT_EQ(static_cast<size_t>(block.rotations_size()), 2 * per);
  for (size_t i = 0; i < per; ++i) {
    ASSERT_EQ(block.rotations(i), wire->rotations[first * per + i]);
    ASSERT_EQ(block.rotations(per + i), wire->rotations[i]);
  }
  EXPECT_EQ(block.hips_translations(3), wire->hips_translations[0]);
}

v1::PoseBlock Block(uint64_t first, int count, int joints, float fill) {
  v1::PoseBlock b;
  b.set_first_frame(first);
  b.set_frame_count(count);
  for (int i = 0; i < count * joints; ++i) {
    for (float v : {fill, 0.0f, 0.0f, 0.0f}) b.add_rotations(v);
  }
  for (int i = 0; i < count * 3; ++i) b.add_hips_translations(fill);
  return b;
}

TEST(OutputCollectorTest, RefusesGapsOverlapsOverrunsAndBadSizes) {
  OutputCollector c(2, 10);
  ASSERT_TRUE(c.Add(Block(0, 4, 2, 1)).ok());
  EXPECT_THAT(c.Add(Block(5, 1, 2, 1)).message(), HasSubstr("expected 4"));
  EXPECT_THAT(c.Add(Block(3, 1, 2, 1)).message(), HasSubstr("expected 4"));
  EXPECT_THAT(c.Add(Block(4, 7, 2, 1)).message(), HasSubstr("goes past"));
  v1::PoseBlock bad = Block(4, 2, 2, 1);
  bad.add_rotations(0);
  EXPECT_THAT(c.Add(bad).message(), HasSubstr("floats"));
  EXPECT_EQ(c.frames(), 4);
  ASSERT_TRUE(c.Add(Block(4, 6, 2, 1)).ok());
  EXPECT_EQ(c.frames(), 10);
}

TEST(OutputCollectorTest, AssemblesRotationsAndHipsOverTheContent) {
  const motion::Motion content = Bundled("bye_normal_001");
  const int joints = content.num_joints();
  const int hips = *content.skeleton.Find("Hips");
  std::vector<int> identity(joints);
  for (int j = 0; j < joints; ++j) identity[j] = j;

  OutputCollector short_output(joints, content.num_frames);
  ASSERT_TRUE(short_output.Add(Block(0, 3, joints, 1)).ok());
  EXPECT_THAT(short_output.Assemble(content, identity).status().message(),
              HasSubstr("returned 3 frames"));

  OutputCollector c(joints, content.num_frames);
  ASSERT_TRUE(c.Add(Block(0, content.num_frames, joints, 2)).ok());
  absl::StatusOr<motion::Motion> out = c.Assemble(content, identity);
  ASSERT_TRUE(out.ok()) << out.status();
  for (int f = 0; f < content.num_frames; f += 17) {
    for (int j = 0; j < joints; ++j) {
      // (2, 0, 0, 0) normalised is the identity.
      ASSERT_NEAR(out->rotation(f, j).w(), 1.0, 1e-12);
      const Eigen::Vector3d expected =
          j == hips ? Eigen::Vector3d(2, 2, 2) : content.translation(f, j);
      ASSERT_TRUE(out->translation(f, j).isApprox(expected)) << j;
    }
  }

  OutputCollector zero(joints, content.num_frames);
  ASSERT_TRUE(zero.Add(Block(0, content.num_frames, joints, 0)).ok());
  EXPECT_THAT(zero.Assemble(content, identity).status().message(),
              HasSubstr("not a finite non-zero quaternion"));
}

}  // namespace
}  // namespace gestyle::client
