#include "gestyle/motion/bvh.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::motion {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

constexpr double kDeg = std::numbers::pi / 180.0;

std::string ReadText(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// The MOTION section of a BVH text, read with nothing but strtod, so the
// checks below compare against the file's own numbers and not against what
// the parser under test made of them.
struct RawMotion {
  int frames = -1;
  double frame_time = 0;
  std::vector<std::vector<double>> rows;
};

RawMotion ReadRawMotion(const std::string& text) {
  RawMotion raw;
  std::istringstream in(text);
  std::string line;
  bool in_motion = false;
  bool have_time = false;
  while (std::getline(in, line)) {
    std::istringstream words(line);
    std::string first;
    if (!(words >> first)) continue;
    if (!in_motion) {
      in_motion = first == "MOTION";
      continue;
    }
    if (first == "Frames:") {
      words >> raw.frames;
      continue;
    }
    if (first == "Frame") {
      std::string time;
      words >> time >> raw.frame_time;
      have_time = true;
      continue;
    }
    if (!have_time) continue;
    std::vector<double> row;
    for (absl::string_view w :
         absl::StrSplit(line, absl::ByAnyChar(" \t\r"), absl::SkipEmpty())) {
      row.push_back(std::strtod(std::string(w).c_str(), nullptr));
    }
    raw.rows.push_back(std::move(row));
  }
  return raw;
}

// Largest absolute difference between corresponding channel values; infinity
// when the shapes differ.
double MaxChannelDifference(const RawMotion& a, const RawMotion& b) {
  if (a.rows.size() != b.rows.size()) {
    return std::numeric_limits<double>::infinity();
  }
  double worst = 0;
  for (size_t f = 0; f < a.rows.size(); ++f) {
    if (a.rows[f].size() != b.rows[f].size()) {
      return std::numeric_limits<double>::infinity();
    }
    for (size_t c = 0; c < a.rows[f].size(); ++c) {
      worst = std::max(worst, std::abs(a.rows[f][c] - b.rows[f][c]));
    }
  }
  return worst;
}

// Parses `text`, writes it back, checks the structure survives and returns
// the largest difference between written and original channel values.
double RoundTripError(const std::string& text, const std::string& source) {
  SCOPED_TRACE(source);
  const absl::StatusOr<Motion> motion = ParseBvh(text, source);
  if (!motion.ok()) {
    ADD_FAILURE() << motion.status();
    return std::numeric_limits<double>::infinity();
  }
  EXPECT_TRUE(CheckWritable(*motion).ok()) << CheckWritable(*motion);
  const std::string written = WriteBvh(*motion);
  const RawMotion original = ReadRawMotion(text);
  const RawMotion rewritten = ReadRawMotion(written);
  EXPECT_EQ(rewritten.frames, original.frames);
  EXPECT_EQ(static_cast<int>(original.rows.size()), original.frames);
  // A printed frame time (0.0333333) is read as the integer rate it stands
  // for and written back at full precision: equal to ~1e-5 relative.
  EXPECT_NEAR(rewritten.frame_time, original.frame_time,
              1e-5 * original.frame_time);

  const absl::StatusOr<Motion> again = ParseBvh(written, source + "#written");
  if (!again.ok()) {
    ADD_FAILURE() << again.status();
    return std::numeric_limits<double>::infinity();
  }
  EXPECT_TRUE(again->skeleton.SameStructure(motion->skeleton, 1e-9));
  for (int j = 0; j < motion->num_joints(); ++j) {
    const Joint& a = motion->skeleton.joint(j);
    const Joint& b = again->skeleton.joint(j);
    EXPECT_EQ(a.channels.count(), b.channels.count()) << a.name;
    EXPECT_EQ(a.channels.rotation_order, b.channels.rotation_order) << a.name;
    EXPECT_EQ(a.end_site.has_value(), b.end_site.has_value()) << a.name;
    if (a.end_site && b.end_site) {
      EXPECT_LT((*a.end_site - *b.end_site).cwiseAbs().maxCoeff(), 1e-9);
    }
  }
  EXPECT_EQ(again->num_frames, motion->num_frames);
  return MaxChannelDifference(original, rewritten);
}

TEST(BvhRoundTripTest, BundledClipsReproduceEveryChannel) {
  const std::vector<std::filesystem::path> clips = testing::BundledClips();
  EXPECT_EQ(clips.size(), 5u);
  for (const auto& path : clips) {
    const double error = RoundTripError(ReadText(path), path.string());
    EXPECT_LT(error, 1e-4) << path;
  }
}

TEST(BvhRoundTripTest, FullDataReproducesEveryChannel) {
  GESTYLE_REQUIRE_FULL_DATA();
  const std::vector<std::filesystem::path> clips = testing::FullDataClips();
  ASSERT_EQ(clips.size(), 174u);
  double worst = 0;
  std::string worst_clip;
  for (const auto& path : clips) {
    const double error = RoundTripError(ReadText(path), path.string());
    EXPECT_LT(error, 1e-4) << path;
    if (error > worst) {
      worst = error;
      worst_clip = path.filename().string();
    }
  }
  const std::string summary = absl::StrFormat("%.3g", worst);
  RecordProperty("max_channel_error", summary);
  RecordProperty("worst_clip", worst_clip);
  std::cout << "max channel error over " << clips.size()
            << " clips: " << summary << " (" << worst_clip << ")\n";
}

TEST(BvhRoundTripTest, ContinuousRangeKeepsRotationsAndRemovesWraps) {
  const std::filesystem::path path = testing::BundledClip("guide_normal_001");
  const absl::StatusOr<Motion> motion = ParseBvh(ReadText(path), path.string());
  ASSERT_TRUE(motion.ok()) << motion.status();
  const std::string written =
      WriteBvh(*motion, {.euler_range = BvhEulerRange::kContinuous});
  const absl::StatusOr<Motion> again = ParseBvh(written, "continuous");
  ASSERT_TRUE(again.ok()) << again.status();
  ASSERT_EQ(again->num_frames, motion->num_frames);
  double worst_angle = 0;
  for (int f = 0; f < motion->num_frames; ++f) {
    for (int j = 0; j < motion->num_joints(); ++j) {
      worst_angle = std::max(
          worst_angle,
          motion->rotation(f, j).angularDistance(again->rotation(f, j)));
    }
  }
  EXPECT_LT(worst_angle, 1e-9);

  // The file wraps angles at +-180; the continuous curves must not.
  const auto max_step = [](const RawMotion& raw) {
    double step = 0;
    for (size_t f = 1; f < raw.rows.size(); ++f) {
      for (size_t c = 0; c < raw.rows[f].size(); ++c) {
        if (c % 6 < 3) continue;  // positions
        step = std::max(step, std::abs(raw.rows[f][c] - raw.rows[f - 1][c]));
      }
    }
    return step;
  };
  EXPECT_GT(max_step(ReadRawMotion(ReadText(path))), 300.0);
  EXPECT_LT(max_step(ReadRawMotion(written)), 45.0);
}

// --- Synthetic input ---------------------------------------------------------

// CRLF line ends, tabs, scientific notation, a leading '+', 3-channel joints
// in XYZ and YXZ order, a 6-channel joint with rotations first and permuted
// positions, and an End Site.
constexpr char kSynthetic[] =
    "HIERARCHY\r\n"
    "ROOT\tPelvis\r\n"
    "{\r\n"
    "\tOFFSET\t1.5e+00 -2E-1 0\r\n"
    "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
    "Yrotation\r\n"
    "\tJOINT\tArm\r\n"
    "\t{\r\n"
    "\t\tOFFSET 10 0 0\r\n"
    "\t\tCHANNELS 3 Xrotation Yrotation Zrotation\r\n"
    "\t\tJOINT Hand\r\n"
    "\t\t{\r\n"
    "\t\t\tOFFSET 5 0 0\r\n"
    "\t\t\tCHANNELS 3 Yrotation Xrotation Zrotation\r\n"
    "\t\t\tEnd Site\r\n"
    "\t\t\t{\r\n"
    "\t\t\t\tOFFSET 2.5e0 0 0\r\n"
    "\t\t\t}\r\n"
    "\t\t}\r\n"
    "\t}\r\n"
    "\tJOINT Tail\r\n"
    "\t{\r\n"
    "\t\tOFFSET 0 -1 -3\r\n"
    "\t\tCHANNELS 6 Zrotation Xrotation Yrotation Yposition Xposition "
    "Zposition\r\n"
    "\t}\r\n"
    "}\r\n"
    "MOTION\r\n"
    "Frames:\t2\r\n"
    "Frame Time:\t4.0e-2\r\n"
    "1.5e1\t9.25E+01 -3 30 -45 60\t10 20 30 -15 25 5e-1 1 2 3 0.5 -0.25 +7\r\n"
    "-1 2 3.5 -170 80 175 -100 -60 45 170 -85 -1.25e2 0 0 0 0 0 0\r\n";

// The BVH convention, built from Eigen's own axis rotations: channels listed
// a0 a1 a2 give R = R_a0(v0) R_a1(v1) R_a2(v2).
Eigen::Quaterniond Expected(const std::array<Axis, 3>& order,
                            const std::array<double, 3>& degrees) {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  for (int k = 0; k < 3; ++k) {
    q = q *
        Eigen::AngleAxisd(degrees[k] * kDeg,
                          Eigen::Vector3d::Unit(static_cast<int>(order[k])));
  }
  return q;
}

constexpr std::array<Axis, 3> kZXY = {Axis::kZ, Axis::kX, Axis::kY};
constexpr std::array<Axis, 3> kXYZ = {Axis::kX, Axis::kY, Axis::kZ};
constexpr std::array<Axis, 3> kYXZ = {Axis::kY, Axis::kX, Axis::kZ};

TEST(BvhParseTest, SyntheticSkeleton) {
  const absl::StatusOr<Motion> m = ParseBvh(kSynthetic, "synthetic.bvh");
  ASSERT_TRUE(m.ok()) << m.status();
  const Skeleton& s = m->skeleton;
  ASSERT_EQ(s.num_joints(), 4);
  EXPECT_EQ(s.joint(0).name, "Pelvis");
  EXPECT_EQ(s.joint(1).name, "Arm");
  EXPECT_EQ(s.joint(2).name, "Hand");
  EXPECT_EQ(s.joint(3).name, "Tail");
  EXPECT_EQ(s.parent(0), -1);
  EXPECT_EQ(s.parent(1), 0);
  EXPECT_EQ(s.parent(2), 1);
  EXPECT_EQ(s.parent(3), 0);
  EXPECT_EQ(s.joint(0).offset, Eigen::Vector3d(1.5, -0.2, 0));
  EXPECT_EQ(s.joint(3).offset, Eigen::Vector3d(0, -1, -3));
  EXPECT_FALSE(s.joint(1).end_site.has_value());
  ASSERT_TRUE(s.joint(2).end_site.has_value());
  EXPECT_EQ(*s.joint(2).end_site, Eigen::Vector3d(2.5, 0, 0));

  EXPECT_TRUE(s.joint(0).channels.has_position);
  EXPECT_TRUE(s.joint(0).channels.position_first);
  EXPECT_EQ(s.joint(0).channels.rotation_order, kZXY);
  EXPECT_FALSE(s.joint(1).channels.has_position);
  EXPECT_EQ(s.joint(1).channels.rotation_order, kXYZ);
  EXPECT_EQ(s.joint(2).channels.rotation_order, kYXZ);
  EXPECT_TRUE(s.joint(3).channels.has_position);
  EXPECT_FALSE(s.joint(3).channels.position_first);
  EXPECT_EQ(s.joint(3).channels.position_order,
            (std::array<Axis, 3>{Axis::kY, Axis::kX, Axis::kZ}));
  EXPECT_EQ(s.num_channels(), 18);
  EXPECT_EQ(s.channel_offset(3), 12);
}

TEST(BvhParseTest, SyntheticValues) {
  const absl::StatusOr<Motion> m = ParseBvh(kSynthetic, "synthetic.bvh");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_frames, 2);
  EXPECT_DOUBLE_EQ(m->fps, 25.0);
  ASSERT_EQ(m->rotations.size(), 8u);
  ASSERT_EQ(m->translations.size(), 8u);

  EXPECT_EQ(m->translation(0, 0), Eigen::Vector3d(15, 92.5, -3));
  EXPECT_EQ(m->translation(0, 1), Eigen::Vector3d(10, 0, 0));  // its offset
  EXPECT_EQ(m->translation(0, 2), Eigen::Vector3d(5, 0, 0));
  EXPECT_EQ(m->translation(0, 3), Eigen::Vector3d(-0.25, 0.5, 7));
  EXPECT_EQ(m->translation(1, 0), Eigen::Vector3d(-1, 2, 3.5));
  EXPECT_EQ(m->translation(1, 3), Eigen::Vector3d(0, 0, 0));

  const struct {
    int frame, joint;
    std::array<Axis, 3> order;
    std::array<double, 3> degrees;
  } kRotations[] = {
      {0, 0, kZXY, {30, -45, 60}},    {0, 1, kXYZ, {10, 20, 30}},
      {0, 2, kYXZ, {-15, 25, 0.5}},   {0, 3, kZXY, {1, 2, 3}},
      {1, 0, kZXY, {-170, 80, 175}},  {1, 1, kXYZ, {-100, -60, 45}},
      {1, 2, kYXZ, {170, -85, -125}}, {1, 3, kZXY, {0, 0, 0}},
  };
  for (const auto& r : kRotations) {
    EXPECT_LT(m->rotation(r.frame, r.joint)
                  .angularDistance(Expected(r.order, r.degrees)),
              1e-12)
        << "frame " << r.frame << " joint " << r.joint;
  }
}

