#include "load.h"

#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <queue>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gestyle/v1/gestyle.grpc.pb.h"
#include "gestyle/wire/fields.h"
#include "gestyle/wire/poses.h"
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
// Largest pose block a stream writes: frames that fell due while a write
// was in flight go out together up to this many (or the chunk, if larger);
// a resumed call catches up with its resent frames in blocks of up to
// kMaxCatchUpFrames.
constexpr int kMaxPendingFrames = 32;
constexpr int kMaxCatchUpFrames = 256;
// A response buffer that grew past this many frames (the server coalesces
// output while a stream lags) is freed rather than kept for reuse.
constexpr uint32_t kMaxKeptResponseFrames = 64;
constexpr double kRegisterTimeoutSeconds = 30;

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

int64_t Micros(Clock::duration d) {
  return std::chrono::duration_cast<std::chrono::microseconds>(d).count();
}

class LoadStream;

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
  LoadStream(RunState* run, int index)
      : run_(run), index_(index), sequencer_(run->frames_per_stream) {}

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

class LoadCall final
    : public grpc::ClientBidiReactor<v1::StylizeRequest, v1::StylizeResponse> {
 public:
  LoadCall(LoadStream* stream, int endpoint, int64_t offset)
      : stream_(stream),
        run_(stream->run_),
        endpoint_(endpoint),
        offset_(offset) {
    sent_ = offset;
  }

  // Binds the call, queues the config and the first read, and starts it.
  // The hold keeps OnDone away until the last write.
  void Start() {
    run_->endpoints->Prepare(&context_);
    context_.AddMetadata(kStyleIdHeader, run_->options.style_id);
    run_->endpoints->stub(endpoint_).async()->Stylize(&context_, this);
    const LoadOptions& o = run_->options;
    v1::StreamConfig* config = request_.mutable_config();
    config->set_style_id(o.style_id);
    config->set_input_fps(o.fps);
    config->set_method(o.method);
    config->set_lookahead_tokens(o.lookahead);
    if (o.strength) config->set_strength(*o.strength);
    config->set_skeleton_bvh(o.skeleton_bvh);
    *config->mutable_rig() = o.rig;
    config->set_lower_body(o.lower_body);
    config->set_model(o.model);
    config->set_quaternion_order(o.quaternion_order);
    AddHold();
    StartWrite(&request_);
    StartRead(&response_);
    StartCall();
  }

  void OnWriteDone(bool ok) override {
    LoadStream::Action action = LoadStream::Action::kNone;
    bool release = false;
    {
      std::lock_guard<std::mutex> lock(stream_->mu_);
      if (ok && request_.has_poses()) {
        const int64_t first = offset_ + request_.poses().first_frame();
        const int64_t end = first + request_.poses().frame_count();
        const int64_t fresh =
            std::max<int64_t>(0, end - std::max(first, stream_->written_));
        run_->frames_sent.fetch_add(fresh, std::memory_order_relaxed);
        run_->frames_resent.fetch_add(end - first - fresh,
                                      std::memory_order_relaxed);
        stream_->written_ = std::max(stream_->written_, end);
        StoreMax(run_->last_write, Clock::now().time_since_epoch().count());
      }
      if (!ok || broken_) {
        // The call is over (or being ended); nothing more is written.
        broken_ = true;
        write_in_flight_ = false;
        release = TakeHoldLocked();
      } else {
        action = stream_->NextWriteLocked(this, &release);
      }
    }
    Act(action, release);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      StopWriting();
      return;
    }
    if (response_.has_ready()) {
      if (latency_frames_ >= 0) return Violation("a second ready message");
      const v1::StreamReady& ready = response_.ready();
      latency_frames_ = ready.latency_frames();
      // The output's joints: the clip's, and the legs the server adds to
      // an upper-body rig (StreamReady.added_joint_names).
      out_joints_ = ready.joint_names_size() > 0 ? ready.joint_names_size()
                                                 : run_->clip.num_joints;
      bool first_ready = false;
      std::string model_mismatch;
      {
        std::lock_guard<std::mutex> lock(run_->mu);
        if (run_->model_id.empty()) run_->model_id = ready.model_id();
        if (ready.model_id() != run_->model_id) {
          model_mismatch = absl::StrCat(
              "replica ", run_->endpoints->address(endpoint_), " serves model ",
              ready.model_id(), ", the run started on ", run_->model_id);
        }
      }
      if (!model_mismatch.empty()) return Violation(model_mismatch);
      {
        std::lock_guard<std::mutex> lock(stream_->mu_);
        had_ready_ = true;
        first_ready = !stream_->had_ready_;
        stream_->had_ready_ = true;
      }
      if (first_ready) {
        run_->streams_ready.fetch_add(1, std::memory_order_relaxed);
      }
      int64_t unset = -1;
      if (run_->latency_frames.compare_exchange_strong(unset,
                                                       latency_frames_)) {
        std::lock_guard<std::mutex> lock(run_->mu);
        run_->latency_seconds = ready.latency_seconds();
      }
    } else if (response_.has_frames()) {
      if (latency_frames_ < 0) return Violation("frames before ready");
      const v1::PoseBlock& block = response_.frames();
      const int64_t count = block.frame_count();
      if (count <= 0) {
        return Violation(
            absl::StrCat("empty output block at frame ", block.first_frame()));
      }
      if (absl::Status s =
              wire::CheckPoseBlockSizes(block, out_joints_, "frames");
          !s.ok()) {
        return Violation(absl::StrCat("output block at frame ",
                                      block.first_frame(), ": ", s.message()));
      }
      const Clock::time_point now = Clock::now();
      OutputSequencer::Accepted accepted;
      std::optional<Clock::time_point> broken_at, last_output_at;
      {
        std::lock_guard<std::mutex> lock(stream_->mu_);
        absl::StatusOr<OutputSequencer::Accepted> a =
            stream_->sequencer_.Add(block.first_frame(), count);
        if (!a.ok()) {
          error_ = std::string(a.status().message());
        } else {
          accepted = *a;
          if (accepted.count > 0) {
            delivered_ = true;
            if (stream_->awaiting_resume_) {
              stream_->awaiting_resume_ = false;
              broken_at = stream_->broken_at_;
              last_output_at = stream_->last_output_at_;
            }
            stream_->last_output_at_ = now;
          }
        }
      }
      if (!error_.empty()) return Violation(error_);
      if (broken_at) {
        run_->resume_latency.Record(Micros(now - *broken_at));
        run_->resume_stall.Record(Micros(now - *last_output_at));
      }
      const int64_t last = run_->frames_per_stream - 1;
      for (int64_t n = accepted.first; n < accepted.first + accepted.count;
           ++n) {
        const Clock::time_point due =
            stream_->DueTime(std::min(n + latency_frames_, last));
        const int64_t us = Micros(now - due);
        if (us < 0) {
          run_->early_frames.fetch_add(1, std::memory_order_relaxed);
          StoreMax(run_->most_early_us, -us);
        }
        if (us > run_->late_threshold_us) {
          run_->late_frames.fetch_add(1, std::memory_order_relaxed);
        }
        run_->latency.Record(us);
        // From input frame n's send time to output frame n's arrival: what
        // an avatar waits, the stated latency included.
        run_->end_to_end.Record(Micros(now - stream_->DueTime(n)));
      }
      if (accepted.count > 0) {
        run_->frames_received.fetch_add(accepted.count,
                                        std::memory_order_relaxed);
        StoreMax(run_->last_receive, now.time_since_epoch().count());
      }
      if (block.frame_count() > kMaxKeptResponseFrames) {
        response_ = v1::StylizeResponse();
      }
    }
    StartRead(&response_);
  }

  void OnDone(const grpc::Status& status) override {
    stream_->CallDone(this, status);
  }

  // Main thread: cancels the call (past the grace period).
  void Cancel() {
    bool release = false;
    {
      std::lock_guard<std::mutex> lock(stream_->mu_);
      if (done_) return;
      cancelled_by_client_ = true;
      broken_ = true;
      if (!write_in_flight_) release = TakeHoldLocked();
    }
    context_.TryCancel();
    if (release) RemoveHold();
  }

 private:
  friend class LoadStream;

  void Act(LoadStream::Action action, bool release) {
    if (action == LoadStream::Action::kWrite) StartWrite(&request_);
    if (action == LoadStream::Action::kWritesDone) StartWritesDone();
    if (release) RemoveHold();
  }

  // Returns whether the caller must RemoveHold (true exactly once); under
  // the stream's mu_.
  bool TakeHoldLocked() {
    if (hold_released_) return false;
    hold_released_ = true;
    return true;
  }

  // The read side is over: no further writes.
  void StopWriting() {
    bool release = false;
    {
      std::lock_guard<std::mutex> lock(stream_->mu_);
      broken_ = true;
      if (!write_in_flight_) release = TakeHoldLocked();
    }
    if (release) RemoveHold();
  }

  void Violation(const std::string& what) {
    protocol_error_ = true;
    error_ = what;
    context_.TryCancel();
    StopWriting();
  }

  LoadStream* const stream_;
  RunState* const run_;
  const int endpoint_;
  const int64_t offset_;  // the stream frame this call's frame 0 stands for
  grpc::ClientContext context_;

  // Write side, guarded by the stream's mu_.
  v1::StylizeRequest request_;   // the config, then pose blocks
  int64_t sent_ = 0;             // next stream frame to write
  bool write_in_flight_ = true;  // the config goes first
  bool writes_done_ = false;
  bool broken_ = false;  // no more writes: the call is over or ending
  bool hold_released_ = false;
  bool cancelled_by_client_ = false;
  bool done_ = false;
  bool had_ready_ = false;  // also read by CallDone, after the read chain

  // Read side: touched only by the read chain's reactions (serialised) and
  // by OnDone, which follows them.
  v1::StylizeResponse response_;
  int64_t latency_frames_ = -1;
  int out_joints_ = 0;      // joints per output frame, from the ready message
  bool delivered_ = false;  // some new output frame came through this call
  bool protocol_error_ = false;
  std::string error_;
};

