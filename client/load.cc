#include "load.h"

#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <memory>
#include <mutex>
#include <optional>
#include <queue>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gestyle/wire/fields.h"
#include "load_stream.h"
#include "rpc.h"

namespace gestyle::client {
namespace {

using load::CallRequest;
using load::Clock;
using load::FromSeconds;
using load::LoadStream;
using load::Micros;
using load::RunState;
using load::StoreMax;
using load::ToSeconds;

constexpr Clock::duration kTick = std::chrono::milliseconds(1);
constexpr Clock::duration kStallThreshold = std::chrono::milliseconds(20);
// How long cancelled streams get to report OnDone before the run gives up
// on freeing them.
constexpr Clock::duration kCancelWait = std::chrono::seconds(10);
constexpr double kRegisterTimeoutSeconds = 30;

absl::Status Validate(const LoadOptions& o, const WireClip& clip) {
  if (o.streams < 1 || o.streams > kMaxLoadStreams) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--streams: ", o.streams, " is outside 1..", kMaxLoadStreams));
  }
  if (!(o.duration_seconds > 0) || o.duration_seconds > kMaxLoadSeconds) {
    return absl::InvalidArgumentError(
        absl::StrCat("--duration: ", o.duration_seconds, " is outside (0, ",
                     kMaxLoadSeconds, "]"));
  }
  if (!(o.start_spread_seconds >= 0) || o.start_spread_seconds > 60) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--start-spread: ", o.start_spread_seconds, " is outside [0, 60]"));
  }
  if (absl::Status s = wire::CheckInputFps(o.fps, "--fps"); !s.ok()) return s;
  if (o.chunk < 1 || o.chunk > kMaxChunkFrames) {
    return absl::InvalidArgumentError(
        absl::StrCat("--chunk: ", o.chunk, " is outside 1..", kMaxChunkFrames));
  }
  if (o.channels < 1 || o.channels > 64 || o.channels > o.streams) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--channels: ", o.channels, " is outside 1..min(64, --streams)"));
  }
  if (!(o.grace_seconds >= 0) || o.grace_seconds > 600) {
    return absl::InvalidArgumentError(
        absl::StrCat("--grace: ", o.grace_seconds, " is outside 0..600"));
  }
  if (o.resume_window < 0) {
    return absl::InvalidArgumentError("--resume-window must be >= 0");
  }
  if (o.style_id.empty()) return absl::InvalidArgumentError("no style id");
  if (clip.num_frames <= 0 || clip.num_joints <= 0) {
    return absl::InvalidArgumentError("the clip has no frames");
  }
  return absl::OkStatus();
}

// Registers the style clip wherever a stream met NOT_FOUND, one endpoint at
// a time, then lets the waiting streams retry.
void RegistrationLoop(RunState& run,
                      std::vector<std::unique_ptr<LoadStream>>& streams) {
  for (;;) {
    int endpoint = 0;
    {
      std::unique_lock<std::mutex> lock(run.register_mu);
      run.register_cv.wait(lock, [&] {
        return run.stop_registering || !run.register_queue.empty();
      });
      if (run.register_queue.empty()) return;
      endpoint = run.register_queue.front();
      run.register_queue.pop_front();
    }
    absl::StatusOr<v1::StyleInfo> info =
        RegisterStyle(*run.endpoints, endpoint, run.options.style_library,
                      kRegisterTimeoutSeconds, run.options.style_id);
    const bool ok = info.ok() && info->style_id() == run.options.style_id;
    if (ok) run.reregistrations.fetch_add(1, std::memory_order_relaxed);
    std::vector<int> waiting;
    {
      std::lock_guard<std::mutex> lock(run.register_mu);
      waiting.swap(run.register_waiting[endpoint]);
    }
    for (int s : waiting) streams[s]->Registered(endpoint, ok);
  }
}

double ProcessCpuSeconds() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  auto seconds = [](const timeval& t) { return t.tv_sec + t.tv_usec * 1e-6; };
  return seconds(usage.ru_utime) + seconds(usage.ru_stime);
}

