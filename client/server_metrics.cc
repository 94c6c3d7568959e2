#include "server_metrics.h"

#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"

namespace gestyle::client {
namespace {

// A page much larger than this is not the gestyle server's.
constexpr size_t kMaxPageBytes = size_t{16} << 20;

struct ParsedLabels {
  std::string key;  // the labels other than `le`, sorted and joined
  std::string le;   // empty when absent
};

// Splits `k="v",k2="v2"` (the text inside the braces); false if malformed.
bool ParseLabels(absl::string_view text, ParsedLabels* out) {
  std::vector<std::pair<std::string, std::string>> labels;
  while (!text.empty()) {
    const size_t eq = text.find('=');
    if (eq == absl::string_view::npos || eq + 1 >= text.size() ||
        text[eq + 1] != '"') {
      return false;
    }
    std::string name(absl::StripAsciiWhitespace(text.substr(0, eq)));
    std::string value;
    size_t i = eq + 2;
    for (; i < text.size() && text[i] != '"'; ++i) {
      if (text[i] == '\\' && i + 1 < text.size()) ++i;
      value.push_back(text[i]);
    }
    if (i >= text.size()) return false;
    text.remove_prefix(i + 1);
    if (!text.empty()) {
      if (text[0] != ',') return false;
      text.remove_prefix(1);
    }
    if (name == "le") {
      out->le = value;
    } else {
      labels.emplace_back(std::move(name), std::move(value));
    }
  }
  std::sort(labels.begin(), labels.end());
  out->key = absl::StrJoin(labels, ",", [](std::string* s, const auto& kv) {
    absl::StrAppend(s, kv.first, "=\"", kv.second, "\"");
  });
  return true;
}

double Value(const MetricSamples& samples, const std::string& name,
             const std::string& labels) {
  auto family = samples.find(name);
  if (family == samples.end()) return 0;
  auto it = family->second.find(labels);
  return it == family->second.end() ? 0 : it->second;
}

std::string WithLe(const std::string& key, const std::string& le) {
  return key.empty() ? absl::StrCat("le=\"", le, "\"")
                     : absl::StrCat(key, ",le=\"", le, "\"");
}

}  // namespace

absl::StatusOr<std::string> FetchMetricsPage(const std::string& address) {
  const size_t colon = address.rfind(':');
  if (colon == std::string::npos || colon == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("--server-metrics: '", address, "' is not HOST:PORT"));
  }
  std::string host = address.substr(0, colon);
  const std::string port = address.substr(colon + 1);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  addrinfo hints{};
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  if (int rc = getaddrinfo(host.c_str(), port.c_str(), &hints, &found);
      rc != 0) {
    return absl::UnavailableError(
        absl::StrCat("--server-metrics ", address, ": ", gai_strerror(rc)));
  }
  int fd = -1;
  for (addrinfo* a = found; a != nullptr && fd < 0; a = a->ai_next) {
    fd = socket(a->ai_family, a->ai_socktype, a->ai_protocol);
    if (fd >= 0 && connect(fd, a->ai_addr, a->ai_addrlen) != 0) {
      close(fd);
      fd = -1;
    }
  }
  freeaddrinfo(found);
  if (fd < 0) {
    return absl::UnavailableError(absl::StrCat(
        "--server-metrics ", address, ": cannot connect: ", strerror(errno)));
  }
  const std::string request =
      absl::StrCat("GET /metrics HTTP/1.0\r\nHost: ", address,
                   "\r\nConnection: close\r\n\r\n");
  size_t sent = 0;
  while (sent < request.size()) {
    const ssize_t n =
        send(fd, request.data() + sent, request.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) {
      close(fd);
      return absl::UnavailableError(
          absl::StrCat("--server-metrics ", address, ": send failed"));
    }
    sent += static_cast<size_t>(n);
  }
  std::string response;
  char buffer[16384];
  for (;;) {
    const ssize_t n = recv(fd, buffer, sizeof buffer, 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    response.append(buffer, static_cast<size_t>(n));
    if (response.size() > kMaxPageBytes) break;
  }
  close(fd);
  const size_t body = response.find("\r\n\r\n");
  if (!absl::StartsWith(response, "HTTP/1.") || body == std::string::npos) {
    return absl::UnavailableError(
        absl::StrCat("--server-metrics ", address, ": not an HTTP response"));
  }
  const absl::string_view status_line =
      absl::string_view(response).substr(0, response.find("\r\n"));
  if (!absl::StrContains(status_line, " 200")) {
    return absl::UnavailableError(
        absl::StrCat("--server-metrics ", address, "/metrics: ", status_line));
  }
  return response.substr(body + 4);
}

absl::StatusOr<MetricSamples> ParseMetricsPage(const std::string& text) {
  MetricSamples samples;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line[0] == '#') continue;
    auto bad = [&] {
      return absl::InvalidArgumentError(
          absl::StrCat("metrics page line ", line_number, ": '",
                       line.substr(0, 120), "' is not a sample"));
    };
    const size_t brace = line.find('{');
    const size_t space = line.find(' ');
    std::string name;
    ParsedLabels labels;
    absl::string_view rest;
    if (brace != absl::string_view::npos &&
        (space == absl::string_view::npos || brace < space)) {
      const size_t close = line.rfind('}');
      if (close == absl::string_view::npos || close < brace) return bad();
      name = std::string(line.substr(0, brace));
      if (!ParseLabels(line.substr(brace + 1, close - brace - 1), &labels)) {
        return bad();
      }
      rest = line.substr(close + 1);
    } else {
      if (space == absl::string_view::npos) return bad();
      name = std::string(line.substr(0, space));
      rest = line.substr(space);
    }
    rest = absl::StripAsciiWhitespace(rest);
    // A timestamp may follow the value.
    const absl::string_view value_text = rest.substr(0, rest.find(' '));
    double value = 0;
    if (value_text == "+Inf") {
      value = INFINITY;
    } else if (!absl::SimpleAtod(value_text, &value)) {
      return bad();
    }
    const std::string key =
        labels.le.empty() ? labels.key : WithLe(labels.key, labels.le);
    samples[name][key] = value;
  }
  return samples;
}

