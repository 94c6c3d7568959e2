#include "service.h"

#if defined(__SANITIZE_THREAD__)
#include <sanitizer/tsan_interface.h>
#endif

#include <algorithm>
#include <cassert>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "absl/time/clock.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/rig.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/wire/clip.h"
#include "gestyle/wire/field_error.h"
#include "gestyle/wire/fields.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/unknown_field_set.h"
#include "google/rpc/error_details.pb.h"
#include "google/rpc/status.pb.h"
#include "log.h"
#include "model_info.h"
#include "style_id.h"
#include "stylize_reactor.h"

namespace gestyle::server {
namespace {

// The largest field number protobuf allows: no gestyle message uses it.
constexpr int kUnreadMarkerField = 536870911;

// One log line per StylizeClip call, with the client's request id.
void LogClip(const v1::StylizeClipRequest& request, const std::string& style,
             absl::Time started, const absl::Status& status) {
  LogEvent("stylize_clip",
           {{"request_id", request.request_id()},
            {"style", style},
            {"seconds", absl::ToDoubleSeconds(absl::Now() - started)},
            {"code", StatusCodeName(static_cast<int>(status.code()))},
            {"message", std::string(status.message())}});
}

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

}  // namespace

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
    if (!ok) {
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
      return;
    }
    const uint64_t limit = service_->registry().max_clip_bytes();
    if (request_.has_header()) {
      if (messages_ > 0) {
        return Fail(
            wire::FieldError("header", "only the first message may carry it"));
      }
      const v1::RegisterStyleRequest::Header& header = request_.header();
      if (absl::Status s = CheckStyleName(header.name(), "header.name");
          !s.ok()) {
        return Fail(s);
      }
      name_ = header.name();
      name_is_default_ = header.name_is_default();
      if (header.total_bytes() > limit) {
        return Fail(grpc::Status(
            grpc::StatusCode::RESOURCE_EXHAUSTED,
            absl::StrCat("header.total_bytes: ", header.total_bytes(),
                         " exceeds the limit of ", limit)));
      }
      if (header.compose_style_ids_size() > stylize::kMaxStyleClips) {
        return Fail(wire::FieldError(
            "header.compose_style_ids",
            absl::StrCat(header.compose_style_ids_size(), " ids, at most ",
                         stylize::kMaxStyleClips)));
      }
      // Ids or names: resolved in Build (names_ is the registry's).
      for (int i = 0; i < header.compose_style_ids_size(); ++i) {
        compose_.push_back(header.compose_style_ids(i));
      }
    }
    ++messages_;
    // clip_start begins a new clip unless the current one is still empty
    // (so marking the first clip, or marking twice, adds no empty clip).
    const bool starts_clip =
        clips_.empty() ? request_.clip_start() || !request_.bvh_chunk().empty()
                       : request_.clip_start() && clips_.back().bytes > 0;
    if (starts_clip) {
      if (clips_.size() >= static_cast<size_t>(stylize::kMaxStyleClips)) {
        return Fail(wire::FieldError(
            "clip_start", absl::StrCat("a style library holds at most ",
                                       stylize::kMaxStyleClips, " clips")));
      }
      clips_.emplace_back();
    }
    const uint64_t chunk = request_.bvh_chunk().size();
    if (total_bytes_ + chunk > limit) {
      return Fail(grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat("style clips exceed the limit of ", limit, " bytes")));
    }
    if (chunk > 0) {
      if (!service_->ReserveUploadBytes(static_cast<int64_t>(chunk))) {
        return Fail(grpc::Status(
            grpc::StatusCode::RESOURCE_EXHAUSTED,
            absl::StrCat("RegisterStyle uploads in progress already hold ",
                         service_->counters().upload_bytes.load(),
                         " bytes, and this one's next ", chunk,
                         " would pass --max-upload-bytes=",
                         service_->options().max_upload_bytes,
                         "; retry later")));
      }
      reserved_bytes_ += static_cast<int64_t>(chunk);
      // Kept as received, not appended to one growing string: a doubling
      // buffer held up to twice the bytes counted, and more while copying.
      clips_.back().chunks.push_back(std::move(*request_.mutable_bvh_chunk()));
      clips_.back().bytes += chunk;
    }
    total_bytes_ += chunk;
    received_bytes_ = total_bytes_;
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
  // A refusal of core's, wire's or the registry's (ToGrpc names its field).
  void Fail(const absl::Status& status) {
    Fail(ToGrpc(status, v1::RegisterStyleRequest::descriptor()));
  }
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

