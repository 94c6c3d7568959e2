#include "stylize_reactor.h"

#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "echo_session.h"
#include "gestyle/wire/field_error.h"
#include "gestyle/wire/poses.h"
#include "grpc/grpc.h"
#include "log.h"
#include "service.h"
#include "style_id.h"

namespace gestyle::server {

StylizeReactor::StylizeReactor(GestyleServiceImpl* service,
                               grpc::CallbackServerContext* context)
    : service_(service),
      context_(context),
      // Read while the call is alive: at OnDone after a server shutdown the
      // peer is gone ("unknown").
      peer_(context->peer()),
      stream_id_(service->NextStreamId()),
      started_(absl::Now()),
      queue_(service->options().max_unsent_bytes) {
  absl::MutexLock lock(&mu_);
  last_activity_ = absl::Now();
}

void StylizeReactor::Start() {
  service_->Track(this);
  MarkUnread(&request_);
  StartRead(&request_);
}

void StylizeReactor::Reject(const grpc::Status& why) {
  service_->CountError(why.error_code());
  {
    absl::MutexLock lock(&mu_);
    phase_ = Phase::kFinished;
    sent_status_ = why;
  }
  Finish(why);
}

StylizeReactor::Next StylizeReactor::Advance() {
  Next next;
  if (phase_ == Phase::kFinished) return next;
  if (const PendingWrite* front = queue_.StartNext(); front != nullptr) {
    ServiceCounters& counters = service_->mutable_counters();
    write_started_ = absl::Now();
    last_write_progress_ = write_started_;
    counters.stage_write_wait.Observe(
        absl::ToDoubleSeconds(write_started_ - front->handed_over));
    counters.writes_in_flight.Observe(
        counters.writes_in_flight_now.fetch_add(1, std::memory_order_relaxed) +
        1);
    next.write = &front->response;
  }
  if (ending()) {
    // Finish exactly once, after the last write, with no task running (it
    // still owns the session) and no read being started (StartRead on a
    // call OnDone has freed: issue 29 item 1). A read outstanding is fine:
    // it completes with ok = false.
    if (phase_ != Phase::kWorking && !queue_.write_in_flight() &&
        reads_starting_ == 0) {
      phase_ = Phase::kFinished;
      sent_status_ = *final_status_;
      next.finish = sent_status_;
    }
    return next;
  }
  if (phase_ == Phase::kReady ||
      (phase_ == Phase::kPaused && queue_.drained())) {
    // No read and no task is outstanding: request_ is free.
    phase_ = Phase::kReading;
    ++reads_starting_;
    last_activity_ = absl::Now();
    next.read = true;
  }
  return next;
}

void StylizeReactor::Act(const Next& next) {
  if (next.write != nullptr) StartWrite(next.write);
  if (next.read) StartReadGuarded();
  if (next.finish.has_value()) Finish(*next.finish);
}

void StylizeReactor::RequestEndLocked(const grpc::Status& status) {
  if (ending()) return;
  final_status_ = status;
  if (!status.ok()) service_->CountError(status.error_code());
}

void StylizeReactor::Continue() {
  MarkUnread(&request_);
  EndTask(std::nullopt);
}

void StylizeReactor::EndTask(std::optional<absl::Status> finish) {
  // The one mapping to what the client sees: an INVALID_ARGUMENT naming a
  // field (as data, wire::FieldOf) carries it as a BadRequest too.
  std::optional<grpc::Status> status;
  if (finish.has_value()) {
    status = ToGrpc(*finish, v1::StylizeRequest::descriptor());
  }
  Next next;
  {
    absl::MutexLock lock(&mu_);
    last_activity_ = absl::Now();
    if (status.has_value()) RequestEndLocked(*status);
    // Backpressure: past the bound, OnWriteDone reads on once the output
    // has drained.
    phase_ = queue_.over_limit() ? Phase::kPaused : Phase::kReady;
    next = Advance();
  }
  Act(next);
}

void StylizeReactor::StartReadGuarded() {
  // Advance has counted this read in reads_starting_ under mu_: until the
  // read is started no Finish may be issued (a cancellation arriving in
  // between would otherwise finish the call, let OnDone delete this
  // reactor, and the read would then be started on freed memory: issue 29
  // item 1).
  MarkUnread(&request_);
  if (const absl::Duration pause =
          service_->options().read_start_delay_for_testing;
      pause > absl::ZeroDuration()) {
    absl::SleepFor(pause);
  }
  StartRead(&request_);
  Next next;
  {
    absl::MutexLock lock(&mu_);
    --reads_starting_;
    // A finish requested while the read was being started is issued now
    // (the read outstanding then completes with ok = false).
    next = Advance();
  }
  Act(next);
}

void StylizeReactor::OnReadDone(bool ok) {
  block_received_ = absl::Now();
  {
    absl::MutexLock lock(&mu_);
    if (ending() || phase_ == Phase::kFinished) return;
    last_activity_ = absl::Now();
    phase_ = Phase::kWorking;
  }
  if (!ok) {
    if (ReadFailedToParse(request_)) {
      EndTask(absl::InvalidArgumentError(absl::StrCat(
          session_ ? "message after the config" : "the first message",
          ": not a valid StylizeRequest")));
      return;
    }
    // Half-close (or cancellation, which OnCancel reports separately).
    if (!session_) {
      EndTask(
          absl::InvalidArgumentError("stream closed before a config message"));
      return;
    }
    Submit(&StylizeReactor::FlushTail);
    return;
  }
  if (session_ && request_.kind_case() == v1::StylizeRequest::kPoses) {
    // What the block holds while it is worked on: itself and its output
    // (as many frames and floats, plus a time code per frame). Refused
    // before any work, so a client cannot make the stream hold more than
    // max_stream_bytes by sending one large block (issue 29 item 3).
    const v1::PoseBlock& block = request_.poses();
    const int64_t in_bytes = static_cast<int64_t>(block.ByteSizeLong());
    const int64_t held = 2 * in_bytes + 8 * int64_t{block.frame_count()};
    if (const int64_t limit = service_->options().max_stream_bytes;
        held > limit) {
      EndTask(absl::ResourceExhaustedError(
          absl::StrCat("poses: a block of ", block.frame_count(), " frames (",
                       in_bytes, " bytes) and its output would hold ", held,
                       " bytes, over --max-stream-bytes=", limit,
                       "; send fewer frames per block")));
      return;
    }
  }
  Submit(session_ ? &StylizeReactor::ProcessBlock : &StylizeReactor::Configure);
}

void StylizeReactor::Submit(void (StylizeReactor::*task)(WorkerContext&)) {
  ServiceCounters& counters = service_->mutable_counters();
  // A stream's set-up (the style's bank, the session's buffers) is timed
  // apart from its per-block work.
  LatencyHistogram* const stage = task == &StylizeReactor::Configure
                                      ? &counters.stage_configure
                                      : &counters.stage_model;
  auto run = [this, task, &counters, stage](WorkerContext& context) {
    const absl::Time start = absl::Now();
    counters.stage_queued.Observe(
        absl::ToDoubleSeconds(start - block_received_));
    (this->*task)(context);
    // `this` may be gone once the task has finished the stream.
    stage->Observe(absl::ToDoubleSeconds(absl::Now() - start));
  };
  // A short block is processed on the gRPC thread that read it: handing it
  // to a worker costs two thread wake-ups, more than its model work (a
  // frame is ~2 us; a token's batch of 8, ~30 us), and at 900 streams x 1
  // frame per message took the server 11% more CPU and doubled the p99.
  // Longer blocks and the end of a stream go to the pool.
  if (task == &StylizeReactor::ProcessBlock &&
      request_.kind_case() == v1::StylizeRequest::kPoses &&
      request_.poses().frame_count() <=
          static_cast<uint32_t>(service_->options().inline_max_frames)) {
    service_->pool().RunHere(run);
    return;
  }
  // Set-up may take a second (a 15 MB skeleton_bvh, a bank rebuilt from
  // disk): on the set-up pool, so no running stream's frames wait for it
  // (issue 29 item 5).
  if (task == &StylizeReactor::Configure) {
    service_->setup_pool().Submit(std::move(run));
    return;
  }
  counters.worker_queue.Observe(service_->pool().Submit(std::move(run)));
}

void StylizeReactor::Configure(WorkerContext& /*context*/) {
  if (absl::Status s = ApplyConfig(); !s.ok()) {
    EndTask(s);
    return;
  }
  Continue();
}

absl::Status StylizeReactor::ApplyConfig() {
  if (request_.kind_case() != v1::StylizeRequest::kConfig) {
    return absl::InvalidArgumentError(
        "the first message of a stream must be a config");
  }
  const v1::StreamConfig& config = request_.config();
  if (config.style_id().empty()) {
    return wire::FieldError("config.style_id",
                            "empty; give a style id or name");
  }
  absl::StatusOr<wire::StreamSettings> settings =
      wire::ParseStreamConfig(config, service_->default_skeleton());
  if (!settings.ok()) return settings.status();
  request_id_ = settings->request_id;
  num_joints_ = settings->skeleton.num_joints();
  const int64_t start_frame = settings->options.start_frame;
  const double input_fps = settings->options.input_fps;
  v1::StylizeResponse response;
  if (service_->options().echo) {
    // Transport-only mode for measuring the serving ceiling (EchoSession).
    style_id_ = "(echo)";
    *response.mutable_ready() =
        wire::MakeStreamReady(*settings, "echo", EchoSession::LatencyFrames());
    session_ = std::make_unique<EchoSession>(
        start_frame, input_fps, num_joints_, service_->options().echo_work_us);
  } else {
    absl::StatusOr<stylize::StreamSession> opened =
        OpenModelSession(config, *settings);
    if (!opened.ok()) return opened.status();
    *response.mutable_ready() =
        wire::MakeStreamReady(*settings, model_->model->id(),
                              opened->latency_frames(), &opened->rig());
    std::vector<int> out_wire_to_joint =
        wire::SetOutputLayout(*settings, *opened, response.mutable_ready());
    session_ = std::make_unique<ModelSession>(
        *std::move(opened), start_frame, input_fps, num_joints_,
        std::move(settings->wire_to_joint), std::move(out_wire_to_joint),
        settings->quaternion_order,
        &service_->mutable_counters().frame_latency);
  }
  Enqueue(std::move(response));
  return absl::OkStatus();
}

absl::StatusOr<stylize::StreamSession> StylizeReactor::OpenModelSession(
    const v1::StreamConfig& config, const wire::StreamSettings& settings) {
  absl::StatusOr<const NamedModel*> chosen =
      service_->ModelNamed(config.model(), "config.model");
  if (!chosen.ok()) return chosen.status();
  model_ = *chosen;
  ++service_->mutable_counters()
        .streams_by_model[model_ - service_->models().data()];
  // An id, or a style's name.
  absl::StatusOr<std::string> style_id =
      service_->registry().Resolve(config.style_id(), "config.style_id");
  if (!style_id.ok()) return style_id.status();
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      service_->registry().GetFor(*style_id, *model_->model);
  if (!style.ok()) return style.status();
  // ModelSession pops after every frame it pushes, so the session's output
  // ring needs no room for frames pushed ahead of popping: a token stride
  // of slack instead of the default 128 frames takes ~85 KB off every
  // session and off the memory it cycles through per token (~6% per frame
  // at 1000 sessions, BM_StreamSessionMany).
  stylize::StreamOptions options = settings.options;
  options.max_unpopped_frames = stylize::kPopEachPushUnpoppedFrames;
  absl::StatusOr<stylize::StreamSession> session =
      stylize::StreamSession::Create(model_->model, *std::move(style),
                                     settings.skeleton, options);
  if (!session.ok()) {
    // The style was found above, so NotFound names a model joint the
    // client's skeleton lacks: the client's argument, not a missing entity.
    return wire::ClientArgument(session.status(), config.skeleton_bvh().empty()
                                                      ? "config"
                                                      : "config.skeleton_bvh");
  }
  style_id_ = *std::move(style_id);
  LogEvent(
      "stream_start",
      {{"stream", stream_id_},
       {"request_id", request_id_},
       {"style", style_id_},
       {"model", model_->name},
       {"peer", peer_},
       {"fps", options.input_fps},
       {"method", std::string(stylize::MethodName(options.method))},
       {"lookahead", static_cast<int64_t>(options.lookahead_tokens)},
       {"strength", static_cast<double>(options.strength)},
       {"rig", session->rig().binding.profile},
       {"latency_frames", static_cast<int64_t>(session->latency_frames())}});
  return session;
}

void StylizeReactor::ProcessBlock(WorkerContext& context) {
  // Every refusal of a block is INVALID_ARGUMENT, still naming the field
  // `why` names (as data: wire::FieldOf).
  auto fail = [this](const absl::Status& why) {
    // Never silently (issue 32 item 4): the frames this stream accepted
    // whose output it held are lost with it; the session says which.
    std::string message(why.message());
    session_->DescribeLoss(&message);
    EndTask(wire::TagField(absl::InvalidArgumentError(message),
                           wire::FieldOf(why).value_or("")));
  };
  if (request_.kind_case() == v1::StylizeRequest::kFlush) {
    FlushSegment(context);
    return;
  }
  if (request_.kind_case() != v1::StylizeRequest::kPoses) {
    return fail(absl::InvalidArgumentError(
        "only the first message of a stream may be a config"));
  }
  const v1::PoseBlock& block = request_.poses();
  const int64_t count = block.frame_count();
  if (count == 0 || count > service_->options().max_frames_per_block) {
    return fail(wire::FieldError(
        "poses.frame_count",
        absl::StrCat(count, " is outside 1..",
                     service_->options().max_frames_per_block)));
  }
  if (static_cast<int64_t>(block.first_frame()) != session_->next_frame()) {
    return fail(wire::FieldError(
        "poses.first_frame",
        absl::StrCat(block.first_frame(), ", expected ", session_->next_frame(),
                     " (blocks must be contiguous)")));
  }
  if (absl::Status s = wire::CheckPoseBlockSizes(block, num_joints_, "poses");
      !s.ok()) {
    return fail(wire::TagField(s, "poses"));
  }
  v1::StylizeResponse response;
  v1::PoseBlock* out = response.mutable_frames();
  const absl::Status status =
      session_->PushBlock(block, block_received_, context.stream_work, out);
  service_->mutable_counters().frames_in += count;
  if (out->frame_count() > 0) Enqueue(std::move(response));
  if (!status.ok()) return fail(status);
  Continue();
}

// A Flush: every held frame out now, as at the end of a clip, and the
// session restarted for the next segment (the stream stays open).
void StylizeReactor::FlushSegment(WorkerContext& context) {
  v1::StylizeResponse response;
  const absl::Status status = session_->EndSegment(
      block_received_, context.stream_work, response.mutable_frames());
  if (response.frames().frame_count() > 0) Enqueue(std::move(response));
  if (!status.ok()) {
    EndTask(status);
    return;
  }
  Continue();
}

void StylizeReactor::FlushTail(WorkerContext& context) {
  v1::StylizeResponse response;
  const absl::Status status = session_->EndStream(
      block_received_, context.stream_work, response.mutable_frames());
  if (response.frames().frame_count() > 0) Enqueue(std::move(response));
  EndTask(status);
}

void StylizeReactor::Enqueue(v1::StylizeResponse response) {
  FrameArrivals arrivals =
      session_ ? session_->TakeArrivals() : FrameArrivals();
  const int frames =
      response.has_frames() ? response.frames().frame_count() : 0;
  Next next;
  {
    absl::MutexLock lock(&mu_);
    if (phase_ == Phase::kFinished ||
        !queue_.Push(std::move(response), absl::Now(), block_received_,
                     std::move(arrivals))) {
      return;  // the client is gone, or stopped reading
    }
    service_->mutable_counters().frames_out += frames;
    next = Advance();
  }
  Act(next);
}

void StylizeReactor::OnWriteDone(bool ok) {
  Next next;
  {
    absl::MutexLock lock(&mu_);
    ServiceCounters& counters = service_->mutable_counters();
    const absl::Time now = absl::Now();
    counters.writes_in_flight_now.fetch_sub(1, std::memory_order_relaxed);
    counters.stage_write.Observe(absl::ToDoubleSeconds(now - write_started_));
    const PendingWrite done = queue_.CompleteWrite();
    if (ok && done.response.has_frames()) {
      counters.stage_total.Observe(
          absl::ToDoubleSeconds(now - done.first_received),
          done.response.frames().frame_count());
      for (const auto& [arrived, frames] : done.arrivals) {
        counters.frame_residence.Observe(absl::ToDoubleSeconds(now - arrived),
                                         static_cast<uint64_t>(frames));
      }
    }
    last_write_progress_ = now;
    if (!ok) {
      // The client went away; nothing more can be delivered.
      queue_.Close();
      queue_.DropWaiting();
      if (!ending()) {
        final_status_ = grpc::Status(grpc::StatusCode::CANCELLED,
                                     "the client stopped receiving");
      }
    }
    next = Advance();
  }
  Act(next);
}

void StylizeReactor::ExpireIfIdle(absl::Time now, absl::Duration timeout,
                                  std::vector<ExpiredCall>* cancels) {
  std::string stalled;
  const std::string idle = absl::StrCat(
      "no message for ", absl::FormatDuration(timeout), " (--idle-timeout)");
  bool flush_held = false;
  {
    absl::MutexLock lock(&mu_);
    if (phase_ == Phase::kFinished || stall_cancelled_) return;
    if (queue_.write_in_flight() && now - last_write_progress_ >= timeout) {
      // The client stopped reading: its pending write never completes, so
      // neither Finish nor any status it carries can reach it. Cancelling
      // sends the status in trailers ahead of the stalled data and completes
      // the write (OnWriteDone(false) then finishes and OnDone frees us).
      stall_cancelled_ = true;
      stalled = absl::StrCat(
          "client stopped reading: no write progress for ",
          absl::FormatDuration(timeout), " (--idle-timeout), ",
          queue_.unsent_bytes(),
          " bytes unsent (--max-unsent-bytes=", queue_.max_unsent_bytes(), ")");
      final_status_ =
          grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, stalled);
      service_->CountError(grpc::StatusCode::RESOURCE_EXHAUSTED);
      // Free the queued output now; the front is the write in flight.
      queue_.Close();
      queue_.DropWaiting();
    } else if (ending() || phase_ == Phase::kWorking ||
               queue_.write_in_flight() || now - last_activity_ < timeout) {
      return;
    } else {
      // Ending here, on a worker (not on the reaper's thread under its
      // lock: ExpiredCall): no new task may start (OnReadDone sees the
      // end requested) and none runs, so the idle task has the session to
      // itself, and the call is not finished before it is done (kWorking).
      RequestEndLocked(grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, idle));
      phase_ = Phase::kWorking;
      flush_held = session_ != nullptr;
    }
  }
  if (!stalled.empty()) {
    // Cancelled by the reaper once it has released its lock.
    grpc_call* call = context_->c_call();
    grpc_call_ref(call);
    cancels->push_back(
        {call, GRPC_STATUS_RESOURCE_EXHAUSTED, std::move(stalled)});
    return;
  }
  if (flush_held) {
    // Model work (the held frames' tail), on a worker as any block's.
    service_->pool().Submit(
        [this, idle](WorkerContext& context) { FlushIdle(context, idle); });
    return;
  }
  // No config yet: nothing to flush.
  service_->pool().Submit([this] { EndTask(std::nullopt); });
}

