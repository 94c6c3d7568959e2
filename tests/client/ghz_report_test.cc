#include "ghz_report.h"

#include <cstdint>
#include <string>

#include "absl/time/time.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "latency.h"
#include "load.h"

namespace gestyle::client {
namespace {

TEST(GhzReportTest, CodeNamesAreGoSpelling) {
  EXPECT_EQ(GhzCodeName("OK"), "OK");
  EXPECT_EQ(GhzCodeName("UNAVAILABLE"), "Unavailable");
  EXPECT_EQ(GhzCodeName("DEADLINE_EXCEEDED"), "DeadlineExceeded");
  EXPECT_EQ(GhzCodeName("INVALID_ARGUMENT"), "InvalidArgument");
}

TEST(GhzReportTest, FramesAreRequestsAndDurationsAreNanoseconds) {
  LatencyHistogram h;
  for (int i = 1; i <= 100; ++i) h.Record(i * 100);  // 0.1 .. 10 ms
  LoadReport r;
  r.options.streams = 3;
  r.options.duration_seconds = 2;
  r.options.connect.server = "127.0.0.1:1";
  r.wall_seconds = 2.5;
  r.latency = h.Snapshot();
  r.latency_frames = 21;
  r.latency_seconds = 0.35;
  r.errors["UNAVAILABLE"] = 1;
  r.error_messages["UNAVAILABLE"] = "replica gone";

  const nlohmann::json g = GhzReportJson(
      r, absl::FromUnixSeconds(1700000000));  // 2023-11-14T22:13:20Z
  EXPECT_EQ(g.at("date"), "2023-11-14T22:13:20Z");
  EXPECT_EQ(g.at("count"), 101);
  EXPECT_EQ(g.at("total"), int64_t{2'500'000'000});
  EXPECT_EQ(g.at("slowest"), int64_t{10'000'000});
  EXPECT_EQ(g.at("average"), int64_t{5'050'000});
  EXPECT_EQ(g.at("fastest"), int64_t{100'000});
  EXPECT_DOUBLE_EQ(g.at("rps").get<double>(), 101 / 2.5);
  EXPECT_EQ(g.at("statusCodeDistribution"),
            nlohmann::json({{"OK", 100}, {"Unavailable", 1}}));
  EXPECT_EQ(g.at("errorDistribution"),
            nlohmann::json(
                {{"rpc error: code = Unavailable desc = replica gone", 1}}));
  const nlohmann::json& d = g.at("latencyDistribution");
  ASSERT_EQ(d.size(), 7u);
  EXPECT_EQ(d[0].at("percentage"), 10);
  // The histogram's resolution: < 0.8% of the value above 128 us.
  EXPECT_NEAR(d[2].at("latency").get<double>(), 5e6, 5e6 * 0.008);
  EXPECT_NEAR(d[6].at("latency").get<double>(), 9.9e6, 9.9e6 * 0.008);
  const nlohmann::json& hist = g.at("histogram");
  ASSERT_EQ(hist.size(), 11u);
  EXPECT_DOUBLE_EQ(hist[0].at("mark").get<double>(), 100e-6);
  EXPECT_DOUBLE_EQ(hist[10].at("mark").get<double>(), 10e-3);
  int64_t counted = 0;
  double frequency = 0;
  for (const nlohmann::json& b : hist) {
    counted += b.at("count").get<int64_t>();
    frequency += b.at("frequency").get<double>();
  }
  EXPECT_EQ(counted, 100);
  EXPECT_NEAR(frequency, 1.0, 1e-12);
  EXPECT_EQ(g.at("options").at("concurrency"), 3);
  EXPECT_EQ(g.at("options").at("duration"), int64_t{2'000'000'000});
  EXPECT_TRUE(g.at("details").is_array());
  EXPECT_THAT(g.at("tags").at("gestyle.latency").get<std::string>(),
              ::testing::HasSubstr("beyond the algorithmic latency"));
}

}  // namespace
}  // namespace gestyle::client
