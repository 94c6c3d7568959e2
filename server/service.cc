#include "service.h"

#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "gestyle/model/config.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/stream_session.h"
#include "model_info.h"
#include "stylize_reactor.h"

namespace gestyle::server {
namespace {

void FillStyleInfo(const StyleRecord& r, const std::string& model_id,
                   v1::StyleInfo* out) {
  out->set_style_id(r.id);
  out->set_name(r.name);
  out->set_frames(r.frames);
  out->set_fps(r.fps);
  out->set_duration_seconds(r.fps > 0 ? r.frames / r.fps : 0);
  out->set_tokens(r.tokens);
  out->set_bank_bytes(r.bank_bytes);
  out->set_model_id(model_id);
}

// Accumulates a client-streamed style clip, then builds it on the pool.
class RegisterStyleReactor final
    : public grpc::ServerReadReactor<v1::RegisterStyleRequest> {
 public:
  RegisterStyleReactor(GestyleServiceImpl* service, v1::StyleInfo* response,
                       const grpc::Status& authorized)
      : service_(service), response_(response) {
    if (!authorized.ok()) {
      service_->CountError(authorized.error_code());
      Finish(authorized);
      return;
    }
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      service_->pool().Submit([this] { Build(); });
      return;
    }
    if (request_.has_header()) {
      if (received_any_) {
        return Fail(
            grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                         "header: only the first message may carry it"));
      }
      name_ = request_.header().name();
      if (request_.header().total_bytes() >
          service_->registry().max_clip_bytes()) {
        return Fail(grpc::Status(
            grpc::StatusCode::RESOURCE_EXHAUSTED,
            absl::StrCat(
                "header.total_bytes: ", request_.header().total_bytes(),
                " exceeds the limit of ",
                service_->registry().max_clip_bytes())));
      }
    }
    received_any_ = true;
    if (text_.size() + request_.bvh_chunk().size() >
        service_->registry().max_clip_bytes()) {
      return Fail(grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat("style clip exceeds the limit of ",
                       service_->registry().max_clip_bytes(), " bytes")));
    }
    text_ += request_.bvh_chunk();
    StartRead(&request_);
  }

  void OnDone() override { delete this; }
  void OnCancel() override {}

 private:
  void Build() {
    if (text_.empty()) {
      return Fail(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                               "bvh_chunk: no clip data received"));
    }
    absl::StatusOr<StyleRegistry::Registered> r =
        service_->registry().Register(name_, text_);
    if (!r.ok()) return Fail(ToGrpc(r.status()));
    FillStyleInfo(r->record, service_->model()->id(), response_);
    response_->set_newly_created(r->newly_created);
    Finish(grpc::Status::OK);
  }
  void Fail(const grpc::Status& status) {
    service_->CountError(status.error_code());
    Finish(status);
  }

  GestyleServiceImpl* const service_;
  v1::StyleInfo* const response_;
  v1::RegisterStyleRequest request_;
  std::string name_;
  std::string text_;
  bool received_any_ = false;
};

}  // namespace

absl::StatusOr<stylize::Method> MethodFromWire(v1::Method method,
                                               std::string_view field) {
  switch (method) {
    case v1::METHOD_UNSPECIFIED:
    case v1::METHOD_SOFT_SWAP:
      return stylize::Method::kSoft;
    case v1::METHOD_HARD_SWAP:
      return stylize::Method::kHard;
    case v1::METHOD_AVATAR_NET:
      return stylize::Method::kAvatarNet;
    case v1::METHOD_ADAIN:
      return stylize::Method::kAdaIN;
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          std::string(field), ": unknown value ", static_cast<int>(method)));
  }
}

grpc::Status ToGrpc(const absl::Status& status) {
  // absl and gRPC share the canonical code numbering.
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()),
                      std::string(status.message()));
}

GestyleServiceImpl::GestyleServiceImpl(
    std::shared_ptr<const model::Model> model,
    motion::Skeleton default_skeleton, StyleRegistry* registry,
    ServiceOptions options)
    : model_(std::move(model)),
      default_skeleton_(std::move(default_skeleton)),
      registry_(registry),
      options_(options),
      pool_(options.workers) {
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
      std::min(absl::Seconds(1), options_.idle_timeout / 4);
  absl::MutexLock lock(&streams_mu_);
  while (!stopping_) {
    streams_mu_.AwaitWithTimeout(absl::Condition(&stopping_), period);
    if (stopping_) break;
    const absl::Time now = absl::Now();
    for (StylizeReactor* r : streams_)
      r->ExpireIfIdle(now, options_.idle_timeout);
  }
}

