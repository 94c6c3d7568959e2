// gestyle-server: serves a model over gRPC (see proto/gestyle/v1).
#include <pthread.h>
#include <signal.h>

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "gestyle/memory.h"
#include "gestyle/model/model.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "log.h"
#include "metrics.h"
#include "model_info.h"
#include "service.h"
#include "style_registry.h"

ABSL_FLAG(std::string, listen, "127.0.0.1:50051", "address to listen on");
ABSL_FLAG(std::string, model, GESTYLE_DEFAULT_MODEL,
          "model file (safetensors); see also --random-init");
ABSL_FLAG(int64_t, random_init, -1,
          "serve a deterministic random model with this seed instead of "
          "--model (tests and benchmarks)");
ABSL_FLAG(std::string, styles_dir, GESTYLE_DEFAULT_STYLES,
          "styles registered at start ('' for none): each *.bvh in it is a "
          "style named by its stem, each subfolder one style library (named "
          "by the folder) of the *.bvh in it");
ABSL_FLAG(std::string, bank_dir, "",
          "directory persisting registered styles (shared by replicas; "
          "verified against their ids on every load)");
ABSL_FLAG(int64_t, bank_dir_max_bytes, 0,
          "quota for --bank-dir (0: none): over it, whole styles are "
          "deleted from it, least recently used first (clients register "
          "them again); the --styles-dir styles are kept");
ABSL_FLAG(int, max_streams, 4096, "concurrent Stylize streams");
ABSL_FLAG(int64_t, bank_cache_bytes, 256ll << 20,
          "memory for cached style banks (LRU)");
ABSL_FLAG(absl::Duration, idle_timeout, absl::Seconds(60),
          "end a stream that sends nothing for this long");
ABSL_FLAG(int64_t, max_unsent_bytes, 1 << 20,
          "per stream: output waiting to be written beyond which the server "
          "stops reading the stream's input until half of it has gone out");
ABSL_FLAG(int, stream_window_bytes, 1 << 20,
          "HTTP/2 receive window per stream (BDP probing off, so it bounds "
          "the input buffered for a stream the server has stopped reading; "
          "0 = gRPC's adaptive windows)");
ABSL_FLAG(int, max_message_bytes, 16 << 20, "largest message received");
ABSL_FLAG(int64_t, max_style_bytes, 64ll << 20,
          "largest style accepted: the bytes of all its clips");
ABSL_FLAG(int, workers, 2, "threads for model work");
ABSL_FLAG(int, clip_workers, 1,
          "threads for StylizeClip (whole-clip work, kept off the streams' "
          "--workers and run at a lower priority)");
ABSL_FLAG(int, clip_queue, 4,
          "StylizeClip calls that may wait for a --clip-workers thread; more "
          "are refused with RESOURCE_EXHAUSTED");
ABSL_FLAG(std::string, metrics_listen, "127.0.0.1:9464",
          "HTTP address for Prometheus /metrics ('' to disable; port 0 "
          "picks a free port)");
ABSL_FLAG(std::string, tls_cert, "", "PEM server certificate (enables TLS)");
ABSL_FLAG(std::string, tls_key, "", "PEM private key of --tls-cert");
ABSL_FLAG(std::string, tls_client_ca, "",
          "PEM CA bundle: require and verify client certificates (mTLS)");
ABSL_FLAG(std::string, auth_token_file, "",
          "file holding a bearer token every RPC must present");
ABSL_FLAG(std::string, health_listen, "",
          "extra plaintext address serving only gRPC health checks (for "
          "probes when --tls-cert is set)");
ABSL_FLAG(bool, echo, false,
          "benchmarking only: Stylize streams return their poses unchanged, "
          "with no model work (the transport ceiling)");
ABSL_FLAG(absl::Duration, drain_timeout, absl::Seconds(20),
          "on SIGTERM, how long open streams may take to finish before "
          "they are cancelled");

