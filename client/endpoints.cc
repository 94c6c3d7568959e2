#include "endpoints.h"

#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "wire.h"

namespace gestyle::client {
namespace {

// PEM files and tokens are small; anything larger is a wrong path.
constexpr int64_t kMaxCredentialFileBytes = 1 << 20;

// round_robin over every resolved address, and client-side health checking
// against the server's overall status (""), which it sets to NOT_SERVING
// while draining.
constexpr char kServiceConfig[] =
    R"({"loadBalancingConfig":[{"round_robin":{}}],)"
    R"("healthCheckConfig":{"serviceName":""}})";

absl::StatusOr<std::string> ReadCredential(const std::string& path,
                                           absl::string_view option) {
  absl::StatusOr<std::string> text =
      ReadFileText(path, kMaxCredentialFileBytes);
  if (!text.ok()) {
    return absl::Status(text.status().code(),
                        absl::StrCat(option, ": ", text.status().message()));
  }
  return text;
}

// gRPC's target schemes: such a --server value is one channel target (a
// comma inside it belongs to the scheme, as in "ipv4:a:1,b:2").
bool IsTargetUri(absl::string_view spec) {
  for (absl::string_view scheme : {"dns:", "ipv4:", "ipv6:", "unix:",
                                   "unix-abstract:", "vsock:", "xds:"}) {
    if (absl::StartsWith(spec, scheme)) return true;
  }
  return false;
}

}  // namespace

const std::vector<options::Option>& ConnectionFlagSpecs() {
  static const std::vector<options::Option>* const specs =
      new std::vector<options::Option>{
          {.name = "server",
           .value_name = "ADDR",
           .help = "server address; a,b,c for several replicas, or a target "
                   "such as dns:///svc:50051 (round_robin)",
           .default_value = "127.0.0.1:50051"},
          {.name = "tls-ca",
           .value_name = "PEM",
           .help = "use TLS, verifying the server with these roots"},
          {.name = "tls-cert",
           .value_name = "PEM",
           .help = "client certificate for mTLS (with --tls-key)"},
          {.name = "tls-key",
           .value_name = "PEM",
           .help = "client private key for mTLS (with --tls-cert)"},
          {.name = "tls-server-name",
           .value_name = "NAME",
           .help = "name to check in the server certificate",
           .default_value = "the host"},
          {.name = "auth-token",
           .value_name = "TOKEN",
           .help = "bearer token sent as 'authorization' metadata"},
          {.name = "auth-token-file",
           .value_name = "FILE",
           .help = "read the bearer token from FILE"},
      };
  return *specs;
}

std::vector<options::Option> WithConnectionFlags(
    std::vector<options::Option> own) {
  const std::vector<options::Option>& common = ConnectionFlagSpecs();
  own.insert(own.begin(), common.begin(), common.end());
  return own;
}

absl::StatusOr<ConnectOptions> ConnectOptionsFromFlags(
    const options::Values& flags) {
  ConnectOptions o;
  o.server = flags.GetOr("server", o.server);
  if (flags.Has("tls-cert") != flags.Has("tls-key")) {
    return absl::InvalidArgumentError(
        "--tls-cert and --tls-key go together (the client's mTLS identity)");
  }
  if (!flags.Has("tls-ca") &&
      (flags.Has("tls-cert") || flags.Has("tls-server-name"))) {
    return absl::InvalidArgumentError(
        "--tls-cert, --tls-key and --tls-server-name need --tls-ca");
  }
  if (const std::optional<std::string> ca = flags.Get("tls-ca")) {
    absl::StatusOr<std::string> pem = ReadCredential(*ca, "--tls-ca");
    if (!pem.ok()) return pem.status();
    o.tls_ca = *std::move(pem);
  }
  if (const std::optional<std::string> cert = flags.Get("tls-cert")) {
    absl::StatusOr<std::string> pem = ReadCredential(*cert, "--tls-cert");
    if (!pem.ok()) return pem.status();
    o.tls_cert = *std::move(pem);
    absl::StatusOr<std::string> key =
        ReadCredential(*flags.Get("tls-key"), "--tls-key");
    if (!key.ok()) return key.status();
    o.tls_key = *std::move(key);
  }
  o.tls_server_name = flags.GetOr("tls-server-name", "");
  if (flags.Has("auth-token") && flags.Has("auth-token-file")) {
    return absl::InvalidArgumentError(
        "give at most one of --auth-token and --auth-token-file");
  }
  if (const std::optional<std::string> token = flags.Get("auth-token")) {
    o.auth_token = std::string(absl::StripAsciiWhitespace(*token));
    if (o.auth_token.empty()) {
      return absl::InvalidArgumentError("--auth-token is empty");
    }
  }
  if (const std::optional<std::string> path = flags.Get("auth-token-file")) {
    absl::StatusOr<std::string> token =
        ReadCredential(*path, "--auth-token-file");
    if (!token.ok()) return token.status();
    o.auth_token = std::string(absl::StripAsciiWhitespace(*token));
    if (o.auth_token.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--auth-token-file: ", *path, " holds no token"));
    }
  }
  return o;
}

absl::StatusOr<std::vector<std::string>> SplitServerSpec(
    absl::string_view spec) {
  const absl::string_view trimmed = absl::StripAsciiWhitespace(spec);
  if (trimmed.empty()) {
    return absl::InvalidArgumentError("--server: no address given");
  }
  if (IsTargetUri(trimmed))
    return std::vector<std::string>{std::string(trimmed)};
  std::vector<std::string> out;
  for (absl::string_view item : absl::StrSplit(trimmed, ',')) {
    item = absl::StripAsciiWhitespace(item);
    if (item.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--server: empty address in '", trimmed, "'"));
    }
    out.emplace_back(item);
  }
  return out;
}

absl::StatusOr<std::unique_ptr<Endpoints>> Endpoints::Create(
    const ConnectOptions& options, int channels_per_address) {
  if (channels_per_address < 1) {
    return absl::InvalidArgumentError("channels per address must be >= 1");
  }
  absl::StatusOr<std::vector<std::string>> addresses =
      SplitServerSpec(options.server);
  if (!addresses.ok()) return addresses.status();
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  if (options.tls_ca.empty()) {
    credentials = grpc::InsecureChannelCredentials();
  } else {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = options.tls_ca;
    ssl.pem_private_key = options.tls_key;
    ssl.pem_cert_chain = options.tls_cert;
    credentials = grpc::SslCredentials(ssl);
  }
  std::unique_ptr<Endpoints> out(new Endpoints());
  out->options_ = options;
  out->addresses_ = static_cast<int>(addresses->size());
  for (int c = 0; c < channels_per_address; ++c) {
    for (const std::string& address : *addresses) {
      grpc::ChannelArguments args;
      // Output blocks coalesce up to 512 frames on the server; style
      // listings and model info are small. 64 MiB leaves room for
      // skeletons of any size.
      args.SetMaxReceiveMessageSize(64 << 20);
      args.SetServiceConfigJSON(kServiceConfig);
      // A replica that went away is retried soon after it comes back.
      args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 200);
      args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 2000);
      if (!options.tls_server_name.empty()) {
        args.SetSslTargetNameOverride(options.tls_server_name);
      }
      if (c != 0) {
        args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
        args.SetInt("gestyle.channel_index", c);
      }
      Entry e;
      e.address = address;
      e.channel = grpc::CreateCustomChannel(address, credentials, args);
      e.stub = v1::GestyleService::NewStub(e.channel);
      out->entries_.push_back(std::move(e));
    }
  }
  return out;
}

const std::string& Endpoints::address(int endpoint) const {
  return entries_[endpoint].address;
}

v1::GestyleService::Stub& Endpoints::stub(int endpoint) const {
  return *entries_[endpoint].stub;
}

grpc::Channel& Endpoints::channel(int endpoint) const {
  return *entries_[endpoint].channel;
}

int Endpoints::After(int failed) const {
  const int n = size();
  for (int step = 1; step <= n; ++step) {
    const int e = (failed + step) % n;
    if (entries_[e].channel->GetState(false) !=
        GRPC_CHANNEL_TRANSIENT_FAILURE) {
      return e;
    }
  }
  return (failed + 1) % n;
}

void Endpoints::Prepare(grpc::ClientContext* context) const {
  if (!options_.auth_token.empty()) {
    context->AddMetadata("authorization",
                         absl::StrCat("Bearer ", options_.auth_token));
  }
}

}  // namespace gestyle::client
