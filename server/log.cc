#include "log.h"

#include <atomic>
#include <cstdio>
#include <string_view>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/string_view.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "grpc/support/log.h"

namespace gestyle::server {
namespace {

std::atomic<bool> g_enabled{true};

// A string field cut to kMaxLogFieldBytes at a UTF-8 character boundary,
// with how much was left out, so that a client's oversized value (an 8 MiB
// request id, issue 29 item 4) cannot make a log line of its size.
void AppendField(std::string* out, const std::string& s) {
  if (s.size() <= kMaxLogFieldBytes) {
    AppendJsonString(s, out);
    return;
  }
  const size_t cut = Utf8CutLength(s, kMaxLogFieldBytes);
  AppendJsonString(absl::StrCat(absl::string_view(s).substr(0, cut), "...(",
                                s.size(), " bytes)"),
                   out);
}

// OpenSSL's reason when the first bytes of a TLS connection are not a TLS
// record: a plaintext gRPC client (its HTTP/2 preface) or an HTTP/1 one.
// Such a client itself sees only "Socket closed" (issue 29 item 14).
bool IsPlaintextOnTlsPort(absl::string_view message) {
  return absl::StrContains(message, "wrong version number") ||
         absl::StrContains(message, "http request");
}

void GrpcLogToLog(gpr_log_func_args* args) {
  const LogLevel level =
      args->severity == GPR_LOG_SEVERITY_ERROR  ? LogLevel::kError
      : args->severity == GPR_LOG_SEVERITY_INFO ? LogLevel::kInfo
                                                : LogLevel::kDebug;
  const std::string message = args->message == nullptr ? "" : args->message;
  const std::string where =
      absl::StrCat(args->file == nullptr ? "" : args->file, ":", args->line);
  if (IsPlaintextOnTlsPort(message)) {
    LogEvent(
        level, "grpc",
        {{"message", message},
         {"source", where},
         {"hint", std::string("a client that does not speak TLS (a plaintext "
                              "client?) connected to this TLS port: the port "
                              "expects TLS (--tls-cert); the client sees only "
                              "'Socket closed'")}});
    return;
  }
  LogEvent(level, "grpc", {{"message", message}, {"source", where}});
}

}  // namespace

const char* LogLevelName(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug:
      return "debug";
    case LogLevel::kInfo:
      return "info";
    case LogLevel::kWarning:
      return "warning";
    case LogLevel::kError:
      return "error";
  }
  return "info";
}

std::string StatusCodeName(int code) {
  std::string name =
      absl::StatusCodeToString(static_cast<absl::StatusCode>(code));
  return name.empty() ? absl::StrCat("CODE_", code) : name;
}

void SetLogEnabled(bool enabled) { g_enabled = enabled; }

void LogEvent(const char* event, LogFields fields) {
  LogEvent(LogLevel::kInfo, event, fields);
}

void LogEvent(LogLevel level, const char* event, LogFields fields) {
  if (!g_enabled) return;
  const std::string line = FormatLogLine(absl::Now(), level, event, fields);
  // One fwrite per line: lines from different threads never interleave.
  std::fwrite(line.data(), 1, line.size(), stderr);
}

void AnnounceEvent(const char* event, LogFields fields) {
  const std::string line =
      FormatLogLine(absl::Now(), LogLevel::kInfo, event, fields);
  if (g_enabled) std::fwrite(line.data(), 1, line.size(), stderr);
  std::fwrite(line.data(), 1, line.size(), stdout);
  std::fflush(stdout);
}

void RouteGrpcLogsToLog() {
  gpr_set_log_function(GrpcLogToLog);
  // Reads GRPC_VERBOSITY (default ERROR) now rather than at grpc_init:
  // until then gRPC drops every line.
  gpr_log_verbosity_init();
}

std::string FormatLogLine(absl::Time when, LogLevel level, const char* event,
                          LogFields fields) {
  std::string line = "{\"ts\":";
  AppendJsonString(
      absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", when, absl::UTCTimeZone()),
      &line);
  line += ",\"level\":";
  AppendJsonString(LogLevelName(level), &line);
  line += ",\"event\":";
  AppendJsonString(event, &line);
  for (const auto& [key, value] : fields) {
    line += ",";
    AppendJsonString(key, &line);
    line += ":";
    if (const auto* s = std::get_if<std::string>(&value)) {
      AppendField(&line, *s);
    } else if (const auto* i = std::get_if<int64_t>(&value)) {
      absl::StrAppend(&line, *i);
    } else if (const auto* d = std::get_if<double>(&value)) {
      absl::StrAppendFormat(&line, "%.6g", *d);
    } else {
      line += std::get<bool>(value) ? "true" : "false";
    }
  }
  line += "}\n";
  return line;
}

}  // namespace gestyle::server
