#include "status.h"

#include <algorithm>
#include <optional>
#include <string>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "gestyle/wire/field_error.h"
#include "google/rpc/error_details.pb.h"
#include "google/rpc/status.pb.h"
#include "log.h"

namespace gestyle::server {
namespace {

// Whether `path` ("config.input_fps", "header.compose_style_ids[2]") names
// a field of `message`.
bool IsFieldPath(absl::string_view path,
                 const google::protobuf::Descriptor& message) {
  const google::protobuf::Descriptor* at = &message;
  for (absl::string_view part : absl::StrSplit(path, '.')) {
    if (at == nullptr) return false;  // a path past a scalar field
    bool indexed = false;
    if (const size_t open = part.find('['); open != absl::string_view::npos) {
      absl::string_view index = part.substr(open + 1);
      if (!absl::ConsumeSuffix(&index, "]") || index.empty() ||
          !std::all_of(index.begin(), index.end(), absl::ascii_isdigit)) {
        return false;
      }
      part = part.substr(0, open);
      indexed = true;
    }
    const google::protobuf::FieldDescriptor* field =
        at->FindFieldByName(std::string(part));
    if (field == nullptr || (indexed && !field->is_repeated())) return false;
    at = field->message_type();
  }
  return true;
}

// `status` (INVALID_ARGUMENT) with the details naming `field`.
grpc::Status WithViolation(const grpc::Status& status,
                           absl::string_view field) {
  const std::string& message = status.error_message();
  absl::string_view description = message;
  if (!absl::ConsumePrefix(&description,
                           absl::StrCat(std::string(field), ": "))) {
    description = message;
  }
  google::rpc::BadRequest bad_request;
  google::rpc::BadRequest::FieldViolation* violation =
      bad_request.add_field_violations();
  violation->set_field(std::string(field));
  violation->set_description(std::string(description));
  google::rpc::Status details;
  details.set_code(static_cast<int32_t>(status.error_code()));
  details.set_message(message);
  details.add_details()->PackFrom(bad_request);
  return grpc::Status(status.error_code(), message,
                      details.SerializeAsString());
}

}  // namespace

std::string CapStatusMessage(absl::string_view message) {
  if (message.size() <= kMaxStatusMessageBytes) return std::string(message);
  const size_t cut = Utf8CutLength(message, kMaxStatusMessageBytes);
  return absl::StrCat(message.substr(0, cut), "... (", message.size(),
                      " bytes in all)");
}

grpc::Status ToGrpc(const absl::Status& status,
                    const google::protobuf::Descriptor* request) {
  // absl and gRPC share the canonical code numbering.
  grpc::Status out(static_cast<grpc::StatusCode>(status.code()),
                   CapStatusMessage(status.message()));
  if (status.code() != absl::StatusCode::kInvalidArgument) return out;
  const std::optional<std::string> field = wire::FieldOf(status);
  if (!field.has_value() || field->empty() ||
      (request != nullptr && !IsFieldPath(*field, *request))) {
    return out;
  }
  return WithViolation(out, *field);
}

}  // namespace gestyle::server