absl::StatusOr<MetricSamples> ScrapeServer(const std::string& address) {
  absl::StatusOr<std::string> page = FetchMetricsPage(address);
  if (!page.ok()) return page.status();
  return ParseMetricsPage(*page);
}

// The pacing thread's queue: when each stream's next block is due.
using Schedule =
    std::priority_queue<std::pair<Clock::time_point, int>,
                        std::vector<std::pair<Clock::time_point, int>>,
                        std::greater<>>;

// What the pacing thread saw: its ticks and the latest wake-up (those
// later than kStallThreshold count in RunState::stalls).
struct PacerStats {
  std::atomic<int64_t> ticks{0};
  std::atomic<int64_t> max_lateness_us{0};
};

// The pacing thread: a tick every kTick from `t0` on, at which it opens
// the calls that are due (the only place that opens calls after the first
// ones) and paces every stream whose next block is due, until `stop`.
void PaceStreams(RunState& run,
                 std::vector<std::unique_ptr<LoadStream>>& streams,
                 Schedule& schedule, Clock::time_point t0,
                 const std::atomic<bool>& stop, PacerStats& stats) {
  std::priority_queue<CallRequest, std::vector<CallRequest>, std::greater<>>
      calls;
  std::vector<CallRequest> incoming;
  Clock::time_point target = t0;
  while (!stop.load(std::memory_order_relaxed)) {
    std::this_thread::sleep_until(target);
    const Clock::time_point now = Clock::now();
    const Clock::duration late = now - target;
    stats.ticks.fetch_add(1, std::memory_order_relaxed);
    if (late > kStallThreshold) {
      run.stalls.fetch_add(1, std::memory_order_relaxed);
    }
    const int64_t late_us = Micros(late);
    if (late_us > stats.max_lateness_us.load(std::memory_order_relaxed)) {
      stats.max_lateness_us.store(late_us, std::memory_order_relaxed);
    }
    {
      std::lock_guard<std::mutex> lock(run.requests_mu);
      incoming.swap(run.requests);
    }
    for (const CallRequest& r : incoming) calls.push(r);
    incoming.clear();
    while (!calls.empty() && calls.top().when <= now) {
      const CallRequest r = calls.top();
      calls.pop();
      streams[r.stream]->OpenCall(r.endpoint);
    }
    while (!schedule.empty() && schedule.top().first <= now) {
      const int i = schedule.top().second;
      schedule.pop();
      if (std::optional<Clock::time_point> next = streams[i]->Pace(now)) {
        schedule.emplace(*next, i);
      }
    }
    target += kTick;
    if (target <= now) target = now + kTick;
  }
}

// The main thread until every stream is done: past `cancel_at` it cancels
// what is still open, and kCancelWait later gives up on it (true: streams
// leaked). `progress`, when set, hears every second.
bool WaitForStreams(RunState& run,
                    std::vector<std::unique_ptr<LoadStream>>& streams,
                    Clock::time_point run_start, Clock::time_point cancel_at,
                    const std::function<void(const LoadProgress&)>& progress) {
  const int64_t num_streams = static_cast<int64_t>(streams.size());
  bool cancelled = false;
  Clock::time_point next_progress = run_start + std::chrono::seconds(1);
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(run.mu);
      const Clock::time_point wake = std::min(
          next_progress, cancelled ? cancel_at + kCancelWait : cancel_at);
      run.cv.wait_until(lock, wake, [&] { return run.done == num_streams; });
      if (run.done == num_streams) return false;
    }
    const Clock::time_point now = Clock::now();
    if (!cancelled && now >= cancel_at) {
      for (std::unique_ptr<LoadStream>& s : streams) s->CancelIfOpen();
      cancelled = true;
    } else if (cancelled && now >= cancel_at + kCancelWait) {
      return true;
    }
    if (now >= next_progress) {
      next_progress += std::chrono::seconds(1);
      if (progress) {
        LoadProgress p;
        p.elapsed_seconds = ToSeconds(now - run_start);
        p.frames_sent = run.frames_sent.load();
        p.frames_received = run.frames_received.load();
        p.open_streams = run.open.load();
        p.failed_streams = run.failed.load();
        p.stalls = run.stalls.load();
        p.latency = run.latency.Snapshot();
        progress(p);
      }
    }
  }
}

