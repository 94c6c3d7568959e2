// gestyle-server: serves a model over gRPC (see proto/gestyle/v1).
#include <pthread.h>
#include <signal.h>

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "gestyle/memory.h"
#include "gestyle/model/model.h"
#include "gestyle/options/options.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "log.h"
#include "memory_trim.h"
#include "metrics.h"
#include "model_info.h"
#include "service.h"
#include "style_registry.h"

namespace {

using gestyle::options::Option;

// Every flag is spelt with dashes; the underscored spelling absl flags took
// (--styles_dir) is still accepted.
Option Flag(std::string name, std::string value_name, std::string help,
            std::string default_value = "") {
  std::string underscored = name;
  std::replace(underscored.begin(), underscored.end(), '-', '_');
  std::vector<std::string> aliases;
  if (underscored != name) aliases.push_back(underscored);
  return Option{.name = std::move(name),
                .value_name = std::move(value_name),
                .help = std::move(help),
                .default_value = std::move(default_value),
                .aliases = std::move(aliases)};
}

constexpr int kMaxWorkers = 256;

// Where the server listens and which models it serves.
std::vector<Option> ServedFlags() {
  return {
      Flag("listen", "ADDR", "address to listen on", "127.0.0.1:50051"),
      Flag("model", "FILE", "model file (safetensors); see also --random-init",
           GESTYLE_DEFAULT_MODEL),
      Flag("realtime-model", "FILE",
           "the low-latency model served beside --model as "
           "StreamConfig.model \"realtime\" ('' for none; with "
           "--random-init, a causal random model of that seed)",
           GESTYLE_DEFAULT_REALTIME_MODEL),
      Flag("random-init", "SEED",
           "serve a deterministic random model with this seed "
           "instead of --model (tests and benchmarks)"),
  };
}

// The styles registered at start and the directory that persists them.
std::vector<Option> StyleStoreFlags() {
  return {
      Flag("styles-dir", "DIR",
           "styles registered at start ('' for none): each *.bvh in "
           "it is a style named by its stem, each subfolder one "
           "style library (named by the folder) of the *.bvh in it",
           GESTYLE_DEFAULT_STYLES),
      Flag("bank-dir", "DIR",
           "directory persisting registered styles (verified "
           "against their ids on every load), locked by this "
           "server (replicas sharing one: --bank-dir-shared)"),
      Flag("bank-dir-shared", "",
           "with --bank-dir: servers that share the directory on "
           "purpose (replicas on one volume) each give this; "
           "without it a server takes the directory alone and "
           "refuses to start while another server uses it"),
      Flag("bank-dir-max-bytes", "N",
           "quota for --bank-dir (0: none): over it, whole styles "
           "are deleted from it, least recently used first (clients "
           "register them again); the --styles-dir styles are kept",
           "0"),
  };
}

// What one stream, message or style may hold, and how many streams run.
std::vector<Option> StreamLimitFlags() {
  return {
      Flag("max-streams", "N", "concurrent Stylize streams", "4096"),
      Flag("bank-cache-bytes", "N", "memory for cached style banks (LRU)",
           absl::StrCat(256ll << 20)),
      Flag("idle-timeout", "DURATION",
           "end a stream that sends nothing for this long", "60s"),
      Flag("max-unsent-bytes", "N",
           "per stream: output waiting to be written beyond which "
           "the server stops reading the stream's input until half "
           "of it has gone out",
           absl::StrCat(1 << 20)),
      Flag("max-stream-bytes", "N",
           "per stream: the most a pose block and its output may "
           "hold; a larger block is refused with RESOURCE_EXHAUSTED "
           "(a stream holds at most about this plus "
           "--max-unsent-bytes)",
           absl::StrCat(4 << 20)),
      Flag("stream-window-bytes", "N",
           "HTTP/2 receive window per stream (BDP probing off, so it "
           "bounds the input buffered for a stream the server has "
           "stopped reading; 0 = gRPC's adaptive windows)",
           absl::StrCat(1 << 20)),
      Flag("max-message-bytes", "N", "largest message received",
           absl::StrCat(16 << 20)),
      Flag("max-style-bytes", "N",
           "largest style accepted: the bytes of all its clips",
           absl::StrCat(64ll << 20)),
  };
}

// The thread pools, their queues, and the bounds on open uploads.
std::vector<Option> WorkerFlags() {
  return {
      Flag("workers", "N",
           absl::StrCat("threads for model work, 1..", kMaxWorkers), "2"),
      Flag("inline-frames", "N",
           "pose blocks of at most N frames are processed on the "
           "gRPC thread that read them, not handed to a worker (0: "
           "all on workers)",
           "16"),
      Flag("clip-workers", "N",
           absl::StrCat("threads for StylizeClip (whole-clip work, "
                        "kept off the streams' --workers and run at "
                        "a lower priority), 1..",
                        kMaxWorkers),
           "1"),
      Flag("clip-queue", "N",
           "StylizeClip calls that may wait for a --clip-workers "
           "thread; more are refused with RESOURCE_EXHAUSTED",
           "4"),
      Flag("setup-workers", "N",
           absl::StrCat("threads for stream set-up (a config's "
                        "skeleton_bvh, a style's bank) and GetStyle, "
                        "kept off the streams' --workers, 1..",
                        kMaxWorkers),
           "1"),
      Flag("register-workers", "N",
           absl::StrCat("threads for RegisterStyle's parse and build "
                        "(kept off --workers, run at a lower "
                        "priority), 1..",
                        kMaxWorkers),
           "1"),
      Flag("register-queue", "N",
           "uploaded styles that may wait for a --register-workers "
           "thread; more are refused with RESOURCE_EXHAUSTED",
           "8"),
      Flag("max-uploads", "N",
           "RegisterStyle calls open at once; more are refused with "
           "RESOURCE_EXHAUSTED",
           "16"),
      Flag("max-upload-bytes", "N",
           "clip bytes all open RegisterStyle calls may hold between "
           "them (at least --max-style-bytes); a chunk past it is "
           "refused with RESOURCE_EXHAUSTED",
           absl::StrCat(256ll << 20)),
      Flag("upload-timeout", "DURATION",
           "a RegisterStyle that has not half-closed this long after "
           "it began (or sent nothing for --idle-timeout) is "
           "cancelled with DEADLINE_EXCEEDED and not registered",
           "120s"),
  };
}

// Metrics and health endpoints, TLS and bearer tokens.
std::vector<Option> AccessFlags() {
  return {
      Flag("metrics-listen", "ADDR",
           "HTTP address for Prometheus /metrics ('' to disable; "
           "port 0 picks a free port)",
           "127.0.0.1:9464"),
      Flag("tls-cert", "PEM", "server certificate (enables TLS)"),
      Flag("tls-key", "PEM", "private key of --tls-cert"),
      Flag("tls-client-ca", "PEM",
           "CA bundle: require and verify client certificates "
           "(mTLS)"),
      Flag("auth-token-file", "FILE",
           "bearer tokens, one a line: 'admin TOKEN', 'read TOKEN' "
           "or a lone TOKEN (admin); every RPC must present one, "
           "and a read token may not delete or rename styles"),
      Flag("health-listen", "ADDR",
           "extra plaintext address serving only gRPC health checks "
           "(for probes when --tls-cert is set)"),
  };
}

// Benchmarking only: the transport ceiling without model work.
std::vector<Option> BenchmarkFlags() {
  return {
      Flag("echo", "",
           "benchmarking only: Stylize streams return their poses "
           "unchanged, with no model work (the transport ceiling)"),
      Flag("echo-work-us", "US",
           "benchmarking only, with --echo: microseconds of the "
           "thread's CPU time spent busy per echoed frame where the "
           "model would run (the ceiling for a model of that cost)",
           "0"),
  };
}

// Every flag, in the order --help lists them.
std::vector<Option> ServerFlags() {
  std::vector<Option> all;
  for (std::vector<Option> group :
       {ServedFlags(), StyleStoreFlags(), StreamLimitFlags(), WorkerFlags(),
        AccessFlags(), BenchmarkFlags()}) {
    all.insert(all.end(), std::make_move_iterator(group.begin()),
               std::make_move_iterator(group.end()));
  }
  all.push_back(Flag("drain-timeout", "DURATION",
                     "on SIGTERM, how long open streams may take to finish "
                     "before they are cancelled",
                     "20s"));
  all.push_back(Flag("malloc-trim-interval", "DURATION",
                     "how often the server looks whether all its streams have "
                     "ended, to give the heap's free pages back to the kernel "
                     "then (malloc_trim; 0: never); freed memory is otherwise "
                     "kept for reuse, and the resident size keeps the "
                     "high-water marks of every load before",
                     "1s"));
  return all;
}

const gestyle::options::Command& ServerCommand() {
  static const gestyle::options::Command* const command =
      new gestyle::options::Command(
          "gestyle-server",
          "gestyle-server [--listen ADDR] [--model M | --random-init SEED] "
          "[--styles-dir DIR] [options]",
          ServerFlags(), "", "Serves a gestyle model over gRPC (gestyle.v1).");
  return *command;
}

// The settings the flags give, each checked against its range.
struct Settings {
  std::string listen;
  std::string model;
  std::string realtime_model;         // empty: none
  bool realtime_model_given = false;  // else a missing default file is none
  int64_t random_init = -1;           // < 0: --model
  std::string styles_dir;
  std::string bank_dir;
  bool bank_dir_shared = false;
  int64_t bank_dir_max_bytes = 0;
  int64_t max_streams = 0;
  int64_t bank_cache_bytes = 0;
  absl::Duration idle_timeout;
  int64_t max_unsent_bytes = 0;
  int64_t max_stream_bytes = 0;
  int64_t setup_workers = 0;
  int64_t register_workers = 0;
  int64_t register_queue = 0;
  int64_t max_uploads = 0;
  int64_t max_upload_bytes = 0;
  absl::Duration upload_timeout;
  int64_t stream_window_bytes = 0;
  int64_t max_message_bytes = 0;
  int64_t max_style_bytes = 0;
  int64_t workers = 0;
  int64_t clip_workers = 0;
  int64_t inline_frames = 0;
  int64_t clip_queue = 0;
  std::string metrics_listen;
  std::string tls_cert;
  std::string tls_key;
  std::string tls_client_ca;
  std::string auth_token_file;
  std::string health_listen;
  bool echo = false;
  double echo_work_us = 0;
  absl::Duration drain_timeout;
  absl::Duration malloc_trim_interval;  // zero: never
};

// InvalidArgument naming the flag and its range for a bad value.
absl::StatusOr<Settings> SettingsFrom(const gestyle::options::Values& v) {
  constexpr int64_t kMaxInt = std::numeric_limits<int>::max();
  constexpr int64_t kMaxInt64 = std::numeric_limits<int64_t>::max();
  Settings s;
  s.listen = v.GetOr("listen", "127.0.0.1:50051");
  s.model = v.GetOr("model", GESTYLE_DEFAULT_MODEL);
  s.realtime_model = v.GetOr("realtime-model", GESTYLE_DEFAULT_REALTIME_MODEL);
  s.realtime_model_given = v.Has("realtime-model");
  s.styles_dir = v.GetOr("styles-dir", GESTYLE_DEFAULT_STYLES);
  s.bank_dir = v.GetOr("bank-dir", "");
  s.metrics_listen = v.GetOr("metrics-listen", "127.0.0.1:9464");
  s.tls_cert = v.GetOr("tls-cert", "");
  s.tls_key = v.GetOr("tls-key", "");
  s.tls_client_ca = v.GetOr("tls-client-ca", "");
  s.auth_token_file = v.GetOr("auth-token-file", "");
  s.health_listen = v.GetOr("health-listen", "");
  s.echo = v.Has("echo");
  s.bank_dir_shared = v.Has("bank-dir-shared");
  if (s.bank_dir_shared && s.bank_dir.empty()) {
    return absl::InvalidArgumentError("--bank-dir-shared needs --bank-dir");
  }
  const struct {
    const char* name;
    int64_t* out;
    int64_t fallback, min, max;
  } ints[] = {
      {"random-init", &s.random_init, -1, 0, kMaxInt64},
      {"bank-dir-max-bytes", &s.bank_dir_max_bytes, 0, 0, kMaxInt64},
      {"max-streams", &s.max_streams, 4096, 1, kMaxInt},
      {"bank-cache-bytes", &s.bank_cache_bytes, 256ll << 20, 0, kMaxInt64},
      {"max-unsent-bytes", &s.max_unsent_bytes, 1 << 20, 1, kMaxInt64},
      {"max-stream-bytes", &s.max_stream_bytes, 4 << 20, 64 << 10, kMaxInt64},
      {"setup-workers", &s.setup_workers, 1, 1, kMaxWorkers},
      {"register-workers", &s.register_workers, 1, 1, kMaxWorkers},
      {"register-queue", &s.register_queue, 8, 1, kMaxInt},
      {"max-uploads", &s.max_uploads, 16, 1, kMaxInt},
      {"max-upload-bytes", &s.max_upload_bytes, 256ll << 20, 1, kMaxInt64},
      {"stream-window-bytes", &s.stream_window_bytes, 1 << 20, 0, kMaxInt},
      {"max-message-bytes", &s.max_message_bytes, 16 << 20, 1, kMaxInt},
      {"max-style-bytes", &s.max_style_bytes, 64ll << 20, 1, kMaxInt64},
      {"workers", &s.workers, 2, 1, kMaxWorkers},
      {"clip-workers", &s.clip_workers, 1, 1, kMaxWorkers},
      {"inline-frames", &s.inline_frames, 16, 0, 4096},
      {"clip-queue", &s.clip_queue, 4, 1, kMaxInt},
  };
  for (const auto& i : ints) {
    absl::StatusOr<int64_t> value = v.GetInt(i.name, i.fallback, i.min, i.max);
    if (!value.ok()) return value.status();
    *i.out = *value;
  }
  absl::StatusOr<double> work = v.GetDouble("echo-work-us", 0, 0, 1000);
  if (!work.ok()) return work.status();
  s.echo_work_us = *work;
  if (s.echo_work_us > 0 && !s.echo) {
    return absl::InvalidArgumentError(
        "--echo-work-us: only with --echo (it replaces the model work)");
  }
  absl::StatusOr<absl::Duration> idle =
      v.GetDuration("idle-timeout", absl::Seconds(60), absl::Nanoseconds(1));
  if (!idle.ok()) return idle.status();
  s.idle_timeout = *idle;
  absl::StatusOr<absl::Duration> drain =
      v.GetDuration("drain-timeout", absl::Seconds(20), absl::ZeroDuration());
  if (!drain.ok()) return drain.status();
  s.drain_timeout = *drain;
  absl::StatusOr<absl::Duration> trim = v.GetDuration(
      "malloc-trim-interval", absl::Seconds(1), absl::ZeroDuration());
  if (!trim.ok()) return trim.status();
  s.malloc_trim_interval = *trim;
  absl::StatusOr<absl::Duration> upload =
      v.GetDuration("upload-timeout", absl::Seconds(120), absl::Nanoseconds(1));
  if (!upload.ok()) return upload.status();
  s.upload_timeout = *upload;
  if (s.max_upload_bytes < s.max_style_bytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("--max-upload-bytes: ", s.max_upload_bytes,
                     " is below --max-style-bytes (", s.max_style_bytes,
                     "), so the largest style could never be uploaded"));
  }
  return s;
}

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
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> Credentials(
    const Settings& settings) {
  const std::string& cert = settings.tls_cert;
  const std::string& key = settings.tls_key;
  const std::string& ca = settings.tls_client_ca;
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

// A start-up failure as a log line (level error) and the exit status 1.
int StartupFailed(absl::string_view message) {
  gestyle::server::LogEvent(gestyle::server::LogLevel::kError, "startup_failed",
                            {{"message", std::string(message)}});
  return 1;
}

// --model, or the random model of --random-init.
absl::StatusOr<std::shared_ptr<const gestyle::model::Model>> LoadModel(
    const Settings& settings) {
  using gestyle::model::Model;
  if (settings.random_init >= 0) {
    return std::make_shared<const Model>(
        Model::RandomInit(static_cast<uint64_t>(settings.random_init)));
  }
  absl::StatusOr<Model> loaded = Model::Load(settings.model);
  if (!loaded.ok()) return loaded.status();
  return std::make_shared<const Model>(*std::move(loaded));
}

// The real-time model (issue 32), on the same skeleton and styles as
// `model`; null when there is none (a default file that is absent is only
// logged).
absl::StatusOr<std::shared_ptr<const gestyle::model::Model>> LoadRealtimeModel(
    const Settings& settings, const gestyle::model::Model& model) {
  using gestyle::model::Model;
  std::shared_ptr<const Model> realtime;
  std::error_code missing;
  if (!settings.realtime_model.empty() && !settings.realtime_model_given &&
      settings.random_init < 0 &&
      !std::filesystem::exists(settings.realtime_model, missing)) {
    gestyle::server::LogEvent("no_realtime_model",
                              {{"path", settings.realtime_model}});
  } else if (!settings.realtime_model.empty()) {
    if (settings.random_init >= 0) {
      realtime = std::make_shared<const Model>(
          Model::RandomInit(static_cast<uint64_t>(settings.random_init),
                            gestyle::model::Geometry::kCausal));
    } else {
      absl::StatusOr<Model> loaded = Model::Load(settings.realtime_model);
      if (!loaded.ok()) {
        return absl::InvalidArgumentError(
            absl::StrCat("--realtime-model: ", loaded.status().message()));
      }
      realtime = std::make_shared<const Model>(*std::move(loaded));
    }
    if (realtime->metadata().skeleton != model.metadata().skeleton) {
      return absl::InvalidArgumentError(absl::StrCat(
          "--realtime-model: skeleton '", realtime->metadata().skeleton,
          "' is not --model's '", model.metadata().skeleton, "'"));
    }
  }
  return realtime;
}

// The style registry's options from the flags; the bank directory quota
// must leave room for at least one clip.
absl::StatusOr<gestyle::server::StyleRegistry::Options> RegistryOptions(
    const Settings& settings) {
  gestyle::server::StyleRegistry::Options registry_options;
  registry_options.bank_dir = settings.bank_dir;
  registry_options.bank_dir_shared = settings.bank_dir_shared;
  registry_options.max_bytes = settings.bank_cache_bytes;
  registry_options.max_clip_bytes = settings.max_style_bytes;
  if (const int64_t quota = settings.bank_dir_max_bytes; quota != 0) {
    if (quota < 0 || registry_options.bank_dir.empty() ||
        static_cast<uint64_t>(quota) < registry_options.max_clip_bytes) {
      return absl::InvalidArgumentError(
          absl::StrCat("--bank-dir-max-bytes: ", quota,
                       " needs --bank-dir and at least --max-style-bytes (",
                       registry_options.max_clip_bytes, ")"));
    }
    registry_options.bank_dir_max_bytes = static_cast<uint64_t>(quota);
  }
  return registry_options;
}

// The styles served from the start: the bank directory's (locked before
// anything in it is read or written) and --styles-dir's.
absl::Status LoadStyles(const Settings& settings,
                        gestyle::server::StyleRegistry* registry) {
  if (absl::Status s = registry->LockBankDirectory(); !s.ok()) return s;
  std::vector<std::string> skipped;
  const int loaded = registry->LoadBankDirectory(&skipped);
  for (const std::string& why : skipped) {
    gestyle::server::LogEvent("bank_skipped", {{"reason", why}});
  }
  if (loaded > 0) {
    gestyle::server::LogEvent(
        "banks_loaded",
        {{"dir", settings.bank_dir}, {"styles", static_cast<int64_t>(loaded)}});
  }
  if (const std::string& dir = settings.styles_dir; !dir.empty()) {
    if (absl::Status s = registry->RegisterDirectory(dir); !s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--styles-dir: ", s.message()));
    }
  }
  return absl::OkStatus();
}

// The service's options from the flags, with the bearer tokens of
// --auth-token-file (warned about without TLS).
absl::StatusOr<gestyle::server::ServiceOptions> ServiceOptionsFrom(
    const Settings& settings) {
  gestyle::server::ServiceOptions options;
  options.max_streams = static_cast<int>(settings.max_streams);
  options.idle_timeout = settings.idle_timeout;
  options.max_unsent_bytes = settings.max_unsent_bytes;
  options.max_stream_bytes = settings.max_stream_bytes;
  options.setup_workers = static_cast<int>(settings.setup_workers);
  options.register_workers = static_cast<int>(settings.register_workers);
  options.register_queue = static_cast<int>(settings.register_queue);
  options.max_uploads = static_cast<int>(settings.max_uploads);
  options.max_upload_bytes = settings.max_upload_bytes;
  options.upload_timeout = settings.upload_timeout;
  options.workers = static_cast<int>(settings.workers);
  options.inline_max_frames = static_cast<int>(settings.inline_frames);
  options.echo = settings.echo;
  options.echo_work_us = settings.echo_work_us;
  options.clip_workers = static_cast<int>(settings.clip_workers);
  options.clip_queue = static_cast<int>(settings.clip_queue);
  if (const std::string& file = settings.auth_token_file; !file.empty()) {
    absl::StatusOr<std::string> text = ReadFile("auth-token-file", file);
    if (!text.ok()) return text.status();
    absl::StatusOr<std::vector<gestyle::server::AuthToken>> tokens =
        gestyle::server::ParseAuthTokens(*text);
    if (!tokens.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "--auth-token-file: ", file, ": ", tokens.status().message()));
    }
    options.auth_tokens = *std::move(tokens);
    if (settings.tls_cert.empty()) {
      // Accepted (loopback, or TLS ended by a proxy in front), but said.
      gestyle::server::LogEvent(
          gestyle::server::LogLevel::kWarning, "token_over_plaintext",
          {{"message",
            std::string("--auth-token-file without --tls-cert: clients send "
                        "the bearer token in plaintext, readable and "
                        "replayable by anyone on the path; set --tls-cert "
                        "and --tls-key unless TLS ends in front of the "
                        "server")}});
    }
  }
  return options;
}

