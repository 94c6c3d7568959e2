#include "ghz_report.h"

#include <cctype>
#include <cmath>
#include <cstdint>
#include <thread>

#include "absl/strings/str_cat.h"

namespace gestyle::client {
namespace {

int64_t Nanos(double seconds) {
  return static_cast<int64_t>(std::llround(seconds * 1e9));
}
int64_t NanosOfMicros(double micros) {
  return static_cast<int64_t>(std::llround(micros * 1e3));
}

}  // namespace

std::string GhzCodeName(const std::string& code) {
  if (code == "OK") return code;
  std::string out;
  bool upper = true;
  for (char c : code) {
    if (c == '_') {
      upper = true;
      continue;
    }
    out.push_back(upper ? static_cast<char>(std::toupper(c))
                        : static_cast<char>(std::tolower(c)));
    upper = false;
  }
  return out;
}

namespace {

// ghz's statusCodeDistribution (by gRPC code name, OK the frames
// received) and errorDistribution (by message), of the streams that failed.
void GhzStatusJson(const LoadReport& r, nlohmann::json* status,
                   nlohmann::json* errors) {
  const HistogramSnapshot& h = r.latency;
  *status = nlohmann::json::object();
  *errors = nlohmann::json::object();
  if (h.count() > 0) (*status)["OK"] = h.count();
  for (const auto& [code, n] : r.errors) {
    const std::string name = GhzCodeName(code);
    (*status)[name] = status->value(name, int64_t{0}) + n;
    const auto message = r.error_messages.find(code);
    (*errors)[absl::StrCat(
        "rpc error: code = ", name,
        " desc = ", message == r.error_messages.end() ? "" : message->second)] =
        n;
  }
  if (r.streams_cancelled_after_grace > 0) {
    (*status)["Canceled"] =
        status->value("Canceled", int64_t{0}) + r.streams_cancelled_after_grace;
    (*errors)
        ["rpc error: code = Canceled desc = cancelled by the client: the "
         "stream had not drained within the grace"] =
            r.streams_cancelled_after_grace;
  }
  if (r.protocol_errors > 0) {
    (*status)["Internal"] =
        status->value("Internal", int64_t{0}) + r.protocol_errors;
    (*errors)[absl::StrCat("protocol error: ", r.first_protocol_error)] =
        r.protocol_errors;
  }
}

// ghz's latencyDistribution (the percentiles) and histogram of `h`.
void GhzLatencyJson(const HistogramSnapshot& h, nlohmann::json* distribution,
                    nlohmann::json* histogram) {
  *distribution = nlohmann::json::array();
  *histogram = nlohmann::json::array();
  if (h.count() == 0) return;
  const int64_t fastest = h.min_micros();
  const int64_t slowest = h.max_micros();
  for (int p : {10, 25, 50, 75, 90, 95, 99}) {
    distribution->push_back({{"percentage", p},
                             {"latency", NanosOfMicros(static_cast<double>(
                                             h.Percentile(p / 100.0)))}});
  }
  // ghz: 10 equal steps from fastest to slowest, the last mark the
  // slowest; each bucket counts the values above the previous mark.
  constexpr int kBuckets = 10;
  const double step = static_cast<double>(slowest - fastest) / kBuckets;
  int64_t below = 0;
  for (int i = 0; i <= kBuckets; ++i) {
    const double mark_us =
        i == kBuckets ? static_cast<double>(slowest) : fastest + step * i;
    const int64_t at_most = i == kBuckets
                                ? h.count()
                                : h.CountAtMost(static_cast<int64_t>(mark_us));
    const int64_t n = at_most - below;
    below = at_most;
    histogram->push_back({{"mark", mark_us / 1e6},
                          {"count", n},
                          {"frequency", static_cast<double>(n) / h.count()}});
  }
}

// ghz's options: what was run against which server.
nlohmann::json GhzOptionsJson(const LoadReport& r) {
  const LoadOptions& o = r.options;
  return {
      {"call", "gestyle.v1.GestyleService.Stylize"},
      {"host", o.connect.server},
      {"insecure", o.connect.tls_ca.empty()},
      {"load-schedule", "const"},
      {"rps", static_cast<int64_t>(std::llround(r.offered_frames_per_second))},
      {"concurrency", o.streams},
      {"connections", o.channels},
      {"duration", Nanos(o.duration_seconds)},
      {"CPUs", static_cast<int>(std::thread::hardware_concurrency())},
      {"name", "gestyle-client load"}};
}

// What a request and a latency are here, which ghz has no fields for.
nlohmann::json GhzTagsJson(const LoadReport& r) {
  const LoadOptions& o = r.options;
  return {{"gestyle.request", "one output frame of a Stylize stream"},
          {"gestyle.latency",
           "per output frame n: from input frame n+L due to be sent (L = the "
           "server's stated algorithmic latency; the input's end for the last "
           "L frames) to output frame n received, i.e. the time beyond the "
           "algorithmic latency; frames that arrived earlier count as 0"},
          {"gestyle.algorithmic_latency",
           absl::StrCat(r.latency_frames, " frames, ", r.latency_seconds * 1e3,
                        " ms")},
          {"gestyle.streams",
           absl::StrCat(o.streams, " x ", o.duration_seconds, " s at ", o.fps,
                        " fps, chunk ", o.chunk)},
          {"gestyle.early_frames", absl::StrCat(r.early_frames)}};
}

}  // namespace

nlohmann::json GhzReportJson(const LoadReport& r, absl::Time date) {
  const HistogramSnapshot& h = r.latency;
  int64_t failed = r.protocol_errors + r.streams_cancelled_after_grace;
  for (const auto& [code, count] : r.errors) failed += count;
  const int64_t count = h.count() + failed;
  nlohmann::json status, errors, distribution, histogram;
  GhzStatusJson(r, &status, &errors);
  GhzLatencyJson(h, &distribution, &histogram);
  const double total_seconds = r.wall_seconds;
  return {
      {"name", "gestyle-client load"},
      {"endReason", r.streams_cancelled_after_grace > 0 ? "timeout" : "normal"},
      {"date",
       absl::FormatTime("%Y-%m-%dT%H:%M:%SZ", date, absl::UTCTimeZone())},
      {"options", GhzOptionsJson(r)},
      {"count", count},
      {"total", Nanos(total_seconds)},
      {"average", NanosOfMicros(h.mean_micros())},
      {"fastest", NanosOfMicros(static_cast<double>(h.min_micros()))},
      {"slowest", NanosOfMicros(static_cast<double>(h.max_micros()))},
      {"rps", total_seconds > 0 ? count / total_seconds : 0.0},
      {"errorDistribution", errors},
      {"statusCodeDistribution", status},
      {"latencyDistribution", distribution},
      {"histogram", histogram},
      {"details", nlohmann::json::array()},
      {"tags", GhzTagsJson(r)},
  };
}

}  // namespace gestyle::client