std::vector<HistogramDelta> HistogramsSince(const MetricSamples& before,
                                            const MetricSamples& after,
                                            const std::string& family) {
  std::vector<HistogramDelta> out;
  auto buckets_after = after.find(family + "_bucket");
  if (buckets_after == after.end()) return out;
  // Group the bucket samples by series: label key -> (bound, cumulative).
  std::map<std::string, std::vector<std::pair<double, double>>> series;
  for (const auto& [key, value] : buckets_after->second) {
    const size_t at = key.rfind("le=\"");
    if (at == std::string::npos) continue;
    std::string series_key = key.substr(0, at);
    if (!series_key.empty() && series_key.back() == ',') series_key.pop_back();
    const std::string le = key.substr(at + 4, key.size() - at - 5);
    double bound = 0;
    if (le == "+Inf") {
      bound = INFINITY;
    } else if (!absl::SimpleAtod(le, &bound)) {
      continue;
    }
    const double earlier = Value(before, family + "_bucket", key);
    series[series_key].emplace_back(bound, value - earlier);
  }
  for (auto& entry : series) {
    const std::string& key = entry.first;
    std::vector<std::pair<double, double>>& buckets = entry.second;
    std::sort(buckets.begin(), buckets.end());
    HistogramDelta d;
    d.name = family;
    d.label = key;
    d.count = Value(after, family + "_count", key) -
              Value(before, family + "_count", key);
    const double sum = Value(after, family + "_sum", key) -
                       Value(before, family + "_sum", key);
    d.mean = d.count > 0 ? sum / d.count : 0;
    auto quantile = [&](double q) {
      if (d.count <= 0 || buckets.empty()) return 0.0;
      const double rank = q * d.count;
      double lower_bound = 0, lower_count = 0;
      for (const auto& [bound, cumulative] : buckets) {
        if (cumulative >= rank) {
          if (std::isinf(bound)) return lower_bound;
          const double width = cumulative - lower_count;
          if (width <= 0) return bound;
          return lower_bound +
                 (bound - lower_bound) * (rank - lower_count) / width;
        }
        lower_bound = bound;
        lower_count = cumulative;
      }
      return lower_bound;
    };
    d.p50 = quantile(0.5);
    d.p90 = quantile(0.9);
    d.p99 = quantile(0.99);
    d.p999 = quantile(0.999);
    out.push_back(std::move(d));
  }
  return out;
}

ServerView ServerViewSince(const MetricSamples& before,
                           const MetricSamples& after) {
  ServerView view;
  view.stages = HistogramsSince(before, after, "gestyle_stream_stage_seconds");
  view.queue_depth =
      HistogramsSince(before, after, "gestyle_worker_queue_depth");
  view.writes_flight =
      HistogramsSince(before, after, "gestyle_writes_in_flight");
  const std::string cpu = "gestyle_process_cpu_seconds_total";
  if (after.count(cpu) > 0) {
    view.cpu_seconds = Value(after, cpu, "") - Value(before, cpu, "");
  }
  return view;
}

}  // namespace gestyle::client
