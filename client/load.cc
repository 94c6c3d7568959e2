#include "load.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <optional>
#include <queue>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gestyle/v1/gestyle.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "rpc.h"

namespace gestyle::client {
namespace {

using Clock = std::chrono::steady_clock;
constexpr Clock::duration kTick = std::chrono::milliseconds(1);
constexpr Clock::duration kStallThreshold = std::chrono::milliseconds(20);
// How long cancelled streams get to report OnDone before the run gives up
// on freeing them.
constexpr Clock::duration kCancelWait = std::chrono::seconds(10);
// Frames a stream may hold waiting behind its in-flight write (or its chunk,
// if larger).
constexpr int kMaxPendingFrames = 32;
// A response buffer that grew past this many frames (the server coalesces
// output while a stream lags) is freed rather than kept for reuse.
constexpr uint32_t kMaxKeptResponseFrames = 64;

template <typename T>
void StoreMax(std::atomic<T>& target, T value) {
  T seen = target.load(std::memory_order_relaxed);
  while (value > seen && !target.compare_exchange_weak(
                             seen, value, std::memory_order_relaxed)) {
  }
}

Clock::duration FromSeconds(double s) {
  return std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(s));
}

double ToSeconds(Clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

// State shared by every stream of one run.
struct RunState {
  RunState(const LoadOptions& o, const WireClip& c, int64_t frames)
      : options(o),
        clip(c),
        frames_per_stream(frames),
        late_threshold_us(static_cast<int64_t>(std::llround(1e6 / o.fps))) {}

  // Copies: reactors that outlive a run (see LoadReport::leaked_streams)
  // must not reach into the caller's objects.
  const LoadOptions options;
  const WireClip clip;
  const int64_t frames_per_stream;
  const int64_t late_threshold_us;

  LatencyHistogram latency;
  std::atomic<int64_t> frames_sent{0};
  std::atomic<int64_t> frames_received{0};
  std::atomic<int64_t> late_frames{0};
  std::atomic<int64_t> early_frames{0};
  std::atomic<int64_t> most_early_us{0};
  // Steady-clock times of the last completed pose write and the last frame
  // received.
  std::atomic<Clock::rep> last_write{0};
  std::atomic<Clock::rep> last_receive{0};
  std::atomic<int64_t> queued_frames{0};
  std::atomic<int64_t> streams_ready{0};
  std::atomic<int64_t> failed{0};
  std::atomic<int64_t> open{0};
  std::atomic<int64_t> peak_open{0};
  std::atomic<int64_t> stalls{0};
  std::atomic<int64_t> latency_frames{-1};

  std::mutex mu;
  std::condition_variable cv;
  int64_t done = 0;  // guarded by mu
  int64_t ok = 0;
  int64_t cancelled_after_grace = 0;
  int64_t protocol_errors = 0;
  std::string first_protocol_error;
  std::map<std::string, int64_t> errors;
  std::map<std::string, std::string> error_messages;
  double latency_seconds = 0;

  void ProtocolError(const std::string& what) {
    std::lock_guard<std::mutex> lock(mu);
    if (protocol_errors++ == 0) first_protocol_error = what;
  }
};

class LoadStream final
    : public grpc::ClientBidiReactor<v1::StylizeRequest, v1::StylizeResponse> {
 public:
  explicit LoadStream(RunState* run) : run_(run) {}

  // Binds the call, queues the config and the first read, and starts it.
  // The hold keeps OnDone away until the pacing thread's last write.
  void Start(v1::GestyleService::Stub* stub) {
    stub->async()->Stylize(&context_, this);
    const LoadOptions& o = run_->options;
    v1::StreamConfig* config = in_flight_.mutable_config();
    config->set_style_id(o.style_id);
    config->set_input_fps(o.fps);
    config->set_method(o.method);
    config->set_lookahead_tokens(o.lookahead);
    config->set_skeleton_bvh(o.skeleton_bvh);
    {
      std::lock_guard<std::mutex> lock(mu_);
      write_in_flight_ = true;
    }
    StoreMax(run_->peak_open, run_->open.fetch_add(1) + 1);
    AddHold();
    StartWrite(&in_flight_);
    StartRead(&response_);
    StartCall();
  }

  // When the stream's frame 0 is due; set before pacing begins.
  void SetStart(Clock::time_point start) {
    start_ns_.store(start.time_since_epoch().count(),
                    std::memory_order_release);
  }

  // Pacing thread: appends every block due by `now` and starts a write if
  // none is in flight. Returns when to call again, nullopt when the stream
  // needs no more pacing (all frames handed over, or it is over).
  std::optional<Clock::time_point> Pace(Clock::time_point now) {
    const LoadOptions& o = run_->options;
    const int64_t total = run_->frames_per_stream;
    bool start_write = false;
    bool start_writes_done = false;
    bool release = false;
    std::optional<Clock::time_point> next;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (broken_ || all_appended_) return std::nullopt;
      bool backlogged = false;
      while (next_frame_ < total) {
        const int count =
            static_cast<int>(std::min<int64_t>(o.chunk, total - next_frame_));
        if (DueTime(next_frame_) > now) break;
        // Frames accumulate only behind a write; past the cap a stream
        // simply falls behind (its frames stay due and their latency counts
        // from the schedule), which bounds memory for any number of streams.
        if (write_in_flight_ &&
            static_cast<int64_t>(pending_.frame_count()) + count >
                std::max(o.chunk, kMaxPendingFrames)) {
          backlogged = true;
          break;
        }
        if (pending_.frame_count() == 0) pending_.set_first_frame(next_frame_);
        AppendFrames(run_->clip, next_frame_, count, &pending_);
        if (write_in_flight_) {
          run_->queued_frames.fetch_add(count, std::memory_order_relaxed);
        }
        next_frame_ += count;
      }
      all_appended_ = next_frame_ == total;
      if (!write_in_flight_) {
        if (pending_.frame_count() > 0) {
          in_flight_.mutable_poses()->Swap(&pending_);
          pending_.Clear();
          write_in_flight_ = true;
          start_write = true;
        } else if (all_appended_ && !writes_done_) {
          writes_done_ = true;
          write_in_flight_ = true;
          start_writes_done = true;
          release = TakeHoldLocked();
        }
      }
      if (!all_appended_) {
        next = DueTime(next_frame_);
        if (backlogged) {
          next = std::max(*next, now + FromSeconds(o.chunk / o.fps));
        }
      }
    }
    if (start_write) StartWrite(&in_flight_);
    if (start_writes_done) StartWritesDone();
    if (release) RemoveHold();
    return next;
  }

  // After OnDone: whether the stream got its ready and then wrote every
  // frame and half-closed without the call breaking first.
  bool Held() {
    std::lock_guard<std::mutex> lock(mu_);
    return had_ready_ && writes_done_;
  }

  // Main thread, past the grace period: cancels the call unless it is over.
  void CancelIfOpen() {
    bool release = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (done_) return;
      cancelled_by_client_ = true;
      broken_ = true;
      if (!write_in_flight_) release = TakeHoldLocked();
    }
    context_.TryCancel();
    if (release) RemoveHold();
  }

