#include "stylize_reactor.h"

#include <cmath>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "gestyle/model/config.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/stylize/transfer.h"
#include "grpc/grpc.h"
#include "log.h"
#include "service.h"
#include "style_id.h"

namespace gestyle::server {
namespace {

// Output blocks grow by coalescing while a write is in flight; past this
// many frames a new message is started so no single message gets large.
constexpr int kMaxCoalescedFrames = 512;

}  // namespace

StylizeReactor::StylizeReactor(GestyleServiceImpl* service,
                               grpc::CallbackServerContext* context)
    : service_(service),
      context_(context),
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
    }
  }
  if (finish) {
    Finish(status);
    return;
  }
  MarkUnread(&request_);
  StartRead(&request_);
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
    service_->pool().Submit([this] { FlushTail(); });
    return;
  }
  if (!configured_) {
    service_->pool().Submit([this] { Configure(); });
  } else {
    service_->pool().Submit([this] { ProcessBlock(); });
  }
}

void StylizeReactor::Configure() {
  auto fail = [this](grpc::StatusCode code, std::string message) {
    {
      absl::MutexLock lock(&mu_);
      task_running_ = false;
    }
    RequestFinish(grpc::Status(code, message));
  };
  if (request_.kind_case() != v1::StylizeRequest::kConfig) {
    return fail(grpc::StatusCode::INVALID_ARGUMENT,
                "the first message of a stream must be a config");
  }
  const v1::StreamConfig& config = request_.config();
  absl::StatusOr<stylize::Method> method =
      MethodFromWire(config.method(), "config.method");
  if (!method.ok()) {
    return fail(grpc::StatusCode::INVALID_ARGUMENT,
                std::string(method.status().message()));
  }
  if (config.lookahead_tokens() > static_cast<uint32_t>(model::kMaxLookahead)) {
    return fail(
        grpc::StatusCode::INVALID_ARGUMENT,
        absl::StrCat("config.lookahead_tokens: ", config.lookahead_tokens(),
                     " is outside 0..", model::kMaxLookahead));
  }
  const double fps =
      config.input_fps() == 0 ? model::kModelFps : config.input_fps();
  if (!std::isfinite(fps) || fps < 1 || fps > 1000) {
    return fail(grpc::StatusCode::INVALID_ARGUMENT,
                absl::StrCat("config.input_fps: ", fps, " is outside 1..1000"));
  }
  if (config.style_id().empty()) {
    return fail(grpc::StatusCode::INVALID_ARGUMENT, "config.style_id is empty");
  }
  float strength = stylize::kDefaultStrength;
  if (config.has_strength()) {
    if (absl::Status s =
            CheckWireStrength(config.strength(), "config.strength");
        !s.ok()) {
      return fail(grpc::StatusCode::INVALID_ARGUMENT, std::string(s.message()));
    }
    strength = config.strength();
  }

  motion::Skeleton skeleton = service_->default_skeleton();
  if (!config.skeleton_bvh().empty()) {
    absl::StatusOr<motion::Motion> parsed =
        motion::ParseBvh(config.skeleton_bvh(), "config.skeleton_bvh");
    if (!parsed.ok()) {
      return fail(grpc::StatusCode::INVALID_ARGUMENT,
                  std::string(parsed.status().message()));
    }
    skeleton = parsed->skeleton;
  }
  num_joints_ = skeleton.num_joints();
  wire_to_joint_.resize(num_joints_);
  if (config.joint_names_size() == 0) {
    for (int j = 0; j < num_joints_; ++j) wire_to_joint_[j] = j;
  } else {
    if (config.joint_names_size() != num_joints_) {
      std::vector<std::string> names;
      for (const motion::Joint& j : skeleton.joints()) names.push_back(j.name);
      return fail(
          grpc::StatusCode::INVALID_ARGUMENT,
          absl::StrCat("config.joint_names: ", config.joint_names_size(),
                       " names given, the skeleton has ", num_joints_, ": ",
                       absl::StrJoin(names, ",")));
    }
    std::vector<bool> seen(num_joints_, false);
    for (int i = 0; i < num_joints_; ++i) {
      std::optional<int> j = skeleton.Find(config.joint_names(i));
      if (!j || seen[*j]) {
        return fail(grpc::StatusCode::INVALID_ARGUMENT,
                    absl::StrCat(
                        "config.joint_names[", i, "]: '", config.joint_names(i),
                        j ? "' is repeated" : "' is not in the skeleton"));
      }
      seen[*j] = true;
      wire_to_joint_[i] = *j;
    }
  }

  if (service_->options().echo) {
    // Transport-only mode for measuring the serving ceiling: poses come back
    // unchanged, with no model work and no latency.
    configured_ = true;
    style_id_ = "(echo)";
    v1::StylizeResponse response;
    v1::StreamReady* ready = response.mutable_ready();
    ready->set_model_id("echo");
    for (int i = 0; i < num_joints_; ++i) {
      ready->add_joint_names(skeleton.joint(wire_to_joint_[i]).name);
    }
    ready->set_model_fps(model::kModelFps);
    ready->set_input_fps(fps);
    ready->set_method(config.method());
    ready->set_strength(strength);
    Enqueue(std::move(response));
    ReadNext();
    return;
  }
  if (absl::Status s = CheckStyleId(config.style_id(), "config.style_id");
      !s.ok()) {
    return fail(grpc::StatusCode::INVALID_ARGUMENT, std::string(s.message()));
  }
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      service_->registry().Get(config.style_id());
  if (!style.ok()) {
    return fail(ToGrpc(style.status()).error_code(),
                std::string(style.status().message()));
  }
  stylize::StreamOptions options;
  options.method = *method;
  options.lookahead_tokens = static_cast<int>(config.lookahead_tokens());
  options.input_fps = fps;
  options.strength = strength;
  if (config.start_frame() > static_cast<uint64_t>(stylize::kMaxStartFrame)) {
    return fail(grpc::StatusCode::INVALID_ARGUMENT,
                absl::StrCat("config.start_frame: ", config.start_frame(),
                             " is outside 0..", stylize::kMaxStartFrame));
  }
  options.start_frame = static_cast<int64_t>(config.start_frame());
  absl::StatusOr<stylize::StreamSession> session =
      stylize::StreamSession::Create(service_->model(), *std::move(style),
                                     skeleton, options);
  if (!session.ok()) {
    // The style was found above, so NotFound names a model joint the
    // client's skeleton lacks: the client's argument, not a missing entity.
    const grpc::StatusCode code =
        session.status().code() == absl::StatusCode::kNotFound
            ? grpc::StatusCode::INVALID_ARGUMENT
            : ToGrpc(session.status()).error_code();
    return fail(code, absl::StrCat(config.skeleton_bvh().empty()
                                       ? "config: "
                                       : "config.skeleton_bvh: ",
                                   session.status().message()));
  }
  session_.emplace(*std::move(session));
  style_id_ = config.style_id();
  LogEvent(
      "stream_start",
      {{"stream", stream_id_},
       {"style", style_id_},
       {"peer", context_->peer()},
       {"fps", fps},
       {"method", std::string(stylize::MethodName(*method))},
       {"lookahead", static_cast<int64_t>(options.lookahead_tokens)},
       {"strength", static_cast<double>(strength)},
       {"latency_frames", static_cast<int64_t>(session_->latency_frames())}});
  frame_rotations_.assign(num_joints_, Eigen::Quaterniond::Identity());
  next_input_frame_ = options.start_frame;
  first_frame_ = options.start_frame;
  configured_ = true;

  v1::StylizeResponse response;
  v1::StreamReady* ready = response.mutable_ready();
  ready->set_model_id(service_->model()->id());
  for (int i = 0; i < num_joints_; ++i) {
    ready->add_joint_names(skeleton.joint(wire_to_joint_[i]).name);
  }
  ready->set_model_fps(model::kModelFps);
  ready->set_input_fps(fps);
  ready->set_latency_frames(session_->latency_frames());
  ready->set_latency_seconds(session_->latency_frames() / fps);
  ready->set_lookahead_tokens(options.lookahead_tokens);
  ready->set_strength(options.strength);
  ready->set_method(config.method() == v1::METHOD_UNSPECIFIED
                        ? v1::METHOD_SOFT_SWAP
                        : config.method());
  Enqueue(std::move(response));
  ReadNext();
}

