// Structured logs: one JSON object per line on stderr, so that log
// collectors (kubectl logs, journald) can parse them without a schema.
#ifndef GESTYLE_SERVER_LOG_H_
#define GESTYLE_SERVER_LOG_H_

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <string_view>
#include <utility>
#include <variant>

#include "absl/time/time.h"

namespace gestyle::server {

using LogValue = std::variant<std::string, int64_t, double, bool>;

// {"ts":"...","event":"<event>", key: value, ...}
void LogEvent(const char* event,
              std::initializer_list<std::pair<const char*, LogValue>> fields);

// Longest string field written as it is; longer ones are cut (at a UTF-8
// character boundary) and say how long they were.
inline constexpr size_t kMaxLogFieldBytes = 256;

// The longest prefix of `s` of at most `max_bytes` that ends on a UTF-8
// character boundary (never inside a multi-byte character): where the log's
// fields and the status messages (CapStatusMessage) are cut.
size_t Utf8CutLength(std::string_view s, size_t max_bytes);

// The line LogEvent writes, newline included.
std::string FormatLogLine(
    absl::Time when, const char* event,
    std::initializer_list<std::pair<const char*, LogValue>> fields);

// Tests silence the log.
void SetLogEnabled(bool enabled);

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_LOG_H_
