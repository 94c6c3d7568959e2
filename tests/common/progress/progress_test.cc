#include "gestyle/progress/progress.h"

#include <cstdio>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::progress {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

// What was written to a temporary stream.
std::string Contents(std::FILE* f) {
  std::fflush(f);
  std::rewind(f);
  std::string out;
  char buffer[4096];
  for (size_t n; (n = std::fread(buffer, 1, sizeof(buffer), f)) > 0;) {
    out.append(buffer, n);
  }
  return out;
}

struct FakeClock {
  double t = 100;
  std::function<double()> Fn() {
    return [this] { return t; };
  }
};

TEST(ProgressTest, FormatsDurations) {
  EXPECT_EQ(FormatDuration(0), "0:00");
  EXPECT_EQ(FormatDuration(7.4), "0:07");
  EXPECT_EQ(FormatDuration(754), "12:34");
  EXPECT_EQ(FormatDuration(3723), "1:02:03");
  EXPECT_EQ(FormatDuration(-1), "?");
}

TEST(ProgressTest, EtaFollowsTheRateSinceTheStart) {
  EXPECT_DOUBLE_EQ(EtaSeconds(0, 10, 40, 5), 15);
  // Resumed at 20: 10 done in 5 s, 10 to go.
  EXPECT_DOUBLE_EQ(EtaSeconds(20, 30, 40, 5), 5);
  EXPECT_LT(EtaSeconds(0, 0, 40, 5), 0);  // nothing done yet
  EXPECT_LT(EtaSeconds(0, 10, 0, 5), 0);  // no total
  EXPECT_DOUBLE_EQ(EtaSeconds(0, 40, 40, 5), 0);
}

TEST(ProgressTest, LineHoldsBarCountsShareElapsedEtaAndDetail) {
  ProgressBar::Config c;
  c.label = "eval inter";
  c.total = 40;
  const std::string line = ProgressBar::Line(c, 10, 5, "bye in happy", 20);
  EXPECT_EQ(line,
            "eval inter [#####...............] 10/40  25%, 0:05 elapsed, "
            "ETA 0:15 | bye in happy");
  c.unit = "s";
  c.total = 10;
  EXPECT_EQ(ProgressBar::Line(c, 2.5, 2.5, "", 0),
            "eval inter 2.5/10.0 s  25%, 0:03 elapsed, ETA 0:08");
  c.total = 0;  // unknown: no bar, share or ETA
  EXPECT_EQ(ProgressBar::Line(c, 3, 1, "", 20),
            "eval inter 3.0 s, 0:01 elapsed");
}

TEST(ProgressTest, ShowFollowsTheSwitches) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  EXPECT_FALSE(Enabled(Show::kAuto, f));  // a file is not a terminal
  EXPECT_TRUE(Enabled(Show::kAlways, f));
  EXPECT_FALSE(Enabled(Show::kNever, f));
  std::fclose(f);

  const options::Command command("tool", "tool [--progress | --quiet]",
                                 Options());
  auto show = [&](std::vector<const char*> args) {
    absl::StatusOr<options::Values> v = command.Parse(args);
    EXPECT_TRUE(v.ok()) << v.status();
    return ShowFromValues(*v);
  };
  EXPECT_EQ(*show({}), Show::kAuto);
  EXPECT_EQ(*show({"--progress"}), Show::kAlways);
  EXPECT_EQ(*show({"--quiet"}), Show::kNever);
  const absl::StatusOr<Show> both = show({"--progress", "--quiet"});
  EXPECT_EQ(both.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(both.status().message(), HasSubstr("exclude each other"));
}

TEST(ProgressTest, AutoOnAFileWritesNothing) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    ProgressBar bar({.label = "x", .total = 3, .stream = f});
    EXPECT_FALSE(bar.enabled());
    bar.Update(1, "one");
    bar.Finish(3);
  }
  EXPECT_EQ(Contents(f), "");
  std::fclose(f);
}

TEST(ProgressTest, PlainLinesAtMostOncePerIntervalAndAtTheEnd) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  FakeClock clock;
  {
    ProgressBar bar({.label = "batch",
                     .total = 4,
                     .show = Show::kAlways,
                     .stream = f,
                     .now = clock.Fn()});
    bar.Update(0, "a.bvh");  // drawn
    clock.t += 0.5;
    bar.Update(1, "b.bvh");  // within the second: skipped
    clock.t += 0.6;
    bar.Update(2, "c.bvh");  // drawn
    bar.Finish(4, "done");
  }
  const std::string out = Contents(f);
  EXPECT_EQ(out,
            "batch 0/4   0%, 0:00 elapsed | a.bvh\n"
            "batch 2/4  50%, 0:01 elapsed, ETA 0:01 | c.bvh\n"
            "batch 4/4 100%, 0:01 elapsed | done\n");
  std::fclose(f);
}

TEST(ProgressTest, TerminalRedrawsInPlaceWithinTheWidthAndClears) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  FakeClock clock;
  {
    ProgressBar bar({.label = "train ae",
                     .total = 100,
                     .show = Show::kAlways,
                     .stream = f,
                     .min_interval_seconds = 0,
                     .now = clock.Fn(),
                     .terminal = 1,
                     .width = 100});
    clock.t += 10;
    bar.Update(50, "loss 0.1");
    bar.Clear();
    bar.Update(60, std::string(200, 'x'));
    bar.Finish(100);
  }
  const std::string out = Contents(f);
  EXPECT_EQ(out.substr(0, 4), "\r\033[K");
  EXPECT_THAT(out, HasSubstr("train ae ["));
  EXPECT_THAT(out, HasSubstr("50/100  50%, 0:10 elapsed, ETA 0:10 | loss 0.1"));
  EXPECT_THAT(out, HasSubstr(std::string(20, 'x')));
  EXPECT_THAT(out, Not(HasSubstr(std::string(99, 'x'))));  // cut to width
  EXPECT_EQ(out.back(), '\n');
  size_t lines = 0;
  for (char ch : out) lines += ch == '\n';
  EXPECT_EQ(lines, 1u);  // one line, redrawn
  std::fclose(f);
}

}  // namespace
}  // namespace gestyle::progress
