#include "metrics.h"

#include <netdb.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle_version.inc"  // GESTYLE_VERSION, GESTYLE_GIT_DESCRIBE
#include "log.h"
#include "prometheus/collectable.h"
#include "prometheus/exposer.h"
#include "prometheus/metric_family.h"
#include "service.h"

namespace gestyle::server {

Histogram::Histogram(std::span<const double> bounds)
    : bounds_(bounds), counts_(bounds.size() + 1) {}

void Histogram::Observe(double value, uint64_t n) {
  size_t i = 0;
  while (i < bounds_.size() && value > bounds_[i]) ++i;
  counts_[i].fetch_add(n, std::memory_order_relaxed);
  sum_.fetch_add(value * static_cast<double>(n), std::memory_order_relaxed);
}

Histogram::Snapshot Histogram::Read() const {
  Snapshot s;
  s.counts.reserve(counts_.size());
  for (const std::atomic<uint64_t>& c : counts_) {
    s.counts.push_back(c.load(std::memory_order_relaxed));
    s.count += s.counts.back();
  }
  s.sum = sum_.load(std::memory_order_relaxed);
  return s;
}

namespace {

// grpc_type of each of kHandledMethods (go-grpc-prometheus).
constexpr const char* kHandledTypes[7] = {
    "client_stream", "unary", "unary", "unary",
    "bidi_stream",   "unary", "unary"};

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

// One histogram family; each entry is a `stage` label value (empty: no
// label) and its histogram.
prometheus::MetricFamily HistogramFamily(
    const std::string& name, const std::string& help,
    std::initializer_list<std::pair<std::string, const Histogram*>> series) {
  prometheus::MetricFamily f{name, help, prometheus::MetricType::Histogram, {}};
  for (const auto& [stage, histogram] : series) {
    const Histogram::Snapshot h = histogram->Read();
    prometheus::ClientMetric m;
    if (!stage.empty()) m.label.push_back({"stage", stage});
    uint64_t cumulative = 0;
    for (size_t i = 0; i < histogram->bounds().size(); ++i) {
      cumulative += h.counts[i];
      m.histogram.bucket.push_back({cumulative, histogram->bounds()[i]});
    }
    cumulative += h.counts.back();
    m.histogram.bucket.push_back({cumulative, INFINITY});
    m.histogram.sample_count = h.count;
    m.histogram.sample_sum = h.sum;
    f.metric.push_back(std::move(m));
  }
  return f;
}

// The process's CPU time, resident memory and file descriptors, under the
// names Prometheus client libraries give them (prometheus-cpp has no
// process collector): read from getrusage and /proc/self at each scrape.
void AppendProcessMetrics(std::vector<prometheus::MetricFamily>* out) {
  using prometheus::MetricType;
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const double cpu =
      static_cast<double>(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
      static_cast<double>(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec) *
          1e-6;
  // gestyle-client --server-metrics reads the first name.
  out->push_back(Scalar("gestyle_process_cpu_seconds_total",
                        "CPU time the server process has used (user + system)",
                        MetricType::Counter, cpu));
  out->push_back(Scalar("process_cpu_seconds_total",
                        "Total user and system CPU time spent in seconds",
                        MetricType::Counter, cpu));
  // statm: size resident ... in pages.
  std::ifstream statm("/proc/self/statm");
  uint64_t size_pages = 0, resident_pages = 0;
  if (statm >> size_pages >> resident_pages) {
    const double page = static_cast<double>(sysconf(_SC_PAGESIZE));
    out->push_back(Scalar("process_resident_memory_bytes",
                          "Resident memory size in bytes", MetricType::Gauge,
                          static_cast<double>(resident_pages) * page));
    out->push_back(Scalar("process_virtual_memory_bytes",
                          "Virtual memory size in bytes", MetricType::Gauge,
                          static_cast<double>(size_pages) * page));
  }
  std::error_code error;
  int64_t fds = 0;
  for (std::filesystem::directory_iterator it("/proc/self/fd", error), end;
       !error && it != end; it.increment(error)) {
    ++fds;
  }
  if (!error) {
    // The iterator's own descriptor is among those listed.
    out->push_back(Scalar("process_open_fds", "Number of open file descriptors",
                          MetricType::Gauge, static_cast<double>(fds - 1)));
  }
  rlimit files{};
  if (getrlimit(RLIMIT_NOFILE, &files) == 0) {
    out->push_back(
        Scalar("process_max_fds", "Maximum number of open file descriptors",
               MetricType::Gauge, static_cast<double>(files.rlim_cur)));
  }
}

// The RPCs ended with an error by status code, and gRPC's handled RPCs.
void AppendRpcFamilies(const ServiceCounters& c,
                       std::vector<prometheus::MetricFamily>* out) {
  using prometheus::MetricType;
  prometheus::MetricFamily errors{"gestyle_errors_total",
                                  "RPCs ended with an error, by status code",
                                  MetricType::Counter,
                                  {}};
  for (int code = 1; code < 17; ++code) {
    prometheus::ClientMetric m;
    m.label.push_back({"code", StatusCodeName(code)});
    m.counter.value = static_cast<double>(c.errors[code].load());
    errors.metric.push_back(std::move(m));
  }
  out->push_back(std::move(errors));

  // The go-grpc-prometheus names and labels, so existing dashboards and
  // alerts read them.
  prometheus::MetricFamily handled{
      "grpc_server_handled_total",
      "RPCs completed on the server, regardless of success or failure",
      MetricType::Counter,
      {}};
  for (int method = 0; method < 7; ++method) {
    for (int code = 0; code < 17; ++code) {
      const int64_t n = c.handled[method][code].load();
      // Every method's OK series always; the others once they happen.
      if (n == 0 && code != 0) continue;
      prometheus::ClientMetric m;
      m.label.push_back({"grpc_code", StatusCodeName(code)});
      m.label.push_back({"grpc_method", kHandledMethods[method]});
      m.label.push_back({"grpc_service", kServiceName});
      m.label.push_back({"grpc_type", kHandledTypes[method]});
      m.counter.value = static_cast<double>(n);
      handled.metric.push_back(std::move(m));
    }
  }
  out->push_back(std::move(handled));
}

// The build and each model served.
void AppendModelFamilies(GestyleServiceImpl* service, const ServiceCounters& c,
                         std::vector<prometheus::MetricFamily>* out) {
  using prometheus::MetricType;
  prometheus::MetricFamily build{
      "gestyle_build_info",
      "Always 1: the server's version (as --version prints it), the git "
      "description of its source and the model it serves",
      MetricType::Gauge,
      {}};
  {
    prometheus::ClientMetric m;
    m.label.push_back({"model_id", service->model()->id()});
    m.label.push_back({"revision", GESTYLE_GIT_DESCRIBE});
    m.label.push_back({"version", GESTYLE_VERSION});
    m.gauge.value = 1;
    build.metric.push_back(std::move(m));
  }
  out->push_back(std::move(build));

  // Each model served (issue 32: the default and the real-time one), with
  // its stated latency and the streams that chose it.
  prometheus::MetricFamily models{
      "gestyle_model_info",
      "Always 1 per model served: its name (StreamConfig.model), id, "
      "geometry and algorithmic latency at 60 fps and lookahead 0",
      MetricType::Gauge,
      {}};
  prometheus::MetricFamily model_streams{"gestyle_model_streams_total",
                                         "Stylize streams started, by model",
                                         MetricType::Counter,
                                         {}};
  const std::vector<NamedModel>& served = service->models();
  for (size_t i = 0; i < served.size(); ++i) {
    const model::Model& m = *served[i].model;
    prometheus::ClientMetric info;
    info.label.push_back({"geometry", model::GeometryName(m.geometry())});
    info.label.push_back(
        {"latency_frames",
         std::to_string(stylize::ModelLatencyFrames(0, m.geometry()))});
    info.label.push_back({"model", served[i].name});
    info.label.push_back({"model_id", m.id()});
    info.gauge.value = 1;
    models.metric.push_back(std::move(info));
    prometheus::ClientMetric streams;
    streams.label.push_back({"model", served[i].name});
    streams.counter.value = static_cast<double>(c.streams_by_model[i].load());
    model_streams.metric.push_back(std::move(streams));
  }
  out->push_back(std::move(models));
  out->push_back(std::move(model_streams));
}

// The latency and stage histograms.
void AppendLatencyHistograms(const ServiceCounters& c,
                             std::vector<prometheus::MetricFamily>* out) {
  out->push_back(HistogramFamily(
      "gestyle_frame_latency_seconds",
      "Server-added latency per output frame: from the arrival of the input "
      "block that completed it to its hand-over for writing",
      {{{}, &c.frame_latency}}));
  out->push_back(HistogramFamily(
      "gestyle_frame_residence_seconds",
      "Per output frame: from the arrival of the input block holding that "
      "frame to the write of its output done. Beside the server's work "
      "(gestyle_frame_latency_seconds) it holds the model's algorithmic "
      "latency (the frames it waits for), the queues and the write",
      {{{}, &c.frame_residence}}));
  out->push_back(HistogramFamily(
      "gestyle_stream_stage_seconds",
      "Where a stream's server time goes. queued: input block read -> its "
      "worker task starts; configure: the config's task (style, session); "
      "model: a block's task (checks, model, hand-over); "
      "write_wait: output handed over -> its write starts; write: write "
      "started -> done; total: per output frame, read of the input block "
      "that completed it -> its write done",
      {{"queued", &c.stage_queued},
       {"configure", &c.stage_configure},
       {"model", &c.stage_model},
       {"write_wait", &c.stage_write_wait},
       {"write", &c.stage_write},
       {"total", &c.stage_total}}));
  out->push_back(HistogramFamily(
      "gestyle_worker_queue_depth",
      "Stream tasks already waiting for a worker, seen by each new task",
      {{{}, &c.worker_queue}}));
  out->push_back(HistogramFamily(
      "gestyle_writes_in_flight",
      "Streams with a write in flight, seen by each write as it starts",
      {{{}, &c.writes_in_flight}}));
}

// The style bank's cache and directory.
void AppendBankMetrics(const RegistryStats& bank,
                       std::vector<prometheus::MetricFamily>* out) {
  using prometheus::MetricType;
  out->push_back(Scalar("gestyle_bank_cache_hits_total",
                        "Style bank lookups served from memory",
                        MetricType::Counter, bank.hits));
  out->push_back(
      Scalar("gestyle_bank_cache_misses_total",
             "Style bank lookups not in memory (rebuilt or not found)",
             MetricType::Counter, bank.misses));
  out->push_back(Scalar("gestyle_bank_cache_evictions_total",
                        "Style banks evicted", MetricType::Counter,
                        bank.evictions));
  out->push_back(Scalar("gestyle_bank_cache_bytes",
                        "Memory held by cached style banks", MetricType::Gauge,
                        bank.bytes));
  out->push_back(Scalar("gestyle_styles", "Registered styles",
                        MetricType::Gauge, bank.styles));
  out->push_back(Scalar("gestyle_bank_dir_evictions_total",
                        "Styles deleted from --bank-dir for its quota",
                        MetricType::Counter, bank.disk_evictions));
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
    AppendRpcFamilies(c, &out);
    AppendModelFamilies(service_, c, &out);
    AppendLatencyHistograms(c, &out);
    AppendProcessMetrics(&out);
    out.push_back(Scalar("gestyle_writes_in_flight_now",
                         "Streams with a write in flight", MetricType::Gauge,
                         c.writes_in_flight_now.load()));
    AppendBankMetrics(bank, &out);
    return out;
  }

 private:
  GestyleServiceImpl* const service_;
};

// Why binding `address` ("host:port", "[v6]:port" or "port") fails, found
// by trying it: "port 9464 is in use (Address already in use)".
std::string WhyBindFails(const std::string& address) {
  std::string host, port = address;
  if (const size_t colon = address.rfind(':'); colon != std::string::npos) {
    host = address.substr(0, colon);
    port = address.substr(colon + 1);
  }
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  if (const int error = getaddrinfo(host.empty() ? nullptr : host.c_str(),
                                    port.c_str(), &hints, &found);
      error != 0) {
    return absl::StrCat("cannot resolve it (", gai_strerror(error), ")");
  }
  std::string why = "the address could not be bound";
  for (const addrinfo* a = found; a != nullptr; a = a->ai_next) {
    const int fd = socket(a->ai_family, a->ai_socktype, a->ai_protocol);
    if (fd < 0) continue;
    const int on = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &on, sizeof(on));
    const bool bound = bind(fd, a->ai_addr, a->ai_addrlen) == 0;
    const int error = errno;
    close(fd);
    if (!bound) {
      why = error == EADDRINUSE
                ? absl::StrCat("port ", port, " is in use (", strerror(error),
                               ")")
                : absl::StrCat("cannot bind it (", strerror(error), ")");
      break;
    }
  }
  freeaddrinfo(found);
  return why;
}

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
    // civetweb's own message says only "null context when constructing
    // CivetServer" (issue 29 item 14): say why the bind failed.
    return absl::UnavailableError(
        absl::StrCat("cannot serve metrics on ", address, ": ",
                     WhyBindFails(address), " (civetweb: ", e.what(), ")"));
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
