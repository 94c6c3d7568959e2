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
#include "register_reactor.h"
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

}  // namespace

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
    for (RegisterStyleReactor* r : uploads_) {
      ExpireUploadIfOverdue(r, now, &expired);
    }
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

void GestyleServiceImpl::FinishRefused(grpc::ServerUnaryReactor* reactor,
                                       const grpc::Status& status) {
  CountError(status.error_code());
  reactor->Finish(status);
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
  return NewRegisterStyleReactor(this, context, response, Authorize(context));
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
      FinishRefused(reactor,
                    ToGrpc(wire::FieldError(
                               "page_token",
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
      return FinishRefused(
          reactor, ToGrpc(r.status(), v1::GetStyleRequest::descriptor()));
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
    FinishRefused(reactor, grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                                        "DeleteStyle needs a token of scope "
                                        "admin (--auth-token-file); this "
                                        "one is read"));
    return reactor;
  }
  const absl::StatusOr<std::string> id =
      registry_->Resolve(request->style_id(), "style_id");
  const absl::StatusOr<bool> deleted =
      id.ok() ? registry_->Delete(*id) : absl::StatusOr<bool>(id.status());
  if (!deleted.ok()) {
    FinishRefused(reactor, ToGrpc(deleted.status(),
                                  v1::DeleteStyleRequest::descriptor()));
    return reactor;
  }
  response->set_deleted(*deleted);
  if (!*deleted) {
    FinishRefused(
        reactor,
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
      LogClip(*request, request->style_id(), started, s);
      FinishRefused(reactor, ToGrpc(s, v1::StylizeClipRequest::descriptor()));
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
    FinishRefused(
        reactor,
        grpc::Status(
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
      field, absl::StrCat("no model '", name.substr(0, Utf8CutLength(name, 64)),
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
    FinishRefused(reactor, ToGrpc(chosen.status(),
                                  v1::GetModelInfoRequest::descriptor()));
    return reactor;
  }
  FillModelInfo(*(*chosen)->model, default_skeleton_, response);
  response->set_name((*chosen)->name);
  for (const NamedModel& m : models_) response->add_models(m.name);
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

}  // namespace gestyle::server