TEST(BvhParseTest, SyntheticRoundTripKeepsChannelLayoutAndValues) {
  const double error = RoundTripError(kSynthetic, "synthetic.bvh");
  EXPECT_LT(error, 1e-6);
}

TEST(BvhParseTest, CaseInsensitiveKeywordsAndColonVariants) {
  const std::string text =
      "hierarchy\nroot A\n{\noffset 0 0 0\nchannels 3 ZROTATION xrotation "
      "Yrotation\nend site\n{\nOFFSET 0 1 0\n}\n}\nmotion\nFRAMES:1\n"
      "frame time : 0.5\n0 0 90\n";
  const absl::StatusOr<Motion> m = ParseBvh(text, "lower.bvh");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_frames, 1);
  EXPECT_DOUBLE_EQ(m->fps, 2.0);
  EXPECT_LT(m->rotation(0, 0).angularDistance(Expected(kZXY, {0, 0, 90})),
            1e-12);
}

TEST(BvhParseTest, ZeroFramesAndByteOrderMarkAccepted) {
  const std::string text =
      "\xEF\xBB\xBFHIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation "
      "Xrotation Yrotation\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n";
  const absl::StatusOr<Motion> m = ParseBvh(text, "empty.bvh");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_frames, 0);
  EXPECT_TRUE(m->rotations.empty());
  const absl::StatusOr<Motion> again = ParseBvh(WriteBvh(*m), "rewritten");
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->num_frames, 0);
}

