#include "latency.h"

#include <algorithm>
#include <bit>
#include <cmath>

namespace gestyle::client {
namespace {

constexpr int64_t kCap =
    (int64_t{1} << (LatencyHistogram::kMaxExponent + 1)) - 1;

}  // namespace

int LatencyHistogram::Bucket(int64_t micros) {
  const int64_t v = std::clamp<int64_t>(micros, 0, kCap);
  if (v < kLinear) return static_cast<int>(v);
  // v in [2^e, 2^(e+1)), e >= 7: 128 sub-buckets of width 2^(e-7).
  const int e = std::bit_width(static_cast<uint64_t>(v)) - 1;
  const int sub = static_cast<int>(v >> (e - 7)) - kLinear;
  return kLinear + (e - 7) * kLinear + sub;
}

int64_t LatencyHistogram::BucketUpperBound(int index) {
  if (index < kLinear) return index;
  const int e = (index - kLinear) / kLinear + 7;
  const int64_t sub = (index - kLinear) % kLinear;
  return ((kLinear + sub + 1) << (e - 7)) - 1;
}

void LatencyHistogram::Record(int64_t micros) {
  const int64_t v = std::clamp<int64_t>(micros, 0, kCap);
  counts_[Bucket(v)].fetch_add(1, std::memory_order_relaxed);
  count_.fetch_add(1, std::memory_order_relaxed);
  sum_.fetch_add(v, std::memory_order_relaxed);
  int64_t seen = max_.load(std::memory_order_relaxed);
  while (v > seen &&
         !max_.compare_exchange_weak(seen, v, std::memory_order_relaxed)) {
  }
}

HistogramSnapshot LatencyHistogram::Snapshot() const {
  HistogramSnapshot s;
  s.counts_.resize(kBuckets);
  int64_t total = 0;
  for (int i = 0; i < kBuckets; ++i) {
    s.counts_[i] = counts_[i].load(std::memory_order_relaxed);
    total += s.counts_[i];
  }
  // Concurrent recording may have advanced the totals past the buckets read;
  // the bucket sum is what percentiles rank against.
  s.count_ = total;
  s.sum_ = sum_.load(std::memory_order_relaxed);
  s.max_ = max_.load(std::memory_order_relaxed);
  return s;
}

double HistogramSnapshot::mean_micros() const {
  return count_ == 0 ? 0.0 : static_cast<double>(sum_) / count_;
}

int64_t HistogramSnapshot::Percentile(double q) const {
  if (count_ == 0) return 0;
  const double clamped = std::clamp(q, 0.0, 1.0);
  const int64_t rank = std::max<int64_t>(
      1,
      static_cast<int64_t>(std::ceil(clamped * static_cast<double>(count_))));
  int64_t seen = 0;
  for (size_t i = 0; i < counts_.size(); ++i) {
    seen += counts_[i];
    if (seen >= rank) {
      return std::min(LatencyHistogram::BucketUpperBound(static_cast<int>(i)),
                      max_);
    }
  }
  return max_;
}

int64_t HistogramSnapshot::CountAtMost(int64_t micros) const {
  int64_t n = 0;
  for (size_t i = 0; i < counts_.size(); ++i) {
    if (LatencyHistogram::BucketUpperBound(static_cast<int>(i)) > micros) break;
    n += counts_[i];
  }
  return n;
}

int64_t HistogramSnapshot::min_micros() const {
  for (size_t i = 0; i < counts_.size(); ++i) {
    if (counts_[i] > 0) {
      return std::min(LatencyHistogram::BucketUpperBound(static_cast<int>(i)),
                      max_);
    }
  }
  return 0;
}

HistogramSnapshot HistogramSnapshot::Since(
    const HistogramSnapshot& earlier) const {
  HistogramSnapshot d;
  d.counts_.resize(counts_.size());
  int64_t top = -1;
  for (size_t i = 0; i < counts_.size(); ++i) {
    const int64_t before = i < earlier.counts_.size() ? earlier.counts_[i] : 0;
    d.counts_[i] = counts_[i] - before;
    d.count_ += d.counts_[i];
    if (d.counts_[i] > 0) top = static_cast<int64_t>(i);
  }
  d.sum_ = sum_ - earlier.sum_;
  d.max_ =
      top < 0
          ? 0
          : std::min(LatencyHistogram::BucketUpperBound(static_cast<int>(top)),
                     max_);
  return d;
}

}  // namespace gestyle::client
