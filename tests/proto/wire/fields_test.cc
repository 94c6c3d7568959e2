#include "gestyle/wire/fields.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include "absl/strings/str_cat.h"
#include "gestyle/model/config.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/stylize/stream_session.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::wire {
namespace {

using ::testing::HasSubstr;

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

TEST(MethodFromWireTest, MapsEveryWireValueAndTheDefault) {
  const struct {
    v1::Method wire;
    stylize::Method core;
  } cases[] = {
      {v1::METHOD_UNSPECIFIED, stylize::Method::kSoft},
      {v1::METHOD_SOFT_SWAP, stylize::Method::kSoft},
      {v1::METHOD_HARD_SWAP, stylize::Method::kHard},
      {v1::METHOD_AVATAR_NET, stylize::Method::kAvatarNet},
      {v1::METHOD_ADAIN, stylize::Method::kAdaIN},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(v1::Method_Name(c.wire));
    absl::StatusOr<stylize::Method> method = MethodFromWire(c.wire, "method");
    ASSERT_TRUE(method.ok()) << method.status();
    EXPECT_EQ(*method, c.core);
  }
}

TEST(MethodFromWireTest, RefusesUnknownValuesNamingTheField) {
  const absl::StatusOr<stylize::Method> method =
      MethodFromWire(static_cast<v1::Method>(99), "config.method");
  EXPECT_EQ(method.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(method.status().message(), "config.method: unknown value 99");
}

TEST(MethodToWireTest, IsTheInverseOfMethodFromWire) {
  for (stylize::Method m :
       {stylize::Method::kSoft, stylize::Method::kHard,
        stylize::Method::kAvatarNet, stylize::Method::kAdaIN}) {
    SCOPED_TRACE(stylize::MethodName(m));
    const v1::Method wire = MethodToWire(m);
    EXPECT_NE(wire, v1::METHOD_UNSPECIFIED);
    EXPECT_EQ(*MethodFromWire(wire, "method"), m);
  }
}

TEST(LookaheadFromWireTest, AcceptsZeroToTheMaximum) {
  for (int64_t f : {int64_t{0}, int64_t{1}, int64_t{model::kMaxLookahead}}) {
    absl::StatusOr<int> lookahead = LookaheadFromWire(f, "lookahead_tokens");
    ASSERT_TRUE(lookahead.ok()) << f << ": " << lookahead.status();
    EXPECT_EQ(*lookahead, f);
  }
}

TEST(LookaheadFromWireTest, RefusesValuesOutsideNamingTheField) {
  const struct {
    int64_t tokens;
    const char* message;
  } cases[] = {
      {model::kMaxLookahead + 1,
       "config.lookahead_tokens: 21 is outside 0..20"},
      {25, "config.lookahead_tokens: 25 is outside 0..20"},
      {-1, "config.lookahead_tokens: -1 is outside 0..20"},
      {std::numeric_limits<uint32_t>::max(),
       "config.lookahead_tokens: 4294967295 is outside 0..20"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.tokens);
    const absl::StatusOr<int> lookahead =
        LookaheadFromWire(c.tokens, "config.lookahead_tokens");
    EXPECT_EQ(lookahead.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(lookahead.status().message(), c.message);
  }
}

TEST(CheckInputFpsTest, AcceptsOneToAThousand) {
  for (double fps : {kMinInputFps, 29.97, 60.0, kMaxInputFps}) {
    EXPECT_TRUE(CheckInputFps(fps, "--fps").ok()) << fps;
  }
}

TEST(CheckInputFpsTest, RefusesValuesOutsideAndNonFinite) {
  for (double fps : {0.0, 0.999, -3.0, 1000.001, kNan, kInf, -kInf}) {
    SCOPED_TRACE(fps);
    const absl::Status s = CheckInputFps(fps, "--fps");
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(s.message(), HasSubstr("--fps: "));
    EXPECT_THAT(s.message(), HasSubstr(" is outside 1..1000"));
  }
  EXPECT_EQ(CheckInputFps(0, "--fps").message(), "--fps: 0 is outside 1..1000");
}

TEST(InputFpsFromWireTest, ZeroIsTheModelRate) {
  EXPECT_EQ(*InputFpsFromWire(0, "config.input_fps"), model::kModelFps);
  EXPECT_EQ(*InputFpsFromWire(30, "config.input_fps"), 30);
  EXPECT_EQ(*InputFpsFromWire(kMinInputFps, "config.input_fps"), kMinInputFps);
  EXPECT_EQ(*InputFpsFromWire(kMaxInputFps, "config.input_fps"), kMaxInputFps);
}

TEST(InputFpsFromWireTest, RefusesOtherRatesOutsideNamingTheField) {
  EXPECT_EQ(InputFpsFromWire(-3, "config.input_fps").status().message(),
            "config.input_fps: -3 is outside 1..1000");
  EXPECT_EQ(InputFpsFromWire(0.5, "config.input_fps").status().message(),
            "config.input_fps: 0.5 is outside 1..1000");
  EXPECT_EQ(InputFpsFromWire(1001, "config.input_fps").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(InputFpsFromWire(kNan, "config.input_fps").status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(SnapFpsTest, TakesRatesWithinTheToleranceOfAWholeRateAsIt) {
  const struct {
    double fps;
    double snapped;
  } cases[] = {
      // 30.0000003: a Frame Time printed rounded.
      {1 / 0.0333333, 30},
      {1 / 0.0166667, 60},
      {1 / 0.04, 25},
      {30, 30},
      {1000.001, 1000},
      {0.999995, 1},
      // Kept: rates of their own (NTSC) and rates below 1.
      {29.97, 29.97},
      {30.001, 30.001},
      {59.94, 59.94},
      {0.5, 0.5},
      {-3, -3},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.fps);
    EXPECT_EQ(motion::SnapFps(c.fps), c.snapped);
  }
  EXPECT_TRUE(std::isnan(motion::SnapFps(kNan)));
  EXPECT_EQ(motion::SnapFps(kInf), kInf);
}

// The server takes a config's rate as the BVH reader takes a clip's, so a
// client that computes 1 / Frame Time itself gets the stream a clip sent
// through StylizeClip would.
TEST(SnapFpsTest, AgreesWithTheBvhReader) {
  for (const char* frame_time :
       {"0.0333333", "0.033333", "0.0333", "0.0166667", "0.016667",
        "0.00833333", "0.04", "0.0333667", "0.0416667", "0.001", "1"}) {
    SCOPED_TRACE(frame_time);
    const std::string bvh = absl::StrCat(
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Zrotation "
        "Xrotation Yrotation\n  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\n"
        "MOTION\nFrames: 1\nFrame Time: ",
        frame_time, "\n0 0 0\n");
    absl::StatusOr<motion::Motion> clip = motion::ParseBvh(bvh, "clip.bvh");
    ASSERT_TRUE(clip.ok()) << clip.status();
    EXPECT_EQ(motion::SnapFps(1 / std::stod(frame_time)), clip->fps);
  }
}

TEST(InputFpsFromWireTest, SnapsARateNextToAWholeOne) {
  EXPECT_EQ(*InputFpsFromWire(1 / 0.0333333, "config.input_fps"), 30);
  EXPECT_EQ(*InputFpsFromWire(30.0000003, "config.input_fps"), 30);
  EXPECT_EQ(*InputFpsFromWire(1000.001, "config.input_fps"), 1000);
  EXPECT_EQ(*InputFpsFromWire(29.97, "config.input_fps"), 29.97);
  // The refusal names the value sent, not its snapped neighbour.
  EXPECT_EQ(InputFpsFromWire(0.5, "config.input_fps").status().message(),
            "config.input_fps: 0.5 is outside 1..1000");
}

TEST(CheckStrengthTest, AcceptsZeroToOne) {
  for (float s : {0.0f, 0.4f, 1.0f}) {
    EXPECT_TRUE(CheckStrength(s, "strength").ok()) << s;
  }
}

TEST(CheckStrengthTest, RefusesValuesOutsideAndNaNNamingTheField) {
  for (float s : {-0.1f, std::nextafter(1.0f, 2.0f), 1.5f,
                  std::numeric_limits<float>::quiet_NaN(),
                  std::numeric_limits<float>::infinity()}) {
    SCOPED_TRACE(s);
    const absl::Status status = CheckStrength(s, "config.strength");
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(status.message(), HasSubstr("config.strength: "));
    EXPECT_THAT(status.message(), HasSubstr(" is outside [0, 1]"));
  }
  EXPECT_EQ(CheckStrength(1.5f, "config.strength").message(),
            "config.strength: 1.5 is outside [0, 1]");
}

TEST(StartFrameFromWireTest, AcceptsZeroToTheMaximum) {
  EXPECT_EQ(*StartFrameFromWire(0, "config.start_frame"), 0);
  EXPECT_EQ(*StartFrameFromWire(480, "config.start_frame"), 480);
  EXPECT_EQ(*StartFrameFromWire(stylize::kMaxStartFrame, "config.start_frame"),
            stylize::kMaxStartFrame);
}

TEST(StartFrameFromWireTest, RefusesLargerValuesNamingTheField) {
  const absl::StatusOr<int64_t> above = StartFrameFromWire(
      static_cast<uint64_t>(stylize::kMaxStartFrame) + 1, "config.start_frame");
  EXPECT_EQ(above.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(above.status().message(),
            "config.start_frame: 68719476737 is outside 0..68719476736");
  // Past int64_t: refused, not wrapped to a negative frame.
  EXPECT_THAT(StartFrameFromWire(std::numeric_limits<uint64_t>::max(),
                                 "config.start_frame")
                  .status()
                  .message(),
              HasSubstr("18446744073709551615 is outside"));
}

}  // namespace
}  // namespace gestyle::wire
