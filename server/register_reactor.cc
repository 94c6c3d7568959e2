#include "register_reactor.h"

#include <atomic>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "gestyle/stylize/style.h"
#include "gestyle/wire/field_error.h"
#include "log.h"
#include "status.h"

namespace gestyle::server {

void FillStyleInfo(const StyleRecord& r, const std::string& model_id,
                   v1::StyleInfo* out) {
  out->set_style_id(r.id);
  out->set_name(r.name);
  out->set_frames(r.frames);
  out->set_fps(r.fps);
  out->set_duration_seconds(r.duration_seconds);
  out->set_tokens(r.tokens);
  out->set_bank_bytes(r.bank_bytes);
  out->set_model_id(model_id);
  out->set_clips(r.clips);
}

// Accumulates a client-streamed style (one or more clips, and styles to
// compose), then builds it on the registration pool. The upload is bounded
// (ServiceOptions::max_uploads, max_upload_bytes, upload_timeout), and only
// an upload the client half-closed is registered: a cancelled one, or one
// the reaper expired, is not (issue 29 items 2 and 9).
class RegisterStyleReactor final
    : public grpc::ServerReadReactor<v1::RegisterStyleRequest> {
 public:
  RegisterStyleReactor(GestyleServiceImpl* service,
                       grpc::CallbackServerContext* context,
                       v1::StyleInfo* response, const grpc::Status& authorized)
      : service_(service),
        context_(context),
        response_(response),
        started_(absl::Now()),
        may_rename_(service->ScopeOf(context) == TokenScope::kAdmin) {
    if (!authorized.ok()) {
      Fail(authorized);
      return;
    }
    if (!service_->OpenUpload(this)) {
      Fail(grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        absl::StrCat(service_->options().max_uploads,
                                     " RegisterStyle uploads are already open "
                                     "(--max-uploads); retry later")));
      return;
    }
    open_ = true;
    {
      absl::MutexLock lock(&mu_);
      last_message_ = started_;
    }
    Read();
  }
  ~RegisterStyleReactor() override {
    service_->ReleaseUploadBytes(reserved_bytes_);
    if (open_) service_->CloseUpload(this);
  }

  void OnReadDone(bool ok) override {
    std::optional<grpc::Status> stopped;
    {
      absl::MutexLock lock(&mu_);
      if (stop_status_ || context_->IsCancelled()) {
        stopped = stop_status_.value_or(grpc::Status::CANCELLED);
      } else {
        last_message_ = absl::Now();
        // The reaper leaves a finished upload to its build.
        if (!ok) building_ = true;
      }
    }
    if (stopped) {
      // Expired or cancelled: the clips are dropped, never registered.
      return Fail(*stopped);
    }
    if (!ok) return EndOfUpload();
    const uint64_t limit = service_->registry().max_clip_bytes();
    if (request_.has_header()) {
      if (std::optional<grpc::Status> refused = TakeHeader(limit)) {
        return Fail(*refused);
      }
    }
    ++messages_;
    if (std::optional<grpc::Status> refused = TakeChunk(limit)) {
      return Fail(*refused);
    }
    Read();
  }

  void OnDone() override {
    {
      // OnCancel may have run just before, on another thread: gRPC orders it
      // before OnDone, and taking mu_ makes that visible to ThreadSanitizer
      // too (gRPC's own ordering is in uninstrumented code).
      absl::MutexLock lock(&mu_);
    }
    delete this;
  }
  void OnCancel() override {
    absl::MutexLock lock(&mu_);
    if (!stop_status_) {
      stop_status_ = grpc::Status(
          grpc::StatusCode::CANCELLED,
          "RegisterStyle cancelled before the client half-closed; the style "
          "was not registered");
    }
  }