TEST(BvhParseTest, RoundedFrameTimeMeansTheIntegerRate) {
  struct Case {
    const char* frame_time;
    double fps;
  };
  const Case cases[] = {{"0.0333333", 30.0},
                        {"0.0166667", 60.0},
                        {"0.04", 25.0},
                        {"0.0123", 1.0 / 0.0123},  // no integer rate near
                        {"0.033", 1.0 / 0.033}};
  for (const Case& c : cases) {
    const std::string text = absl::StrCat(
        "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation "
        "Xrotation Yrotation\n}\nMOTION\nFrames: 0\nFrame Time: ",
        c.frame_time, "\n");
    const absl::StatusOr<Motion> m = ParseBvh(text, "rate.bvh");
    ASSERT_TRUE(m.ok()) << m.status();
    EXPECT_DOUBLE_EQ(m->fps, c.fps) << c.frame_time;
  }
}

TEST(BvhParseTest, BlankLinesBetweenFramesAreSkipped) {
  const std::string text =
      "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation "
      "Yrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n\n1 2 3\n  \t\n4 5 6\n"
      "\n\n";
  const absl::StatusOr<Motion> m = ParseBvh(text, "blank.bvh");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_LT(m->rotation(1, 0).angularDistance(Expected(kZXY, {4, 5, 6})),
            1e-12);
}

