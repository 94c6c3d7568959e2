// `gestyle-client load`: many concurrent paced streams, ghz-style report
// per frame.
#include <cstdio>
#include <fstream>
#include <string>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "commands.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/progress/progress.h"
#include "gestyle/stylize/transfer.h"
#include "ghz_report.h"
#include "load.h"
#include "nlohmann/json.hpp"
#include "rig_flags.h"
#include "rpc.h"
#include "style_library.h"
#include "usage.h"
#include "wire.h"

namespace gestyle::client {
namespace {

constexpr char kSynopsis[] =
    "gestyle-client load --server ADDR[,ADDR...] --streams N --duration "
    "SECONDS [--fps 60] [--chunk K] [--style ID | --style F.bvh ... | "
    "--style-dir DIR ...] [--compose ID ...] [--strength S] [--lookahead F] "
    "[--json OUT.json [--format gestyle|ghz]] [--clip F.bvh] "
    "[--rig auto|NAME|FILE.json] [--units auto|cm|m] [--up auto|y|z] "
    "[--quaternion-order wxyz|xyzw] [--progress | --quiet]";

const std::vector<options::Option>& Specs() {
  static const std::vector<options::Option>* const specs = [] {
    // Without a style option the streams use the server's first style;
    // clips are registered first and again on a replica that lacks them.
    std::vector<options::Option> own = StyleFlagSpecs();
    own.insert(
        own.end(),
        {
            {"streams", "N", "concurrent streams, 1..10000 (default 1)"},
            {"duration", "SECONDS",
             "how long each stream sends, up to 3600 (default 10)"},
            {"fps", "RATE",
             "frames per second per stream, also its input_fps (default 60)"},
            {"chunk", "K", "frames per message, 1..4096 (default 1)"},
            {"start-spread", "SECONDS",
             "stream starts spread evenly over this long, rounded up to "
             "whole message periods, 0..60 (default 1; 0: one period)"},
            {"lookahead", "F", "lookahead tokens 0..20 (default 0)"},
            {"method", "NAME", "soft (default), hard, avatarnet or adain"},
            {"clip", "FILE",
             "content clip each stream loops (default: bundled "
             "bye_normal_001)"},
            {"channels", "C",
             "TCP connections per address to spread the streams on (default "
             "1)"},
            {"grace", "SECONDS",
             "drain time after the last frame before cancelling (default 10)"},
            {"resume-window", "FRAMES",
             "input frames kept per stream for a resume; streams no longer "
             "than this resume exactly (default 3600)"},
            {"json", "FILE",
             "also write every figure, and each stream's delivery, as JSON"},
            {"format", "NAME",
             "what --json writes: gestyle (default: every figure, per "
             "stream) or ghz (ghz's JSON report, for ghz tooling: one request "
             "= one output frame, its latency = from input n+L due to output "
             "n received, L the stated algorithmic latency, i.e. the time "
             "beyond it; failed streams count as failed requests; durations "
             "in ns)"},
            {"server-metrics", "HOST:PORT",
             "the server's --metrics-listen: report its per-stage latencies, "
             "queue depths and CPU over the run"},
        });
    for (options::Option& o : RigFlagSpecs()) own.push_back(std::move(o));
    for (options::Option& o : progress::Options("no progress line")) {
      own.push_back(std::move(o));
    }
    return new std::vector<options::Option>(
        WithConnectionFlags(std::move(own)));
  }();
  return *specs;
}

double Ms(int64_t micros) { return micros / 1e3; }

nlohmann::json LatencyJson(const HistogramSnapshot& h) {
  return {{"count", h.count()},
          {"mean", h.mean_micros() / 1e3},
          {"p50", Ms(h.Percentile(0.50))},
          {"p90", Ms(h.Percentile(0.90))},
          {"p99", Ms(h.Percentile(0.99))},
          {"p999", Ms(h.Percentile(0.999))},
          {"max", Ms(h.max_micros())}};
}

nlohmann::json StreamJson(int index, const StreamReport& s) {
  return {{"stream", index},
          {"status", s.status},
          {"message", s.message},
          {"frames_expected", s.frames_expected},
          {"frames_received", s.frames_received},
          {"complete", s.frames_received == s.frames_expected && s.gaps == 0 &&
                           s.out_of_order == 0},
          {"gaps", s.gaps},
          {"out_of_order", s.out_of_order},
          {"duplicates_dropped", s.duplicates_dropped},
          {"calls", s.calls},
          {"resumes", s.resumes},
          {"retries", s.retries},
          {"reregistrations", s.reregistrations},
          {"replicas", s.replicas}};
}

// The stage histograms have one label, stage="..."; the others none.
std::string SeriesName(const HistogramDelta& d) {
  const size_t q = d.label.find('"');
  if (q == std::string::npos) return "all";
  return d.label.substr(q + 1, d.label.rfind('"') - q - 1);
}

nlohmann::json HistogramsJson(const std::vector<HistogramDelta>& series,
                              double scale) {
  nlohmann::json out = nlohmann::json::object();
  for (const HistogramDelta& d : series) {
    out[SeriesName(d)] = {{"count", d.count},     {"mean", d.mean * scale},
                          {"p50", d.p50 * scale}, {"p90", d.p90 * scale},
                          {"p99", d.p99 * scale}, {"p999", d.p999 * scale}};
  }
  return out;
}

nlohmann::json ServerJson(const ServerView& v, double wall_seconds) {
  return {{"stage_ms", HistogramsJson(v.stages, 1e3)},
          {"worker_queue_depth", HistogramsJson(v.queue_depth, 1)},
          {"writes_in_flight", HistogramsJson(v.writes_flight, 1)},
          {"cpu_seconds", v.cpu_seconds},
          {"cpu_cores", wall_seconds > 0 && v.cpu_seconds >= 0
                            ? v.cpu_seconds / wall_seconds
                            : 0.0}};
}

// The rig options every stream was configured with, as given (a custom
// profile by its size: its text can be long).
nlohmann::json RigJson(const LoadOptions& o) {
  const std::string& profile = o.rig.profile();
  const bool json_text =
      absl::StartsWith(absl::StripLeadingAsciiWhitespace(profile), "{");
  return {{"profile", profile.empty() ? "auto"
                      : json_text     ? absl::StrCat("custom JSON (",
                                                     profile.size(), " bytes)")
                                      : profile},
          {"units", o.rig.units().empty() ? "auto" : o.rig.units()},
          {"up", o.rig.up().empty() ? "auto" : o.rig.up()},
          {"quaternion_order",
           o.quaternion_order == v1::QUATERNION_ORDER_XYZW ? "xyzw" : "wxyz"}};
}

nlohmann::json ReportJson(const LoadReport& r) {
  const LoadOptions& o = r.options;
  nlohmann::json recovered = nlohmann::json::object();
  for (const auto& [code, count] : r.recovered_errors) recovered[code] = count;
  nlohmann::json per_stream = nlohmann::json::array();
  for (size_t i = 0; i < r.per_stream.size(); ++i) {
    per_stream.push_back(StreamJson(static_cast<int>(i), r.per_stream[i]));
  }
  nlohmann::json errors = nlohmann::json::object();
  for (const auto& [code, count] : r.errors) errors[code] = count;
  nlohmann::json messages = nlohmann::json::object();
  for (const auto& [code, message] : r.error_messages) messages[code] = message;
  int64_t error_total = 0;
  for (const auto& [code, count] : r.errors) error_total += count;
  return {
      {"config",
       {{"server", o.connect.server},
        {"tls", !o.connect.tls_ca.empty()},
        {"resume_window_frames", o.resume_window},
        {"streams", o.streams},
        {"duration_seconds", o.duration_seconds},
        {"fps", o.fps},
        {"chunk", o.chunk},
        {"start_spread_seconds", o.start_spread_seconds},
        {"channels", o.channels},
        {"style_id", o.style_id},
        {"method", MethodName(o.method)},
        {"lookahead_tokens", o.lookahead},
        {"strength",
         o.strength ? nlohmann::json(*o.strength) : nlohmann::json(nullptr)},
        {"grace_seconds", o.grace_seconds},
        {"rig", RigJson(o)}}},
      {"frames",
       {{"per_stream", r.frames_per_stream},
        {"offered_per_second", r.offered_frames_per_second},
        {"sent", r.frames_sent},
        {"received", r.frames_received},
        {"sent_per_second", r.frames_sent / r.sent_window_seconds},
        {"received_per_second", r.frames_received / r.received_window_seconds},
        {"sent_window_seconds", r.sent_window_seconds},
        {"received_window_seconds", r.received_window_seconds},
        {"delivered_ratio",
         r.frames_sent > 0
             ? static_cast<double>(r.frames_received) / r.frames_sent
             : 0.0},
        {"queued_behind_write", r.frames_queued_behind_write}}},
      {"streams",
       {{"started", r.streams_started},
        {"ready", r.streams_ready},
        {"held", r.streams_held},
        {"ok", r.streams_ok},
        {"peak_open", r.peak_open_streams},
        {"cancelled_after_grace", r.streams_cancelled_after_grace},
        {"leaked", r.leaked_streams}}},
      {"server_latency",
       {{"frames", r.latency_frames}, {"seconds", r.latency_seconds}}},
      {"latency_ms", LatencyJson(r.latency)},
      {"end_to_end_ms", LatencyJson(r.end_to_end)},
      {"late_frames", r.late_frames},
      {"late_share",
       r.latency.count() > 0
           ? static_cast<double>(r.late_frames) / r.latency.count()
           : 0.0},
      {"late_threshold_ms", 1e3 / o.fps},
      {"early_frames", r.early_frames},
      {"max_early_ms", r.max_early_ms},
      {"errors", errors},
      {"error_total", error_total},
      {"error_messages", messages},
      {"protocol_errors", r.protocol_errors},
      {"first_protocol_error", r.first_protocol_error},
      {"pacing",
       {{"tick_ms", 1},
        {"ticks", r.ticks},
        {"stalls", r.stalls},
        {"stall_threshold_ms", 20},
        {"max_tick_lateness_ms", r.max_tick_lateness_ms}}},
      {"recovery",
       {{"resumes", r.resumes},
        {"retries", r.retries},
        {"reregistrations", r.reregistrations},
        {"recovered_errors", recovered},
        {"frames_resent", r.frames_resent},
        {"duplicates_dropped", r.duplicates_dropped},
        {"context_frames", r.resume_policy.context_frames},
        {"grid_frames", r.resume_policy.grid_frames},
        {"resume_ms", LatencyJson(r.resume_latency)},
        {"stall_ms", LatencyJson(r.resume_stall)}}},
      {"completeness",
       {{"streams_complete", r.streams_complete},
        {"gaps", r.gaps},
        {"out_of_order", r.out_of_order}}},
      {"per_stream", per_stream},
      {"wall_seconds", r.wall_seconds},
      {"client_cpu_seconds", r.client_cpu_seconds},
      {"server", r.server ? ServerJson(*r.server, r.wall_seconds)
                          : nlohmann::json(nullptr)},
  };
}

void PrintServerView(const ServerView& v, double wall_seconds) {
  for (const HistogramDelta& d : v.stages) {
    std::printf(
        "stage:     %-10s n %-9.0f mean %7.3f  p50 %7.3f  p99 %8.3f  p99.9 "
        "%8.3f ms\n",
        SeriesName(d).c_str(), d.count, d.mean * 1e3, d.p50 * 1e3, d.p99 * 1e3,
        d.p999 * 1e3);
  }
  auto depth = [](const char* what, const std::vector<HistogramDelta>& s) {
    for (const HistogramDelta& d : s) {
      std::printf("%-10s mean %.1f, p50 %.0f, p99 %.0f, p99.9 %.0f\n", what,
                  d.mean, d.p50, d.p99, d.p999);
    }
  };
  depth("queue:", v.queue_depth);
  depth("writing:", v.writes_flight);
  if (v.cpu_seconds >= 0) {
    std::printf("server cpu: %.1f s (%.2f cores)\n", v.cpu_seconds,
                wall_seconds > 0 ? v.cpu_seconds / wall_seconds : 0.0);
  }
}

// The run: what was offered, sent and received, and how many streams got how
// far.
void PrintTraffic(const LoadReport& r) {
  const LoadOptions& o = r.options;
  std::printf(
      "load: %d streams x %g s at %g fps, chunk %d, starts over %g s, style "
      "%s, method %s, lookahead %u, strength %s, server %s\n",
      o.streams, o.duration_seconds, o.fps, o.chunk, o.start_spread_seconds,
      o.style_id.c_str(), MethodName(o.method).c_str(), o.lookahead,
      o.strength ? absl::StrFormat("%g", *o.strength).c_str() : "default",
      o.connect.server.c_str());
  std::printf(
      "frames:    offered %.0f/s, sent %lld (%.0f/s), received %lld (%.0f/s), "
      "%.2f%% delivered\n",
      r.offered_frames_per_second, static_cast<long long>(r.frames_sent),
      r.frames_sent / r.sent_window_seconds,
      static_cast<long long>(r.frames_received),
      r.frames_received / r.received_window_seconds,
      r.frames_sent > 0 ? 100.0 * r.frames_received / r.frames_sent : 0.0);
  std::printf(
      "streams:   %lld started, %lld ready, %lld held to the end, %lld ok, "
      "%lld cancelled after the grace\n",
      static_cast<long long>(r.streams_started),
      static_cast<long long>(r.streams_ready),
      static_cast<long long>(r.streams_held),
      static_cast<long long>(r.streams_ok),
      static_cast<long long>(r.streams_cancelled_after_grace));
  if (r.latency_frames >= 0) {
    std::printf("server:    algorithmic latency %lld frames (%.1f ms)\n",
                static_cast<long long>(r.latency_frames),
                r.latency_seconds * 1e3);
  }
}

// Each frame's latency beyond the algorithmic one, end to end, and the frames
// late, early or queued.
void PrintLatencies(const LoadReport& r) {
  const LoadOptions& o = r.options;
  const HistogramSnapshot& h = r.latency;
  std::printf(
      "latency per frame beyond the algorithmic one (%lld frames): p50 %.2f, "
      "p90 %.2f, p99 %.2f, p99.9 %.2f, max %.2f ms\n",
      static_cast<long long>(h.count()), Ms(h.Percentile(0.5)),
      Ms(h.Percentile(0.9)), Ms(h.Percentile(0.99)), Ms(h.Percentile(0.999)),
      Ms(h.max_micros()));
  const HistogramSnapshot& e = r.end_to_end;
  std::printf(
      "end to end per frame (input n sent -> output n received, the "
      "algorithmic latency included): p50 %.2f, p90 %.2f, p99 %.2f, max %.2f "
      "ms\n",
      Ms(e.Percentile(0.5)), Ms(e.Percentile(0.9)), Ms(e.Percentile(0.99)),
      Ms(e.max_micros()));
  std::printf(
      "late:      %lld frames (%.3f%%) later than one frame (%.1f ms)\n",
      static_cast<long long>(r.late_frames),
      h.count() > 0 ? 100.0 * r.late_frames / h.count() : 0.0, 1e3 / o.fps);
  if (r.early_frames > 0) {
    std::printf(
        "early:     %lld frames (%.1f%%) arrived before input n+%lld was due, "
        "up to %.1f ms (the stated latency bounds them; counted as 0)\n",
        static_cast<long long>(r.early_frames),
        h.count() > 0 ? 100.0 * r.early_frames / h.count() : 0.0,
        static_cast<long long>(r.latency_frames), r.max_early_ms);
  }
  if (r.frames_queued_behind_write > 0) {
    std::printf(
        "queued:    %lld frames waited for the stream's previous write "
        "(flow control)\n",
        static_cast<long long>(r.frames_queued_behind_write));
  }
}

// Whether every stream got every frame once and in order, the client's cost,
// the server's view, recovery and pacing.
void PrintDelivery(const LoadReport& r) {
  std::printf(
      "delivery:  %lld of %lld streams got every frame once and in order "
      "(%lld gaps, %lld out of order)\n",
      static_cast<long long>(r.streams_complete),
      static_cast<long long>(r.streams_started), static_cast<long long>(r.gaps),
      static_cast<long long>(r.out_of_order));
  std::printf("client cpu: %.1f s (%.2f cores)\n", r.client_cpu_seconds,
              r.wall_seconds > 0 ? r.client_cpu_seconds / r.wall_seconds : 0.0);
  if (r.server) PrintServerView(*r.server, r.wall_seconds);
  if (r.resumes + r.retries + r.reregistrations > 0) {
    std::printf(
        "recovery:  %lld resumes, %lld retries, %lld re-registrations; "
        "%lld frames resent, %lld repeated outputs dropped; resume p50 "
        "%.1f ms, max %.1f ms (stall max %.1f ms)\n",
        static_cast<long long>(r.resumes), static_cast<long long>(r.retries),
        static_cast<long long>(r.reregistrations),
        static_cast<long long>(r.frames_resent),
        static_cast<long long>(r.duplicates_dropped),
        Ms(r.resume_latency.Percentile(0.5)), Ms(r.resume_latency.max_micros()),
        Ms(r.resume_stall.max_micros()));
  }
  std::printf(
      "pacing:    %lld ticks, %lld stalls (> 20 ms late), worst %.1f ms\n",
      static_cast<long long>(r.ticks), static_cast<long long>(r.stalls),
      r.max_tick_lateness_ms);
}

// The errors by code, the protocol's, and streams that never finished.
void PrintErrors(const LoadReport& r) {
  if (r.errors.empty() && r.protocol_errors == 0) {
    std::printf("errors:    none%s\n",
                r.streams_cancelled_after_grace > 0
                    ? " (but streams were cancelled after the grace)"
                    : "");
  }
  for (const auto& [code, count] : r.errors) {
    std::printf("errors:    %s x %lld: %s\n", code.c_str(),
                static_cast<long long>(count),
                r.error_messages.at(code).c_str());
  }
  if (r.protocol_errors > 0) {
    std::printf("errors:    protocol x %lld: %s\n",
                static_cast<long long>(r.protocol_errors),
                r.first_protocol_error.c_str());
  }
  if (r.leaked_streams) {
    std::printf("warning:   some streams never finished after cancellation\n");
  }
}

void PrintReport(const LoadReport& r) {
  PrintTraffic(r);
  PrintLatencies(r);
  PrintDelivery(r);
  PrintErrors(r);
}

// Once a second on stderr (progress/progress.h: on a terminal, or with
// --progress); the latency figures cover the last second.
class ProgressLine {
 public:
  ProgressLine(double duration, progress::Show show)
      : bar_({.label = "load",
              .total = duration,
              .unit = "s",
              .show = show,
              .min_interval_seconds = 0,
              .line_interval_seconds = 0}) {}
  // Ends the line; nothing is printed afterwards.
  void End() {
    if (!last_detail_.empty()) bar_.Finish(previous_elapsed_, last_detail_);
  }