void StylizeReactor::FlushIdle(WorkerContext& context,
                               std::string idle_message) {
  v1::StylizeResponse response;
  int64_t held = 0;
  const absl::Status made = session_->EndIdle(
      block_received_, context.stream_work, response.mutable_frames(), &held);
  const int64_t sent = response.frames().frame_count();
  if (sent > 0) Enqueue(std::move(response));
  if (held == 0) {
    absl::StrAppend(&idle_message, "; no frames were held");
  } else if (sent == held) {
    absl::StrAppend(&idle_message, "; the ", held,
                    " held frames were sent first (edge-padded, as at a "
                    "Flush)");
  } else {
    absl::StrAppend(&idle_message, "; ", held - sent, " of the ", held,
                    " held frames were dropped",
                    made.ok() ? "" : absl::StrCat(": ", made.message()));
  }
  {
    absl::MutexLock lock(&mu_);
    // A cancellation meanwhile keeps its own status.
    if (final_status_->error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
      final_status_ =
          grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, idle_message);
    }
  }
  EndTask(std::nullopt);
}

void StylizeReactor::OnCancel() {
  Next next;
  {
    absl::MutexLock lock(&mu_);
    queue_.Close();  // what is queued still goes out; nothing more is taken
    RequestEndLocked(grpc::Status::CANCELLED);
    next = Advance();
  }
  Act(next);
}

