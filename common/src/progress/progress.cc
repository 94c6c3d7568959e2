#include "gestyle/progress/progress.h"

#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace gestyle::progress {
namespace {

constexpr int kDefaultWidth = 100;
constexpr int kMinBarWidth = 10;
constexpr int kMaxBarWidth = 30;

bool IsTerminal(std::FILE* stream) {
  return stream != nullptr && isatty(fileno(stream)) == 1;
}

int TerminalWidth(std::FILE* stream) {
  if (const char* columns = std::getenv("COLUMNS")) {
    int n = 0;
    if (absl::SimpleAtoi(columns, &n) && n > 0) return n;
  }
  winsize w{};
  if (stream != nullptr && ioctl(fileno(stream), TIOCGWINSZ, &w) == 0 &&
      w.ws_col > 0) {
    return w.ws_col;
  }
  return kDefaultWidth;
}

double SteadySeconds() {
  return std::chrono::duration<double>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::string Count(const ProgressBar::Config& c, double v) {
  return c.unit == "s" ? absl::StrFormat("%.1f", v)
                       : absl::StrFormat("%.0f", v);
}

}  // namespace

std::vector<options::Option> Options(std::string_view quiet_help) {
  return {
      {.name = "progress",
       .help = "show progress on stderr even when it is not a terminal "
               "(default: only on a terminal)"},
      {.name = "quiet", .help = std::string(quiet_help)},
  };
}

absl::StatusOr<Show> ShowFromValues(const options::Values& values,
                                    Show fallback) {
  const bool progress = values.Has("progress");
  const bool quiet = values.Has("quiet");
  if (progress && quiet) {
    return absl::InvalidArgumentError(
        "options --progress and --quiet exclude each other");
  }
  if (quiet) return Show::kNever;
  if (progress) return Show::kAlways;
  return fallback;
}

bool Enabled(Show show, std::FILE* stream) {
  switch (show) {
    case Show::kNever:
      return false;
    case Show::kAlways:
      return stream != nullptr;
    case Show::kAuto:
      return IsTerminal(stream);
  }
  return false;
}

std::string FormatDuration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const auto s = static_cast<int64_t>(std::llround(seconds));
  if (s >= 3600) {
    return absl::StrFormat("%d:%02d:%02d", s / 3600, (s / 60) % 60, s % 60);
  }
  return absl::StrFormat("%d:%02d", s / 60, s % 60);
}

double EtaSeconds(double start, double done, double total, double elapsed) {
  if (total <= 0 || done <= start || elapsed <= 0) return -1;
  if (done >= total) return 0;
  return elapsed * (total - done) / (done - start);
}

ProgressBar::ProgressBar(Config config) : config_(std::move(config)) {
  enabled_ = Enabled(config_.show, config_.stream);
  terminal_ =
      config_.terminal < 0 ? IsTerminal(config_.stream) : config_.terminal == 1;
  if (enabled_ && terminal_) {
    width_ = config_.width > 0 ? config_.width : TerminalWidth(config_.stream);
  }
  started_ = Now();
}

ProgressBar::~ProgressBar() {
  if (enabled_ && !finished_ && drawn_ && terminal_) {
    std::fputc('\n', config_.stream);
    std::fflush(config_.stream);
  }
}

double ProgressBar::Now() const {
  return config_.now ? config_.now() : SteadySeconds();
}

std::string ProgressBar::Line(const Config& c, double done, double elapsed,
                              std::string_view detail, int bar_width) {
  std::string line = c.label;
  const bool known = c.total > 0;
  const double share = known ? std::clamp(done / c.total, 0.0, 1.0) : 0;
  if (known && bar_width > 0) {
    const int filled = static_cast<int>(share * bar_width);
    absl::StrAppend(&line, line.empty() ? "" : " ", "[",
                    std::string(static_cast<size_t>(filled), '#'),
                    std::string(static_cast<size_t>(bar_width - filled), '.'),
                    "]");
  }
  absl::StrAppend(&line, line.empty() ? "" : " ", Count(c, done));
  if (known) absl::StrAppend(&line, "/", Count(c, c.total));
  if (!c.unit.empty()) absl::StrAppend(&line, " ", c.unit);
  if (known) absl::StrAppendFormat(&line, " %3.0f%%", 100.0 * share);
  absl::StrAppend(&line, ", ", FormatDuration(elapsed), " elapsed");
  if (const double eta = EtaSeconds(c.start, done, c.total, elapsed);
      known && done < c.total && eta >= 0) {
    absl::StrAppend(&line, ", ETA ", FormatDuration(eta));
  }
  if (!detail.empty()) line.append(" | ").append(detail);
  return line;
}

void ProgressBar::Update(double done, std::string_view detail) {
  if (!enabled_ || finished_) return;
  const double now = Now();
  const double interval = terminal_ ? config_.min_interval_seconds
                                    : std::max(config_.min_interval_seconds,
                                               config_.line_interval_seconds);
  if (now - last_draw_ < interval) return;
  last_draw_ = now;
  Draw(done, detail, /*final=*/false);
}

void ProgressBar::Finish(double done, std::string_view detail) {
  if (!enabled_ || finished_) return;
  Draw(done, detail, /*final=*/true);
  finished_ = true;
}

void ProgressBar::Clear() {
  if (!enabled_ || !terminal_ || !drawn_) return;
  std::fputs("\r\033[K", config_.stream);
  std::fflush(config_.stream);
  drawn_ = false;
  last_draw_ = -1e300;  // the next update draws at once
}

void ProgressBar::Draw(double done, std::string_view detail, bool final) {
  const double elapsed = Now() - started_;
  if (!terminal_) {
    std::fprintf(config_.stream, "%s\n",
                 Line(config_, done, elapsed, detail, 0).c_str());
    std::fflush(config_.stream);
    return;
  }
  // A bar of a fixed share of the width (so that it does not jump as the
  // detail changes); the line is cut to the width so that "\r" redraws it
  // in place.
  const int bar = std::min(kMaxBarWidth, width_ / 4);
  std::string line = Line(config_, done, elapsed, detail,
                          config_.total > 0 && bar >= kMinBarWidth ? bar : 0);
  if (static_cast<int>(line.size()) > width_ - 1) {
    line.resize(static_cast<size_t>(std::max(0, width_ - 1)));
  }
  std::fprintf(config_.stream, "\r\033[K%s%s", line.c_str(), final ? "\n" : "");
  std::fflush(config_.stream);
  drawn_ = !final;
}

}  // namespace gestyle::progress