// When the run began, when stream 0's frame 0 was due, and when it ended.
struct RunTimes {
  Clock::time_point run_start, t0, run_end;
};

// The run's report from what its streams, the pacer and the server (with
// --server-metrics, its counters since `metrics_before`) say; without the
// per-stream reports when streams leaked. No secret of the options is
// copied into it.
LoadReport MakeReport(const LoadOptions& options, RunState& run,
                      const std::vector<std::unique_ptr<LoadStream>>& streams,
                      bool leaked, const RunTimes& times,
                      const PacerStats& pacer, double cpu_before,
                      const std::optional<MetricSamples>& metrics_before) {
  LoadReport report;
  report.options = options;
  report.options.skeleton_bvh.clear();
  report.options.style_library.clips.clear();
  report.options.connect.tls_key.clear();
  report.options.connect.auth_token.clear();
  report.frames_per_stream = run.frames_per_stream;
  report.offered_frames_per_second = options.streams * options.fps;
  report.frames_sent = run.frames_sent.load();
  report.frames_resent = run.frames_resent.load();
  report.frames_received = run.frames_received.load();
  const Clock::time_point last_write{Clock::duration(run.last_write.load())};
  const Clock::time_point last_receive{
      Clock::duration(run.last_receive.load())};
  report.sent_window_seconds =
      std::max(options.duration_seconds, ToSeconds(last_write - times.t0));
  report.wall_seconds = ToSeconds(times.run_end - times.run_start);
  report.streams_started = options.streams;
  report.streams_ready = run.streams_ready.load();
  report.resume_policy = run.policy;
  if (!leaked) {
    for (const std::unique_ptr<LoadStream>& s : streams) {
      report.streams_held += s->Held() ? 1 : 0;
      report.streams_complete += s->Complete() ? 1 : 0;
      report.per_stream.push_back(s->Report());
      const StreamReport& r = report.per_stream.back();
      report.resumes += r.resumes;
      report.retries += r.retries;
      report.duplicates_dropped += r.duplicates_dropped;
      report.gaps += r.gaps;
      report.out_of_order += r.out_of_order;
    }
  }
  report.reregistrations = run.reregistrations.load();
  report.peak_open_streams = run.peak_open.load();
  report.latency = run.latency.Snapshot();
  report.end_to_end = run.end_to_end.Snapshot();
  report.client_cpu_seconds = ProcessCpuSeconds() - cpu_before;
  if (metrics_before) {
    // A server that stopped answering leaves the report without its view.
    if (absl::StatusOr<MetricSamples> after =
            ScrapeServer(options.server_metrics);
        after.ok()) {
      report.server = ServerViewSince(*metrics_before, *after);
    }
  }
  report.resume_latency = run.resume_latency.Snapshot();
  report.resume_stall = run.resume_stall.Snapshot();
  report.late_frames = run.late_frames.load();
  report.early_frames = run.early_frames.load();
  report.max_early_ms = run.most_early_us.load() / 1e3;
  report.ticks = pacer.ticks.load();
  report.stalls = run.stalls.load();
  report.max_tick_lateness_ms = pacer.max_lateness_us.load() / 1e3;
  report.frames_queued_behind_write = run.queued_frames.load();
  report.latency_frames = run.latency_frames.load();
  {
    std::lock_guard<std::mutex> lock(run.mu);
    report.streams_ok = run.ok;
    report.streams_cancelled_after_grace = run.cancelled_after_grace;
    report.errors = run.errors;
    report.error_messages = run.error_messages;
    report.recovered_errors = run.recovered_errors;
    report.protocol_errors = run.protocol_errors;
    report.first_protocol_error = run.first_protocol_error;
    report.latency_seconds = run.latency_seconds;
  }
  // Output trails input by the algorithmic latency by design.
  report.received_window_seconds =
      std::max(options.duration_seconds,
               ToSeconds(last_receive - times.t0) - report.latency_seconds);
  report.leaked_streams = leaked;
  return report;
}

}  // namespace

