#include "latency.h"

#include <algorithm>
#include <random>
#include <thread>
#include <vector>

#include "gtest/gtest.h"

namespace gestyle::client {
namespace {

TEST(LatencyHistogramTest, BucketsAreContiguousAndNarrow) {
  int64_t previous = -1;
  for (int i = 0; i < LatencyHistogram::kBuckets; ++i) {
    const int64_t upper = LatencyHistogram::BucketUpperBound(i);
    ASSERT_GT(upper, previous) << i;
    // Every value of the bucket maps back to it.
    ASSERT_EQ(LatencyHistogram::Bucket(previous + 1), i);
    ASSERT_EQ(LatencyHistogram::Bucket(upper), i);
    if (previous >= 128) {
      ASSERT_LE(static_cast<double>(upper - previous) / (previous + 1),
                1.0 / 128);
    }
    previous = upper;
  }
  EXPECT_EQ(LatencyHistogram::Bucket(-5), 0);
  EXPECT_EQ(LatencyHistogram::Bucket(int64_t{1} << 60),
            LatencyHistogram::kBuckets - 1);
}

TEST(LatencyHistogramTest, PercentilesMatchExactRanksWithinABucket) {
  std::mt19937_64 rng(3);
  std::lognormal_distribution<double> dist(7.0, 1.5);  // ~1 ms, long tail
  LatencyHistogram h;
  std::vector<int64_t> values;
  for (int i = 0; i < 100000; ++i) {
    values.push_back(static_cast<int64_t>(dist(rng)));
    h.Record(values.back());
  }
  std::sort(values.begin(), values.end());
  const HistogramSnapshot s = h.Snapshot();
  ASSERT_EQ(s.count(), 100000);
  EXPECT_EQ(s.max_micros(), values.back());
  for (double q : {0.0, 0.5, 0.9, 0.99, 0.999, 1.0}) {
    const size_t rank =
        std::max<size_t>(1, static_cast<size_t>(std::ceil(q * values.size())));
    const int64_t exact = values[rank - 1];
    const int64_t got = s.Percentile(q);
    EXPECT_GE(got, exact) << q;
    EXPECT_LE(got, exact + exact / 128 + 1) << q;
  }
  double sum = 0;
  for (int64_t v : values) sum += v;
  EXPECT_NEAR(s.mean_micros(), sum / values.size(), 1e-6);
}

TEST(LatencyHistogramTest, SinceIsolatesAnInterval) {
  LatencyHistogram h;
  for (int i = 0; i < 1000; ++i) h.Record(100);
  const HistogramSnapshot before = h.Snapshot();
  for (int i = 0; i < 10; ++i) h.Record(50'000);
  const HistogramSnapshot interval = h.Snapshot().Since(before);
  EXPECT_EQ(interval.count(), 10);
  EXPECT_GE(interval.Percentile(0.5), 50'000);
  EXPECT_LE(interval.Percentile(0.5), 50'000 + 50'000 / 128);
  EXPECT_NEAR(interval.mean_micros(), 50'000, 1e-9);
  EXPECT_EQ(HistogramSnapshot().Percentile(0.5), 0);
}

TEST(LatencyHistogramTest, ConcurrentRecordingLosesNothing) {
  LatencyHistogram h;
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&h, t] {
      for (int i = 0; i < 20000; ++i) h.Record(t * 1000 + i % 997);
    });
  }
  for (std::thread& t : threads) t.join();
  const HistogramSnapshot s = h.Snapshot();
  EXPECT_EQ(s.count(), 80000);
  EXPECT_EQ(s.max_micros(), 3000 + 996);
}

}  // namespace
}  // namespace gestyle::client
