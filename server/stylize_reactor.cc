#include "stylize_reactor.h"

#include <time.h>

#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "gestyle/model/config.h"
#include "gestyle/wire/poses.h"
#include "grpc/grpc.h"
#include "log.h"
#include "service.h"
#include "style_id.h"

namespace gestyle::server {
namespace {

// Output blocks grow by coalescing while a write is in flight; past this
// many frames a new message is started so no single message gets large.
constexpr int kMaxCoalescedFrames = 512;

// CPU time the calling thread has used.
int64_t ThreadCpuNanos() {
  timespec now{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &now);
  return static_cast<int64_t>(now.tv_sec) * 1000000000 + now.tv_nsec;
}

}  // namespace

StylizeReactor::StylizeReactor(GestyleServiceImpl* service,
                               grpc::CallbackServerContext* context)
    : service_(service),
      context_(context),
      // Read while the call is alive: at OnDone after a server shutdown the
      // peer is gone ("unknown").
      peer_(context->peer()),
      stream_id_(service->NextStreamId()),
      started_(absl::Now()) {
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
    finished_ = true;
    sent_status_ = why;
  }
  Finish(why);
}

void StylizeReactor::ReadNext() {
  // The message just handled is freed now, not at the next read: a stream
  // whose reads pause for backpressure would otherwise hold its last input
  // block too. The caller's task still owns request_.
  MarkUnread(&request_);
  bool finish = false;
  grpc::Status status;
  {
    absl::MutexLock lock(&mu_);
    task_running_ = false;
    last_activity_ = absl::Now();
    if (finished_) return;
    if (finish_pending_) {
      // Cancelled or expired while the task ran: finish now unless a write
      // is still in flight (OnWriteDone finishes then).
      if (write_in_flight_) return;
      finished_ = true;
      finish = true;
      status = final_status_;
      sent_status_ = status;
    } else if (unsent_bytes_ > service_->options().max_unsent_bytes) {
      // Backpressure: OnWriteDone reads on once the output has drained.
      read_paused_ = true;
      return;
    } else {
      ++reads_starting_;
    }
  }
  if (finish) {
    Finish(status);
    return;
  }
  StartReadGuarded();
}

void StylizeReactor::StartReadGuarded() {
  // The caller has counted itself in reads_starting_ under mu_: until the read
  // is started no Finish may be issued (a cancellation arriving in between
  // would otherwise finish the call, let OnDone delete this reactor, and the
  // read would then be started on freed memory: issue 29 item 1).
  MarkUnread(&request_);
  if (const absl::Duration pause =
          service_->options().read_start_delay_for_testing;
      pause > absl::ZeroDuration()) {
    absl::SleepFor(pause);
  }
  StartRead(&request_);
  bool finish = false;
  grpc::Status status;
  {
    absl::MutexLock lock(&mu_);
    --reads_starting_;
    // A finish requested while the read was being started: issue it now
    // (the read outstanding then completes with ok = false).
    if (finish_pending_ && !finished_ && !write_in_flight_ && !task_running_ &&
        reads_starting_ == 0) {
      finished_ = true;
      finish = true;
      status = final_status_;
      sent_status_ = status;
    }
  }
  if (finish) Finish(status);
}

