// Style ids: the one validator every RPC and every bank-directory file
// operation goes through, and the hashes that make them. Ids are content
// hashes written as a fixed number of lower-case hex digits, so a validated
// id (or clip digest) can never name a path outside the bank directory (no
// '/', '.', NUL or absolute path can pass).
#ifndef GESTYLE_SERVER_STYLE_ID_H_
#define GESTYLE_SERVER_STYLE_ID_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace gestyle::server {

// Hex digits of a style id: SHA-256 truncated to 128 bits, ample against
// accidental and deliberate collisions for a per-deployment registry.
inline constexpr size_t kStyleIdDigits = 32;
// Hex digits of a clip digest: the full SHA-256 of the clip's bytes.
inline constexpr size_t kClipDigestDigits = 64;

// Whether `id` is exactly kStyleIdDigits characters of [0-9a-f].
bool IsStyleId(absl::string_view id);
// Whether `digest` is exactly kClipDigestDigits characters of [0-9a-f].
bool IsClipDigest(absl::string_view digest);

// OK for a well-formed id; else InvalidArgument "<field>: '<id>' is not a
// style id (...)", the id quoted by QuoteId.
absl::Status CheckStyleId(absl::string_view id, absl::string_view field);

// `id` made safe to quote in a client-facing message: at most 64 bytes,
// non-printable bytes as \xNN, "..." appended when cut.
std::string QuoteId(absl::string_view id);

// SHA-256 of `bytes`, kClipDigestDigits lower-case hex digits.
std::string ClipDigest(absl::string_view bytes);

// The id of the style built with model `model_id` from the clips with these
// digests: SHA-256 over the model id and the sorted, de-duplicated digests,
// truncated to kStyleIdDigits. The clips are a set: their order and any
// repetition do not change the id.
std::string StyleIdOf(absl::string_view model_id,
                      absl::Span<const std::string> clip_digests);

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_STYLE_ID_H_
