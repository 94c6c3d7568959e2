#include "auth.h"

#include <string>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "service.h"
#include "style_id.h"

namespace gestyle::server {

bool HasBearerToken(
    const std::multimap<grpc::string_ref, grpc::string_ref>& metadata,
    const std::string& token) {
  // RFC 7235: the scheme is case-insensitive ("bearer", "BEARER"); the
  // token is compared exactly.
  constexpr absl::string_view kScheme = "bearer ";
  const auto [begin, end] = metadata.equal_range("authorization");
  for (auto it = begin; it != end; ++it) {
    const absl::string_view got(it->second.data(), it->second.size());
    if (got.size() != kScheme.size() + token.size() ||
        !absl::EqualsIgnoreCase(got.substr(0, kScheme.size()), kScheme)) {
      continue;
    }
    // Constant time in the token's content.
    unsigned char diff = 0;
    for (size_t i = 0; i < token.size(); ++i) {
      diff |= static_cast<unsigned char>(got[kScheme.size() + i] ^ token[i]);
    }
    if (diff == 0) return true;
  }
  return false;
}

const AuthToken* PresentedToken(
    const std::multimap<grpc::string_ref, grpc::string_ref>& metadata,
    const std::vector<AuthToken>& tokens) {
  for (const AuthToken& t : tokens) {
    if (HasBearerToken(metadata, t.token)) return &t;
  }
  return nullptr;
}

const char* TokenScopeName(TokenScope scope) {
  return scope == TokenScope::kAdmin ? "admin" : "read";
}

absl::StatusOr<std::vector<AuthToken>> ParseAuthTokens(absl::string_view text) {
  std::vector<AuthToken> tokens;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line[0] == '#') continue;
    const std::vector<absl::string_view> fields =
        absl::StrSplit(line, absl::ByAnyChar(" \t"), absl::SkipEmpty());
    AuthToken token;
    if (fields.size() == 1) {
      token.token = std::string(fields[0]);  // a bare token: admin
    } else if (fields.size() == 2 &&
               (fields[0] == "admin" || fields[0] == "read")) {
      token.scope =
          fields[0] == "admin" ? TokenScope::kAdmin : TokenScope::kRead;
      token.token = std::string(fields[1]);
    } else {
      // Never the line itself: it holds a token.
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_number,
                       ": expected 'admin TOKEN', 'read TOKEN' or a "
                       "lone TOKEN (admin), found ",
                       fields.size(), " fields",
                       fields.size() == 2 ? " with an unknown scope" : ""));
    }
    for (const AuthToken& seen : tokens) {
      if (seen.token == token.token) {
        return absl::InvalidArgumentError(
            absl::StrCat("line ", line_number,
                         ": a token given before (every token once, "
                         "with one scope)"));
      }
    }
    tokens.push_back(std::move(token));
  }
  if (tokens.empty()) {
    return absl::InvalidArgumentError("no token (every line blank or '#')");
  }
  return tokens;
}

namespace {

constexpr char kUnauthenticatedMessage[] =
    "missing or invalid bearer token (send metadata "
    "'authorization: Bearer <token>')";

// One per guarded call (see RequireTokenInterceptorFactory). Server
// interceptors cannot end a call themselves, so a refused call runs, but
// every message it sends is replaced by an empty one and its status by
// UNAUTHENTICATED.
class RequireTokenInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit RequireTokenInterceptor(const std::vector<AuthToken>* tokens)
      : tokens_(tokens) {}

  void Intercept(
      grpc::experimental::InterceptorBatchMethods* methods) override {
    using grpc::experimental::InterceptionHookPoints;
    if (methods->QueryInterceptionHookPoint(
            InterceptionHookPoints::POST_RECV_INITIAL_METADATA)) {
      refused_ = PresentedToken(*methods->GetRecvInitialMetadata(), *tokens_) ==
                 nullptr;
    }
    if (refused_) {
      if (methods->QueryInterceptionHookPoint(
              InterceptionHookPoints::PRE_SEND_MESSAGE)) {
        if (grpc::ByteBuffer* out = methods->GetSerializedSendMessage()) {
          const grpc::Slice nothing;
          grpc::ByteBuffer empty(&nothing, 1);
          out->Swap(&empty);
        }
      }
      if (methods->QueryInterceptionHookPoint(
              InterceptionHookPoints::PRE_SEND_STATUS)) {
        methods->ModifySendStatus(grpc::Status(
            grpc::StatusCode::UNAUTHENTICATED, kUnauthenticatedMessage));
      }
    }
    methods->Proceed();
  }

 private:
  const std::vector<AuthToken>* const tokens_;
  bool refused_ = false;
};

class RequireTokenInterceptorFactoryImpl final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit RequireTokenInterceptorFactoryImpl(std::vector<AuthToken> tokens)
      : tokens_(std::move(tokens)) {}

  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    const absl::string_view method =
        info->method() == nullptr ? "" : info->method();
    // GestyleService checks (and counts) its own calls; health stays open.
    if (absl::StartsWith(method, "/gestyle.v1.GestyleService/") ||
        absl::StartsWith(method, "/grpc.health.v1.Health/")) {
      return nullptr;
    }
    return new RequireTokenInterceptor(&tokens_);
  }

 private:
  const std::vector<AuthToken> tokens_;
};

}  // namespace

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
RequireTokenInterceptorFactory(std::vector<AuthToken> tokens) {
  return std::make_unique<RequireTokenInterceptorFactoryImpl>(
      std::move(tokens));
}

std::string GestyleServiceImpl::TokenId(
    const grpc::CallbackServerContext* context) const {
  if (options_.auth_tokens.empty()) return "";
  const AuthToken* token =
      PresentedToken(context->client_metadata(), options_.auth_tokens);
  if (token == nullptr) return "none";
  // Names the token in audit lines without revealing it.
  return absl::StrCat("sha256:", ClipDigest(token->token).substr(0, 12));
}

TokenScope GestyleServiceImpl::ScopeOf(
    const grpc::CallbackServerContext* context) const {
  if (options_.auth_tokens.empty()) return TokenScope::kAdmin;
  const AuthToken* token =
      PresentedToken(context->client_metadata(), options_.auth_tokens);
  return token == nullptr ? TokenScope::kRead : token->scope;
}

grpc::Status GestyleServiceImpl::Authorize(
    const grpc::CallbackServerContext* context) {
  if (options_.auth_tokens.empty()) return grpc::Status::OK;
  if (PresentedToken(context->client_metadata(), options_.auth_tokens) !=
      nullptr) {
    return grpc::Status::OK;
  }
  return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                      kUnauthenticatedMessage);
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

}  // namespace gestyle::server