namespace {

absl::StatusOr<std::string> ReadFile(const std::string& flag,
                                     const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    return absl::NotFoundError(
        absl::StrCat("--", flag, ": cannot read ", path));
  std::ostringstream text;
  text << in.rdbuf();
  return std::move(text).str();
}

// Insecure on loopback by default; TLS (and mTLS) when certificates are
// given.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> Credentials() {
  const std::string cert = absl::GetFlag(FLAGS_tls_cert);
  const std::string key = absl::GetFlag(FLAGS_tls_key);
  const std::string ca = absl::GetFlag(FLAGS_tls_client_ca);
  if (cert.empty() != key.empty()) {
    return absl::InvalidArgumentError("--tls-cert and --tls-key go together");
  }
  if (cert.empty()) {
    if (!ca.empty()) {
      return absl::InvalidArgumentError("--tls-client-ca needs --tls-cert");
    }
    return grpc::InsecureServerCredentials();
  }
  grpc::SslServerCredentialsOptions options;
  grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
  absl::StatusOr<std::string> cert_pem = ReadFile("tls-cert", cert);
  if (!cert_pem.ok()) return cert_pem.status();
  absl::StatusOr<std::string> key_pem = ReadFile("tls-key", key);
  if (!key_pem.ok()) return key_pem.status();
  pair.cert_chain = *cert_pem;
  pair.private_key = *key_pem;
  options.pem_key_cert_pairs.push_back(pair);
  if (!ca.empty()) {
    absl::StatusOr<std::string> ca_pem = ReadFile("tls-client-ca", ca);
    if (!ca_pem.ok()) return ca_pem.status();
    options.pem_root_certs = *ca_pem;
    options.client_certificate_request =
        GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  }
  return grpc::SslServerCredentials(options);
}

}  // namespace

