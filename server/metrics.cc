#include "metrics.h"

#include <cmath>
#include <exception>
#include <vector>

#include "absl/strings/str_cat.h"
#include "prometheus/collectable.h"
#include "prometheus/exposer.h"
#include "prometheus/metric_family.h"
#include "service.h"

namespace gestyle::server {

void LatencyHistogram::Observe(double seconds) {
  size_t i = 0;
  while (i < kBounds.size() && seconds > kBounds[i]) ++i;
  counts_[i].fetch_add(1, std::memory_order_relaxed);
  sum_nanos_.fetch_add(static_cast<uint64_t>(std::max(0.0, seconds) * 1e9),
                       std::memory_order_relaxed);
}

LatencyHistogram::Snapshot LatencyHistogram::Read() const {
  Snapshot s;
  for (size_t i = 0; i < counts_.size(); ++i) {
    s.counts[i] = counts_[i].load(std::memory_order_relaxed);
    s.count += s.counts[i];
  }
  s.sum_seconds = sum_nanos_.load(std::memory_order_relaxed) * 1e-9;
  return s;
}

namespace {

constexpr const char* kCodeNames[17] = {"OK",
                                        "CANCELLED",
                                        "UNKNOWN",
                                        "INVALID_ARGUMENT",
                                        "DEADLINE_EXCEEDED",
                                        "NOT_FOUND",
                                        "ALREADY_EXISTS",
                                        "PERMISSION_DENIED",
                                        "RESOURCE_EXHAUSTED",
                                        "FAILED_PRECONDITION",
                                        "ABORTED",
                                        "OUT_OF_RANGE",
                                        "UNIMPLEMENTED",
                                        "INTERNAL",
                                        "UNAVAILABLE",
                                        "DATA_LOSS",
                                        "UNAUTHENTICATED"};

prometheus::MetricFamily Scalar(const std::string& name,
                                const std::string& help,
                                prometheus::MetricType type, double value) {
  prometheus::MetricFamily f{name, help, type, {}};
  prometheus::ClientMetric m;
  if (type == prometheus::MetricType::Counter) {
    m.counter.value = value;
  } else {
    m.gauge.value = value;
  }
  f.metric.push_back(std::move(m));
  return f;
}

class ServiceCollector : public prometheus::Collectable {
 public:
  explicit ServiceCollector(GestyleServiceImpl* service) : service_(service) {}

  std::vector<prometheus::MetricFamily> Collect() const override {
    using prometheus::MetricType;
    const ServiceCounters& c = service_->counters();
    const RegistryStats bank = service_->registry().stats();
    std::vector<prometheus::MetricFamily> out;
    out.push_back(Scalar("gestyle_active_streams", "Open Stylize streams",
                         MetricType::Gauge, c.active_streams.load()));
    out.push_back(Scalar("gestyle_streams_total", "Stylize streams started",
                         MetricType::Counter, c.streams_total.load()));
    out.push_back(Scalar("gestyle_frames_in_total", "Pose frames received",
                         MetricType::Counter, c.frames_in.load()));
    out.push_back(Scalar("gestyle_frames_out_total", "Stylized frames sent",
                         MetricType::Counter, c.frames_out.load()));

    prometheus::MetricFamily errors{"gestyle_errors_total",
                                    "RPCs ended with an error, by status code",
                                    MetricType::Counter,
                                    {}};
    for (int code = 1; code < 17; ++code) {
      prometheus::ClientMetric m;
      m.label.push_back({"code", kCodeNames[code]});
      m.counter.value = static_cast<double>(c.errors[code].load());
      errors.metric.push_back(std::move(m));
    }
    out.push_back(std::move(errors));

    const LatencyHistogram::Snapshot h = c.frame_latency.Read();
    prometheus::MetricFamily latency{
        "gestyle_frame_latency_seconds",
        "Server-added latency per output frame: from the arrival of the input "
        "block that completed it to its hand-over for writing",
        MetricType::Histogram,
        {}};
    prometheus::ClientMetric hm;
    uint64_t cumulative = 0;
    for (size_t i = 0; i < LatencyHistogram::kBounds.size(); ++i) {
      cumulative += h.counts[i];
      hm.histogram.bucket.push_back({cumulative, LatencyHistogram::kBounds[i]});
    }
    cumulative += h.counts.back();
    hm.histogram.bucket.push_back({cumulative, INFINITY});
    hm.histogram.sample_count = h.count;
    hm.histogram.sample_sum = h.sum_seconds;
    latency.metric.push_back(std::move(hm));
    out.push_back(std::move(latency));

    out.push_back(Scalar("gestyle_bank_cache_hits_total",
                         "Style bank lookups served from memory",
                         MetricType::Counter, bank.hits));
    out.push_back(
        Scalar("gestyle_bank_cache_misses_total",
               "Style bank lookups not in memory (rebuilt or not found)",
               MetricType::Counter, bank.misses));
    out.push_back(Scalar("gestyle_bank_cache_evictions_total",
                         "Style banks evicted", MetricType::Counter,
                         bank.evictions));
    out.push_back(Scalar("gestyle_bank_cache_bytes",
                         "Memory held by cached style banks", MetricType::Gauge,
                         bank.bytes));
    out.push_back(Scalar("gestyle_styles", "Registered styles",
                         MetricType::Gauge, bank.styles));
    out.push_back(Scalar("gestyle_bank_dir_evictions_total",
                         "Styles deleted from --bank-dir for its quota",
                         MetricType::Counter, bank.disk_evictions));
    return out;
  }

 private:
  GestyleServiceImpl* const service_;
};

}  // namespace

struct MetricsServer::Impl {
  std::unique_ptr<prometheus::Exposer> exposer;
  std::shared_ptr<ServiceCollector> collector;
};

absl::StatusOr<std::unique_ptr<MetricsServer>> MetricsServer::Start(
    const std::string& address, GestyleServiceImpl* service) {
  auto impl = std::make_unique<Impl>();
  try {
    // civetweb throws when it cannot bind; nothing else here throws.
    impl->exposer = std::make_unique<prometheus::Exposer>(address, 2);
  } catch (const std::exception& e) {
    return absl::UnavailableError(
        absl::StrCat("cannot serve metrics on ", address, ": ", e.what()));
  }
  impl->collector = std::make_shared<ServiceCollector>(service);
  impl->exposer->RegisterCollectable(impl->collector, "/metrics");
  return std::unique_ptr<MetricsServer>(new MetricsServer(std::move(impl)));
}

MetricsServer::MetricsServer(std::unique_ptr<Impl> impl)
    : impl_(std::move(impl)) {}
MetricsServer::~MetricsServer() = default;

int MetricsServer::port() const {
  std::vector<int> ports = impl_->exposer->GetListeningPorts();
  return ports.empty() ? 0 : ports.front();
}

}  // namespace gestyle::server