namespace {

// ListStyles page tokens: the (name, id) of the page's last style, after a
// version tag, in web-safe base64. Opaque to clients; checked like any
// input when it comes back.
constexpr absl::string_view kPageTokenTag = "L1";

std::string EncodePageToken(const StyleRecord& last) {
  return absl::WebSafeBase64Escape(
      absl::StrCat(kPageTokenTag, last.id, last.name));
}

std::optional<StyleRegistry::ListCursor> DecodePageToken(
    absl::string_view token) {
  std::string raw;
  if (token.size() > 4 * kMaxStyleNameBytes ||
      !absl::WebSafeBase64Unescape(token, &raw)) {
    return std::nullopt;
  }
  absl::string_view rest = raw;
  if (!absl::ConsumePrefix(&rest, kPageTokenTag) ||
      rest.size() < kStyleIdDigits) {
    return std::nullopt;
  }
  StyleRegistry::ListCursor cursor;
  cursor.id = std::string(rest.substr(0, kStyleIdDigits));
  cursor.name = std::string(rest.substr(kStyleIdDigits));
  if (!IsStyleId(cursor.id) || !CheckStyleName(cursor.name, "").ok()) {
    return std::nullopt;
  }
  return cursor;
}

}  // namespace

void MarkUnread(google::protobuf::Message* message) {
  message->Clear();
  message->GetReflection()->MutableUnknownFields(message)->AddVarint(
      kUnreadMarkerField, 1);
#if defined(__SANITIZE_THREAD__)
  // The read that follows completes on another thread, ordered after this
  // by gRPC in code TSan does not see: tests/sanitizers/tsan_absl_sync.cc
  // acquires the message where gRPC parses into it.
  __tsan_release(message);
#endif
}

bool ReadFailedToParse(const google::protobuf::Message& message) {
#if defined(__SANITIZE_THREAD__)
  // A read that ended the stream parsed nothing (see MarkUnread).
  __tsan_acquire(const_cast<google::protobuf::Message*>(&message));
#endif
  const google::protobuf::UnknownFieldSet& unknown =
      message.GetReflection()->GetUnknownFields(message);
  return !(unknown.field_count() == 1 &&
           unknown.field(0).number() == kUnreadMarkerField);
}

GestyleServiceImpl::GestyleServiceImpl(
    std::shared_ptr<const model::Model> model,
    motion::Skeleton default_skeleton, StyleRegistry* registry,
    ServiceOptions options)
    : model_(std::move(model)),
      models_({NamedModel{"default", model_}}),
      default_skeleton_(std::move(default_skeleton)),
      registry_(registry),
      options_(options),
      pool_(options.workers),
      clip_pool_(options.clip_workers, options.clip_queue, options.clip_nice),
      setup_pool_(options.setup_workers),
      register_pool_(options.register_workers, options.register_queue,
                     options.register_nice) {
  for (const NamedModel& m : options_.other_models) models_.push_back(m);
  // ServiceCounters::streams_by_model has a slot per served model.
  assert(models_.size() <= ServiceCounters::kMaxModels &&
         "more served models than ServiceCounters::kMaxModels");
  reaper_ = std::thread([this] { ReapIdleStreams(); });
}

GestyleServiceImpl::~GestyleServiceImpl() {
  {
    absl::MutexLock lock(&streams_mu_);
    stopping_ = true;
  }
  reaper_.join();
}

