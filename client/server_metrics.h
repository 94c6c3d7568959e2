// The server's own view of a load run: its Prometheus /metrics page read
// before and after, and the difference turned into per-stage latency
// percentiles (where a frame's server time went), queue depths and CPU.
#ifndef GESTYLE_CLIENT_SERVER_METRICS_H_
#define GESTYLE_CLIENT_SERVER_METRICS_H_

#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace gestyle::client {

// One scrape: every sample by metric name, then by its labels (sorted,
// `k="v"` joined by commas; "" when it has none).
using MetricSamples = std::map<std::string, std::map<std::string, double>>;

// GET http://ADDRESS/metrics (ADDRESS is HOST:PORT; plain HTTP, as the
// server's --metrics-listen serves it).
absl::StatusOr<std::string> FetchMetricsPage(const std::string& address);
// Parses the Prometheus text format; a malformed line is an error naming
// its line number.
absl::StatusOr<MetricSamples> ParseMetricsPage(const std::string& text);

// A histogram series over an interval.
struct HistogramDelta {
  std::string name;   // the family, e.g. "gestyle_stream_stage_seconds"
  std::string label;  // the series' labels without braces ("" if none)
  double count = 0;
  double mean = 0;
  // histogram_quantile's estimate: linear within the bucket, the largest
  // finite bound when the rank falls in +Inf.
  double p50 = 0, p90 = 0, p99 = 0, p999 = 0;
};

// The histogram series of `family` (one per label set) recorded between
// `before` and `after`; empty if the family is absent.
std::vector<HistogramDelta> HistogramsSince(const MetricSamples& before,
                                            const MetricSamples& after,
                                            const std::string& family);

// What the load report prints of the server (from two scrapes).
struct ServerView {
  std::vector<HistogramDelta> stages;         // gestyle_stream_stage_seconds
  std::vector<HistogramDelta> queue_depth;    // gestyle_worker_queue_depth
  std::vector<HistogramDelta> writes_flight;  // gestyle_writes_in_flight
  double cpu_seconds = -1;  // gestyle_process_cpu_seconds_total delta
};
ServerView ServerViewSince(const MetricSamples& before,
                           const MetricSamples& after);

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_SERVER_METRICS_H_
