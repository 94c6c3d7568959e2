// Text as gestyle checks and writes it: the one UTF-8 validator (RFC 3629)
// and the one JSON string escaper, for core's model files (safetensors
// headers), the server's style names and log lines, and the tools. (Whole
// JSON documents are nlohmann_json's; these are for the hand-written
// formats whose bytes are fixed: safetensors headers, one-line logs.)
#ifndef GESTYLE_TEXT_H_
#define GESTYLE_TEXT_H_

#include <cstddef>
#include <string>

#include "absl/strings/string_view.h"

namespace gestyle {

// Length of the well-formed UTF-8 sequence starting at s[i] (RFC 3629: no
// overlong forms, no surrogates, nothing above U+10FFFF), or 0 if there is
// none. s[i] must be >= 0x80 (an ASCII byte is a sequence of one).
size_t Utf8SequenceLength(absl::string_view s, size_t i);

// Whether `s` is well-formed UTF-8 throughout (Utf8SequenceLength).
bool IsValidUtf8(absl::string_view s);

// The longest prefix of `s` of at most `max_bytes` that ends on a UTF-8
// character boundary (never inside a multi-byte character): where log
// fields, status messages and labels are cut.
size_t Utf8CutLength(absl::string_view s, size_t max_bytes);

// Appends `s` as a JSON string, quotes included: '"', '\\' and control
// characters escaped (\b \f \n \r \t, else \u00XX), every other byte as
// it is. Bytes are not checked: a caller that must write valid JSON checks
// IsValidUtf8 first (the safetensors writer refuses ill-formed names; a
// log line passes a client's bytes through, which the log has always done).
void AppendJsonString(absl::string_view s, std::string* out);

}  // namespace gestyle

#endif  // GESTYLE_TEXT_H_