void StylizeReactor::OnReadDone(bool ok) {
  block_received_ = absl::Now();
  {
    absl::MutexLock lock(&mu_);
    if (finish_pending_ || finished_) return;
    last_activity_ = absl::Now();
    task_running_ = true;
  }
  if (!ok) {
    if (ReadFailedToParse(request_)) {
      {
        absl::MutexLock lock(&mu_);
        task_running_ = false;
      }
      RequestFinish(
          grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                       absl::StrCat(configured_ ? "message after the config"
                                                : "the first message",
                                    ": not a valid StylizeRequest")));
      return;
    }
    // Half-close (or cancellation, which OnCancel reports separately).
    if (!configured_) {
      {
        absl::MutexLock lock(&mu_);
        task_running_ = false;
      }
      RequestFinish(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                 "stream closed before a config message"));
      return;
    }
    Submit(&StylizeReactor::FlushTail);
    return;
  }
  if (configured_ && request_.kind_case() == v1::StylizeRequest::kPoses) {
    // What the block holds while it is worked on: itself and its output
    // (as many frames and floats, plus a time code per frame). Refused
    // before any work, so a client cannot make the stream hold more than
    // max_stream_bytes by sending one large block (issue 29 item 3).
    const v1::PoseBlock& block = request_.poses();
    const int64_t in_bytes = static_cast<int64_t>(block.ByteSizeLong());
    const int64_t held = 2 * in_bytes + 8 * int64_t{block.frame_count()};
    if (const int64_t limit = service_->options().max_stream_bytes;
        held > limit) {
      {
        absl::MutexLock lock(&mu_);
        task_running_ = false;
      }
      RequestFinish(grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat("poses: a block of ", block.frame_count(), " frames (",
                       in_bytes, " bytes) and its output would hold ", held,
                       " bytes, over --max-stream-bytes=", limit,
                       "; send fewer frames per block")));
      return;
    }
  }
  Submit(configured_ ? &StylizeReactor::ProcessBlock
                     : &StylizeReactor::Configure);
}

void StylizeReactor::Submit(void (StylizeReactor::*task)()) {
  ServiceCounters& counters = service_->mutable_counters();
  // A stream's set-up (the style's bank, the session's buffers) is timed
  // apart from its per-block work.
  LatencyHistogram* const stage = task == &StylizeReactor::Configure
                                      ? &counters.stage_configure
                                      : &counters.stage_model;
  auto run = [this, task, &counters, stage] {
    const absl::Time start = absl::Now();
    counters.stage_queued.Observe(
        absl::ToDoubleSeconds(start - block_received_));
    (this->*task)();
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
    run();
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

void StylizeReactor::Configure() {
  if (absl::Status s = ApplyConfig(); !s.ok()) {
    {
      absl::MutexLock lock(&mu_);
      task_running_ = false;
    }
    RequestFinish(ToGrpc(s));
    return;
  }
  ReadNext();
}

absl::Status StylizeReactor::ApplyConfig() {
  if (request_.kind_case() != v1::StylizeRequest::kConfig) {
    return absl::InvalidArgumentError(
        "the first message of a stream must be a config");
  }
  const v1::StreamConfig& config = request_.config();
  if (config.style_id().empty()) {
    return absl::InvalidArgumentError(
        "config.style_id: empty; give a style id or name");
  }
  absl::StatusOr<wire::StreamSettings> settings =
      wire::ParseStreamConfig(config, service_->default_skeleton());
  if (!settings.ok()) return settings.status();
  request_id_ = settings->request_id;
  input_fps_ = settings->options.input_fps;
  v1::StylizeResponse response;
  if (service_->options().echo) {
    // Transport-only mode for measuring the serving ceiling: poses come back
    // unchanged, with no model work, in the real path's batches (EchoBlock).
    style_id_ = "(echo)";
    *response.mutable_ready() = wire::MakeStreamReady(
        *settings, "echo", model::kFramesPerTokenStride - 1);
  } else {
    if (absl::Status s = OpenSession(config, *settings); !s.ok()) return s;
    *response.mutable_ready() =
        wire::MakeStreamReady(*settings, model_->model->id(),
                              session_->latency_frames(), &session_->rig());
    out_wire_to_joint_ =
        wire::SetOutputLayout(*settings, *session_, response.mutable_ready());
  }
  quaternion_order_ = settings->quaternion_order;
  num_joints_ = settings->skeleton.num_joints();
  wire_to_joint_ = std::move(settings->wire_to_joint);
  if (!session_) out_wire_to_joint_ = wire_to_joint_;  // echo mode
  frame_rotations_.assign(num_joints_, Eigen::Quaterniond::Identity());
  next_input_frame_ = settings->options.start_frame;
  first_frame_ = settings->options.start_frame;
  segment_first_ = first_frame_;
  configured_ = true;
  Enqueue(std::move(response));
  return absl::OkStatus();
}

absl::Status StylizeReactor::OpenSession(const v1::StreamConfig& config,
                                         const wire::StreamSettings& settings) {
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
  // ProcessBlock pops after every frame it pushes, so the session's output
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
    return absl::Status(
        session.status().code() == absl::StatusCode::kNotFound
            ? absl::StatusCode::kInvalidArgument
            : session.status().code(),
        absl::StrCat(config.skeleton_bvh().empty() ? "config: "
                                                   : "config.skeleton_bvh: ",
                     session.status().message()));
  }
  session_.emplace(*std::move(session));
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
       {"rig", session_->rig().binding.profile},
       {"latency_frames", static_cast<int64_t>(session_->latency_frames())}});
  return absl::OkStatus();
}

