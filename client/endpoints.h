// Where the client connects and how: one or several server addresses, a
// gRPC target with round_robin load balancing over whatever it resolves to
// (dns:///host:port, e.g. a Kubernetes headless Service), TLS and a bearer
// token. Every subcommand takes the same connection options.
#ifndef GESTYLE_CLIENT_ENDPOINTS_H_
#define GESTYLE_CLIENT_ENDPOINTS_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "gestyle/options/options.h"
#include "gestyle/v1/gestyle.grpc.pb.h"
#include "grpcpp/grpcpp.h"

namespace gestyle::client {

struct ConnectOptions {
  // "host:port", "a:1,b:2,c:3" (one channel per address; the client spreads
  // streams over them and fails over between them), or any gRPC target URI
  // ("dns:///svc:50051", "ipv4:10.0.0.1:50051,10.0.0.2:50051"), which is one
  // channel balancing round_robin over the addresses it resolves to.
  std::string server = "127.0.0.1:50051";
  // TLS when tls_ca is set: PEM roots that verify the server; tls_cert and
  // tls_key (both or neither) are the client's certificate for mTLS;
  // tls_server_name overrides the name checked against the certificate.
  std::string tls_ca;
  std::string tls_cert;
  std::string tls_key;
  std::string tls_server_name;
  // Sent as "authorization: Bearer <token>" on every call when not empty.
  std::string auth_token;
};

// The connection options every subcommand accepts: --server, --tls-ca,
// --tls-cert, --tls-key, --tls-server-name, --auth-token, --auth-token-file.
const std::vector<options::Option>& ConnectionFlagSpecs();

// `own` followed by ConnectionFlagSpecs().
std::vector<options::Option> WithConnectionFlags(
    std::vector<options::Option> own);

// Reads the connection options. InvalidArgument for --tls-cert without
// --tls-key (or the reverse), TLS files without --tls-ca, both --auth-token
// and --auth-token-file, or an empty token; NotFound naming the file when
// one cannot be read.
absl::StatusOr<ConnectOptions> ConnectOptionsFromFlags(
    const options::Values& flags);

// The addresses of a --server value: a comma-separated list is split
// (spaces trimmed, empty items refused); a target URI (it has a scheme such
// as dns:, ipv4:, ipv6:, unix:) stays one target. InvalidArgument for an
// empty value or item.
absl::StatusOr<std::vector<std::string>> SplitServerSpec(
    absl::string_view spec);

// A set of channels to the service. Endpoint e is channel (e / addresses)
// of address (e % addresses), so consecutive endpoints are different
// addresses and streams placed on endpoint i % size() spread over them.
class Endpoints {
 public:
  // `channels_per_address` >= 1: channels with distinct indices get their
  // own TCP connection. Every channel uses round_robin with client-side
  // health checking, so a replica that reports NOT_SERVING (draining) gets
  // no new calls on a channel that has another.
  static absl::StatusOr<std::unique_ptr<Endpoints>> Create(
      const ConnectOptions& options, int channels_per_address = 1);

  int size() const { return static_cast<int>(entries_.size()); }
  int addresses() const { return addresses_; }
  const std::string& address(int endpoint) const;
  v1::GestyleService::Stub& stub(int endpoint) const;
  grpc::Channel& channel(int endpoint) const;

  // The endpoint to try after `failed`: the next one in order whose channel
  // is not in TRANSIENT_FAILURE, or simply the next one when all are.
  int After(int failed) const;

  // Adds the bearer token (if any) to a call's metadata.
  void Prepare(grpc::ClientContext* context) const;
  const ConnectOptions& options() const { return options_; }

 private:
  struct Entry {
    std::string address;
    std::shared_ptr<grpc::Channel> channel;
    std::unique_ptr<v1::GestyleService::Stub> stub;
  };
  Endpoints() = default;
  ConnectOptions options_;
  int addresses_ = 0;
  std::vector<Entry> entries_;
};

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_ENDPOINTS_H_