void GestyleServiceImpl::ReapIdleStreams() {
  const absl::Duration period =
      std::min({absl::Seconds(1), options_.idle_timeout / 4,
                options_.upload_timeout / 4});
  absl::MutexLock lock(&streams_mu_);
  while (!stopping_) {
    streams_mu_.AwaitWithTimeout(absl::Condition(&stopping_), period);
    if (stopping_) break;
    const absl::Time now = absl::Now();
    // Expiring is decided under the lock (it keeps the reactors alive); no
    // call is ended under it (ExpiredCall: a handler gRPC runs inline would
    // wait for this lock on this very thread).
    std::vector<ExpiredCall> expired;
    for (StylizeReactor* r : streams_) {
      r->ExpireIfIdle(now, options_.idle_timeout, &expired);
    }
    for (RegisterStyleReactor* r : uploads_) r->ExpireIfOverdue(now, &expired);
    if (expired.empty()) continue;
    streams_mu_.Unlock();
    for (ExpiredCall& e : expired) {
      if (options_.before_reaper_cancels_for_testing) {
        options_.before_reaper_cancels_for_testing();
      }
      grpc_call_cancel_with_status(e.call, e.code, e.why.c_str(), nullptr);
      grpc_call_unref(e.call);
    }
    streams_mu_.Lock();
  }
}

namespace {

// One per GestyleService call but Stylize: counts the status the call ends
// with and logs the call's end (Stylize's reactor logs its own stream_end).
class HandledInterceptor final : public grpc::experimental::Interceptor {
 public:
  HandledInterceptor(ServiceCounters* counters, int method, std::string peer)
      : counters_(counters),
        method_(method),
        peer_(std::move(peer)),
        started_(absl::Now()) {}

  void Intercept(
      grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      const grpc::Status status = methods->GetSendStatus();
      const int code = static_cast<int>(status.error_code());
      if (code >= 0 && code < 17) {
        counters_->handled[method_][code].fetch_add(1,
                                                    std::memory_order_relaxed);
      }
      LogEvent(status.ok() ? LogLevel::kInfo : LogLevel::kWarning, "call_end",
               {{"method", std::string(kHandledMethods[method_])},
                {"code", StatusCodeName(code)},
                {"message", status.error_message()},
                {"peer", peer_},
                {"seconds", absl::ToDoubleSeconds(absl::Now() - started_)}});
    }
    methods->Proceed();
  }

 private:
  ServiceCounters* const counters_;
  const int method_;
  const std::string peer_;
  const absl::Time started_;
};

class HandledInterceptorFactoryImpl final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit HandledInterceptorFactoryImpl(ServiceCounters* counters)
      : counters_(counters) {}

  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    absl::string_view method = info->method() == nullptr ? "" : info->method();
    if (!absl::ConsumePrefix(&method, "/") ||
        !absl::ConsumePrefix(&method, kServiceName) ||
        !absl::ConsumePrefix(&method, "/")) {
      return nullptr;
    }
    for (int i = 0; i < 7; ++i) {
      if (i == kStylizeHandledIndex) continue;  // counted by its reactor
      if (method == kHandledMethods[i]) {
        return new HandledInterceptor(counters_, i,
                                      info->server_context()->peer());
      }
    }
    return nullptr;
  }

 private:
  ServiceCounters* const counters_;
};

}  // namespace

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
HandledInterceptorFactory(ServiceCounters* counters) {
  return std::make_unique<HandledInterceptorFactoryImpl>(counters);
}

bool GestyleServiceImpl::ReaperLockFreeForTesting() {
  for (int i = 0; i < 10; ++i) {
    if (streams_mu_.TryLock()) {
      streams_mu_.Unlock();
      return true;
    }
    absl::SleepFor(absl::Milliseconds(1));
  }
  return false;
}

void GestyleServiceImpl::CountError(grpc::StatusCode code) {
  const int i = static_cast<int>(code);
  if (i >= 0 && i < 17) ++counters_.errors[i];
}

void GestyleServiceImpl::Track(StylizeReactor* reactor) {
  absl::MutexLock lock(&streams_mu_);
  streams_.insert(reactor);
}