// --- Bad input
// -----------------------------------------------------------------

// Lines: 1 HIERARCHY ... 15 '}', 16 MOTION, 17 Frames, 18 Frame Time,
// 19-20 frames of 9 channels.
std::vector<std::string> BaseLines() {
  return {"HIERARCHY",
          "ROOT Hips",
          "{",
          "  OFFSET 0 0 0",
          "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
          "Yrotation",
          "  JOINT Chest",
          "  {",
          "    OFFSET 0 10 0",
          "    CHANNELS 3 Zrotation Xrotation Yrotation",
          "    End Site",
          "    {",
          "      OFFSET 0 5 0",
          "    }",
          "  }",
          "}",
          "MOTION",
          "Frames: 2",
          "Frame Time: 0.0333333",
          "0 90 0 10 20 30 1 2 3",
          "1 91 0 11 21 31 4 5 6"};
}

std::string Join(const std::vector<std::string>& lines) {
  std::string out;
  for (const std::string& l : lines) absl::StrAppend(&out, l, "\n");
  return out;
}

// The base text with 1-based line `n` replaced by `replacement`.
std::string WithLine(int n, const std::string& replacement) {
  std::vector<std::string> lines = BaseLines();
  lines[n - 1] = replacement;
  return Join(lines);
}
// The base text with `line` inserted after 1-based line `n`.
std::string WithInserted(int n, const std::string& line) {
  std::vector<std::string> lines = BaseLines();
  lines.insert(lines.begin() + n, line);
  return Join(lines);
}
// The first `n` lines of the base text.
std::string FirstLines(int n) {
  std::vector<std::string> lines = BaseLines();
  lines.resize(n);
  return Join(lines);
}

struct BadCase {
  std::string name;
  std::string text;
  int line;
  std::string message_part;
  BvhLimits limits = {};
};

class BvhBadInputTest : public ::testing::TestWithParam<BadCase> {};

TEST_P(BvhBadInputTest, RefusedWithSourceAndLine) {
  const BadCase& c = GetParam();
  const absl::StatusOr<Motion> m = ParseBvh(c.text, "bad.bvh", c.limits);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(m.status().message()),
              StartsWith(absl::StrCat("bad.bvh:", c.line, ": ")));
  EXPECT_THAT(std::string(m.status().message()), HasSubstr(c.message_part));
}

BvhLimits MaxJoints(int n) {
  BvhLimits l;
  l.max_joints = n;
  return l;
}
BvhLimits MaxFrames(int n) {
  BvhLimits l;
  l.max_frames = n;
  return l;
}