void LoadStream::OpenCall(int endpoint) {
  LoadCall* call = nullptr;
  std::string lost;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_) return;
    if (cancelled_) {
      lost = "cancelled";
    } else {
      absl::StatusOr<int64_t> offset =
          ResumeStart(run_->policy, sequencer_.next_output(), produced_);
      if (!offset.ok()) {
        lost = std::string(offset.status().message());
      } else {
        sequencer_.BeginCall(*offset);
        calls_.push_back(std::make_unique<LoadCall>(this, endpoint, *offset));
        call = calls_.back().get();
        current_ = call;
        report_.replicas.push_back(run_->endpoints->address(endpoint));
      }
    }
  }
  if (call != nullptr) {
    call->Start();
  } else if (lost == "cancelled") {
    Finish("CANCELLED_AFTER_GRACE", "", false, true);
  } else {
    Finish("FAILED_PRECONDITION", lost, false, false);
  }
}

std::optional<Clock::time_point> LoadStream::Pace(Clock::time_point now) {
  const int64_t total = run_->frames_per_stream;
  LoadCall* call = nullptr;
  Action action = Action::kNone;
  bool release = false;
  std::optional<Clock::time_point> next;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_) return std::nullopt;
    const bool behind_write = current_ != nullptr && current_->write_in_flight_;
    while (produced_ < total && DueTime(produced_) <= now) {
      const int64_t count =
          std::min<int64_t>(run_->options.chunk, total - produced_);
      if (behind_write) {
        run_->queued_frames.fetch_add(count, std::memory_order_relaxed);
      }
      produced_ += count;
    }
    if (current_ != nullptr && !current_->write_in_flight_ &&
        !current_->broken_) {
      call = current_;
      action = NextWriteLocked(call, &release);
    }
    if (produced_ < total) next = DueTime(produced_);
  }
  if (call != nullptr) call->Act(action, release);
  return next;
}