  // Called by the service's reaper, under its lock: when the upload has not
  // half-closed within upload_timeout or has sent nothing for idle_timeout,
  // marks it stopped and adds its call to `expired`, to be cancelled with
  // DEADLINE_EXCEEDED. The reaper cancels the calls after releasing its lock
  // (ExpiredCall says why); the read outstanding
  // then completes, OnReadDone finishes with the status and the clips are
  // freed unused.
  void ExpireIfOverdue(absl::Time now, std::vector<ExpiredCall>* expired) {
    const ServiceOptions& options = service_->options();
    std::string why;
    {
      absl::MutexLock lock(&mu_);
      if (building_ || finished_ || stop_status_) return;
      if (now - started_ >= options.upload_timeout) {
        why = absl::StrCat("RegisterStyle did not half-close within ",
                           absl::FormatDuration(options.upload_timeout),
                           " (--upload-timeout)");
      } else if (now - last_message_ >= options.idle_timeout) {
        why = absl::StrCat("RegisterStyle sent no message for ",
                           absl::FormatDuration(options.idle_timeout),
                           " (--idle-timeout)");
      } else {
        return;
      }
      absl::StrAppend(&why, " after ", received_bytes_.load(),
                      " bytes; the style was not registered");
      stop_status_ = grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, why);
    }
    grpc_call* call = context_->c_call();
    grpc_call_ref(call);
    expired->push_back({call, GRPC_STATUS_DEADLINE_EXCEEDED, std::move(why)});
  }

 private:
  void Read() {
    MarkUnread(&request_);
    StartRead(&request_);
  }

  // The end of the upload (the client half-closed): the style is built on
  // the registration pool, or the call refused.
  void EndOfUpload() {
    if (ReadFailedToParse(request_)) {
      return Fail(
          grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                       absl::StrCat("message ", messages_,
                                    ": not a valid RegisterStyleRequest")));
    }
    // Parsing a library takes up to a second: on the registration pool,
    // never the streams' (issue 29 item 5).
    if (!service_->register_pool().TrySubmit([this] { Build(); })) {
      return Fail(grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat(
              "RegisterStyle: ", service_->register_pool().max_queued(),
              " registrations are already waiting "
              "(--register-queue); retry later")));
    }
  }

  // The first message's header: the style's name and the styles it
  // composes. The refusal, if any.
  std::optional<grpc::Status> TakeHeader(uint64_t limit) {
    if (messages_ > 0) {
      return Refusal(
          wire::FieldError("header", "only the first message may carry it"));
    }
    const v1::RegisterStyleRequest::Header& header = request_.header();
    if (absl::Status s = CheckStyleName(header.name(), "header.name");
        !s.ok()) {
      return Refusal(s);
    }
    name_ = header.name();
    name_is_default_ = header.name_is_default();
    if (header.total_bytes() > limit) {
      return grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat("header.total_bytes: ", header.total_bytes(),
                       " exceeds the limit of ", limit));
    }
    if (header.compose_style_ids_size() > stylize::kMaxStyleClips) {
      return Refusal(wire::FieldError(
          "header.compose_style_ids",
          absl::StrCat(header.compose_style_ids_size(), " ids, at most ",
                       stylize::kMaxStyleClips)));
    }
    // Ids or names: resolved in Build (names_ is the registry's).
    for (int i = 0; i < header.compose_style_ids_size(); ++i) {
      compose_.push_back(header.compose_style_ids(i));
    }
    return std::nullopt;
  }

  // A message's clip_start and bvh_chunk, counted against the style's limit
  // and the uploads' byte budget. The refusal, if any.
  std::optional<grpc::Status> TakeChunk(uint64_t limit) {
    // clip_start begins a new clip unless the current one is still empty
    // (so marking the first clip, or marking twice, adds no empty clip).
    const bool starts_clip =
        clips_.empty() ? request_.clip_start() || !request_.bvh_chunk().empty()
                       : request_.clip_start() && clips_.back().bytes > 0;
    if (starts_clip) {
      if (clips_.size() >= static_cast<size_t>(stylize::kMaxStyleClips)) {
        return Refusal(wire::FieldError(
            "clip_start", absl::StrCat("a style library holds at most ",
                                       stylize::kMaxStyleClips, " clips")));
      }
      clips_.emplace_back();
    }
    const uint64_t chunk = request_.bvh_chunk().size();
    if (total_bytes_ + chunk > limit) {
      return grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat("style clips exceed the limit of ", limit, " bytes"));
    }
    if (chunk > 0) {
      if (!service_->ReserveUploadBytes(static_cast<int64_t>(chunk))) {
        return grpc::Status(
            grpc::StatusCode::RESOURCE_EXHAUSTED,
            absl::StrCat("RegisterStyle uploads in progress already hold ",
                         service_->counters().upload_bytes.load(),
                         " bytes, and this one's next ", chunk,
                         " would pass --max-upload-bytes=",
                         service_->options().max_upload_bytes,
                         "; retry later"));
      }
      reserved_bytes_ += static_cast<int64_t>(chunk);
      // Kept as received, not appended to one growing string: a doubling
      // buffer held up to twice the bytes counted, and more while copying.
      clips_.back().chunks.push_back(std::move(*request_.mutable_bvh_chunk()));
      clips_.back().bytes += chunk;
    }
    total_bytes_ += chunk;
    received_bytes_ = total_bytes_;
    return std::nullopt;
  }

  // A refusal of core's, wire's or the registry's (ToGrpc names its field).
  static grpc::Status Refusal(const absl::Status& status) {
    return ToGrpc(status, v1::RegisterStyleRequest::descriptor());
  }

  void Build() {
    // A cancellation that OnReadDone did not see yet (it and OnCancel race):
    // still not registered.
    std::optional<grpc::Status> stopped;
    {
      absl::MutexLock lock(&mu_);
      stopped = stop_status_;
    }
    if (!stopped && context_->IsCancelled()) stopped = grpc::Status::CANCELLED;
    if (stopped) return Fail(*stopped);
    if (clips_.size() == 1 && clips_[0].bytes == 0) clips_.clear();
    if (clips_.empty() && compose_.empty()) {
      return Fail(wire::FieldError("bvh_chunk", "no clip data received"));
    }
    std::vector<std::string> sources;
    for (size_t k = 0; k < clips_.size(); ++k) {
      if (clips_[k].bytes == 0) {
        return Fail(grpc::Status(
            grpc::StatusCode::INVALID_ARGUMENT,
            absl::StrCat("clip ", k, ": no bvh_chunk data after clip_start")));
      }
      // A single clip is named as it always was (by the style's name); in a
      // library the index tells the client which one.
      sources.push_back(clips_.size() == 1 && compose_.empty()
                            ? (name_.empty() ? "<request>" : name_)
                            : absl::StrCat("clip ", k));
    }
    // Each clip joined once, its chunks freed as they are copied: one clip
    // at a time is held twice, on this pool's few threads.
    std::vector<std::string> texts(clips_.size());
    for (size_t k = 0; k < clips_.size(); ++k) {
      texts[k].reserve(clips_[k].bytes);
      for (std::string& chunk : clips_[k].chunks) {
        texts[k] += chunk;
        std::string().swap(chunk);
      }
    }
    std::vector<ClipView> clips;
    for (size_t k = 0; k < clips_.size(); ++k) {
      clips.push_back({texts[k], sources[k]});
    }
    for (size_t i = 0; i < compose_.size(); ++i) {
      absl::StatusOr<std::string> id = service_->registry().Resolve(
          compose_[i], absl::StrCat("header.compose_style_ids[", i, "]"));
      if (!id.ok()) return Fail(id.status());
      compose_[i] = *std::move(id);
    }
    absl::StatusOr<StyleRegistry::Registered> r = service_->registry().Register(
        name_, clips, compose_, name_is_default_,
        StyleRegistry::Persistence::kRequired, may_rename_);
    if (!r.ok()) return Fail(r.status());
    FillStyleInfo(r->record, service_->model()->id(), response_);
    response_->set_newly_created(r->newly_created);
    response_->set_renamed(r->renamed);
    response_->set_previous_name(r->previous_name);
    // The audit line of a change to the style bank: who, what, the names.
    LogEvent("style_registered",
             {{"style", r->record.id},
              {"name", r->record.name},
              {"created", r->newly_created},
              {"renamed", r->renamed},
              {"previous_name", r->previous_name},
              {"clips", static_cast<int64_t>(clips_.size())},
              {"peer", context_->peer()},
              {"token", service_->TokenId(context_)}});
    {
      absl::MutexLock lock(&mu_);
      finished_ = true;
    }
    Finish(grpc::Status::OK);
  }
  void Fail(const absl::Status& status) { Fail(Refusal(status)); }
  void Fail(const grpc::Status& status) {
    {
      absl::MutexLock lock(&mu_);
      finished_ = true;
    }
    service_->CountError(status.error_code());
    Finish(status);
  }

  GestyleServiceImpl* const service_;
  grpc::CallbackServerContext* const context_;  // peer() for audit lines
  v1::StyleInfo* const response_;
  const absl::Time started_;
  const bool may_rename_;  // an admin token's call (TokenScope)
  bool open_ = false;      // counted by OpenUpload
  v1::RegisterStyleRequest request_;
  std::string name_;
  bool name_is_default_ = false;
  std::vector<std::string> compose_;
  // The clips received: each as its chunks (the bytes counted in the
  // service's upload budget).
  struct ReceivedClip {
    std::vector<std::string> chunks;
    uint64_t bytes = 0;
  };
  std::vector<ReceivedClip> clips_;
  uint64_t total_bytes_ = 0;
  std::atomic<uint64_t> received_bytes_{0};  // total_bytes_, for the reaper
  int64_t reserved_bytes_ = 0;               // counted by ReserveUploadBytes
  int messages_ = 0;

  absl::Mutex mu_;  // OnCancel and the reaper race the reads
  absl::Time last_message_ ABSL_GUARDED_BY(mu_);
  bool building_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  // Why the upload stops unregistered: cancelled, or expired by the reaper.
  std::optional<grpc::Status> stop_status_ ABSL_GUARDED_BY(mu_);
};

grpc::ServerReadReactor<v1::RegisterStyleRequest>* NewRegisterStyleReactor(
    GestyleServiceImpl* service, grpc::CallbackServerContext* context,
    v1::StyleInfo* response, const grpc::Status& authorized) {
  return new RegisterStyleReactor(service, context, response, authorized);
}

void ExpireUploadIfOverdue(RegisterStyleReactor* reactor, absl::Time now,
                           std::vector<ExpiredCall>* expired) {
  reactor->ExpireIfOverdue(now, expired);
}

}  // namespace gestyle::server