std::vector<BadCase> BadCases() {
  const std::string frame_line = "0 90 0 10 20 30 1 2 3";
  std::vector<std::string> blank_tail = BaseLines();
  blank_tail.pop_back();
  blank_tail.back() =
      "0.00000 90.00000 0.00000 10.00000 20.00000 30.00000 1.0000 2.0000 3.0";
  blank_tail.push_back("");
  blank_tail.push_back("");
  std::vector<std::string> no_motion = BaseLines();
  no_motion.resize(15);
  std::vector<std::string> missing_close = BaseLines();
  missing_close.erase(missing_close.begin() + 13);  // line 14, Chest's '}'
  return {
      {"Empty", "", 1, "empty input"},
      {"NotHierarchy", WithLine(1, "HIERARCHIE"), 1, "expected HIERARCHY"},
      {"NoRoot", WithLine(2, "JOINT Hips"), 2, "expected ROOT"},
      {"UnknownKeyword", WithLine(8, "    OFSET 0 10 0"), 8,
       "unknown keyword 'OFSET'"},
      {"NonNumericOffset", WithLine(8, "    OFFSET 0 ten 0"), 8,
       "expected a number, found 'ten'"},
      {"InfiniteOffset", WithLine(4, "  OFFSET inf 0 0"), 4, "not a finite"},
      {"HugeOffset", WithLine(4, "  OFFSET 1e999 0 0"), 4, "out of the range"},
      {"MissingOffset", WithLine(8, ""), 10, "needs OFFSET and CHANNELS"},
      {"DuplicateOffset", WithInserted(8, "    OFFSET 0 1 0"), 9,
       "second OFFSET"},
      {"ChannelCountFour",
       WithLine(9, "    CHANNELS 4 Zrotation Xrotation Yrotation Xposition"), 9,
       "CHANNELS count must be 3 or 6, found '4'"},
      {"ChannelCountZero", WithLine(9, "    CHANNELS 0"), 9,
       "CHANNELS count must be 3 or 6"},
      {"UnknownChannel", WithLine(9, "    CHANNELS 3 Zrotation Wrotation Y"), 9,
       "unknown channel 'Wrotation'"},
      {"RepeatedChannel",
       WithLine(9, "    CHANNELS 3 Zrotation Zrotation Yrotation"), 9,
       "repeated"},
      {"ThreePositionChannels",
       WithLine(9, "    CHANNELS 3 Xposition Yposition Zposition"), 9,
       "rotation channels"},
      {"InterleavedChannels",
       WithLine(5,
                "  CHANNELS 6 Xposition Zrotation Yposition Zposition "
                "Xrotation Yrotation"),
       5, "consecutive"},
      {"DuplicateJointName", WithLine(6, "  JOINT Hips"), 6,
       "duplicate joint name 'Hips'"},
      {"TooManyJoints", Join(BaseLines()), 6, "more than 1 joints",
       MaxJoints(1)},
      {"MissingOpenBrace", WithLine(7, ""), 8, "expected '{'"},
      {"ChannelsInEndSite",
       WithLine(12, "      CHANNELS 3 Zrotation Xrotation Yrotation"), 12,
       "End Site holds only OFFSET"},
      {"TruncatedInHierarchy", FirstLines(9), 9,
       "file ends inside joint 'Chest'"},
      {"UnbalancedMissingClose", Join(missing_close), 15,
       "MOTION inside joint 'Hips'"},
      {"UnbalancedExtraClose", WithInserted(15, "}"), 16, "unbalanced '}'"},
      {"SecondRoot", WithInserted(15, "ROOT Other"), 16, "second ROOT"},
      {"MissingMotion", Join(no_motion), 15, "missing MOTION"},
      {"NotMotion", WithLine(16, "MOTIONS"), 16, "expected MOTION"},
      {"MissingFramesLabel", WithLine(17, "Frame: 2"), 17,
       "expected 'Frames:'"},
      {"NonNumericFrameCount", WithLine(17, "Frames: two"), 17,
       "non-negative integer"},
      {"NegativeFrameCount", WithLine(17, "Frames: -2"), 17,
       "non-negative integer"},
      {"AbsurdFrameCount", WithLine(17, "Frames: 99999999999999999999"), 17,
       "exceeds the limit"},
      {"FramesOverLimit", Join(BaseLines()), 17, "exceeds the limit of 1",
       MaxFrames(1)},
      {"FramesNotBackedByLines", WithLine(17, "Frames: 1000"), 17,
       "only 2 lines follow"},
      {"FramesNotBackedByBytes",
       Join({"HIERARCHY", "ROOT A", "{", "OFFSET 0 0 0",
             "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
             "Yrotation",
             "}", "MOTION", "Frames: 3", "Frame Time: 0.1", "0", "0", "0"}),
       8, "needs at least"},
      {"MissingFrameTime", WithLine(18, "Frame Tme: 0.03"), 18,
       "expected 'Frame Time:'"},
      {"NonNumericFrameTime", WithLine(18, "Frame Time: fast"), 18,
       "expected a number"},
      {"ZeroFrameTime", WithLine(18, "Frame Time: 0"), 18, "must be positive"},
      {"NegativeFrameTime", WithLine(18, "Frame Time: -0.033"), 18,
       "must be positive"},
      {"NanFrameTime", WithLine(18, "Frame Time: nan"), 18, "not a finite"},
      {"TinyFrameTime", WithLine(18, "Frame Time: 1e-300"), 18, "outside"},
      {"TextAfterFrameTime", WithLine(18, "Frame Time: 0.03 fast"), 18,
       "after Frame Time"},
      {"TooFewValues", WithLine(20, "1 91 0 11 21 31 4 5"), 20,
       "frame 1 has 8 values, expected 9"},
      {"TooManyValues", WithLine(20, "1 91 0 11 21 31 4 5 6 7"), 20,
       "frame 1 has 10 values, expected 9"},
      {"NonNumericValue", WithLine(19, "0 90 0 10 abc 30 1 2 3"), 19,
       "frame 0, channel 4: expected a number, found 'abc'"},
      {"TrailingGarbageInValue", WithLine(19, "0 90 0 10 20x 30 1 2 3"), 19,
       "found '20x'"},
      {"NanValue", WithLine(20, "1 91 nan 11 21 31 4 5 6"), 20, "not a finite"},
      {"InfValue", WithLine(19, "0 90 0 10 20 -inf 1 2 3"), 19, "not a finite"},
      {"TruncatedFrames", Join(blank_tail), 19,
       "file ends after 1 of 2 frames"},
      {"DataAfterLastFrame", WithInserted(20, frame_line), 21,
       "after the last of 2 frames"},
  };
}

INSTANTIATE_TEST_SUITE_P(Cases, BvhBadInputTest,
                         ::testing::ValuesIn(BadCases()),
                         [](const ::testing::TestParamInfo<BadCase>& info) {
                           return info.param.name;
                         });

