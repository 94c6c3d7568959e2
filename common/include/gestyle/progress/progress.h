// Progress of long work on stderr, one way for every binary: a bar with the
// share done, the elapsed time and an ETA, redrawn in place on a terminal.
//
// When it shows (Show):
//   kAuto    only when the stream is a terminal (the default: piped or
//            captured output, e.g. in tests, stays clean and deterministic)
//   kAlways  also elsewhere, as plain lines at most once per
//            Config::min_interval_seconds (--progress)
//   kNever   never (--quiet)
// Commands declare the two switches with Options() and read them with
// ShowFromValues(), so `--progress` and `--quiet` mean the same everywhere.
//
// On a terminal the line is cut to the terminal's width (COLUMNS, else the
// window size, else 100) and redrawn with "\r"; Clear() erases it so that
// another line can be printed, and the next Update() draws it again.
#ifndef GESTYLE_PROGRESS_PROGRESS_H_
#define GESTYLE_PROGRESS_PROGRESS_H_

#include <cstdint>
#include <cstdio>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "gestyle/options/options.h"

namespace gestyle::progress {

enum class Show { kAuto, kAlways, kNever };

// "--progress" (show even when stderr is not a terminal) and "--quiet" (no
// progress), with `quiet_help` for what else --quiet silences.
std::vector<options::Option> Options(
    std::string_view quiet_help = "no progress on stderr");
// kNever for --quiet, kAlways for --progress, else `fallback`.
// InvalidArgument when both are given.
absl::StatusOr<Show> ShowFromValues(const options::Values& values,
                                    Show fallback = Show::kAuto);

// Whether progress shows on `stream` under `show`.
bool Enabled(Show show, std::FILE* stream = stderr);

// "0:07", "12:34", "1:02:03"; "?" for a negative or non-finite time.
std::string FormatDuration(double seconds);

// Seconds left at the rate since the start: elapsed * (total - done) /
// (done - start); negative when unknown (nothing done yet, or no total).
double EtaSeconds(double start, double done, double total, double elapsed);

class ProgressBar {
 public:
  struct Config {
    std::string label = {};  // what runs, e.g. "eval inter"
    // Units of work in all (pairs, steps, frames, seconds); <= 0: unknown
    // (no bar, no ETA).
    double total = 0;
    // Done already when the bar starts (a resumed run): the ETA counts the
    // rate from here.
    double start = 0;
    // Shown after the counts ("s" prints them as seconds with a decimal).
    std::string unit = {};
    Show show = Show::kAuto;
    std::FILE* stream = stderr;
    // Between two draws (Finish always draws); 0 draws every update.
    double min_interval_seconds = 0.2;
    // Between two plain lines when the stream is not a terminal.
    double line_interval_seconds = 1.0;
    // Seconds since an arbitrary origin (tests pass a fake clock); empty:
    // the steady clock.
    std::function<double()> now = {};
    // Forces terminal or plain-line drawing (tests); unset: isatty.
    int terminal = -1;  // -1 auto, 0 no, 1 yes
    int width = 0;      // terminal columns; 0: detect
  };

  explicit ProgressBar(Config config);
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;
  ~ProgressBar();  // ends the line if Finish was not called

  bool enabled() const { return enabled_; }

  // `done` units of `total` are done; `detail` follows the figures. Drawn
  // unless the last draw is more recent than the interval.
  void Update(double done, std::string_view detail = {});
  // Draws the final state (`done` units) and ends the line; nothing is
  // drawn afterwards.
  void Finish(double done, std::string_view detail = {});
  // Erases the bar on a terminal (before another line is printed there);
  // the next Update draws it again.
  void Clear();

  // The text of one line, without "\r" or "\n": label, bar (when the total
  // is known and `bar_width` > 0), counts, percentage, elapsed and ETA,
  // detail.
  static std::string Line(const Config& config, double done, double elapsed,
                          std::string_view detail, int bar_width);

 private:
  double Now() const;
  void Draw(double done, std::string_view detail, bool final);

  Config config_;
  bool enabled_ = false;
  bool terminal_ = false;
  int width_ = 100;
  double started_ = 0;
  double last_draw_ = -1e300;
  bool drawn_ = false;  // a bar is on the terminal line
  bool finished_ = false;
};

}  // namespace gestyle::progress

#endif  // GESTYLE_PROGRESS_PROGRESS_H_