void StylizeReactor::ProcessBlock() {
  auto fail = [this](std::string message) {
    // Never silently (issue 32 item 4): the frames this stream accepted
    // whose output it held are lost with it; say which.
    const int64_t accepted = next_input_frame_ - first_frame_;
    if (session_ && accepted > frames_sent_) {
      absl::StrAppend(&message, " (the stream ends: the output of frames ",
                      first_frame_ + frames_sent_, "..", next_input_frame_ - 1,
                      ", which were accepted and held, is not sent)");
    }
    {
      absl::MutexLock lock(&mu_);
      task_running_ = false;
    }
    RequestFinish(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, message));
  };
  if (request_.kind_case() == v1::StylizeRequest::kFlush) {
    FlushSegment();
    return;
  }
  if (request_.kind_case() != v1::StylizeRequest::kPoses) {
    return fail("only the first message of a stream may be a config");
  }
  const v1::PoseBlock& block = request_.poses();
  const int64_t count = block.frame_count();
  if (count == 0 || count > service_->options().max_frames_per_block) {
    return fail(absl::StrCat("poses.frame_count: ", count, " is outside 1..",
                             service_->options().max_frames_per_block));
  }
  if (static_cast<int64_t>(block.first_frame()) != next_input_frame_) {
    return fail(absl::StrCat("poses.first_frame: ", block.first_frame(),
                             ", expected ", next_input_frame_,
                             " (blocks must be contiguous)"));
  }
  if (absl::Status s = wire::CheckPoseBlockSizes(block, num_joints_, "poses");
      !s.ok()) {
    return fail(std::string(s.message()));
  }
  v1::StylizeResponse response;
  v1::PoseBlock* out = response.mutable_frames();
  if (!session_) {  // echo mode
    EchoBlock(block, out);
    service_->mutable_counters().frames_in += count;
    if (out->frame_count() > 0) Enqueue(std::move(response));
    ReadNext();
    return;
  }
  arrivals_.emplace_back(next_input_frame_ + count, block_received_);
  absl::Status status;
  for (int64_t k = 0; k < count && status.ok(); ++k) {
    const Eigen::Vector3d hips =
        wire::ReadFrame(block, k, wire_to_joint_,
                        absl::MakeSpan(frame_rotations_), quaternion_order_);
    status = session_->Push(frame_rotations_, hips);
    if (!status.ok()) {
      status = absl::InvalidArgumentError(absl::StrCat(
          "poses frame ", next_input_frame_, ": ", status.message()));
      break;
    }
    ++next_input_frame_;
    DrainSession(out);
  }
  service_->mutable_counters().frames_in += count;
  if (out->frame_count() > 0) Enqueue(std::move(response));
  if (!status.ok()) return fail(std::string(status.message()));
  ReadNext();
}

