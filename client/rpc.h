// gRPC plumbing shared by the subcommands: channels, deadlines, status
// formatting, method names, chunked style registration.
#ifndef GESTYLE_CLIENT_RPC_H_
#define GESTYLE_CLIENT_RPC_H_

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "gestyle/v1/gestyle.grpc.pb.h"
#include "grpcpp/grpcpp.h"

namespace gestyle::client {

inline constexpr char kDefaultServer[] = "127.0.0.1:50051";
// RegisterStyle sends the clip in chunks of this size.
inline constexpr size_t kStyleChunkBytes = 64 * 1024;
// Style clips larger than this are refused before anything is sent.
inline constexpr int64_t kMaxStyleFileBytes = int64_t{256} << 20;

// An insecure channel to `address`. Channels with distinct `index` values
// get their own TCP connection (identical channels share one).
std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address,
                                           int index = 0);

// "NOT_FOUND", "UNAVAILABLE", ...
std::string StatusCodeName(grpc::StatusCode code);

// The gRPC status as an absl::Status of the same code whose message reads
// "<rpc>: <CODE_NAME>: <server's message>"; OK stays OK.
absl::Status FromGrpc(absl::string_view rpc, const grpc::Status& status);

// Sets a deadline `seconds` from now on `context`.
void SetTimeout(grpc::ClientContext* context, double seconds);

// "soft" | "hard" | "avatarnet" | "adain" (also the enum's own names).
absl::StatusOr<v1::Method> ParseMethod(absl::string_view name);
std::string MethodName(v1::Method method);

// Registers BVH text as a style (RegisterStyle, 64 KiB chunks, header with
// the name and total size). Idempotent on the server: the same clip returns
// the same id with newly_created = false.
absl::StatusOr<v1::StyleInfo> RegisterStyle(v1::GestyleService::Stub& stub,
                                            absl::string_view name,
                                            absl::string_view bvh_text,
                                            double timeout_seconds);

// Reads a BVH file and registers it, named by `name` or else the file's
// stem.
absl::StatusOr<v1::StyleInfo> RegisterStyleFile(v1::GestyleService::Stub& stub,
                                                const std::string& path,
                                                absl::string_view name,
                                                double timeout_seconds);

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_RPC_H_
