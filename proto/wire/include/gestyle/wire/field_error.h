// Which request field a refusal is about, carried as data beside the
// message: the server's one status mapping (server/status.h, ToGrpc) turns
// it into the google.rpc.BadRequest field violation of the rich error model,
// so no one reads the field back out of the message text.
//
// The field is an absl::Status payload under kFieldPayloadUrl holding the
// path of the field as the request spells it ("config.input_fps",
// "rig.profile", "header.compose_style_ids[1]").
#ifndef GESTYLE_WIRE_FIELD_ERROR_H_
#define GESTYLE_WIRE_FIELD_ERROR_H_

#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace gestyle::wire {

inline constexpr char kFieldPayloadUrl[] = "type.gestyle.dev/wire.FieldPath";

// InvalidArgument "<field>: <description>" naming `field`.
absl::Status FieldError(absl::string_view field, absl::string_view description);

// `status` naming the field a check refused, for the checks that are handed
// the field's name (fields.h, motion::ParseBvh's source, the registry's
// Resolve) and start their messages with it, maybe followed by a sub-field
// ("rig" -> "rig.profile: ...") or an index ("style_library_bvh[2]: ...").
// The field named is that whole leading path (up to ": "), or `field`
// itself when the message goes on with ':' ("content_bvh:3: ..." names
// content_bvh). Unchanged when the message does not start so, when `field`
// holds a space (a source such as "clip 2" is not a field), when the code is
// not InvalidArgument (not the request's fault), and when it already names
// a field.
absl::Status TagField(absl::Status status, absl::string_view field);

// A core status about something the client sent in `field` (a skeleton, a
// clip): NotFound (a joint the client's skeleton lacks, once the style was
// found) is the client's argument, InvalidArgument; its message is prefixed
// "<field>: " and it names `field`. Other codes keep their code.
absl::Status ClientArgument(const absl::Status& status,
                            absl::string_view field);

// The field `status` names, if any.
std::optional<std::string> FieldOf(const absl::Status& status);

}  // namespace gestyle::wire

#endif  // GESTYLE_WIRE_FIELD_ERROR_H_
