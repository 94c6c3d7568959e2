// A load test's report in ghz's JSON report format (ghz.sh, `ghz -O json`),
// so that tools made for ghz (ghz-web, dashboards, diff scripts) read it.
//
// One ghz "request" is one output frame. Its latency is what
// `gestyle-client load` reports per frame: from the moment input frame
// n + L was due to be sent (L = the server's stated algorithmic latency; the
// input's end for the tail) to output frame n received, i.e. the time the
// service took beyond the algorithmic latency (frames that arrived earlier
// count as 0). Streams that failed add one request each with their gRPC
// status and message. Field by field:
//   date                    when the report was made (RFC 3339, UTC)
//   count                   frames measured + failed streams
//   total                   the run's wall time, drain included (ns)
//   average, fastest,       of the per-frame latencies (ns); fastest at
//   slowest                 the histogram's resolution (< 0.8% of the value)
//   rps                     count / total
//   statusCodeDistribution  "OK": frames measured; each failed stream under
//                           its code, spelt as ghz spells gRPC codes
//                           ("Unavailable", "DeadlineExceeded")
//   errorDistribution       "rpc error: code = C desc = MESSAGE": streams
//   latencyDistribution     [{percentage, latency (ns)}] at 10, 25, 50, 75,
//                           90, 95, 99
//   histogram               [{mark (s), count, frequency}]: 11 marks from
//                           fastest to slowest, as ghz makes them
//   details                 [] (per-request details are not kept)
//   tags                    what the figures mean, and the stated latency
#ifndef GESTYLE_CLIENT_GHZ_REPORT_H_
#define GESTYLE_CLIENT_GHZ_REPORT_H_

#include <string>

#include "absl/time/time.h"
#include "load.h"
#include "nlohmann/json.hpp"

namespace gestyle::client {

nlohmann::json GhzReportJson(const LoadReport& report, absl::Time date);

// "DEADLINE_EXCEEDED" -> "DeadlineExceeded", "OK" -> "OK" (Go's
// codes.Code.String(), which ghz prints).
std::string GhzCodeName(const std::string& code);

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_GHZ_REPORT_H_
