// gRPC plumbing shared by the subcommands: channels, deadlines, status
// formatting, method names, chunked style registration.
#ifndef GESTYLE_CLIENT_RPC_H_
#define GESTYLE_CLIENT_RPC_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "endpoints.h"
#include "gestyle/v1/gestyle.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "style_library.h"

namespace gestyle::client {

// RegisterStyle sends the clip in chunks of this size.
inline constexpr size_t kStyleChunkBytes = 64 * 1024;
// Style clips larger than this are refused before anything is sent.
inline constexpr int64_t kMaxStyleFileBytes = int64_t{256} << 20;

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

// Metadata naming a call's style, on which a proxy in front of the
// replicas can hash (deploy/k8s/envoy: ring_hash) so that a style's
// streams and registrations meet the replica that holds its bank.
inline constexpr char kStyleIdHeader[] = "x-gestyle-style-id";

// Registers BVH text as a style on `endpoint` (RegisterStyle, 64 KiB
// chunks, header with the name and total size). Idempotent on the server:
// the same clip returns the same id with newly_created = false. When the
// id is known already (registering again where it is missing), pass it as
// `style_id` so the call is routed like the style's streams.
absl::StatusOr<v1::StyleInfo> RegisterStyle(const Endpoints& endpoints,
                                            int endpoint,
                                            absl::string_view name,
                                            absl::string_view bvh_text,
                                            double timeout_seconds,
                                            absl::string_view style_id = "");

// Registers a style library in one call: the header (name, total size,
// compose_style_ids), then each clip in 64 KiB chunks, clip_start set on
// the first chunk of every clip after the first. A library of one clip and
// no composed styles is exactly the single-clip call above.
// InvalidArgument, before anything is sent, for a library without clips or
// composed styles or with an empty clip.
absl::StatusOr<v1::StyleInfo> RegisterStyle(const Endpoints& endpoints,
                                            int endpoint,
                                            const StyleLibrary& library,
                                            double timeout_seconds,
                                            absl::string_view style_id = "");

// Calls `send` with each RegisterStyle message for `library` in order, one
// chunk at a time (a library may hold hundreds of megabytes), until it
// returns false (exposed for tests).
void ForEachRegisterStyleRequest(
    const StyleLibrary& library,
    absl::FunctionRef<bool(const v1::RegisterStyleRequest&)> send);

// "style ID (NAME, registered|already registered): C clips, T tokens" and a
// newline, on stdout. A server that predates libraries leaves
// StyleInfo.clips 0; that is one clip.
void PrintRegisteredStyle(const v1::StyleInfo& info);

// The file's text and the style's label: `name`, or else the file's stem.
struct StyleClip {
  std::string name;
  std::string bvh_text;
};
absl::StatusOr<StyleClip> ReadStyleClip(const std::string& path,
                                        absl::string_view name);

// Runs `call(endpoint)` on each address in turn until one does not answer
// UNAVAILABLE (a replica that is down or draining); that answer, or the
// last UNAVAILABLE.
template <typename T, typename Call>
absl::StatusOr<T> OnAnyAddress(const Endpoints& endpoints, Call call) {
  absl::StatusOr<T> result = call(0);
  for (int e = 1;
       e < endpoints.addresses() && absl::IsUnavailable(result.status()); ++e) {
    result = call(e);
  }
  return result;
}

// GetModelInfo from any address (see OnAnyAddress), of the served model
// `model` names (GetModelInfoRequest.model: "" the default one).
absl::StatusOr<v1::ModelInfo> FetchModelInfo(const Endpoints& endpoints,
                                             double timeout_seconds,
                                             const std::string& model = "");

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_RPC_H_