TEST(BvhBadInputBaseTest, BaseTextIsValid) {
  // Guards the table: each case above must fail for its own reason only.
  const absl::StatusOr<Motion> m = ParseBvh(Join(BaseLines()), "base.bvh");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_frames, 2);
  EXPECT_EQ(m->num_joints(), 2);
}

TEST(BvhLimitsTest, DeepNestingNeedsNoRecursionAndHonoursTheJointLimit) {
  // A long chain of joints must neither overflow the stack nor pass the limit.
  std::string text =
      "HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\nCHANNELS 3 "
      "Zrotation Xrotation Yrotation\n";
  constexpr int kDepth = 5000;
  for (int i = 1; i < kDepth; ++i) {
    absl::StrAppend(&text, "JOINT J", i,
                    " {\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation "
                    "Yrotation\n");
  }
  const absl::StatusOr<Motion> m = ParseBvh(text, "deep.bvh");
  ASSERT_FALSE(m.ok());
  EXPECT_THAT(std::string(m.status().message()),
              HasSubstr("more than 1024 joints"));

  BvhLimits limits;
  limits.max_joints = kDepth;
  for (int i = 0; i < kDepth; ++i) text += "}\n";
  text += "MOTION\nFrames: 0\nFrame Time: 0.1\n";
  const absl::StatusOr<Motion> deep = ParseBvh(text, "deep.bvh", limits);
  ASSERT_TRUE(deep.ok()) << deep.status();
  EXPECT_EQ(deep->num_joints(), kDepth);
  EXPECT_EQ(deep->skeleton.parent(kDepth - 1), kDepth - 2);
}

// --- Writing
// -------------------------------------------------------------------

// One 6-channel ZXY joint holding the given Euler angles (degrees) per frame.
Motion SingleJoint(const std::vector<std::array<double, 3>>& degrees) {
  Joint j;
  j.name = "Root";
  j.channels.has_position = true;
  Motion m;
  m.skeleton = Skeleton({j});
  m.fps = 30;
  m.Resize(static_cast<int>(degrees.size()));
  for (int f = 0; f < m.num_frames; ++f) {
    m.rotation(f, 0) = Expected(kZXY, degrees[f]);
  }
  return m;
}

// The rotation channels (degrees) of the written text, per frame.
std::vector<std::array<double, 3>> WrittenAngles(const std::string& text) {
  std::vector<std::array<double, 3>> out;
  for (const auto& row : ReadRawMotion(text).rows) {
    out.push_back({row[3], row[4], row[5]});
  }
  return out;
}

TEST(BvhWriteTest, PrincipalRangeWrapsASpinAndContinuousFollowsIt) {
  std::vector<std::array<double, 3>> spin;
  for (int f = 0; f <= 72; ++f) spin.push_back({0, 0, 10.0 * f});
  const Motion m = SingleJoint(spin);

  const auto principal = WrittenAngles(WriteBvh(m));
  ASSERT_EQ(principal.size(), spin.size());
  for (size_t f = 0; f < spin.size(); ++f) {
    EXPECT_LE(std::abs(principal[f][1]), 90.0) << f;
    EXPECT_LE(std::abs(principal[f][0]), 180.0) << f;
    EXPECT_LE(std::abs(principal[f][2]), 180.0) << f;
    EXPECT_LT(Expected(kZXY, principal[f]).angularDistance(m.rotation(f, 0)),
              1e-8)
        << f;
  }
  const auto continuous =
      WrittenAngles(WriteBvh(m, {.euler_range = BvhEulerRange::kContinuous}));
  ASSERT_EQ(continuous.size(), spin.size());
  for (size_t f = 0; f < spin.size(); ++f) {
    EXPECT_NEAR(continuous[f][0], 0, 1e-6) << f;
    EXPECT_NEAR(continuous[f][1], 0, 1e-6) << f;
    EXPECT_NEAR(continuous[f][2], 10.0 * f, 1e-6) << f;
  }
}

TEST(BvhWriteTest, PassingThroughGimbalLock) {
  // The middle angle sweeps 80..100 degrees through the lock at 90.
  std::vector<std::array<double, 3>> sweep;
  for (int x = 80; x <= 100; ++x) sweep.push_back({30, double(x), 20});
  const Motion m = SingleJoint(sweep);

  const auto continuous =
      WrittenAngles(WriteBvh(m, {.euler_range = BvhEulerRange::kContinuous}));
  ASSERT_EQ(continuous.size(), sweep.size());
  for (size_t f = 0; f < sweep.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(continuous[f][k], sweep[f][k], 1e-6) << f << "," << k;
    }
  }
  const auto principal = WrittenAngles(WriteBvh(m));
  ASSERT_EQ(principal.size(), sweep.size());
  for (size_t f = 0; f < sweep.size(); ++f) {
    // Past the lock the other branch: (30 - 180, 180 - x, 20 - 180).
    const bool past = sweep[f][1] > 90;
    EXPECT_NEAR(principal[f][0], past ? -150 : 30, 1e-6) << f;
    EXPECT_NEAR(principal[f][1], past ? 180 - sweep[f][1] : sweep[f][1], 1e-6)
        << f;
    EXPECT_NEAR(principal[f][2], past ? -160 : 20, 1e-6) << f;
  }
}