void GestyleServiceImpl::Untrack(StylizeReactor* reactor) {
  bool tracked;
  {
    absl::MutexLock lock(&streams_mu_);
    tracked = streams_.erase(reactor) > 0;
  }
  if (tracked) --counters_.active_streams;
}

bool GestyleServiceImpl::OpenUpload(RegisterStyleReactor* reactor) {
  if (++counters_.uploads_open > options_.max_uploads) {
    --counters_.uploads_open;
    return false;
  }
  absl::MutexLock lock(&streams_mu_);
  uploads_.insert(reactor);
  return true;
}

void GestyleServiceImpl::CloseUpload(RegisterStyleReactor* reactor) {
  {
    absl::MutexLock lock(&streams_mu_);
    uploads_.erase(reactor);
  }
  --counters_.uploads_open;
}

bool GestyleServiceImpl::ReserveUploadBytes(int64_t bytes) {
  int64_t held = counters_.upload_bytes.load();
  do {
    if (held + bytes > options_.max_upload_bytes) return false;
  } while (!counters_.upload_bytes.compare_exchange_weak(held, held + bytes));
  return true;
}

void GestyleServiceImpl::ReleaseUploadBytes(int64_t bytes) {
  counters_.upload_bytes -= bytes;
}

grpc::ServerReadReactor<v1::RegisterStyleRequest>*
GestyleServiceImpl::RegisterStyle(grpc::CallbackServerContext* context,
                                  v1::StyleInfo* response) {
  return new RegisterStyleReactor(this, context, response, Authorize(context));
}