// The gRPC server of `service` on --listen, started; null when it cannot
// listen. `*port` is the port bound.
std::unique_ptr<grpc::Server> StartServer(
    const Settings& settings,
    const std::shared_ptr<grpc::ServerCredentials>& credentials,
    const gestyle::server::ServiceOptions& options,
    gestyle::server::GestyleServiceImpl* service, int* port) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(settings.listen, credentials, port);
  builder.SetMaxReceiveMessageSize(
      static_cast<int>(settings.max_message_bytes));
  // gRPC binds with SO_REUSEPORT by default, so a second server on a port
  // in use started silently and took half its connections (issue 29 item
  // 14): refuse the port instead.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  if (const int window = static_cast<int>(settings.stream_window_bytes);
      window > 0) {
    // Backpressure has to reach the client: with adaptive (BDP) windows
    // the transport keeps accepting many MB for a stream that is not read.
    builder.AddChannelArgument(GRPC_ARG_HTTP2_BDP_PROBE, 0);
    builder.AddChannelArgument(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, window);
  }
  {
    std::vector<
        std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>>
        interceptors;
    // grpc_server_handled_total.
    interceptors.push_back(gestyle::server::HandledInterceptorFactory(
        &service->mutable_counters()));
    if (!options.auth_tokens.empty()) {
      // Reflection (and anything else but health) needs a token too;
      // GestyleService checks it itself.
      interceptors.push_back(
          gestyle::server::RequireTokenInterceptorFactory(options.auth_tokens));
    }
    builder.experimental().SetInterceptorCreators(std::move(interceptors));
  }
  builder.RegisterService(service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || *port == 0) return nullptr;
  // Health per service name too (grpc.health.v1: "" is the server, a
  // service's full name that service); SetServingStatus(false) on drain
  // turns every name NOT_SERVING.
  server->GetHealthCheckService()->SetServingStatus(
      gestyle::server::kServiceName, true);
  // And per model: "gestyle.v1.GestyleService/realtime".
  for (const gestyle::server::NamedModel& m : service->models()) {
    server->GetHealthCheckService()->SetServingStatus(
        absl::StrCat(gestyle::server::kServiceName, "/", m.name), true);
  }
  return server;
}

