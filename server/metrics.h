// Prometheus metrics: counters the service updates lock-free on its hot
// path, turned into metric families only when scraped.
#ifndef GESTYLE_SERVER_METRICS_H_
#define GESTYLE_SERVER_METRICS_H_

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace gestyle::server {

class GestyleServiceImpl;

// Fixed-bucket latency histogram; Observe is wait-free.
class LatencyHistogram {
 public:
  static constexpr std::array<double, 14> kBounds = {
      0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01,
      0.02,   0.05,    0.1,    0.25,  0.5,    1.0,   2.5};

  void Observe(double seconds);

  struct Snapshot {
    std::array<uint64_t, kBounds.size() + 1> counts{};  // last = +Inf
    uint64_t count = 0;
    double sum_seconds = 0;
  };
  Snapshot Read() const;

 private:
  std::array<std::atomic<uint64_t>, kBounds.size() + 1> counts_{};
  std::atomic<uint64_t> sum_nanos_{0};
};

// Serves /metrics over HTTP on `address` ("127.0.0.1:9464"); port 0 picks a
// free port, reported by port().
class MetricsServer {
 public:
  static absl::StatusOr<std::unique_ptr<MetricsServer>> Start(
      const std::string& address, GestyleServiceImpl* service);
  ~MetricsServer();
  int port() const;

 private:
  struct Impl;
  explicit MetricsServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_METRICS_H_
