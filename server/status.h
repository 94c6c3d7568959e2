// The one mapping from core's and wire's statuses to what a gRPC client
// sees: the code (absl and gRPC share the numbering), the message capped, and
// for a refusal that names a request field (wire/field_error.h: the field is
// carried as data) the google.rpc.BadRequest field violation of the rich
// error model.
#ifndef GESTYLE_SERVER_STATUS_H_
#define GESTYLE_SERVER_STATUS_H_

#include <cstddef>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "google/protobuf/descriptor.h"
#include "grpcpp/support/status.h"

namespace gestyle::server {

// Longest status message sent as it is. A client's oversized input echoed in
// an error (an 11,000-character unknown key of a rig profile made a 41 KB
// message, which a default Python client received as RESOURCE_EXHAUSTED;
// issue 29 item 9) is cut, at a UTF-8 boundary, saying how long it was.
inline constexpr size_t kMaxStatusMessageBytes = 1024;
std::string CapStatusMessage(absl::string_view message);

// `status` as the gRPC status of the same code, its message capped
// (CapStatusMessage). An INVALID_ARGUMENT that names a field
// (wire::FieldOf) also carries, in the grpc-status-details-bin trailer, a
// google.rpc.Status of the same code and message whose details hold a
// google.rpc.BadRequest with that field violation (its description the
// message after "<field>: "). With a request message type, only a field
// path that exists in it is named (fields joined by '.', a repeated one
// optionally indexed: "header.compose_style_ids[1]").
grpc::Status ToGrpc(const absl::Status& status,
                    const google::protobuf::Descriptor* request = nullptr);

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_STATUS_H_
