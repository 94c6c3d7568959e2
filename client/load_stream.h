// The streams of a load test (load.h) and the calls that carry them, apart
// from the run that paces and reports them (load.cc): the state every
// stream of a run shares, and one logical stream with its calls (a first
// one, and one per retry or resume; LoadCall, the callback reactor, is
// load_stream.cc's own).
#ifndef GESTYLE_CLIENT_LOAD_STREAM_H_
#define GESTYLE_CLIENT_LOAD_STREAM_H_

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "grpcpp/grpcpp.h"
#include "load.h"

namespace gestyle::client::load {

using Clock = std::chrono::steady_clock;

template <typename T>
void StoreMax(std::atomic<T>& target, T value) {
  T seen = target.load(std::memory_order_relaxed);
  while (value > seen && !target.compare_exchange_weak(
                             seen, value, std::memory_order_relaxed)) {
  }
}

inline Clock::duration FromSeconds(double s) {
  return std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(s));
}

inline double ToSeconds(Clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

inline int64_t Micros(Clock::duration d) {
  return std::chrono::duration_cast<std::chrono::microseconds>(d).count();
}

// A request to open a call for stream `stream` on `endpoint` at `when`.
struct CallRequest {
  Clock::time_point when;
  int stream = 0;
  int endpoint = 0;
  bool operator>(const CallRequest& o) const { return when > o.when; }
};

// State shared by every stream of one run.
struct RunState {
  RunState(const LoadOptions& o, const WireClip& c, int64_t frames,
           std::unique_ptr<Endpoints> e)
      : options(o),
        clip(c),
        frames_per_stream(frames),
        late_threshold_us(static_cast<int64_t>(std::llround(1e6 / o.fps))),
        policy(MakeResumePolicy(o.fps, o.model_fps, o.omega,
                                o.model_latency_frames, o.chunk,
                                o.resume_window)),
        endpoints(std::move(e)) {}

  // Copies: reactors that outlive a run (see LoadReport::leaked_streams)
  // must not reach into the caller's objects.
  const LoadOptions options;
  const WireClip clip;
  const int64_t frames_per_stream;
  const int64_t late_threshold_us;
  const ResumePolicy policy;
  const std::unique_ptr<Endpoints> endpoints;

  LatencyHistogram latency;
  LatencyHistogram end_to_end;
  LatencyHistogram resume_latency;
  LatencyHistogram resume_stall;
  std::atomic<int64_t> frames_sent{0};
  std::atomic<int64_t> frames_resent{0};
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
  std::atomic<int64_t> reregistrations{0};

  std::mutex mu;
  std::condition_variable cv;
  int64_t done = 0;  // guarded by mu
  int64_t ok = 0;
  int64_t cancelled_after_grace = 0;
  int64_t protocol_errors = 0;
  std::string first_protocol_error;
  std::map<std::string, int64_t> errors;
  std::map<std::string, std::string> error_messages;
  std::map<std::string, int64_t> recovered_errors;
  double latency_seconds = 0;
  std::string model_id;  // from the first ready

  // Calls to open, handed to the pacing thread (which alone opens calls
  // after the first ones, so no reaction ever starts an RPC).
  std::mutex requests_mu;
  std::vector<CallRequest> requests;

  // Style registrations, run on a thread of their own: per endpoint the
  // streams waiting for one.
  std::mutex register_mu;
  std::condition_variable register_cv;
  std::deque<int> register_queue;
  std::map<int, std::vector<int>> register_waiting;
  bool stop_registering = false;

  void RequestCall(int stream, int endpoint, Clock::time_point when) {
    std::lock_guard<std::mutex> lock(requests_mu);
    requests.push_back({when, stream, endpoint});
  }

  void RequestRegistration(int stream, int endpoint) {
    std::lock_guard<std::mutex> lock(register_mu);
    std::vector<int>& waiting = register_waiting[endpoint];
    waiting.push_back(stream);
    if (waiting.size() == 1) {
      register_queue.push_back(endpoint);
      register_cv.notify_one();
    }
  }
};

class LoadCall;

// One logical stream: the frames it is due to send, the output delivered,
// and its calls (a first one, and one per retry or resume).
class LoadStream {
 public:
  // Both out of line: LoadCall, which its calls are, is load_stream.cc's.
  LoadStream(RunState* run, int index);
  ~LoadStream();

  // Opens a call on `endpoint`, resending from the resume point. Never
  // called from a reaction.
  void OpenCall(int endpoint);

  // When the stream's frame 0 is due; set before pacing begins.
  void SetStart(Clock::time_point start) {
    start_ns_.store(start.time_since_epoch().count(),
                    std::memory_order_release);
  }

  // Pacing thread: marks every block due by `now` as produced and starts a
  // write if the current call has none in flight. Returns when to call
  // again, nullopt once every frame is due or the stream is over.
  std::optional<Clock::time_point> Pace(Clock::time_point now);

  // Main thread, past the grace period: cancels whatever is still open.
  void CancelIfOpen();

  // After the run: whether some call got a ready and then wrote every frame
  // and half-closed.
  bool Held() {
    std::lock_guard<std::mutex> lock(mu_);
    return had_ready_ && all_written_;
  }
  StreamReport Report() {
    std::lock_guard<std::mutex> lock(mu_);
    StreamReport r = report_;
    r.frames_expected = run_->frames_per_stream;
    r.frames_received = sequencer_.next_output();
    r.duplicates_dropped = sequencer_.duplicates();
    r.gaps = sequencer_.gaps();
    r.out_of_order = sequencer_.out_of_order();
    r.calls = sequencer_.calls();
    return r;
  }
  bool Complete() {
    std::lock_guard<std::mutex> lock(mu_);
    return sequencer_.complete() && sequencer_.gaps() == 0 &&
           sequencer_.out_of_order() == 0;
  }
  // Registration finished on `endpoint` (ok: the style is there now).
  void Registered(int endpoint, bool ok);

 private:
  friend class LoadCall;
  enum class Action { kNone, kWrite, kWritesDone };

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

  // Fills `call`'s next write; under mu_. Sets *release when the call's
  // hold must be removed.
  Action NextWriteLocked(LoadCall* call, bool* release);
  // A call's outcome; called from its OnDone. `this` may be destroyed as
  // soon as the run learns the stream is over.
  void CallDone(LoadCall* call, const grpc::Status& status);
  // Ends the stream; mu_ must not be held. Touches nothing of the stream
  // after the run's lock is released.
  void Finish(const std::string& status, const std::string& message,
              bool protocol, bool cancelled_after_grace);

  RunState* const run_;
  const int index_;
  std::atomic<Clock::rep> start_ns_{0};

  std::mutex mu_;
  int64_t produced_ = 0;  // frames due so far (what a live source handed over)
  int64_t written_ = 0;   // frames written at least once
  OutputSequencer sequencer_;
  LoadCall* current_ = nullptr;                   // the open call, if any
  std::vector<std::unique_ptr<LoadCall>> calls_;  // freed with the stream
  bool finished_ = false;
  bool cancelled_ = false;
  bool had_ready_ = false;
  bool all_written_ = false;
  int failures_without_progress_ = 0;
  // A resume is under way: the time the broken call ended and the last
  // output frame before it.
  bool awaiting_resume_ = false;
  Clock::time_point broken_at_;
  Clock::time_point last_output_at_;
  StreamReport report_;
};

}  // namespace gestyle::client::load

#endif  // GESTYLE_CLIENT_LOAD_STREAM_H_