// Probes cannot present client certificates: a second, plaintext server
// answering only health checks (its own default health service) on
// --health-listen, started and announced; null without --health-listen.
absl::StatusOr<std::unique_ptr<grpc::Server>> StartHealthServer(
    const Settings& settings) {
  std::unique_ptr<grpc::Server> health_server;
  if (const std::string& addr = settings.health_listen; !addr.empty()) {
    grpc::ServerBuilder health_builder;
    int health_port = 0;
    health_builder.AddListeningPort(addr, grpc::InsecureServerCredentials(),
                                    &health_port);
    health_server = health_builder.BuildAndStart();
    if (health_server == nullptr || health_port == 0) {
      return absl::UnavailableError(
          absl::StrCat("cannot listen on --health-listen ", addr));
    }
    health_server->GetHealthCheckService()->SetServingStatus(
        gestyle::server::kServiceName, true);
    // On stdout too: the port hand-over for scripts and tests.
    gestyle::server::AnnounceEvent(
        "health_listening",
        {{"address", addr}, {"port", static_cast<int64_t>(health_port)}});
  }
  return health_server;
}

// The Prometheus endpoint on --metrics-listen, started and announced; null
// without --metrics-listen.
absl::StatusOr<std::unique_ptr<gestyle::server::MetricsServer>> StartMetrics(
    const Settings& settings, gestyle::server::GestyleServiceImpl* service) {
  std::unique_ptr<gestyle::server::MetricsServer> metrics;
  if (const std::string& addr = settings.metrics_listen; !addr.empty()) {
    absl::StatusOr<std::unique_ptr<gestyle::server::MetricsServer>> started =
        gestyle::server::MetricsServer::Start(addr, service);
    if (!started.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--metrics-listen: ", started.status().message()));
    }
    metrics = *std::move(started);
    gestyle::server::AnnounceEvent(
        "metrics_listening",
        {{"address", addr}, {"port", static_cast<int64_t>(metrics->port())}});
  }
  return metrics;
}