grpc::ServerUnaryReactor* GestyleServiceImpl::ListStyles(
    grpc::CallbackServerContext* context, const v1::ListStylesRequest* request,
    v1::ListStylesResponse* response) {
  if (grpc::ServerUnaryReactor* r = RejectUnauthorized(context)) return r;
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  std::optional<StyleRegistry::ListCursor> after;
  if (!request->page_token().empty()) {
    after = DecodePageToken(request->page_token());
    if (!after) {
      CountError(grpc::StatusCode::INVALID_ARGUMENT);
      reactor->Finish(ToGrpc(
          wire::FieldError("page_token",
                           "not a next_page_token from ListStyles (send it "
                           "back unchanged, or empty for the first page)"),
          v1::ListStylesRequest::descriptor()));
      return reactor;
    }
  }
  const uint32_t asked = request->page_size();
  const size_t page_size =
      asked == 0
          ? static_cast<size_t>(std::max(1, options_.list_page_size))
          : std::min<size_t>(asked, static_cast<size_t>(std::max(
                                        1, options_.max_list_page_size)));
  bool more = false;
  const std::vector<StyleRecord> page =
      registry_->ListPage(after, page_size, &more);
  for (const StyleRecord& r : page) {
    FillStyleInfo(r, model_->id(), response->add_styles());
  }
  if (more && !page.empty()) {
    response->set_next_page_token(EncodePageToken(page.back()));
  }
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

grpc::ServerUnaryReactor* GestyleServiceImpl::GetStyle(
    grpc::CallbackServerContext* context, const v1::GetStyleRequest* request,
    v1::StyleInfo* response) {
  if (grpc::ServerUnaryReactor* r = RejectUnauthorized(context)) return r;
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  // Describe may rebuild an evicted bank: not on a polling thread, nor on
  // the streams' pool.
  setup_pool_.Submit([this, reactor, request, response] {
    absl::StatusOr<StyleRecord> r = [&]() -> absl::StatusOr<StyleRecord> {
      absl::StatusOr<std::string> id =
          registry_->Resolve(request->style_id(), "style_id");
      if (!id.ok()) return id.status();
      return registry_->Describe(*id);
    }();
    if (!r.ok()) {
      CountError(static_cast<grpc::StatusCode>(r.status().code()));
      return reactor->Finish(
          ToGrpc(r.status(), v1::GetStyleRequest::descriptor()));
    }
    FillStyleInfo(*r, model_->id(), response);
    reactor->Finish(grpc::Status::OK);
  });
  return reactor;
}

grpc::ServerUnaryReactor* GestyleServiceImpl::DeleteStyle(
    grpc::CallbackServerContext* context, const v1::DeleteStyleRequest* request,
    v1::DeleteStyleResponse* response) {
  if (grpc::ServerUnaryReactor* r = RejectUnauthorized(context)) return r;
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  // Other clients may rely on the style: only an admin deletes (issue 29
  // item 7).
  if (ScopeOf(context) != TokenScope::kAdmin) {
    CountError(grpc::StatusCode::PERMISSION_DENIED);
    reactor->Finish(grpc::Status(
        grpc::StatusCode::PERMISSION_DENIED,
        "DeleteStyle needs a token of scope admin (--auth-token-file); this "
        "one is read"));
    return reactor;
  }
  const absl::StatusOr<std::string> id =
      registry_->Resolve(request->style_id(), "style_id");
  const absl::StatusOr<bool> deleted =
      id.ok() ? registry_->Delete(*id) : absl::StatusOr<bool>(id.status());
  if (!deleted.ok()) {
    CountError(static_cast<grpc::StatusCode>(deleted.status().code()));
    reactor->Finish(
        ToGrpc(deleted.status(), v1::DeleteStyleRequest::descriptor()));
    return reactor;
  }
  response->set_deleted(*deleted);
  if (!*deleted) {
    CountError(grpc::StatusCode::NOT_FOUND);
    reactor->Finish(
        grpc::Status(grpc::StatusCode::NOT_FOUND,
                     absl::StrCat("style '", QuoteId(request->style_id()),
                                  "' is not registered")));
  } else {
    // An audit line for every change to the style bank.
    LogEvent("style_deleted", {{"style", *id},
                               {"as", request->style_id()},
                               {"peer", context->peer()},
                               {"token", TokenId(context)}});
    reactor->Finish(grpc::Status::OK);
  }
  return reactor;
}

grpc::ServerBidiReactor<v1::StylizeRequest, v1::StylizeResponse>*
GestyleServiceImpl::Stylize(grpc::CallbackServerContext* context) {
  auto* reactor = new StylizeReactor(this, context);
  ++counters_.streams_total;
  if (grpc::Status auth = Authorize(context); !auth.ok()) {
    reactor->Reject(auth);
  } else if (draining_) {
    reactor->Reject(grpc::Status(grpc::StatusCode::UNAVAILABLE,
                                 "the server is shutting down; retry on "
                                 "another replica"));
  } else if (++counters_.active_streams > options_.max_streams) {
    --counters_.active_streams;
    reactor->Reject(grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat("the server is at --max-streams=", options_.max_streams)));
  } else {
    reactor->Start();
  }
  return reactor;
}

