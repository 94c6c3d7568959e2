// gestyle-server: serves a model over gRPC (see proto/gestyle/v1).
#include <algorithm>
#include <csignal>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "gestyle/model/model.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "log.h"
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
          "BVH clips registered as styles at start ('' for none)");
ABSL_FLAG(std::string, bank_dir, "",
          "directory persisting registered style clips (shared by replicas)");
ABSL_FLAG(int, max_streams, 4096, "concurrent Stylize streams");
ABSL_FLAG(int64_t, bank_cache_bytes, 256ll << 20,
          "memory for cached style banks (LRU)");
ABSL_FLAG(absl::Duration, idle_timeout, absl::Seconds(60),
          "end a stream that sends nothing for this long");
ABSL_FLAG(int, max_message_bytes, 16 << 20, "largest message received");
ABSL_FLAG(int64_t, max_style_bytes, 64ll << 20, "largest style clip accepted");
ABSL_FLAG(int, workers, 2, "threads for model work");
ABSL_FLAG(absl::Duration, drain_timeout, absl::Seconds(20),
          "on SIGTERM, how long open streams may take to finish before "
          "they are cancelled");

namespace {

absl::Notification* g_shutdown = nullptr;

void OnSignal(int) {
  if (g_shutdown != nullptr && !g_shutdown->HasBeenNotified()) {
    g_shutdown->Notify();
  }
}

}  // namespace

int main(int argc, char** argv) {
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
  options.workers = std::max(1, absl::GetFlag(FLAGS_workers));
  gestyle::server::GestyleServiceImpl service(model, *skeleton, &registry,
                                              options);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(absl::GetFlag(FLAGS_listen),
                           grpc::InsecureServerCredentials(), &port);
  builder.SetMaxReceiveMessageSize(absl::GetFlag(FLAGS_max_message_bytes));
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || port == 0) {
    std::fprintf(stderr, "gestyle-server: cannot listen on %s\n",
                 absl::GetFlag(FLAGS_listen).c_str());
    return 1;
  }
  // Tests and scripts parse this line to learn the bound port (":0" binds
  // any free port).
  std::printf("gestyle-server listening on port %d (model %s, %zu styles)\n",
              port, model->id().c_str(), registry.List().size());
  std::fflush(stdout);

  absl::Notification shutdown;
  g_shutdown = &shutdown;
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  shutdown.WaitForNotification();
  // Drain: new streams are refused with UNAVAILABLE (clients retry
  // elsewhere) and readiness fails so load balancers stop sending; open
  // streams finish until the deadline, then whatever is left is cancelled.
  service.BeginDrain();
  server->GetHealthCheckService()->SetServingStatus(false);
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
  gestyle::server::LogEvent("stopped", {{"cancelled_streams", cancelled}});
  return 0;
}