void StylizeReactor::ProcessBlock() {
  auto fail = [this](std::string message) {
    {
      absl::MutexLock lock(&mu_);
      task_running_ = false;
    }
    RequestFinish(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, message));
  };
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
  if (block.rotations_size() != count * num_joints_ * 4) {
    return fail(absl::StrCat("poses.rotations: ", block.rotations_size(),
                             " floats for ", count, " frames of ", num_joints_,
                             " joints, expected ", count * num_joints_ * 4));
  }
  if (block.hips_translations_size() != count * 3) {
    return fail(absl::StrCat(
        "poses.hips_translations: ", block.hips_translations_size(),
        " floats for ", count, " frames, expected ", count * 3));
  }
  v1::StylizeResponse response;
  v1::PoseBlock* out = response.mutable_frames();
  if (!session_) {  // echo mode
    *out = block;
    next_input_frame_ += count;
    service_->mutable_counters().frames_in += count;
    Enqueue(std::move(response));
    ReadNext();
    return;
  }
  absl::Status status;
  for (int64_t k = 0; k < count && status.ok(); ++k) {
    const float* r = block.rotations().data() + k * num_joints_ * 4;
    for (int i = 0; i < num_joints_; ++i) {
      frame_rotations_[wire_to_joint_[i]] = Eigen::Quaterniond(
          r[4 * i], r[4 * i + 1], r[4 * i + 2], r[4 * i + 3]);
    }
    const float* t = block.hips_translations().data() + k * 3;
    status =
        session_->Push(frame_rotations_, Eigen::Vector3d(t[0], t[1], t[2]));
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

void StylizeReactor::FlushTail() {
  absl::Status status;
  v1::StylizeResponse response;
  if (session_) {
    status = session_->Finish();
    DrainSession(response.mutable_frames());
  }
  if (response.frames().frame_count() > 0) Enqueue(std::move(response));
  {
    absl::MutexLock lock(&mu_);
    task_running_ = false;
  }
  RequestFinish(status.ok() ? grpc::Status::OK : ToGrpc(status));
}

void StylizeReactor::DrainSession(v1::PoseBlock* out) {
  stylize::OutputFrame frame;
  while (session_->Pop(&frame)) {
    service_->mutable_counters().frame_latency.Observe(
        absl::ToDoubleSeconds(absl::Now() - block_received_));
    if (out->frame_count() == 0) {
      out->set_first_frame(first_frame_ + frame.index);
    }
    out->set_frame_count(out->frame_count() + 1);
    for (int i = 0; i < num_joints_; ++i) {
      const Eigen::Quaterniond& q = frame.rotations[wire_to_joint_[i]];
      out->add_rotations(static_cast<float>(q.w()));
      out->add_rotations(static_cast<float>(q.x()));
      out->add_rotations(static_cast<float>(q.y()));
      out->add_rotations(static_cast<float>(q.z()));
    }
    for (int a = 0; a < 3; ++a) {
      out->add_hips_translations(static_cast<float>(frame.hips_translation[a]));
    }
  }
}

void StylizeReactor::Enqueue(v1::StylizeResponse response) {
  const v1::StylizeResponse* to_start = nullptr;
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
        writes_.back().has_frames() &&
        static_cast<int>(writes_.back().frames().frame_count()) <
            kMaxCoalescedFrames) {
      write_bytes_.back() += bytes;
      v1::PoseBlock* back = writes_.back().mutable_frames();
      const v1::PoseBlock& add = response.frames();
      back->set_frame_count(back->frame_count() + add.frame_count());
      back->mutable_rotations()->Add(add.rotations().begin(),
                                     add.rotations().end());
      back->mutable_hips_translations()->Add(add.hips_translations().begin(),
                                             add.hips_translations().end());
      return;
    }
    writes_.push_back(std::move(response));
    write_bytes_.push_back(bytes);
    if (write_in_flight_) return;
    write_in_flight_ = true;
    last_write_progress_ = absl::Now();
    to_start = &writes_.front();
  }
  StartWrite(to_start);
}