absl::StatusOr<LoadReport> RunLoadTest(
    const LoadOptions& options, const WireClip& clip,
    const std::function<void(const LoadProgress&)>& progress) {
  if (absl::Status s = Validate(options, clip); !s.ok()) return s;
  // The server's counters before the run; a metrics address that does not
  // answer fails the run before any stream opens.
  std::optional<MetricSamples> metrics_before;
  if (!options.server_metrics.empty()) {
    absl::StatusOr<MetricSamples> m = ScrapeServer(options.server_metrics);
    if (!m.ok()) return m.status();
    metrics_before = *std::move(m);
  }
  const double cpu_before = ProcessCpuSeconds();
  absl::StatusOr<std::unique_ptr<Endpoints>> endpoints =
      Endpoints::Create(options.connect, options.channels);
  if (!endpoints.ok()) return endpoints.status();
  const int64_t frames_per_stream = std::max<int64_t>(
      1,
      static_cast<int64_t>(std::floor(options.duration_seconds * options.fps)));
  auto run_state = std::make_unique<RunState>(options, clip, frames_per_stream,
                                              *std::move(endpoints));
  RunState& run = *run_state;
  const int num_endpoints = run.endpoints->size();

  RunTimes times;
  times.run_start = Clock::now();
  std::vector<std::unique_ptr<LoadStream>> streams;
  streams.reserve(options.streams);
  for (int i = 0; i < options.streams; ++i) {
    streams.push_back(std::make_unique<LoadStream>(run_state.get(), i));
  }
  std::thread registrar([&] { RegistrationLoop(run, streams); });
  for (int i = 0; i < options.streams; ++i) {
    StoreMax(run.peak_open, run.open.fetch_add(1) + 1);
    streams[i]->OpenCall(i % num_endpoints);
  }

  // Stream i starts i/N of the spread after stream 0, so sends spread
  // evenly over each block period instead of bunching in one tick. The
  // spread defaults to a second: independent streams start at unrelated
  // times, so whatever a server does every few frames (a model token every
  // 8) falls at evenly spread times too, not on one frame of every stream.
  const double block_seconds = options.chunk / options.fps;
  const double spread_seconds =
      block_seconds *
      std::max(1.0, std::ceil(options.start_spread_seconds / block_seconds));
  times.t0 = Clock::now() + std::chrono::milliseconds(5);
  Schedule schedule;
  for (int i = 0; i < options.streams; ++i) {
    const Clock::time_point start =
        times.t0 + FromSeconds(spread_seconds * i / options.streams);
    streams[i]->SetStart(start);
    const int64_t first_block =
        std::min<int64_t>(options.chunk, frames_per_stream);
    schedule.emplace(start + FromSeconds((first_block - 1) / options.fps), i);
  }

  std::atomic<bool> stop_pacing{false};
  PacerStats pacer_stats;
  std::thread pacer([&] {
    PaceStreams(run, streams, schedule, times.t0, stop_pacing, pacer_stats);
  });
  const Clock::time_point last_due =
      times.t0 +
      FromSeconds(spread_seconds + (frames_per_stream - 1) / options.fps);
  const bool leaked =
      WaitForStreams(run, streams, times.run_start,
                     last_due + FromSeconds(options.grace_seconds), progress);
  stop_pacing.store(true);
  pacer.join();
  {
    std::lock_guard<std::mutex> lock(run.register_mu);
    run.stop_registering = true;
    run.register_cv.notify_all();
  }
  registrar.join();
  times.run_end = Clock::now();

  LoadReport report = MakeReport(options, run, streams, leaked, times,
                                 pacer_stats, cpu_before, metrics_before);
  if (leaked) {
    // A reactor that never reported OnDone may still be called back: its
    // memory, the streams and the channels must outlive this function.
    for (std::unique_ptr<LoadStream>& s : streams) (void)s.release();
    (void)run_state.release();
  }
  return report;
}

}  // namespace gestyle::client
