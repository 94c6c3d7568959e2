// Who may call the service: the bearer tokens of --auth-token-file, their
// scopes, and the check of the token a call presents.
#ifndef GESTYLE_SERVER_AUTH_H_
#define GESTYLE_SERVER_AUTH_H_

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "grpcpp/support/server_interceptor.h"
#include "grpcpp/support/string_ref.h"

namespace gestyle::server {

// What a bearer token may do (--auth-token-file, issue 29 item 7). An admin
// token may do everything; a read token everything a client of the styles
// needs (streams, StylizeClip, listing and describing styles, model info,
// and registering a style: content-addressed, so adding one changes no
// other), but not change what other clients rely on: DeleteStyle, and a
// RegisterStyle that would rename a registered style, are
// PERMISSION_DENIED.
enum class TokenScope { kRead, kAdmin };

struct AuthToken {
  std::string token;
  TokenScope scope = TokenScope::kAdmin;
};

// The tokens of an --auth-token-file: one a line, "admin TOKEN" or "read
// TOKEN", or a line of just the token, which is admin (the file of one
// token of earlier releases still means what it did). Blank lines and lines
// starting with '#' are skipped. InvalidArgument naming the line (never the
// token) for an unknown scope, more than two fields, a token given twice,
// or no token at all.
absl::StatusOr<std::vector<AuthToken>> ParseAuthTokens(absl::string_view text);

// "read" or "admin".
const char* TokenScopeName(TokenScope scope);

// Whether `metadata` carries "authorization: Bearer <token>" (the scheme
// case-insensitive, the token compared exactly and in constant time).
bool HasBearerToken(
    const std::multimap<grpc::string_ref, grpc::string_ref>& metadata,
    const std::string& token);
// The first of `tokens` that `metadata` carries, or null.
const AuthToken* PresentedToken(
    const std::multimap<grpc::string_ref, grpc::string_ref>& metadata,
    const std::vector<AuthToken>& tokens);

// For a server with a token: every call GestyleService does not check
// itself (server reflection, and any other service but health checks, which
// probes make without a token) must present it. A call without it ends
// UNAUTHENTICATED, and whatever the service answered is sent as empty
// messages, so nothing of the schema leaks.
std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
RequireTokenInterceptorFactory(std::vector<AuthToken> tokens);

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_AUTH_H_