void StylizeReactor::OnDone() {
  grpc::Status status;
  bool stall_cancelled;
  {
    absl::MutexLock lock(&mu_);
    status = sent_status_;
    stall_cancelled = stall_cancelled_;
  }
  // A cancelled call's client never got the status given to Finish (if
  // any): count and log what it saw instead (issue 29 item 11: a stream cut
  // at the drain deadline was logged OK while its client got UNAVAILABLE).
  // The stall cancellation sends its own status, which is sent_status_.
  if (!stall_cancelled && context_->IsCancelled()) {
    status = service_->drain_deadline_passed()
                 ? grpc::Status(grpc::StatusCode::UNAVAILABLE,
                                "cut at the drain deadline (--drain-timeout): "
                                "the server shut down")
                 : grpc::Status(grpc::StatusCode::CANCELLED,
                                "cancelled by the client, or its connection "
                                "closed");
  }
  if (const int code = static_cast<int>(status.error_code());
      code >= 0 && code < 17) {
    service_->mutable_counters().handled[kStylizeHandledIndex][code].fetch_add(
        1, std::memory_order_relaxed);
  }
  LogEvent(status.ok() ? LogLevel::kInfo : LogLevel::kWarning, "stream_end",
           {{"stream", stream_id_},
            {"request_id", request_id_},
            {"style", style_id_},
            {"peer", peer_},
            // The whole stream's, across its segments (a session's own
            // counts restart at each Flush).
            {"frames_in", session_ ? session_->frames_in() : int64_t{0}},
            {"frames_out", session_ ? session_->frames_out() : int64_t{0}},
            {"seconds", absl::ToDoubleSeconds(absl::Now() - started_)},
            {"code", StatusCodeName(static_cast<int>(status.error_code()))},
            {"message", status.error_message()}});
  service_->Untrack(this);
  delete this;
}

}  // namespace gestyle::server