void StylizeReactor::OnWriteDone(bool ok) {
  const v1::StylizeResponse* to_start = nullptr;
  bool finish = false;
  bool resume_reading = false;
  grpc::Status status;
  {
    absl::MutexLock lock(&mu_);
    writes_.pop_front();
    unsent_bytes_ -= write_bytes_.front();
    write_bytes_.pop_front();
    last_write_progress_ = absl::Now();
    if (!ok) {
      // The client went away; nothing more can be delivered.
      writes_.clear();
      write_bytes_.clear();
      unsent_bytes_ = 0;
      cancelled_ = true;
      if (!finish_pending_) {
        finish_pending_ = true;
        final_status_ = grpc::Status(grpc::StatusCode::CANCELLED,
                                     "the client stopped receiving");
      }
    }
    if (!writes_.empty()) {
      to_start = &writes_.front();
    } else {
      write_in_flight_ = false;
      if (finish_pending_ && !finished_ && !task_running_) {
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
      last_activity_ = absl::Now();
    }
  }
  if (to_start != nullptr) StartWrite(to_start);
  if (finish) Finish(status);
  if (resume_reading) {
    // No read and no task is outstanding while paused: request_ is free.
    MarkUnread(&request_);
    StartRead(&request_);
  }
}

void StylizeReactor::RequestFinish(const grpc::Status& status) {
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
    if (!write_in_flight_ && !task_running_) {
      finished_ = true;
      finish_now = true;
      final_status = final_status_;
      sent_status_ = final_status;
    }
  }
  if (finish_now) Finish(final_status);
}