void StylizeReactor::EchoBlock(const v1::PoseBlock& block, v1::PoseBlock* out) {
  const int64_t count = block.frame_count();
  const int rotation_floats = 4 * num_joints_;
  for (int64_t k = 0; k < count; ++k) {
    if (echo_held_.frame_count() == 0) {
      echo_held_.set_first_frame(next_input_frame_);
    }
    echo_held_.set_frame_count(echo_held_.frame_count() + 1);
    const auto rotations = block.rotations().begin() + k * rotation_floats;
    echo_held_.mutable_rotations()->Add(rotations, rotations + rotation_floats);
    const auto hips = block.hips_translations().begin() + 3 * k;
    echo_held_.mutable_hips_translations()->Add(hips, hips + 3);
    echo_held_.add_time_codes(static_cast<double>(next_input_frame_) /
                              input_fps_);
    ++next_input_frame_;
    // A batch ends where the session's would: on the last frame of a token
    // stride, counted from the stream's start.
    if ((next_input_frame_ - segment_first_) % model::kFramesPerTokenStride ==
        0) {
      SpendEchoWork(echo_held_.frame_count());
      ReleaseEcho(out);
    }
  }
}

void StylizeReactor::SpendEchoWork(int64_t frames) const {
  const double us = service_->options().echo_work_us;
  if (us <= 0 || frames <= 0) return;
  // A busy loop, like the model's work: the thread stays on the CPU. It is
  // timed in the thread's CPU time, not wall time: a model's work is not cut
  // short when its thread is preempted, and on a loaded 2-core machine a
  // wall-clock loop would spend well under what it was asked to.
  const int64_t until =
      ThreadCpuNanos() +
      static_cast<int64_t>(us * 1000.0 * static_cast<double>(frames));
  while (ThreadCpuNanos() < until) {
  }
}

void StylizeReactor::ReleaseEcho(v1::PoseBlock* out) {
  if (echo_held_.frame_count() == 0) return;
  if (out->frame_count() == 0) {
    out->Swap(&echo_held_);
  } else {
    out->set_frame_count(out->frame_count() + echo_held_.frame_count());
    out->mutable_rotations()->Add(echo_held_.rotations().begin(),
                                  echo_held_.rotations().end());
    out->mutable_hips_translations()->Add(
        echo_held_.hips_translations().begin(),
        echo_held_.hips_translations().end());
    out->mutable_time_codes()->Add(echo_held_.time_codes().begin(),
                                   echo_held_.time_codes().end());
  }
  echo_held_.Clear();
}

// A Flush: every held frame out now, as at the end of a clip, and the
// session restarted for the next segment (the stream stays open).
void StylizeReactor::FlushSegment() {
  absl::Status status;
  v1::StylizeResponse response;
  if (session_) {
    if (next_input_frame_ > segment_first_) {  // else nothing is held
      status = session_->Finish();
      DrainSession(response.mutable_frames());
      session_->Reset();
    }
  } else {
    SpendEchoWork(echo_held_.frame_count());
    ReleaseEcho(response.mutable_frames());
  }
  segment_first_ = next_input_frame_;
  if (response.frames().frame_count() > 0) Enqueue(std::move(response));
  if (!status.ok()) {
    {
      absl::MutexLock lock(&mu_);
      task_running_ = false;
    }
    RequestFinish(ToGrpc(status));
    return;
  }
  ReadNext();
}

void StylizeReactor::FlushTail() {
  absl::Status status;
  v1::StylizeResponse response;
  // A stream that ends right after a Flush has nothing left to finish (a
  // stream with no frames at all is still refused by Finish).
  if (session_) {
    if (next_input_frame_ > segment_first_ || segment_first_ == first_frame_) {
      status = session_->Finish();
      DrainSession(response.mutable_frames());
    }
  } else {
    SpendEchoWork(echo_held_.frame_count());
    ReleaseEcho(response.mutable_frames());
  }
  if (response.frames().frame_count() > 0) Enqueue(std::move(response));
  {
    absl::MutexLock lock(&mu_);
    task_running_ = false;
  }
  RequestFinish(status.ok() ? grpc::Status::OK : ToGrpc(status));
}

