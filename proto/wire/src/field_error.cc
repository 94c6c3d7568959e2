#include "gestyle/wire/field_error.h"

#include <string>

#include "absl/strings/cord.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace gestyle::wire {

absl::Status FieldError(absl::string_view field,
                        absl::string_view description) {
  absl::Status status = absl::InvalidArgumentError(
      absl::StrCat(std::string(field), ": ", std::string(description)));
  status.SetPayload(kFieldPayloadUrl, absl::Cord(field));
  return status;
}

absl::Status TagField(absl::Status status, absl::string_view field) {
  const absl::string_view message = status.message();
  // A field path has no spaces: "clip 2" or a style's name is a source in
  // prose, not a field of any request.
  if (status.code() != absl::StatusCode::kInvalidArgument || field.empty() ||
      field.find(' ') != absl::string_view::npos ||
      !absl::StartsWith(message, field) || message.size() == field.size() ||
      status.GetPayload(kFieldPayloadUrl).has_value()) {
    return status;
  }
  const char next = message[field.size()];
  if (next != ':' && next != '.' && next != '[') return status;
  absl::string_view path = field;
  const size_t colon = message.find(": ");
  // The check's own sub-path ("rig.profile"), never past a space (prose).
  if (next != ':' && colon != absl::string_view::npos &&
      message.substr(0, colon).find(' ') == absl::string_view::npos) {
    path = message.substr(0, colon);
  }
  status.SetPayload(kFieldPayloadUrl, absl::Cord(path));
  return status;
}

absl::Status ClientArgument(const absl::Status& status,
                            absl::string_view field) {
  if (status.ok()) return status;
  const absl::StatusCode code = status.code() == absl::StatusCode::kNotFound
                                    ? absl::StatusCode::kInvalidArgument
                                    : status.code();
  return TagField(
      absl::Status(code, absl::StrCat(std::string(field), ": ",
                                      std::string(status.message()))),
      field);
}

std::optional<std::string> FieldOf(const absl::Status& status) {
  const absl::optional<absl::Cord> field = status.GetPayload(kFieldPayloadUrl);
  if (!field.has_value()) return std::nullopt;
  return std::string(*field);
}

}  // namespace gestyle::wire