LoadStream::Action LoadStream::NextWriteLocked(LoadCall* call, bool* release) {
  const int64_t total = run_->frames_per_stream;
  if (call->broken_) {
    call->write_in_flight_ = false;
    *release = call->TakeHoldLocked();
    return Action::kNone;
  }
  if (call->sent_ < produced_) {
    const int chunk = run_->options.chunk;
    const int64_t cap = call->sent_ < written_
                            ? std::max(chunk, kMaxCatchUpFrames)
                            : std::max(chunk, kMaxPendingFrames);
    const int count =
        static_cast<int>(std::min<int64_t>(produced_ - call->sent_, cap));
    v1::PoseBlock* block = call->request_.mutable_poses();
    block->Clear();
    block->set_first_frame(static_cast<uint64_t>(call->sent_ - call->offset_));
    AppendFrames(run_->clip, call->sent_, count, block);
    call->sent_ += count;
    call->write_in_flight_ = true;
    return Action::kWrite;
  }
  if (produced_ == total && call->sent_ == total && !call->writes_done_) {
    call->writes_done_ = true;
    call->write_in_flight_ = true;
    all_written_ = true;
    *release = call->TakeHoldLocked();
    return Action::kWritesDone;
  }
  call->write_in_flight_ = false;
  return Action::kNone;
}