void StylizeReactor::DrainSession(v1::PoseBlock* out) {
  const int64_t ready = session_->ready_frames();
  if (ready == 0) return;
  // Room for every frame at once, not one regrowth of each field per
  // doubling as AppendFrame adds them.
  wire::ReserveFrames(static_cast<int>(ready),
                      static_cast<int>(out_wire_to_joint_.size()), out);
  stylize::OutputFrame frame;
  uint64_t popped = 0;
  while (session_->Pop(&frame)) {
    ++popped;
    if (out->frame_count() == 0) {
      out->set_first_frame(segment_first_ + frame.index);
    }
    // The arrival of this frame's input, for its residence time.
    const int64_t input = segment_first_ + frame.index;
    while (arrivals_.size() > 1 && arrivals_.front().first <= input) {
      arrivals_.pop_front();
    }
    if (!arrivals_.empty()) {
      const absl::Time arrived = arrivals_.front().second;
      if (!drained_arrivals_.empty() &&
          drained_arrivals_.back().first == arrived) {
        ++drained_arrivals_.back().second;
      } else {
        drained_arrivals_.emplace_back(arrived, 1);
      }
    }
    out->add_time_codes(static_cast<double>(segment_first_ + frame.index) /
                        input_fps_);
    wire::AppendFrame(frame.rotations, frame.hips_translation,
                      out_wire_to_joint_, out, quaternion_order_);
  }
  frames_sent_ += static_cast<int64_t>(popped);
  // One clock read and one histogram update per drain, not per frame: the
  // frames of a drain became ready together, microseconds apart.
  if (popped > 0) {
    service_->mutable_counters().frame_latency.Observe(
        absl::ToDoubleSeconds(absl::Now() - block_received_), popped);
  }
}

void StylizeReactor::Enqueue(v1::StylizeResponse response) {
  const v1::StylizeResponse* to_start = nullptr;
  const absl::Time now = absl::Now();
  FrameArrivals arrivals = std::move(drained_arrivals_);
  drained_arrivals_.clear();
  {
    absl::MutexLock lock(&mu_);
    if (finished_ || cancelled_ || stall_cancelled_) return;
    if (response.has_frames()) {
      service_->mutable_counters().frames_out +=
          response.frames().frame_count();
    }
    // Coalesce into the last queued (not yet started) frames message.
    const int64_t bytes = static_cast<int64_t>(response.ByteSizeLong());
    unsent_bytes_ += bytes;
    if (response.has_frames() && writes_.size() > 1 &&
        writes_.back().response.has_frames() &&
        static_cast<int>(writes_.back().response.frames().frame_count()) <
            kMaxCoalescedFrames) {
      writes_.back().bytes += bytes;
      v1::PoseBlock* back = writes_.back().response.mutable_frames();
      const v1::PoseBlock& add = response.frames();
      back->set_frame_count(back->frame_count() + add.frame_count());
      back->mutable_rotations()->Add(add.rotations().begin(),
                                     add.rotations().end());
      back->mutable_hips_translations()->Add(add.hips_translations().begin(),
                                             add.hips_translations().end());
      back->mutable_time_codes()->Add(add.time_codes().begin(),
                                      add.time_codes().end());
      writes_.back().arrivals.insert(writes_.back().arrivals.end(),
                                     arrivals.begin(), arrivals.end());
      return;
    }
    writes_.push_back({std::move(response), bytes, now, block_received_,
                       std::move(arrivals)});
    if (write_in_flight_) return;
    write_in_flight_ = true;
    to_start = BeginWriteLocked();
  }
  StartWrite(to_start);
}

const v1::StylizeResponse* StylizeReactor::BeginWriteLocked() {
  ServiceCounters& counters = service_->mutable_counters();
  write_started_ = absl::Now();
  last_write_progress_ = write_started_;
  counters.stage_write_wait.Observe(
      absl::ToDoubleSeconds(write_started_ - writes_.front().handed_over));
  counters.writes_in_flight.Observe(
      counters.writes_in_flight_now.fetch_add(1, std::memory_order_relaxed) +
      1);
  return &writes_.front().response;
}