grpc::Status GestyleServiceImpl::Authorize(
    const grpc::CallbackServerContext* context) {
  if (options_.auth_token.empty()) return grpc::Status::OK;
  const std::string expected = "Bearer " + options_.auth_token;
  const auto [begin, end] =
      context->client_metadata().equal_range("authorization");
  for (auto it = begin; it != end; ++it) {
    const grpc::string_ref& got = it->second;
    if (got.size() != expected.size()) continue;
    // Constant time in the token's content.
    unsigned char diff = 0;
    for (size_t i = 0; i < expected.size(); ++i) {
      diff |= static_cast<unsigned char>(got.data()[i] ^ expected[i]);
    }
    if (diff == 0) return grpc::Status::OK;
  }
  return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                      "missing or invalid bearer token (send metadata "
                      "'authorization: Bearer <token>')");
}

grpc::ServerUnaryReactor* GestyleServiceImpl::RejectUnauthorized(
    grpc::CallbackServerContext* context) {
  grpc::Status auth = Authorize(context);
  if (auth.ok()) return nullptr;
  CountError(auth.error_code());
  grpc::ServerUnaryReactor* rejected = context->DefaultReactor();
  rejected->Finish(auth);
  return rejected;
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

grpc::ServerReadReactor<v1::RegisterStyleRequest>*
GestyleServiceImpl::RegisterStyle(grpc::CallbackServerContext* context,
                                  v1::StyleInfo* response) {
  return new RegisterStyleReactor(this, response, Authorize(context));
}

grpc::ServerUnaryReactor* GestyleServiceImpl::ListStyles(
    grpc::CallbackServerContext* context,
    const v1::ListStylesRequest* /*request*/,
    v1::ListStylesResponse* response) {
  if (grpc::ServerUnaryReactor* r = RejectUnauthorized(context)) return r;
  for (const StyleRecord& r : registry_->List()) {
    FillStyleInfo(r, model_->id(), response->add_styles());
  }
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

grpc::ServerUnaryReactor* GestyleServiceImpl::GetStyle(
    grpc::CallbackServerContext* context, const v1::GetStyleRequest* request,
    v1::StyleInfo* response) {
  if (grpc::ServerUnaryReactor* r = RejectUnauthorized(context)) return r;
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  // Describe may rebuild an evicted bank: not on a polling thread.
  pool_.Submit([this, reactor, request, response] {
    absl::StatusOr<StyleRecord> r = registry_->Describe(request->style_id());
    if (!r.ok()) {
      CountError(static_cast<grpc::StatusCode>(r.status().code()));
      return reactor->Finish(ToGrpc(r.status()));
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
  const bool deleted = registry_->Delete(request->style_id());
  response->set_deleted(deleted);
  if (!deleted) {
    CountError(grpc::StatusCode::NOT_FOUND);
    reactor->Finish(grpc::Status(
        grpc::StatusCode::NOT_FOUND,
        absl::StrCat("style '", request->style_id(), "' is not registered")));
  } else {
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
  pool_.Submit([this, reactor, request, response] {
    auto fail = [&](const absl::Status& s) {
      CountError(static_cast<grpc::StatusCode>(s.code()));
      reactor->Finish(ToGrpc(s));
    };
    std::string style_id = request->style_id();
    if (style_id.empty() == request->style_bvh().empty()) {
      return fail(absl::InvalidArgumentError(
          "give exactly one of style_id and style_bvh"));
    }
    if (!request->style_bvh().empty()) {
      absl::StatusOr<StyleRegistry::Registered> r =
          registry_->Register("", request->style_bvh());
      if (!r.ok()) return fail(r.status());
      style_id = r->record.id;
    }
    absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
        registry_->Get(style_id);
    if (!style.ok()) return fail(style.status());
    absl::StatusOr<motion::Motion> content =
        motion::ParseBvh(request->content_bvh(), "content_bvh");
    if (!content.ok()) return fail(content.status());
    stylize::StylizeOptions options;
    absl::StatusOr<stylize::Method> method =
        MethodFromWire(request->method(), "method");
    if (!method.ok()) return fail(method.status());
    options.method = *method;
    if (request->has_lookahead_tokens()) {
      if (request->lookahead_tokens() >
          static_cast<uint32_t>(model::kMaxLookahead)) {
        return fail(absl::InvalidArgumentError(
            absl::StrCat("lookahead_tokens: ", request->lookahead_tokens(),
                         " is outside 0..", model::kMaxLookahead)));
      }
      options.lookahead_tokens = static_cast<int>(request->lookahead_tokens());
    }
    absl::StatusOr<motion::Motion> result =
        stylize::StylizeOffline(*model_, **style, *content, options);
    if (!result.ok()) return fail(result.status());
    response->set_result_bvh(motion::WriteBvh(*result));
    response->set_style_id(style_id);
    response->set_frames(result->num_frames);
    response->set_fps(result->fps);
    reactor->Finish(grpc::Status::OK);
  });
  return reactor;
}

grpc::ServerUnaryReactor* GestyleServiceImpl::GetModelInfo(
    grpc::CallbackServerContext* context,
    const v1::GetModelInfoRequest* /*request*/, v1::ModelInfo* response) {
  if (grpc::ServerUnaryReactor* r = RejectUnauthorized(context)) return r;
  FillModelInfo(*model_, default_skeleton_, response);
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

}  // namespace gestyle::server