void StylizeReactor::ExpireIfIdle(absl::Time now, absl::Duration timeout) {
  std::string stalled;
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
        writes_.pop_back();
        unsent_bytes_ -= write_bytes_.back();
        write_bytes_.pop_back();
      }
    } else if (finish_pending_ || task_running_ || write_in_flight_ ||
               now - last_activity_ < timeout) {
      return;
    }
  }
  if (!stalled.empty()) {
    grpc_call_cancel_with_status(context_->c_call(),
                                 GRPC_STATUS_RESOURCE_EXHAUSTED,
                                 stalled.c_str(), nullptr);
    return;
  }
  RequestFinish(grpc::Status(
      grpc::StatusCode::DEADLINE_EXCEEDED,
      absl::StrCat("no message for ", absl::FormatDuration(timeout),
                   " (--idle-timeout)")));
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
  {
    absl::MutexLock lock(&mu_);
    status = sent_status_;
  }
  LogEvent("stream_end",
           {{"stream", stream_id_},
            {"style", style_id_},
            {"peer", context_->peer()},
            {"frames_in", session_ ? session_->frames_in() : int64_t{0}},
            {"frames_out", session_ ? session_->frames_out() : int64_t{0}},
            {"seconds", absl::ToDoubleSeconds(absl::Now() - started_)},
            {"code", static_cast<int64_t>(status.error_code())},
            {"message", status.error_message()}});
  service_->Untrack(this);
  delete this;
}

}  // namespace gestyle::server