grpc::ServerUnaryReactor* GestyleServiceImpl::StylizeClip(
    grpc::CallbackServerContext* context, const v1::StylizeClipRequest* request,
    v1::StylizeClipResponse* response) {
  if (grpc::ServerUnaryReactor* r = RejectUnauthorized(context)) return r;
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  // Whole-clip work never runs on the streams' pool (see clip_pool_).
  ++counters_.clips_in_progress;
  const bool queued = clip_pool_.TrySubmit([this, reactor, request, response] {
    ++counters_.clips_running;
    struct Done {
      std::atomic<int64_t>* in_progress;
      std::atomic<int64_t>* running;
      ~Done() {
        --*running;
        --*in_progress;
      }
    } done{&counters_.clips_in_progress, &counters_.clips_running};
    const absl::Time started = absl::Now();
    auto fail = [&](const absl::Status& s) {
      CountError(static_cast<grpc::StatusCode>(s.code()));
      LogClip(*request, request->style_id(), started, s);
      reactor->Finish(ToGrpc(s, v1::StylizeClipRequest::descriptor()));
    };
    absl::StatusOr<wire::ClipSettings> settings =
        wire::ParseClipRequest(*request);
    if (!settings.ok()) return fail(settings.status());
    std::string style_id = settings->style_id;
    if (!settings->inline_style.empty()) {
      std::vector<ClipView> clips;
      for (const wire::InlineStyleClip& c : settings->inline_style) {
        clips.push_back({c.text, c.source});
      }
      // An inline style is a cache of this call's: kept in memory when the
      // bank directory cannot take it (a full disk fails no StylizeClip).
      absl::StatusOr<StyleRegistry::Registered> r = registry_->Register(
          "", clips, {}, false, StyleRegistry::Persistence::kBestEffort);
      if (!r.ok()) {
        // A clip's refusal names it by its field (style_library_bvh[2]).
        absl::Status s = r.status();
        for (const wire::InlineStyleClip& c : settings->inline_style) {
          s = wire::TagField(std::move(s), c.source);
        }
        return fail(s);
      }
      style_id = r->record.id;
    } else {
      absl::StatusOr<std::string> id = registry_->Resolve(style_id, "style_id");
      if (!id.ok()) return fail(id.status());
      style_id = *std::move(id);
    }
    absl::StatusOr<const NamedModel*> chosen =
        ModelNamed(settings->model, "model");
    if (!chosen.ok()) return fail(chosen.status());
    const model::Model& model = *(*chosen)->model;
    absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
        registry_->GetFor(style_id, model);
    if (!style.ok()) return fail(style.status());
    const motion::Motion& content = settings->content;
    absl::StatusOr<motion::Motion> result =
        stylize::StylizeOffline(model, **style, content, settings->options);
    if (!result.ok()) {
      // The style was found above: a missing joint is the content's.
      if (result.status().code() == absl::StatusCode::kNotFound) {
        return fail(wire::ClientArgument(result.status(), "content_bvh"));
      }
      return fail(result.status());
    }
    response->set_result_bvh(motion::WriteBvh(*result));
    // The estimated legs added to an upper-body rig (StylizeOffline).
    for (const motion::Joint& j : result->skeleton.joints()) {
      if (!content.skeleton.Find(j.name).has_value()) {
        response->add_added_joint_names(j.name);
      }
    }
    response->set_style_id(style_id);
    response->set_frames(result->num_frames);
    response->set_fps(result->fps);
    response->set_request_id(request->request_id());
    LogClip(*request, style_id, started, absl::OkStatus());
    reactor->Finish(grpc::Status::OK);
  });
  if (!queued) {
    --counters_.clips_in_progress;
    CountError(grpc::StatusCode::RESOURCE_EXHAUSTED);
    reactor->Finish(grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat(
            "StylizeClip: ", clip_pool_.max_queued(),
            " calls are already waiting (--clip-queue); retry later")));
  }
  return reactor;
}

absl::StatusOr<const NamedModel*> GestyleServiceImpl::ModelNamed(
    absl::string_view name, absl::string_view field) const {
  if (name.empty()) return &models_.front();
  for (const NamedModel& m : models_) {
    if (m.name == name || m.model->id() == name) return &m;
  }
  std::vector<std::string> names;
  for (const NamedModel& m : models_) names.push_back(m.name);
  return wire::FieldError(
      field,
      absl::StrCat(
          "no model '",
          name.substr(
              0, Utf8CutLength(std::string_view(name.data(), name.size()), 64)),
          "' on this server (", absl::StrJoin(names, ", "),
          ", or a model id)"));
}

grpc::ServerUnaryReactor* GestyleServiceImpl::GetModelInfo(
    grpc::CallbackServerContext* context,
    const v1::GetModelInfoRequest* request, v1::ModelInfo* response) {
  if (grpc::ServerUnaryReactor* r = RejectUnauthorized(context)) return r;
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  absl::StatusOr<const NamedModel*> chosen =
      ModelNamed(request->model(), "model");
  if (!chosen.ok()) {
    CountError(grpc::StatusCode::INVALID_ARGUMENT);
    reactor->Finish(
        ToGrpc(chosen.status(), v1::GetModelInfoRequest::descriptor()));
    return reactor;
  }
  FillModelInfo(*(*chosen)->model, default_skeleton_, response);
  response->set_name((*chosen)->name);
  for (const NamedModel& m : models_) response->add_models(m.name);
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

}  // namespace gestyle::server