void StylizeReactor::OnWriteDone(bool ok) {
  const v1::StylizeResponse* to_start = nullptr;
  bool finish = false;
  bool resume_reading = false;
  grpc::Status status;
  {
    absl::MutexLock lock(&mu_);
    ServiceCounters& counters = service_->mutable_counters();
    const absl::Time now = absl::Now();
    counters.writes_in_flight_now.fetch_sub(1, std::memory_order_relaxed);
    counters.stage_write.Observe(absl::ToDoubleSeconds(now - write_started_));
    const PendingWrite& done = writes_.front();
    if (ok && done.response.has_frames()) {
      counters.stage_total.Observe(
          absl::ToDoubleSeconds(now - done.first_received),
          done.response.frames().frame_count());
      for (const auto& [arrived, frames] : done.arrivals) {
        counters.frame_residence.Observe(absl::ToDoubleSeconds(now - arrived),
                                         static_cast<uint64_t>(frames));
      }
    }
    unsent_bytes_ -= done.bytes;
    writes_.pop_front();
    last_write_progress_ = now;
    if (!ok) {
      // The client went away; nothing more can be delivered.
      writes_.clear();
      unsent_bytes_ = 0;
      cancelled_ = true;
      if (!finish_pending_) {
        finish_pending_ = true;
        final_status_ = grpc::Status(grpc::StatusCode::CANCELLED,
                                     "the client stopped receiving");
      }
    }
    if (!writes_.empty()) {
      to_start = BeginWriteLocked();
    } else {
      write_in_flight_ = false;
      if (finish_pending_ && !finished_ && !task_running_ &&
          reads_starting_ == 0) {
        finished_ = true;
        finish = true;
        status = final_status_;
        sent_status_ = status;
      }
    }
    if (read_paused_ && !finish_pending_ && !finished_ &&
        unsent_bytes_ <= service_->options().max_unsent_bytes / 2) {
      read_paused_ = false;
      resume_reading = true;
      ++reads_starting_;
      last_activity_ = absl::Now();
    }
  }
  if (to_start != nullptr) StartWrite(to_start);
  if (finish) Finish(status);
  // No read and no task is outstanding while paused: request_ is free.
  if (resume_reading) StartReadGuarded();
}

void StylizeReactor::RequestFinish(const grpc::Status& given) {
  // An INVALID_ARGUMENT naming a field carries it as a BadRequest too.
  const grpc::Status status =
      WithFieldViolation(given, *v1::StylizeRequest::descriptor());
  bool finish_now = false;
  grpc::Status final_status;
  {
    absl::MutexLock lock(&mu_);
    if (finished_) return;
    if (!finish_pending_) {
      finish_pending_ = true;
      final_status_ = status;
      if (!status.ok()) service_->CountError(status.error_code());
    }
    if (!write_in_flight_ && !task_running_ && reads_starting_ == 0) {
      finished_ = true;
      finish_now = true;
      final_status = final_status_;
      sent_status_ = final_status;
    }
  }
  if (finish_now) Finish(final_status);
}

