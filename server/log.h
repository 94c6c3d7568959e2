// Structured logs: one JSON object per line on stderr, so that log
// collectors (kubectl logs, journald) can parse them without a schema.
#ifndef GESTYLE_SERVER_LOG_H_
#define GESTYLE_SERVER_LOG_H_

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <string>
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

// The line LogEvent writes, newline included.
std::string FormatLogLine(
    absl::Time when, const char* event,
    std::initializer_list<std::pair<const char*, LogValue>> fields);

// Tests silence the log.
void SetLogEnabled(bool enabled);

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_LOG_H_