int main(int argc, char** argv) {
  // SIGINT/SIGTERM are blocked before any thread starts (every thread
  // inherits the mask) and taken synchronously by sigwait below: no signal
  // can arrive before the server is ready to drain, and no handler runs in
  // signal context.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  // Before any thread: freed memory stays for reuse (memory.h), so a
  // StylizeClip does not fault its buffers in afresh.
  gestyle::KeepFreedMemory();

  absl::SetProgramUsageMessage(
      "gestyle-server [--listen ADDR] [--model M | --random-init SEED] ...");
  // Flags are documented with dashes (--styles-dir); absl spells them with
  // underscores. Accept both.
  std::vector<std::string> args(argv, argv + argc);
  std::vector<char*> arg_ptrs;
  for (std::string& a : args) {
    if (a.rfind("--", 0) == 0) {
      const size_t end = std::min(a.find('='), a.size());
      std::replace(a.begin() + 2, a.begin() + end, '-', '_');
    }
    arg_ptrs.push_back(a.data());
  }
  absl::ParseCommandLine(static_cast<int>(arg_ptrs.size()), arg_ptrs.data());
  using gestyle::model::Model;

  std::shared_ptr<const Model> model;
  if (absl::GetFlag(FLAGS_random_init) >= 0) {
    model = std::make_shared<const Model>(Model::RandomInit(
        static_cast<uint64_t>(absl::GetFlag(FLAGS_random_init))));
  } else {
    absl::StatusOr<Model> loaded = Model::Load(absl::GetFlag(FLAGS_model));
    if (!loaded.ok()) {
      std::fprintf(stderr, "gestyle-server: %s\n",
                   std::string(loaded.status().message()).c_str());
      return 1;
    }
    model = std::make_shared<const Model>(*std::move(loaded));
  }
  absl::StatusOr<gestyle::motion::Skeleton> skeleton =
      gestyle::server::ModelSkeleton(*model);
  if (!skeleton.ok()) {
    std::fprintf(stderr, "gestyle-server: %s\n",
                 std::string(skeleton.status().message()).c_str());
    return 1;
  }

  gestyle::server::StyleRegistry::Options registry_options;
  registry_options.bank_dir = absl::GetFlag(FLAGS_bank_dir);
  registry_options.max_bytes = absl::GetFlag(FLAGS_bank_cache_bytes);
  registry_options.max_clip_bytes = absl::GetFlag(FLAGS_max_style_bytes);
  if (const int64_t quota = absl::GetFlag(FLAGS_bank_dir_max_bytes);
      quota != 0) {
    if (quota < 0 || registry_options.bank_dir.empty() ||
        static_cast<uint64_t>(quota) < registry_options.max_clip_bytes) {
      std::fprintf(
          stderr,
          "gestyle-server: --bank-dir-max-bytes: %lld needs "
          "--bank-dir and at least --max-style-bytes (%llu)\n",
          static_cast<long long>(quota),
          static_cast<unsigned long long>(registry_options.max_clip_bytes));
      return 1;
    }
    registry_options.bank_dir_max_bytes = static_cast<uint64_t>(quota);
  }
  gestyle::server::StyleRegistry registry(model, registry_options);
  {
    std::vector<std::string> skipped;
    const int loaded = registry.LoadBankDirectory(&skipped);
    for (const std::string& why : skipped) {
      gestyle::server::LogEvent("bank_skipped", {{"reason", why}});
    }
    if (loaded > 0) {
      gestyle::server::LogEvent("banks_loaded",
                                {{"dir", registry_options.bank_dir},
                                 {"styles", static_cast<int64_t>(loaded)}});
    }
  }
  if (const std::string dir = absl::GetFlag(FLAGS_styles_dir); !dir.empty()) {
    if (absl::Status s = registry.RegisterDirectory(dir); !s.ok()) {
      std::fprintf(stderr, "gestyle-server: --styles-dir: %s\n",
                   std::string(s.message()).c_str());
      return 1;
    }
  }

  gestyle::server::ServiceOptions options;
  options.max_streams = absl::GetFlag(FLAGS_max_streams);
  options.idle_timeout = absl::GetFlag(FLAGS_idle_timeout);
  options.max_unsent_bytes = absl::GetFlag(FLAGS_max_unsent_bytes);
  if (options.max_unsent_bytes < 1) {
    std::fprintf(stderr,
                 "gestyle-server: --max-unsent-bytes: %lld is not "
                 "positive\n",
                 static_cast<long long>(options.max_unsent_bytes));
    return 1;
  }
  if (options.idle_timeout <= absl::ZeroDuration()) {
    std::fprintf(stderr,
                 "gestyle-server: --idle-timeout: %s is not "
                 "positive\n",
                 absl::FormatDuration(options.idle_timeout).c_str());
    return 1;
  }
  options.workers = std::max(1, absl::GetFlag(FLAGS_workers));
  options.echo = absl::GetFlag(FLAGS_echo);
  options.clip_workers = absl::GetFlag(FLAGS_clip_workers);
  options.clip_queue = absl::GetFlag(FLAGS_clip_queue);
  if (options.clip_workers < 1 || options.clip_queue < 1) {
    std::fprintf(stderr,
                 "gestyle-server: --clip-workers (%d) and --clip-queue (%d) "
                 "must be at least 1\n",
                 options.clip_workers, options.clip_queue);
    return 1;
  }
  if (const std::string file = absl::GetFlag(FLAGS_auth_token_file);
      !file.empty()) {
    absl::StatusOr<std::string> token = ReadFile("auth-token-file", file);
    if (!token.ok()) {
      std::fprintf(stderr, "gestyle-server: %s\n",
                   std::string(token.status().message()).c_str());
      return 1;
    }
    options.auth_token = std::string(absl::StripAsciiWhitespace(*token));
    if (options.auth_token.empty()) {
      std::fprintf(stderr, "gestyle-server: --auth-token-file: %s is empty\n",
                   file.c_str());
      return 1;
    }
  }
  absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> credentials =
      Credentials();
  if (!credentials.ok()) {
    std::fprintf(stderr, "gestyle-server: %s\n",
                 std::string(credentials.status().message()).c_str());
    return 1;
  }
  gestyle::server::GestyleServiceImpl service(model, *skeleton, &registry,
                                              options);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(absl::GetFlag(FLAGS_listen), *credentials, &port);
  builder.SetMaxReceiveMessageSize(absl::GetFlag(FLAGS_max_message_bytes));
  if (const int window = absl::GetFlag(FLAGS_stream_window_bytes); window > 0) {
    // Backpressure has to reach the client: with adaptive (BDP) windows
    // the transport keeps accepting many MB for a stream that is not read.
    builder.AddChannelArgument(GRPC_ARG_HTTP2_BDP_PROBE, 0);
    builder.AddChannelArgument(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, window);
  } else if (window < 0) {
    std::fprintf(stderr,
                 "gestyle-server: --stream-window-bytes: %d is "
                 "negative\n",
                 window);
    return 1;
  }
  if (!options.auth_token.empty()) {
    // Reflection (and anything else but health) needs the token too;
    // GestyleService checks it itself.
    std::vector<
        std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>>
        interceptors;
    interceptors.push_back(
        gestyle::server::RequireTokenInterceptorFactory(options.auth_token));
    builder.experimental().SetInterceptorCreators(std::move(interceptors));
  }
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || port == 0) {
    std::fprintf(stderr, "gestyle-server: cannot listen on %s\n",
                 absl::GetFlag(FLAGS_listen).c_str());
    return 1;
  }
  // Probes cannot present client certificates: a second, plaintext server
  // answering only health checks (its own default health service).
  std::unique_ptr<grpc::Server> health_server;
  if (const std::string addr = absl::GetFlag(FLAGS_health_listen);
      !addr.empty()) {
    grpc::ServerBuilder health_builder;
    int health_port = 0;
    health_builder.AddListeningPort(addr, grpc::InsecureServerCredentials(),
                                    &health_port);
    health_server = health_builder.BuildAndStart();
    if (health_server == nullptr || health_port == 0) {
      std::fprintf(stderr,
                   "gestyle-server: cannot listen on --health-listen %s\n",
                   addr.c_str());
      return 1;
    }
    std::printf("gestyle-server health on port %d\n", health_port);
  }
  std::unique_ptr<gestyle::server::MetricsServer> metrics;
  if (const std::string addr = absl::GetFlag(FLAGS_metrics_listen);
      !addr.empty()) {
    absl::StatusOr<std::unique_ptr<gestyle::server::MetricsServer>> started =
        gestyle::server::MetricsServer::Start(addr, &service);
    if (!started.ok()) {
      std::fprintf(stderr, "gestyle-server: --metrics-listen: %s\n",
                   std::string(started.status().message()).c_str());
      return 1;
    }
    metrics = *std::move(started);
    std::printf("gestyle-server metrics on port %d\n", metrics->port());
  }
  // Tests and scripts parse this line to learn the bound port (":0" binds
  // any free port).
  std::printf("gestyle-server listening on port %d (model %s, %zu styles)\n",
              port, model->id().c_str(), registry.List().size());
  std::fflush(stdout);

  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  // Drain: new streams are refused with UNAVAILABLE (clients retry
  // elsewhere) and readiness fails so load balancers stop sending; open
  // streams finish until the deadline, then whatever is left is cancelled.
  service.BeginDrain();
  server->GetHealthCheckService()->SetServingStatus(false);
  if (health_server)
    health_server->GetHealthCheckService()->SetServingStatus(false);
  const absl::Time deadline = absl::Now() + absl::GetFlag(FLAGS_drain_timeout);
  gestyle::server::LogEvent(
      "draining",
      {{"active_streams", service.counters().active_streams.load()}});
  while (service.counters().active_streams.load() > 0 &&
         absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(20));
  }
  const int64_t cancelled = service.counters().active_streams.load();
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
  server->Wait();
  if (health_server) health_server->Shutdown();
  gestyle::server::LogEvent("stopped", {{"cancelled_streams", cancelled}});
  return 0;
}