  void OnWriteDone(bool ok) override {
    bool start_write = false;
    bool start_writes_done = false;
    bool release = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (ok && in_flight_.has_poses()) {
        run_->frames_sent.fetch_add(in_flight_.poses().frame_count(),
                                    std::memory_order_relaxed);
        StoreMax(run_->last_write, Clock::now().time_since_epoch().count());
      }
      if (!ok || broken_) {
        // The call is over (or being ended); nothing more is written.
        broken_ = true;
        write_in_flight_ = false;
        release = TakeHoldLocked();
      } else if (pending_.frame_count() > 0) {
        in_flight_.mutable_poses()->Swap(&pending_);
        pending_.Clear();
        start_write = true;
      } else if (all_appended_ && !writes_done_) {
        writes_done_ = true;
        start_writes_done = true;
        release = TakeHoldLocked();
      } else {
        write_in_flight_ = false;
      }
    }
    if (start_write) StartWrite(&in_flight_);
    if (start_writes_done) StartWritesDone();
    if (release) RemoveHold();
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      StopWriting();
      return;
    }
    if (response_.has_ready()) {
      if (latency_frames_ >= 0) {
        return Violation("a second ready message");
      }
      latency_frames_ = response_.ready().latency_frames();
      had_ready_ = true;
      run_->streams_ready.fetch_add(1, std::memory_order_relaxed);
      int64_t unset = -1;
      if (run_->latency_frames.compare_exchange_strong(unset,
                                                       latency_frames_)) {
        std::lock_guard<std::mutex> lock(run_->mu);
        run_->latency_seconds = response_.ready().latency_seconds();
      }
    } else if (response_.has_frames()) {
      if (latency_frames_ < 0) return Violation("frames before ready");
      const v1::PoseBlock& block = response_.frames();
      const int64_t count = block.frame_count();
      if (static_cast<int64_t>(block.first_frame()) != next_output_ ||
          count <= 0 || count > run_->frames_per_stream - next_output_) {
        return Violation(absl::StrCat("output block of ", count, " frames at ",
                                      block.first_frame(), ", expected frame ",
                                      next_output_, " of ",
                                      run_->frames_per_stream));
      }
      if (block.rotations_size() != count * run_->clip.num_joints * 4 ||
          block.hips_translations_size() != count * 3) {
        return Violation(absl::StrCat("output block at frame ", next_output_,
                                      " is mis-sized"));
      }
      const Clock::time_point now = Clock::now();
      const int64_t last = run_->frames_per_stream - 1;
      for (int64_t n = next_output_; n < next_output_ + count; ++n) {
        const Clock::time_point due =
            DueTime(std::min(n + latency_frames_, last));
        const int64_t us =
            std::chrono::duration_cast<std::chrono::microseconds>(now - due)
                .count();
        if (us < 0) {
          run_->early_frames.fetch_add(1, std::memory_order_relaxed);
          StoreMax(run_->most_early_us, -us);
        }
        if (us > run_->late_threshold_us) {
          run_->late_frames.fetch_add(1, std::memory_order_relaxed);
        }
        run_->latency.Record(us);
      }
      next_output_ += count;
      run_->frames_received.fetch_add(count, std::memory_order_relaxed);
      StoreMax(run_->last_receive, now.time_since_epoch().count());
      if (block.frame_count() > kMaxKeptResponseFrames) {
        response_ = v1::StylizeResponse();
      }
    }
    StartRead(&response_);
  }

  void OnDone(const grpc::Status& status) override {
    bool cancelled_by_client;
    {
      std::lock_guard<std::mutex> lock(mu_);
      done_ = true;
      cancelled_by_client = cancelled_by_client_;
    }
    run_->open.fetch_sub(1);
    std::lock_guard<std::mutex> lock(run_->mu);
    if (protocol_error_) {
      run_->failed.fetch_add(1, std::memory_order_relaxed);
    } else if (status.ok()) {
      if (next_output_ == run_->frames_per_stream) {
        ++run_->ok;
      } else {
        run_->failed.fetch_add(1, std::memory_order_relaxed);
        if (run_->protocol_errors++ == 0) {
          run_->first_protocol_error =
              absl::StrCat("stream ended OK after ", next_output_, " of ",
                           run_->frames_per_stream, " output frames");
        }
      }
    } else if (cancelled_by_client) {
      run_->failed.fetch_add(1, std::memory_order_relaxed);
      ++run_->cancelled_after_grace;
    } else {
      run_->failed.fetch_add(1, std::memory_order_relaxed);
      const std::string code = StatusCodeName(status.error_code());
      if (run_->errors[code]++ == 0) {
        run_->error_messages[code] = status.error_message();
      }
    }
    ++run_->done;
    run_->cv.notify_all();
    // `this` may be deleted as soon as the lock is released.
  }

 private:
  // The scheduled send time of the block holding `frame`: a block leaves
  // when its last frame is due, frame k of the stream at start + k / fps.
  Clock::time_point DueTime(int64_t frame) const {
    const int64_t chunk = run_->options.chunk;
    const int64_t last =
        std::min((frame / chunk + 1) * chunk, run_->frames_per_stream) - 1;
    const Clock::time_point start{
        Clock::duration(start_ns_.load(std::memory_order_acquire))};
    return start + FromSeconds(static_cast<double>(last) / run_->options.fps);
  }

  // Returns whether the caller must RemoveHold (true exactly once).
  bool TakeHoldLocked() {
    if (hold_released_) return false;
    hold_released_ = true;
    return true;
  }

  // The read side is over: no further writes.
  void StopWriting() {
    bool release = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      broken_ = true;
      if (!write_in_flight_) release = TakeHoldLocked();
    }
    if (release) RemoveHold();
  }

  void Violation(const std::string& what) {
    protocol_error_ = true;
    run_->ProtocolError(what);
    context_.TryCancel();
    StopWriting();
  }

  RunState* const run_;
  grpc::ClientContext context_;
  std::atomic<Clock::rep> start_ns_{0};

  std::mutex mu_;
  v1::StylizeRequest in_flight_;  // the config, then pose blocks
  v1::PoseBlock pending_;         // frames due while a write is in flight
  int64_t next_frame_ = 0;        // next frame to append
  bool write_in_flight_ = false;  // a write or WritesDone is outstanding
  bool all_appended_ = false;
  bool writes_done_ = false;
  bool broken_ = false;  // no more writes: the call is over or ending
  bool hold_released_ = false;
  bool cancelled_by_client_ = false;
  bool done_ = false;

  // Read side: touched only by the read chain's reactions (serialised) and
  // by OnDone, which follows them.
  v1::StylizeResponse response_;
  int64_t latency_frames_ = -1;
  int64_t next_output_ = 0;
  bool had_ready_ = false;
  bool protocol_error_ = false;
};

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
  if (!(o.fps >= 1) || o.fps > 1000) {
    return absl::InvalidArgumentError(
        absl::StrCat("--fps: ", o.fps, " is outside 1..1000"));
  }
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
  if (o.style_id.empty()) return absl::InvalidArgumentError("no style id");
  if (clip.num_frames <= 0 || clip.num_joints <= 0) {
    return absl::InvalidArgumentError("the clip has no frames");
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<LoadReport> RunLoadTest(
    const LoadOptions& options, const WireClip& clip,
    const std::function<void(const LoadProgress&)>& progress) {
  if (absl::Status s = Validate(options, clip); !s.ok()) return s;
  const int64_t frames_per_stream = std::max<int64_t>(
      1,
      static_cast<int64_t>(std::floor(options.duration_seconds * options.fps)));
  auto run_state = std::make_unique<RunState>(options, clip, frames_per_stream);
  RunState& run = *run_state;

  std::vector<std::shared_ptr<grpc::Channel>> channels;
  std::vector<std::unique_ptr<v1::GestyleService::Stub>> stubs;
  for (int c = 0; c < options.channels; ++c) {
    channels.push_back(MakeChannel(options.server, c));
    stubs.push_back(v1::GestyleService::NewStub(channels.back()));
  }
  const Clock::time_point run_start = Clock::now();
  std::vector<std::unique_ptr<LoadStream>> streams;
  streams.reserve(options.streams);
  for (int i = 0; i < options.streams; ++i) {
    streams.push_back(std::make_unique<LoadStream>(run_state.get()));
    streams.back()->Start(stubs[i % options.channels].get());
  }

  // Stream i starts i/N of a block period after stream 0, so sends spread
  // evenly over each period instead of bunching in one tick.
  const double block_seconds = options.chunk / options.fps;
  const Clock::time_point t0 = Clock::now() + std::chrono::milliseconds(5);
  using Entry = std::pair<Clock::time_point, int>;
  std::priority_queue<Entry, std::vector<Entry>, std::greater<>> schedule;
  for (int i = 0; i < options.streams; ++i) {
    const Clock::time_point start =
        t0 + FromSeconds(block_seconds * i / options.streams);
    streams[i]->SetStart(start);
    const int64_t first_block =
        std::min<int64_t>(options.chunk, frames_per_stream);
    schedule.emplace(start + FromSeconds((first_block - 1) / options.fps), i);
  }

  std::atomic<bool> stop_pacing{false};
  std::atomic<int64_t> ticks{0};
  std::atomic<int64_t> max_lateness_us{0};
  std::thread pacer([&] {
    Clock::time_point target = t0;
    while (!schedule.empty() && !stop_pacing.load(std::memory_order_relaxed)) {
      std::this_thread::sleep_until(target);
      const Clock::time_point now = Clock::now();
      const Clock::duration late = now - target;
      ticks.fetch_add(1, std::memory_order_relaxed);
      if (late > kStallThreshold) {
        run.stalls.fetch_add(1, std::memory_order_relaxed);
      }
      const int64_t late_us =
          std::chrono::duration_cast<std::chrono::microseconds>(late).count();
      if (late_us > max_lateness_us.load(std::memory_order_relaxed)) {
        max_lateness_us.store(late_us, std::memory_order_relaxed);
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
  });

  const Clock::time_point last_due =
      t0 + FromSeconds(block_seconds + (frames_per_stream - 1) / options.fps);
  const Clock::time_point cancel_at =
      last_due + FromSeconds(options.grace_seconds);
  bool cancelled = false;
  bool leaked = false;
  Clock::time_point next_progress = run_start + std::chrono::seconds(1);
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(run.mu);
      const Clock::time_point wake = std::min(
          next_progress, cancelled ? cancel_at + kCancelWait : cancel_at);
      run.cv.wait_until(lock, wake,
                        [&] { return run.done == options.streams; });
      if (run.done == options.streams) break;
    }
    const Clock::time_point now = Clock::now();
    if (!cancelled && now >= cancel_at) {
      stop_pacing.store(true);
      for (std::unique_ptr<LoadStream>& s : streams) s->CancelIfOpen();
      cancelled = true;
    } else if (cancelled && now >= cancel_at + kCancelWait) {
      leaked = true;
      break;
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
  stop_pacing.store(true);
  pacer.join();
  const Clock::time_point run_end = Clock::now();

  LoadReport report;
  report.options = options;
  report.options.skeleton_bvh.clear();
  report.frames_per_stream = frames_per_stream;
  report.offered_frames_per_second = options.streams * options.fps;
  report.frames_sent = run.frames_sent.load();
  report.frames_received = run.frames_received.load();
  const Clock::time_point last_write{Clock::duration(run.last_write.load())};
  const Clock::time_point last_receive{
      Clock::duration(run.last_receive.load())};
  report.sent_window_seconds =
      std::max(options.duration_seconds, ToSeconds(last_write - t0));
  report.wall_seconds = ToSeconds(run_end - run_start);
  report.streams_started = options.streams;
  report.streams_ready = run.streams_ready.load();
  if (!leaked) {
    for (const std::unique_ptr<LoadStream>& s : streams) {
      report.streams_held += s->Held() ? 1 : 0;
    }
  }
  report.peak_open_streams = run.peak_open.load();
  report.latency = run.latency.Snapshot();
  report.late_frames = run.late_frames.load();
  report.early_frames = run.early_frames.load();
  report.max_early_ms = run.most_early_us.load() / 1e3;
  report.ticks = ticks.load();
  report.stalls = run.stalls.load();
  report.max_tick_lateness_ms = max_lateness_us.load() / 1e3;
  report.frames_queued_behind_write = run.queued_frames.load();
  report.latency_frames = run.latency_frames.load();
  {
    std::lock_guard<std::mutex> lock(run.mu);
    report.streams_ok = run.ok;
    report.streams_cancelled_after_grace = run.cancelled_after_grace;
    report.errors = run.errors;
    report.error_messages = run.error_messages;
    report.protocol_errors = run.protocol_errors;
    report.first_protocol_error = run.first_protocol_error;
    report.latency_seconds = run.latency_seconds;
  }
  // Output trails input by the algorithmic latency by design.
  report.received_window_seconds =
      std::max(options.duration_seconds,
               ToSeconds(last_receive - t0) - report.latency_seconds);
  report.leaked_streams = leaked;
  if (leaked) {
    // A reactor that never reported OnDone may still be called back: its
    // memory, the stubs and the channels must outlive this function.
    for (std::unique_ptr<LoadStream>& s : streams) (void)s.release();
    for (std::unique_ptr<v1::GestyleService::Stub>& s : stubs) {
      (void)s.release();
    }
    (void)run_state.release();
    auto* keep = new std::vector<std::shared_ptr<grpc::Channel>>(channels);
    (void)keep;
  }
  return report;
}

}  // namespace gestyle::client