void LoadStream::CancelIfOpen() {
  LoadCall* call = nullptr;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_) return;
    cancelled_ = true;
    call = current_;
  }
  if (call != nullptr) {
    call->Cancel();
  } else {
    // Waiting for a retry or a registration: nothing to cancel.
    Finish("CANCELLED_AFTER_GRACE", "", false, true);
  }
}

void LoadStream::CallDone(LoadCall* call, const grpc::Status& status) {
  enum class Next { kFinish, kRetry, kRegister } next = Next::kFinish;
  std::string final_status, message;
  bool protocol = false, after_grace = false;
  int retry_endpoint = 0;
  Clock::time_point retry_at;
  const std::string code = StatusCodeName(status.error_code());
  {
    std::lock_guard<std::mutex> lock(mu_);
    call->done_ = true;
    if (current_ == call) current_ = nullptr;
    if (finished_) return;
    failures_without_progress_ =
        call->delivered_ ? 0 : failures_without_progress_ + 1;
    if (call->protocol_error_) {
      final_status = "PROTOCOL";
      message = call->error_;
      protocol = true;
    } else if (status.ok()) {
      if (sequencer_.complete()) {
        final_status = "OK";
      } else {
        final_status = "PROTOCOL";
        message =
            absl::StrCat("stream ended OK after ", sequencer_.next_output(),
                         " of ", run_->frames_per_stream, " output frames");
        protocol = true;
      }
    } else if (cancelled_ || call->cancelled_by_client_) {
      final_status = "CANCELLED_AFTER_GRACE";
      after_grace = true;
    } else {
      const Recovery recovery = Classify(status.error_code(), call->had_ready_,
                                         call->cancelled_by_client_);
      const bool can_register = !run_->options.style_library.empty();
      const bool budget =
          sequencer_.calls() < kMaxStreamAttempts &&
          failures_without_progress_ <= kMaxFailuresWithoutProgress;
      if (recovery == Recovery::kFail || !budget ||
          (recovery == Recovery::kRegisterAndRetry && !can_register)) {
        final_status = code;
        message = status.error_message();
        if (!budget) {
          message = absl::StrCat(message, " (gave up after ",
                                 sequencer_.calls(), " calls)");
        }
      } else {
        const Clock::time_point now = Clock::now();
        if (call->had_ready_) {
          ++report_.resumes;
          if (!awaiting_resume_) {
            awaiting_resume_ = true;
            broken_at_ = now;
            if (sequencer_.next_output() == 0) last_output_at_ = now;
          }
        } else {
          ++report_.retries;
        }
        if (recovery == Recovery::kRegisterAndRetry) {
          ++report_.reregistrations;
          next = Next::kRegister;
          retry_endpoint = call->endpoint_;
        } else {
          next = Next::kRetry;
          retry_endpoint = run_->endpoints->After(call->endpoint_);
          retry_at = now + RetryDelay(failures_without_progress_);
        }
      }
    }
    if (next == Next::kFinish) finished_ = true;
  }
  if (next != Next::kFinish) {
    {
      std::lock_guard<std::mutex> lock(run_->mu);
      ++run_->recovered_errors[code];
    }
    if (next == Next::kRegister) {
      run_->RequestRegistration(index_, retry_endpoint);
    } else {
      run_->RequestCall(index_, retry_endpoint, retry_at);
    }
    return;
  }
  Finish(final_status, message, protocol, after_grace);
}