// Drain: new streams are refused with UNAVAILABLE (clients retry
// elsewhere) and readiness fails so load balancers stop sending; open
// streams finish until the deadline, then whatever is left is cancelled.
void DrainAndStop(const Settings& settings,
                  gestyle::server::GestyleServiceImpl* service,
                  grpc::Server* server, grpc::Server* health_server) {
  service->BeginDrain();
  server->GetHealthCheckService()->SetServingStatus(false);
  if (health_server)
    health_server->GetHealthCheckService()->SetServingStatus(false);
  const absl::Time deadline = absl::Now() + settings.drain_timeout;
  gestyle::server::LogEvent(
      "draining",
      {{"active_streams", service->counters().active_streams.load()}});
  while (service->counters().active_streams.load() > 0 &&
         absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(20));
  }
  const int64_t cancelled = service->counters().active_streams.load();
  if (cancelled > 0) {
    service->DrainDeadlinePassed();
    gestyle::server::LogEvent(
        gestyle::server::LogLevel::kWarning, "drain_deadline",
        {{"open_streams", cancelled},
         {"message", std::string("--drain-timeout passed: the open streams "
                                 "are cut (their clients see UNAVAILABLE)")}});
  }
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
  server->Wait();
  if (health_server) health_server->Shutdown();
  gestyle::server::LogEvent("stopped", {{"cancelled_streams", cancelled}});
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
#ifdef NDEBUG
  // Debian builds Abseil without NDEBUG, which leaves absl::Mutex's deadlock
  // detection on: every lock and unlock then updates one process-wide lock
  // graph (GraphCycles, 1.2% of the server's CPU at 1000 streams), a lock
  // shared by every stream. A release build of Abseil has it off.
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
#endif

  const gestyle::options::Command& command = ServerCommand();
  const absl::StatusOr<gestyle::options::Values> values =
      command.ParseArgv(argc, argv);
  if (std::optional<int> done = command.ExitEarly(values)) return *done;
  const absl::StatusOr<Settings> parsed = SettingsFrom(*values);
  if (!parsed.ok()) return command.UsageError(parsed.status().message());
  const Settings& settings = *parsed;
  // gRPC's own lines ("E1224 ... Handshake failed") as lines of the JSON
  // log, before the first gRPC call can log.
  gestyle::server::RouteGrpcLogsToLog();

  const absl::StatusOr<std::shared_ptr<const gestyle::model::Model>> model =
      LoadModel(settings);
  if (!model.ok()) return StartupFailed(model.status().message());
  absl::StatusOr<gestyle::motion::Skeleton> skeleton =
      gestyle::server::ModelSkeleton(**model);
  if (!skeleton.ok()) return StartupFailed(skeleton.status().message());
  const absl::StatusOr<std::shared_ptr<const gestyle::model::Model>> realtime =
      LoadRealtimeModel(settings, **model);
  if (!realtime.ok()) return StartupFailed(realtime.status().message());
  const absl::StatusOr<gestyle::server::StyleRegistry::Options>
      registry_options = RegistryOptions(settings);
  if (!registry_options.ok()) {
    return StartupFailed(registry_options.status().message());
  }
  gestyle::server::StyleRegistry registry(*model, *registry_options);
  if (absl::Status s = LoadStyles(settings, &registry); !s.ok()) {
    return StartupFailed(s.message());
  }
  absl::StatusOr<gestyle::server::ServiceOptions> options =
      ServiceOptionsFrom(settings);
  if (!options.ok()) return StartupFailed(options.status().message());
  absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> credentials =
      Credentials(settings);
  if (!credentials.ok()) return StartupFailed(credentials.status().message());
  if (*realtime != nullptr)
    options->other_models.push_back({"realtime", *realtime});
  gestyle::server::GestyleServiceImpl service(*model, *skeleton, &registry,
                                              *options);
  int port = 0;
  std::unique_ptr<grpc::Server> server =
      StartServer(settings, *credentials, *options, &service, &port);
  if (server == nullptr) {
    return StartupFailed(absl::StrCat("cannot listen on ", settings.listen,
                                      " (is another server using the port?)"));
  }
  absl::StatusOr<std::unique_ptr<grpc::Server>> health_server =
      StartHealthServer(settings);
  if (!health_server.ok()) {
    return StartupFailed(health_server.status().message());
  }
  absl::StatusOr<std::unique_ptr<gestyle::server::MetricsServer>> metrics =
      StartMetrics(settings, &service);
  if (!metrics.ok()) return StartupFailed(metrics.status().message());
  // Last of the start-up lines, on stdout too: tests and scripts read the
  // bound port from it (":0" binds any free port), and that the server is
  // ready (issue 29 item 11: every line JSON, stdout's too).
  gestyle::server::AnnounceEvent(
      "listening",
      {{"address", settings.listen},
       {"port", static_cast<int64_t>(port)},
       {"model", (*model)->id()},
       {"realtime_model", *realtime != nullptr ? (*realtime)->id() : ""},
       {"styles", static_cast<int64_t>(registry.List().size())},
       {"tls", !settings.tls_cert.empty()},
       {"client_certificates", !settings.tls_client_ca.empty()},
       {"token", !options->auth_tokens.empty()}});

  // Freed memory is kept for reuse (KeepFreedMemory above); this gives its
  // pages back whenever the streams have all ended (issue 29 item 10: RSS
  // +13.5% in a 10-minute soak, memory_trim.h).
  std::optional<gestyle::server::MemoryTrimmer> trimmer;
  if (settings.malloc_trim_interval > absl::ZeroDuration()) {
    trimmer.emplace(settings.malloc_trim_interval, [&service] {
      return service.counters().active_streams.load();
    });
  }

  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  DrainAndStop(settings, &service, server.get(), health_server->get());
  return 0;
}