TEST(BvhWriteTest, ExactGimbalLockKeepsThePreviousSplit) {
  // At lock only the sum of the outer angles is defined; the split written
  // for frame 0 must be kept, not re-chosen per frame.
  const Motion m = SingleJoint({{40, 90, -10}, {40, 90, -10}, {40, 90, -10}});
  for (BvhEulerRange range :
       {BvhEulerRange::kPrincipal, BvhEulerRange::kContinuous}) {
    const auto written = WrittenAngles(WriteBvh(m, {.euler_range = range}));
    ASSERT_EQ(written.size(), 3u);
    for (size_t f = 0; f < 3; ++f) {
      EXPECT_NEAR(written[f][1], 90, 1e-6);
      EXPECT_LT(Expected(kZXY, written[f]).angularDistance(m.rotation(f, 0)),
                1e-8);
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(written[f][k], written[0][k], 1e-9) << f << "," << k;
      }
    }
  }
}

TEST(BvhWriteTest, FrameZeroOutsideTheBranchNearestZero) {
  // Bandai's Spine at frame 0: the other branch (-58.475, 91.8466, 58.068)
  // is nearer zero, yet the principal range writes the file's own triple.
  const Motion m = SingleJoint({{121.525, 88.1534, -121.932}});
  const auto principal = WrittenAngles(WriteBvh(m));
  ASSERT_EQ(principal.size(), 1u);
  EXPECT_NEAR(principal[0][0], 121.525, 1e-6);
  EXPECT_NEAR(principal[0][1], 88.1534, 1e-6);
  EXPECT_NEAR(principal[0][2], -121.932, 1e-6);
  const auto continuous =
      WrittenAngles(WriteBvh(m, {.euler_range = BvhEulerRange::kContinuous}));
  ASSERT_EQ(continuous.size(), 1u);
  EXPECT_NEAR(continuous[0][0], 121.525 - 180, 1e-6);
  EXPECT_NEAR(continuous[0][1], 180 - 88.1534, 1e-6);
  EXPECT_NEAR(continuous[0][2], -121.932 + 180, 1e-6);
}

TEST(BvhWriteTest, OuterAngleAtBoundaryKeepsThePreviousFramesSide) {
  // Sequences from the Bandai data where a channel reads exactly +-180.
  const Motion plus = SingleJoint({{-178.123, -0.294356, 177.893},
                                   {-178.953, 1.5112, 180},
                                   {-177.392, 5.79357, -178.343}});
  const auto p = WrittenAngles(WriteBvh(plus));
  ASSERT_EQ(p.size(), 3u);
  EXPECT_NEAR(p[1][2], 180, 1e-6);
  EXPECT_NEAR(p[2][2], -178.343, 1e-6);
  const Motion minus = SingleJoint({{-179.543, -0.83094, 165.682},
                                    {-180, -1.74516, 164.809},
                                    {179.761, -1.85771, 164.817}});
  const auto n = WrittenAngles(WriteBvh(minus));
  ASSERT_EQ(n.size(), 3u);
  EXPECT_NEAR(n[1][0], -180, 1e-6);
  EXPECT_NEAR(n[2][0], 179.761, 1e-6);
}

TEST(BvhWriteTest, NumbersKeepSixDecimalsAtAnyMagnitude) {
  Motion m = SingleJoint({{0, 0, 0}});
  m.translation(0, 0) = Eigen::Vector3d(118.2312345678, 123456.7890123, -1e-7);
  m.skeleton = Skeleton({[] {
    Joint j;
    j.name = "Root";
    j.channels.has_position = true;
    j.offset = Eigen::Vector3d(98765432.123456, 0.000123456789, 0);
    return j;
  }()});
  const absl::StatusOr<Motion> again = ParseBvh(WriteBvh(m), "numbers");
  ASSERT_TRUE(again.ok()) << again.status();
  const Eigen::Vector3d t = again->translation(0, 0);
  EXPECT_NEAR(t.x(), 118.2312345678, 1e-6);
  EXPECT_NEAR(t.y(), 123456.7890123, 1e-6);
  EXPECT_NEAR(t.z(), -1e-7, 1e-12);
  const Eigen::Vector3d o = again->skeleton.joint(0).offset;
  EXPECT_NEAR(o.x(), 98765432.123456, 1e-6);
  EXPECT_NEAR(o.y(), 0.000123456789, 1e-12);
}

TEST(BvhWriteTest, ThreeChannelJointsWriteRotationsOnly) {
  const absl::StatusOr<Motion> m = ParseBvh(kSynthetic, "synthetic.bvh");
  ASSERT_TRUE(m.ok()) << m.status();
  const std::string written = WriteBvh(*m);
  EXPECT_THAT(written, HasSubstr("CHANNELS 3 Xrotation Yrotation Zrotation"));
  EXPECT_THAT(written, HasSubstr("CHANNELS 3 Yrotation Xrotation Zrotation"));
  EXPECT_THAT(written, HasSubstr("CHANNELS 6 Zrotation Xrotation Yrotation "
                                 "Yposition Xposition Zposition"));
  for (const auto& row : ReadRawMotion(written).rows)
    EXPECT_EQ(row.size(), 18u);
}

struct UnwritableCase {
  std::string name;
  void (*spoil)(Motion*);
  std::string message_part;
};

