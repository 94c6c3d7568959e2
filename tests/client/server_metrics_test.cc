// The load client's reading of the server's /metrics page.
#include "server_metrics.h"

#include <cmath>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::client {
namespace {

using ::testing::HasSubstr;

// Two scrapes of one histogram series (buckets 1, 2, 4 and +Inf, cumulative)
// and an unlabelled one.
constexpr char kBefore[] = R"(# HELP gestyle_stream_stage_seconds stages
# TYPE gestyle_stream_stage_seconds histogram
gestyle_stream_stage_seconds_count{stage="model"} 10
gestyle_stream_stage_seconds_sum{stage="model"} 10
gestyle_stream_stage_seconds_bucket{stage="model",le="1"} 10
gestyle_stream_stage_seconds_bucket{stage="model",le="2"} 10
gestyle_stream_stage_seconds_bucket{stage="model",le="4"} 10
gestyle_stream_stage_seconds_bucket{stage="model",le="+Inf"} 10
gestyle_process_cpu_seconds_total 1.5
)";
constexpr char kAfter[] =
    R"(gestyle_stream_stage_seconds_count{stage="model"} 110
gestyle_stream_stage_seconds_sum{stage="model"} 260
gestyle_stream_stage_seconds_bucket{stage="model",le="1"} 10
gestyle_stream_stage_seconds_bucket{stage="model",le="2"} 60
gestyle_stream_stage_seconds_bucket{stage="model",le="4"} 100
gestyle_stream_stage_seconds_bucket{stage="model",le="+Inf"} 110
gestyle_worker_queue_depth_count 4
gestyle_worker_queue_depth_sum 2
gestyle_worker_queue_depth_bucket{le="0"} 2
gestyle_worker_queue_depth_bucket{le="1"} 4
gestyle_worker_queue_depth_bucket{le="+Inf"} 4
gestyle_process_cpu_seconds_total 4 1700000000000
)";

TEST(ServerMetricsTest, ParsesSamplesByNameAndSortedLabels) {
  absl::StatusOr<MetricSamples> m = ParseMetricsPage(
      "a{z=\"1\",b=\"q\\\"x\"} 3\nb 2.5e-3\n# comment\n\nc{le=\"+Inf\"} "
      "+Inf\n");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ((*m)["a"]["b=\"q\"x\",z=\"1\""], 3);
  EXPECT_DOUBLE_EQ((*m)["b"][""], 2.5e-3);
  EXPECT_TRUE(std::isinf((*m)["c"]["le=\"+Inf\""]));
}

TEST(ServerMetricsTest, MalformedLineNamesItsNumber) {
  absl::StatusOr<MetricSamples> m = ParseMetricsPage("a 1\nb{x=\"1\" 2\n");
  ASSERT_FALSE(m.ok());
  EXPECT_THAT(m.status().message(), HasSubstr("line 2"));
  EXPECT_FALSE(ParseMetricsPage("a one\n").ok());
}

TEST(ServerMetricsTest, HistogramDeltaInterpolatesWithinBuckets) {
  const MetricSamples before = *ParseMetricsPage(kBefore);
  const MetricSamples after = *ParseMetricsPage(kAfter);
  const std::vector<HistogramDelta> stages =
      HistogramsSince(before, after, "gestyle_stream_stage_seconds");
  ASSERT_EQ(stages.size(), 1u);
  const HistogramDelta& d = stages[0];
  EXPECT_EQ(d.label, "stage=\"model\"");
  // 100 new samples: 50 in (1, 2], 40 in (2, 4], 10 above 4.
  EXPECT_EQ(d.count, 100);
  EXPECT_DOUBLE_EQ(d.mean, 2.5);
  EXPECT_DOUBLE_EQ(d.p50, 2.0);  // rank 50: the top of (1, 2]
  EXPECT_DOUBLE_EQ(d.p90, 4.0);  // rank 90: the top of (2, 4]
  EXPECT_DOUBLE_EQ(d.p99, 4.0);  // in +Inf: the largest finite bound
  EXPECT_TRUE(HistogramsSince(before, after, "absent").empty());
}

TEST(ServerMetricsTest, ServerViewTakesDepthsAndCpuOverTheInterval) {
  const ServerView v =
      ServerViewSince(*ParseMetricsPage(kBefore), *ParseMetricsPage(kAfter));
  ASSERT_EQ(v.stages.size(), 1u);
  ASSERT_EQ(v.queue_depth.size(), 1u);
  EXPECT_EQ(v.queue_depth[0].label, "");
  EXPECT_EQ(v.queue_depth[0].count, 4);
  // Rank 2 of 4 is the last sample at depth 0.
  EXPECT_DOUBLE_EQ(v.queue_depth[0].p50, 0);
  // Rank 3.96 is 98% of the way through the (0, 1] bucket.
  EXPECT_DOUBLE_EQ(v.queue_depth[0].p99, 0.98);
  EXPECT_TRUE(v.writes_flight.empty());
  EXPECT_DOUBLE_EQ(v.cpu_seconds, 2.5);
}

TEST(ServerMetricsTest, FetchFromAClosedPortIsUnavailable) {
  absl::StatusOr<std::string> page = FetchMetricsPage("127.0.0.1:1");
  ASSERT_FALSE(page.ok());
  EXPECT_EQ(page.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(page.status().message(), HasSubstr("127.0.0.1:1"));
  EXPECT_EQ(FetchMetricsPage("nocolon").status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace gestyle::client