void StylizeReactor::ExpireIfIdle(absl::Time now, absl::Duration timeout,
                                  std::vector<ExpiredCall>* cancels) {
  std::string stalled;
  const std::string idle = absl::StrCat(
      "no message for ", absl::FormatDuration(timeout), " (--idle-timeout)");
  bool flush_held = false;
  bool finish_idle = false;
  {
    absl::MutexLock lock(&mu_);
    if (finished_ || stall_cancelled_) return;
    if (write_in_flight_ && now - last_write_progress_ >= timeout) {
      // The client stopped reading: its pending write never completes, so
      // neither Finish nor any status it carries can reach it. Cancelling
      // sends the status in trailers ahead of the stalled data and completes
      // the write (OnWriteDone(false) then finishes and OnDone frees us).
      stall_cancelled_ = true;
      stalled =
          absl::StrCat("client stopped reading: no write progress for ",
                       absl::FormatDuration(timeout), " (--idle-timeout), ",
                       unsent_bytes_, " bytes unsent (--max-unsent-bytes=",
                       service_->options().max_unsent_bytes, ")");
      finish_pending_ = true;
      final_status_ =
          grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, stalled);
      service_->CountError(grpc::StatusCode::RESOURCE_EXHAUSTED);
      // Free the queued output now; the front is the write in flight.
      while (writes_.size() > 1) {
        unsent_bytes_ -= writes_.back().bytes;
        writes_.pop_back();
      }
    } else if (finish_pending_ || task_running_ || write_in_flight_ ||
               now - last_activity_ < timeout) {
      return;
    } else if (configured_) {
      // Ending here: no new task may start (OnReadDone sees the pending
      // finish) and none runs, so FlushIdle has the session to itself, and
      // the call is not finished before it is done (task_running_).
      finish_pending_ = true;
      task_running_ = true;
      final_status_ = grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, idle);
      service_->CountError(grpc::StatusCode::DEADLINE_EXCEEDED);
      flush_held = true;
    } else {
      // No config yet: nothing to flush. Finished on a worker too, not on
      // the reaper's thread under its lock (ExpiredCall); task_running_
      // keeps the call from finishing, and this reactor alive, till then.
      task_running_ = true;
      finish_idle = true;
    }
  }
  if (flush_held) {
    // Model work (the held frames' tail), on a worker as any block's.
    service_->pool().Submit([this, idle] { FlushIdle(idle); });
    return;
  }
  if (finish_idle) {
    service_->pool().Submit([this, idle] {
      {
        absl::MutexLock lock(&mu_);
        task_running_ = false;
      }
      RequestFinish(grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, idle));
    });
    return;
  }
  if (!stalled.empty()) {
    // Cancelled by the reaper once it has released its lock.
    grpc_call* call = context_->c_call();
    grpc_call_ref(call);
    cancels->push_back(
        {call, GRPC_STATUS_RESOURCE_EXHAUSTED, std::move(stalled)});
  }
}

void StylizeReactor::FlushIdle(std::string idle_message) {
  v1::StylizeResponse response;
  absl::Status made;
  int64_t held = 0;
  if (session_) {
    // The input frames of this segment whose output was not sent yet.
    held = next_input_frame_ - segment_first_ - session_->frames_out();
    if (held > 0) {
      made = session_->Finish();
      if (made.ok()) DrainSession(response.mutable_frames());
    }
  } else {
    held = echo_held_.frame_count();
    SpendEchoWork(held);
    ReleaseEcho(response.mutable_frames());
  }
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
  bool finish = false;
  grpc::Status status;
  {
    absl::MutexLock lock(&mu_);
    // A cancellation meanwhile keeps its own status.
    if (final_status_.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
      final_status_ =
          grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, idle_message);
    }
    task_running_ = false;
    if (!finished_ && !write_in_flight_ && reads_starting_ == 0) {
      finished_ = true;
      finish = true;
      status = final_status_;
      sent_status_ = status;
    }
  }
  if (finish) Finish(status);
}

void StylizeReactor::OnCancel() {
  {
    absl::MutexLock lock(&mu_);
    cancelled_ = true;
  }
  RequestFinish(grpc::Status::CANCELLED);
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
  LogEvent(
      status.ok() ? LogLevel::kInfo : LogLevel::kWarning, "stream_end",
      {{"stream", stream_id_},
       {"request_id", request_id_},
       {"style", style_id_},
       {"peer", peer_},
       // The whole stream's, across its segments (a session's own
       // counts restart at each Flush).
       {"frames_in", session_ ? next_input_frame_ - first_frame_ : int64_t{0}},
       {"frames_out", frames_sent_},
       {"seconds", absl::ToDoubleSeconds(absl::Now() - started_)},
       {"code", StatusCodeName(static_cast<int>(status.error_code()))},
       {"message", status.error_message()}});
  service_->Untrack(this);
  delete this;
}

}  // namespace gestyle::server