class BvhCheckWritableTest : public ::testing::TestWithParam<UnwritableCase> {};

TEST_P(BvhCheckWritableTest, RefusesWithReason) {
  absl::StatusOr<Motion> m = ParseBvh(Join(BaseLines()), "base.bvh");
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_TRUE(CheckWritable(*m).ok());
  GetParam().spoil(&*m);
  const absl::Status s = CheckWritable(*m);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr(GetParam().message_part));
}

Skeleton Renamed(const Skeleton& s, int joint, std::string name) {
  std::vector<Joint> joints = s.joints();
  joints[joint].name = std::move(name);
  return Skeleton(std::move(joints));
}

INSTANTIATE_TEST_SUITE_P(
    Cases, BvhCheckWritableTest,
    ::testing::Values(
        UnwritableCase{"NameWithSpace",
                       [](Motion* m) {
                         m->skeleton = Renamed(m->skeleton, 1, "Left Arm");
                       },
                       "not a BVH token"},
        UnwritableCase{
            "NameWithBrace",
            [](Motion* m) { m->skeleton = Renamed(m->skeleton, 1, "Arm{"); },
            "not a BVH token"},
        UnwritableCase{
            "DuplicateName",
            [](Motion* m) { m->skeleton = Renamed(m->skeleton, 1, "Hips"); },
            "duplicate"},
        UnwritableCase{"ShortArrays",
                       [](Motion* m) { m->rotations.pop_back(); },
                       "frame arrays"},
        UnwritableCase{"ZeroFps", [](Motion* m) { m->fps = 0; }, "fps"},
        UnwritableCase{"NanRotation",
                       [](Motion* m) {
                         m->rotation(1, 0).w() =
                             std::numeric_limits<double>::quiet_NaN();
                       },
                       "frame 1, joint 0: rotation"},
        UnwritableCase{"InfiniteTranslation",
                       [](Motion* m) {
                         m->translation(0, 0).x() =
                             std::numeric_limits<double>::infinity();
                       },
                       "frame 0, joint 0: translation"}),
    [](const ::testing::TestParamInfo<UnwritableCase>& info) {
      return info.param.name;
    });

// --- Files
// -----------------------------------------------------------------------

std::filesystem::path TempPath(const std::string& name) {
  return std::filesystem::path(::testing::TempDir()) / name;
}

TEST(BvhFileTest, WriteThenReadFile) {
  const absl::StatusOr<Motion> m = ParseBvh(kSynthetic, "synthetic.bvh");
  ASSERT_TRUE(m.ok()) << m.status();
  const std::string path = TempPath("gestyle_bvh_test_roundtrip.bvh").string();
  ASSERT_TRUE(WriteBvhFile(*m, path).ok());
  const absl::StatusOr<Motion> again = ReadBvhFile(path);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_TRUE(again->skeleton.SameStructure(m->skeleton, 1e-9));
  EXPECT_EQ(again->num_frames, 2);
  std::filesystem::remove(path);
}

TEST(BvhFileTest, MissingFileIsNotFoundAndNamesThePath) {
  const std::string path = TempPath("gestyle_bvh_test_no_such_file.bvh");
  const absl::StatusOr<Motion> m = ReadBvhFile(path);
  EXPECT_EQ(m.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(m.status().message()), HasSubstr(path));
}

TEST(BvhFileTest, DirectoryIsRefused) {
  const std::string path = ::testing::TempDir();
  const absl::StatusOr<Motion> m = ReadBvhFile(path);
  EXPECT_FALSE(m.ok());
  EXPECT_THAT(std::string(m.status().message()), HasSubstr(path));
}

TEST(BvhFileTest, FileOverTheSizeLimitIsRefused) {
  BvhLimits limits;
  limits.max_file_bytes = 1000;
  const std::string path = testing::BundledClip("bye_normal_001").string();
  const absl::StatusOr<Motion> m = ReadBvhFile(path, limits);
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(m.status().message()), HasSubstr(path));
  EXPECT_THAT(std::string(m.status().message()), HasSubstr("1000-byte limit"));
}

TEST(BvhFileTest, ParseErrorsNameThePathAndLine) {
  const std::string path = TempPath("gestyle_bvh_test_bad.bvh").string();
  {
    std::ofstream out(path, std::ios::binary);
    out << WithLine(19, "0 90 0 10 20 30 1 2");
  }
  const absl::StatusOr<Motion> m = ReadBvhFile(path);
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(m.status().message()), StartsWith(path + ":19: "));
  std::filesystem::remove(path);
}

TEST(BvhFileTest, WriteErrorsNameThePath) {
  const absl::StatusOr<Motion> m = ParseBvh(kSynthetic, "synthetic.bvh");
  ASSERT_TRUE(m.ok()) << m.status();
  const std::string path =
      TempPath("gestyle_bvh_test_missing_dir/out.bvh").string();
  const absl::Status s = WriteBvhFile(*m, path);
  EXPECT_EQ(s.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(s.message()), HasSubstr(path));

  Motion bad = *m;
  bad.fps = -1;
  const absl::Status refused = WriteBvhFile(bad, TempPath("x.bvh").string());
  EXPECT_EQ(refused.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(refused.message()), HasSubstr("x.bvh"));
}

}  // namespace
}  // namespace gestyle::motion