  void operator()(const LoadProgress& p) {
    if (!bar_.enabled()) return;
    const HistogramSnapshot last = p.latency.Since(previous_latency_);
    const double dt = p.elapsed_seconds - previous_elapsed_;
    const double sent = dt > 0 ? (p.frames_sent - previous_sent_) / dt : 0;
    const double received =
        dt > 0 ? (p.frames_received - previous_received_) / dt : 0;
    last_detail_ = absl::StrFormat(
        "open %lld, failed %lld | sent %.0f/s, received %.0f/s | last 1 s: "
        "p50 %.2f ms, p99 %.2f ms beyond the algorithmic latency | stalls %lld",
        static_cast<long long>(p.open_streams),
        static_cast<long long>(p.failed_streams), sent, received,
        Ms(last.Percentile(0.5)), Ms(last.Percentile(0.99)),
        static_cast<long long>(p.stalls));
    bar_.Update(p.elapsed_seconds, last_detail_);
    previous_latency_ = p.latency;
    previous_elapsed_ = p.elapsed_seconds;
    previous_sent_ = p.frames_sent;
    previous_received_ = p.frames_received;
  }

 private:
  progress::ProgressBar bar_;
  std::string last_detail_;
  HistogramSnapshot previous_latency_;
  double previous_elapsed_ = 0;
  int64_t previous_sent_ = 0;
  int64_t previous_received_ = 0;
};

absl::StatusOr<std::string> FirstStyle(const Endpoints& endpoints) {
  return OnAnyAddress<std::string>(
      endpoints, [&](int e) -> absl::StatusOr<std::string> {
        grpc::ClientContext context;
        SetTimeout(&context, 30);
        endpoints.Prepare(&context);
        v1::ListStylesResponse response;
        if (absl::Status s =
                FromGrpc("ListStyles",
                         endpoints.stub(e).ListStyles(
                             &context, v1::ListStylesRequest(), &response));
            !s.ok()) {
          return s;
        }
        if (response.styles_size() == 0) {
          return absl::FailedPreconditionError(
              "the server has no styles registered: give --style FILE.bvh");
        }
        return response.styles(0).style_id();
      });
}

// The numbers and the method of the load run from the flags: usage errors.
absl::Status LoadSettingsFromFlags(const options::Values& flags,
                                   LoadOptions* options) {
  absl::StatusOr<int64_t> streams =
      flags.GetInt("streams", 1, 1, kMaxLoadStreams);
  absl::StatusOr<double> duration =
      flags.GetDouble("duration", 10, 1e-3, kMaxLoadSeconds);
  absl::StatusOr<double> fps = flags.GetDouble("fps", 60, 1, 1000);
  absl::StatusOr<int64_t> chunk = flags.GetInt("chunk", 1, 1, kMaxChunkFrames);
  absl::StatusOr<int64_t> lookahead =
      flags.GetInt("lookahead", stylize::kDefaultLookahead, 0, 1000);
  absl::StatusOr<int64_t> channels = flags.GetInt("channels", 1, 1, 64);
  absl::StatusOr<double> grace = flags.GetDouble("grace", 10, 0, 600);
  absl::StatusOr<double> start_spread =
      flags.GetDouble("start-spread", 1, 0, 60);
  absl::StatusOr<int64_t> window = flags.GetInt(
      "resume-window", kDefaultResumeWindowFrames, 0, int64_t{1} << 40);
  absl::StatusOr<v1::Method> method =
      ParseMethod(flags.GetOr("method", "soft"));
  for (const absl::Status& s :
       {streams.status(), duration.status(), fps.status(), chunk.status(),
        lookahead.status(), channels.status(), grace.status(), window.status(),
        method.status(), start_spread.status()}) {
    if (!s.ok()) return s;
  }
  options->streams = static_cast<int>(*streams);
  options->duration_seconds = *duration;
  options->fps = *fps;
  options->chunk = static_cast<int>(*chunk);
  options->start_spread_seconds = *start_spread;
  options->lookahead = static_cast<uint32_t>(*lookahead);
  options->server_metrics = flags.GetOr("server-metrics", "");
  options->channels = static_cast<int>(std::min(*channels, *streams));
  options->grace_seconds = *grace;
  options->resume_window = *window;
  options->method = *method;
  return absl::OkStatus();
}

// What the server decides of the load run: the model's band and rate (they
// size what a resumed stream resends) and the style streamed, registered
// from the style flags or else the server's first.
absl::Status ServerSettings(const options::Values& flags,
                            const Endpoints& endpoints, LoadOptions* options) {
  absl::StatusOr<v1::ModelInfo> model =
      FetchModelInfo(endpoints, 30, options->model);
  if (!model.ok()) return model.status();
  options->omega = static_cast<int>(model->omega());
  if (model->model_fps() > 0) options->model_fps = model->model_fps();
  if (options->lookahead <
      static_cast<uint32_t>(model->latency_frames_by_lookahead_size())) {
    options->model_latency_frames = static_cast<int>(
        model->latency_frames_by_lookahead(options->lookahead));
  }
  absl::StatusOr<StyleSelection> selection =
      StyleSelectionFromFlags(flags, {}, /*required=*/false);
  if (!selection.ok()) return selection.status();
  absl::StatusOr<std::string> style_id;
  if (!selection->library.empty()) {
    absl::StatusOr<v1::StyleInfo> info =
        OnAnyAddress<v1::StyleInfo>(endpoints, [&](int e) {
          return RegisterStyle(endpoints, e, selection->library, 60);
        });
    style_id = info.ok() ? absl::StatusOr<std::string>(info->style_id())
                         : info.status();
    options->style_library = std::move(selection->library);
  } else if (!selection->style_id.empty()) {
    style_id = selection->style_id;
  } else {
    style_id = FirstStyle(endpoints);
  }
  if (!style_id.ok()) return style_id.status();
  options->style_id = *style_id;
  return absl::OkStatus();
}

// The report as JSON (`format` gestyle or ghz) in `json_path`.
absl::Status WriteJsonReport(const LoadReport& report,
                             const std::string& format,
                             const std::string& json_path) {
  std::ofstream out(json_path);
  out << (format == "ghz" ? GhzReportJson(report, absl::Now())
                          : ReportJson(report))
             .dump(2)
      << "\n";
  out.close();
  if (!out) {
    return absl::PermissionDeniedError(
        absl::StrCat(json_path, ": cannot write the report"));
  }
  return absl::OkStatus();
}

}  // namespace

int RunLoad(absl::Span<char* const> args) {
  const std::vector<options::Option>& specs = Specs();
  std::optional<options::Values> flags(std::in_place);
  if (std::optional<int> done =
          ParseOptionsOnly(args, specs, kSynopsis, &*flags)) {
    return *done;
  }
  LoadOptions options;
  absl::StatusOr<std::optional<float>> strength = StrengthFromFlags(*flags);
  if (!strength.ok()) {
    return UsageError(strength.status().message(), kSynopsis, specs);
  }
  options.strength = *strength;
  absl::StatusOr<ConnectOptions> connect = ConnectOptionsFromFlags(*flags);
  if (!connect.ok()) {
    return UsageError(connect.status().message(), kSynopsis, specs);
  }
  options.connect = *std::move(connect);
  if (absl::Status s = LoadSettingsFromFlags(*flags, &options); !s.ok()) {
    return UsageError(s.message(), kSynopsis, specs);
  }
  const std::string format = flags->GetOr("format", "gestyle");
  if (format != "gestyle" && format != "ghz") {
    return UsageError(
        absl::StrCat("option --format: '", format, "' is not gestyle or ghz"),
        kSynopsis, specs);
  }
  if (flags->Has("format") && !flags->Has("json")) {
    return UsageError("option --format needs --json FILE to write to",
                      kSynopsis, specs);
  }
  bool rig_usage_error = false;
  absl::StatusOr<StreamRig> rig = StreamRigFromFlags(*flags, &rig_usage_error);
  if (!rig.ok()) {
    return rig_usage_error
               ? UsageError(rig.status().message(), kSynopsis, specs)
               : Failure(rig.status());
  }
  options.rig = rig->wire;
  options.lower_body = rig->lower_body;
  options.model = rig->model;
  options.quaternion_order = rig->quaternion_order;

  const std::string clip_path = flags->GetOr("clip", GESTYLE_DEFAULT_CLIP);
  absl::StatusOr<std::string> text =
      ReadFileText(clip_path, motion::BvhLimits().max_file_bytes);
  if (!text.ok()) return Failure(text.status());
  absl::StatusOr<motion::Motion> clip = motion::ParseBvh(*text, clip_path);
  if (!clip.ok()) return Failure(clip.status());
  absl::StatusOr<std::string> header = SkeletonHeader(*text, clip_path);
  if (!header.ok()) return Failure(header.status());
  absl::StatusOr<int> hips = StreamHipsJoint(clip->skeleton, rig->local);
  if (!hips.ok()) {
    return Failure(
        absl::Status(hips.status().code(),
                     absl::StrCat(clip_path, ": ", hips.status().message())));
  }
  absl::StatusOr<WireClip> wire =
      ToWire(*clip, {.hips = *hips, .quaternion_order = rig->quaternion_order});
  if (!wire.ok()) {
    return Failure(absl::InvalidArgumentError(
        absl::StrCat(clip_path, ": ", wire.status().message())));
  }
  options.skeleton_bvh = *std::move(header);

  {
    absl::StatusOr<std::unique_ptr<Endpoints>> endpoints =
        Endpoints::Create(options.connect);
    if (!endpoints.ok()) {
      return UsageError(endpoints.status().message(), kSynopsis, specs);
    }
    if (absl::Status s = ServerSettings(*flags, **endpoints, &options);
        !s.ok()) {
      return Failure(s);
    }
  }

  absl::StatusOr<progress::Show> show = progress::ShowFromValues(*flags);
  if (!show.ok()) return UsageError(show.status().message(), kSynopsis, specs);
  ProgressLine progress(options.duration_seconds, *show);
  absl::StatusOr<LoadReport> report =
      RunLoadTest(options, *wire, [&](const LoadProgress& p) { progress(p); });
  progress.End();
  if (!report.ok()) {
    return UsageError(report.status().message(), kSynopsis, specs);
  }
  PrintReport(*report);
  if (const std::optional<std::string> json_path = flags->Get("json")) {
    if (absl::Status s = WriteJsonReport(*report, format, *json_path);
        !s.ok()) {
      return Failure(s);
    }
  }
  const bool failed = !report->errors.empty() || report->protocol_errors > 0 ||
                      report->streams_cancelled_after_grace > 0 ||
                      report->leaked_streams || report->frames_received == 0 ||
                      report->streams_complete != report->streams_started;
  return failed ? 1 : 0;
}

}  // namespace gestyle::client
