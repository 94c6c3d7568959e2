#include "load_stream.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "gestyle/v1/gestyle.grpc.pb.h"
#include "gestyle/wire/poses.h"
#include "rpc.h"

namespace gestyle::client::load {
namespace {

// Largest pose block a stream writes: frames that fell due while a write
// was in flight go out together up to this many (or the chunk, if larger);
// a resumed call catches up with its resent frames in blocks of up to
// kMaxCatchUpFrames.
constexpr int kMaxPendingFrames = 32;
constexpr int kMaxCatchUpFrames = 256;
// A response buffer that grew past this many frames (the server coalesces
// output while a stream lags) is freed rather than kept for reuse.
constexpr uint32_t kMaxKeptResponseFrames = 64;

}  // namespace

// One call of a stream: its callback reactor, deleted with its stream.
class LoadCall final
    : public grpc::ClientBidiReactor<v1::StylizeRequest, v1::StylizeResponse> {
 public:
  LoadCall(LoadStream* stream, int endpoint, int64_t offset,
           int64_t start_frame)
      : stream_(stream),
        run_(stream->run_),
        endpoint_(endpoint),
        offset_(offset),
        start_frame_(start_frame) {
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
    config->set_start_frame(static_cast<uint64_t>(start_frame_));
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
        const int64_t first =
            offset_ + request_.poses().first_frame() - start_frame_;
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
      if (!TakeReady(response_.ready())) return;
    } else if (response_.has_frames()) {
      if (!TakeFrames(response_.frames())) return;
      if (response_.frames().frame_count() > kMaxKeptResponseFrames) {
        response_ = v1::StylizeResponse();
      }
    }
    StartRead(&response_);
  }

  // The ready message: the latency and the output's joints; the run's
  // model (every replica must serve the same) and its stated latency, from
  // the first. False, the call cancelled, when it breaks the protocol.
  bool TakeReady(const v1::StreamReady& ready) {
    if (latency_frames_ >= 0) return Fail("a second ready message");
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
    if (!model_mismatch.empty()) return Fail(model_mismatch);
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
    if (run_->latency_frames.compare_exchange_strong(unset, latency_frames_)) {
      std::lock_guard<std::mutex> lock(run_->mu);
      run_->latency_seconds = ready.latency_seconds();
    }
    return true;
  }

  // An output block: checked, sequenced (duplicates of a resumed call
  // dropped), and each new frame's latency recorded. False, the call
  // cancelled, when it breaks the protocol.
  bool TakeFrames(const v1::PoseBlock& block) {
    if (latency_frames_ < 0) return Fail("frames before ready");
    const int64_t count = block.frame_count();
    if (count <= 0) {
      return Fail(
          absl::StrCat("empty output block at frame ", block.first_frame()));
    }
    if (absl::Status s =
            wire::CheckPoseBlockSizes(block, out_joints_, "frames");
        !s.ok()) {
      return Fail(absl::StrCat("output block at frame ", block.first_frame(),
                               ": ", s.message()));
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
    if (!error_.empty()) return Fail(error_);
    if (broken_at) {
      run_->resume_latency.Record(Micros(now - *broken_at));
      run_->resume_stall.Record(Micros(now - *last_output_at));
    }
    const int64_t last = run_->frames_per_stream - 1;
    for (int64_t n = accepted.first; n < accepted.first + accepted.count; ++n) {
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
    return true;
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
  bool Fail(const std::string& what) {
    Violation(what);
    return false;
  }

  LoadStream* const stream_;
  RunState* const run_;
  const int endpoint_;
  const int64_t offset_;  // the stream frame this call's first frame is
  // The call's number of that frame (StreamConfig.start_frame): its blocks,
  // and the server's output, count from it.
  const int64_t start_frame_;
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

LoadStream::LoadStream(RunState* run, int index)
    : run_(run), index_(index), sequencer_(run->frames_per_stream) {}

LoadStream::~LoadStream() = default;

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
        // The load client sends no Flush: one segment from frame 0.
        const int64_t start_frame = CallStartFrame(*offset, 0);
        sequencer_.BeginCall(*offset, start_frame);
        calls_.push_back(
            std::make_unique<LoadCall>(this, endpoint, *offset, start_frame));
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
    block->set_first_frame(static_cast<uint64_t>(call->sent_ - call->offset_ +
                                                 call->start_frame_));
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

}  // namespace gestyle::client::load
