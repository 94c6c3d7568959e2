// Latency histogram for load tests: log-linear buckets (exact below 128 us,
// then 128 buckets per power of two, so a bucket is < 0.8% wide), recorded
// lock-free from any thread, read through snapshots so that an interval's
// distribution is the difference of two snapshots.
#ifndef GESTYLE_CLIENT_LATENCY_H_
#define GESTYLE_CLIENT_LATENCY_H_

#include <array>
#include <atomic>
#include <cstdint>
#include <vector>

namespace gestyle::client {

class HistogramSnapshot {
 public:
  HistogramSnapshot() = default;

  int64_t count() const { return count_; }
  // Mean of the recorded values (exact), 0 when empty.
  double mean_micros() const;
  // Largest recorded value: exact for a full snapshot, the bucket bound for
  // a difference of snapshots.
  int64_t max_micros() const { return max_; }
  // The value below which a share q in [0, 1] of the recordings lie: the
  // upper bound of the bucket holding rank ceil(q * count), capped at the
  // maximum. 0 when empty.
  int64_t Percentile(double q) const;
  // Recordings at or below `micros`, at bucket resolution: the buckets
  // whose upper bound is at most `micros`.
  int64_t CountAtMost(int64_t micros) const;
  // The smallest recording at bucket resolution (the upper bound of the
  // lowest non-empty bucket, capped at the maximum); 0 when empty.
  int64_t min_micros() const;

  // What was recorded after `earlier` (a snapshot of the same histogram).
  HistogramSnapshot Since(const HistogramSnapshot& earlier) const;

 private:
  friend class LatencyHistogram;
  std::vector<int64_t> counts_;
  int64_t count_ = 0;
  int64_t sum_ = 0;
  int64_t max_ = 0;
};

class LatencyHistogram {
 public:
  static constexpr int kLinear = 128;  // exact buckets, and per power of two
  static constexpr int kMaxExponent = 40;  // values are capped at 2^41 us
  static constexpr int kBuckets = kLinear * (kMaxExponent - 6 + 1);

  // Negative values count as 0.
  void Record(int64_t micros);
  HistogramSnapshot Snapshot() const;

  static int Bucket(int64_t micros);
  // Largest value that falls in bucket `index`.
  static int64_t BucketUpperBound(int index);

 private:
  std::array<std::atomic<int64_t>, kBuckets> counts_{};
  std::atomic<int64_t> count_{0};
  std::atomic<int64_t> sum_{0};
  std::atomic<int64_t> max_{0};
};

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_LATENCY_H_
