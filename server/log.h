// Structured logs: one JSON object per line on stderr, so that log
// collectors (kubectl logs, journald) can parse them without a schema.
// Every line carries "ts", "level" and "event"; gRPC's own log lines are
// routed here too (RouteGrpcLogsToLog).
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
#include "gestyle/text.h"

namespace gestyle::server {

using LogValue = std::variant<std::string, int64_t, double, bool>;
using LogFields = std::initializer_list<std::pair<const char*, LogValue>>;

enum class LogLevel { kDebug, kInfo, kWarning, kError };

// "debug", "info", "warning", "error": the line's "level".
const char* LogLevelName(LogLevel level);

// {"ts":"...","level":"info","event":"<event>", key: value, ...}
void LogEvent(const char* event, LogFields fields);
void LogEvent(LogLevel level, const char* event, LogFields fields);

// A line of the log that is also the server's hand-over to whoever started
// it: written to stderr as LogEvent does (when the log is enabled) and, the
// same JSON line, to stdout, flushed. stdout carries only these lines
// (listening, metrics_listening, health_listening), which scripts and tests
// read the bound ports from (":0" binds any free port).
void AnnounceEvent(const char* event, LogFields fields);

// A gRPC status code as logs and metrics spell it ("UNAVAILABLE"; gRPC and
// absl share the numbering).
std::string StatusCodeName(int code);

// Longest string field written as it is; longer ones are cut (at a UTF-8
// character boundary) and say how long they were.
inline constexpr size_t kMaxLogFieldBytes = 256;

// Where the log's fields and the status messages (CapStatusMessage) are
// cut: core's gestyle::Utf8CutLength (gestyle/text.h).
using ::gestyle::Utf8CutLength;

// The line LogEvent writes, newline included.
std::string FormatLogLine(absl::Time when, LogLevel level, const char* event,
                          LogFields fields);

// gRPC's own logging (gpr_log: "E1224 ... Handshake failed") written as
// lines of this log, event "grpc", with gRPC's severity as the level; a
// TLS handshake that failed because the client did not speak TLS also says
// so. gRPC 1.51 (Debian 12) logs through gpr_log only, not absl's log.
void RouteGrpcLogsToLog();

// Tests silence the log.
void SetLogEnabled(bool enabled);

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_LOG_H_