void LoadStream::Registered(int endpoint, bool ok) {
  const int target = ok ? endpoint : run_->endpoints->After(endpoint);
  run_->RequestCall(index_, target, Clock::now());
}

void LoadStream::Finish(const std::string& status, const std::string& message,
                        bool protocol, bool cancelled_after_grace) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    finished_ = true;
    if (report_.status.empty()) {
      report_.status = status;
      report_.message = message;
    }
  }
  run_->open.fetch_sub(1);
  std::lock_guard<std::mutex> lock(run_->mu);
  if (status == "OK") {
    ++run_->ok;
  } else {
    run_->failed.fetch_add(1, std::memory_order_relaxed);
    if (protocol) {
      if (run_->protocol_errors++ == 0) run_->first_protocol_error = message;
    } else if (cancelled_after_grace) {
      ++run_->cancelled_after_grace;
    } else if (run_->errors[status]++ == 0) {
      run_->error_messages[status] = message;
    }
  }
  ++run_->done;
  run_->cv.notify_all();
  // The stream may be destroyed as soon as the lock is released.
}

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

  const Clock::time_point run_start = Clock::now();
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
  const Clock::time_point t0 = Clock::now() + std::chrono::milliseconds(5);
  using Entry = std::pair<Clock::time_point, int>;
  std::priority_queue<Entry, std::vector<Entry>, std::greater<>> schedule;
  for (int i = 0; i < options.streams; ++i) {
    const Clock::time_point start =
        t0 + FromSeconds(spread_seconds * i / options.streams);
    streams[i]->SetStart(start);
    const int64_t first_block =
        std::min<int64_t>(options.chunk, frames_per_stream);
    schedule.emplace(start + FromSeconds((first_block - 1) / options.fps), i);
  }

  std::atomic<bool> stop_pacing{false};
  std::atomic<int64_t> ticks{0};
  std::atomic<int64_t> max_lateness_us{0};
  std::thread pacer([&] {
    std::priority_queue<CallRequest, std::vector<CallRequest>, std::greater<>>
        calls;
    std::vector<CallRequest> incoming;
    Clock::time_point target = t0;
    while (!stop_pacing.load(std::memory_order_relaxed)) {
      std::this_thread::sleep_until(target);
      const Clock::time_point now = Clock::now();
      const Clock::duration late = now - target;
      ticks.fetch_add(1, std::memory_order_relaxed);
      if (late > kStallThreshold) {
        run.stalls.fetch_add(1, std::memory_order_relaxed);
      }
      const int64_t late_us = Micros(late);
      if (late_us > max_lateness_us.load(std::memory_order_relaxed)) {
        max_lateness_us.store(late_us, std::memory_order_relaxed);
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
  });

  const Clock::time_point last_due =
      t0 + FromSeconds(spread_seconds + (frames_per_stream - 1) / options.fps);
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
  {
    std::lock_guard<std::mutex> lock(run.register_mu);
    run.stop_registering = true;
    run.register_cv.notify_all();
  }
  registrar.join();
  const Clock::time_point run_end = Clock::now();

  LoadReport report;
  report.options = options;
  report.options.skeleton_bvh.clear();
  report.options.style_library.clips.clear();
  report.options.connect.tls_key.clear();
  report.options.connect.auth_token.clear();
  report.frames_per_stream = frames_per_stream;
  report.offered_frames_per_second = options.streams * options.fps;
  report.frames_sent = run.frames_sent.load();
  report.frames_resent = run.frames_resent.load();
  report.frames_received = run.frames_received.load();
  const Clock::time_point last_write{Clock::duration(run.last_write.load())};
  const Clock::time_point last_receive{
      Clock::duration(run.last_receive.load())};
  report.sent_window_seconds =
      std::max(options.duration_seconds, ToSeconds(last_write - t0));
  report.wall_seconds = ToSeconds(run_end - run_start);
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
    report.recovered_errors = run.recovered_errors;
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
    // memory, the streams and the channels must outlive this function.
    for (std::unique_ptr<LoadStream>& s : streams) (void)s.release();
    (void)run_state.release();
  }
  return report;
}

}  // namespace gestyle::client
