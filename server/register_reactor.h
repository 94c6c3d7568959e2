// RegisterStyle's reactor: a client-streamed style accumulated within the
// service's upload bounds, then built on the registration pool.
#ifndef GESTYLE_SERVER_REGISTER_REACTOR_H_
#define GESTYLE_SERVER_REGISTER_REACTOR_H_

#include <string>
#include <vector>

#include "absl/time/time.h"
#include "gestyle/v1/gestyle.grpc.pb.h"
#include "service.h"
#include "style_registry.h"

namespace gestyle::server {

// A new reactor for one RegisterStyle call (deleted by itself in OnDone);
// `authorized` is the call's token check (Authorize): a refusal finishes it.
grpc::ServerReadReactor<v1::RegisterStyleRequest>* NewRegisterStyleReactor(
    GestyleServiceImpl* service, grpc::CallbackServerContext* context,
    v1::StyleInfo* response, const grpc::Status& authorized);

// For the service's reaper, under its lock: when the upload has not
// half-closed within ServiceOptions::upload_timeout or has sent nothing for
// idle_timeout, marks it stopped and adds its call to `expired`, to be
// cancelled with DEADLINE_EXCEEDED (ExpiredCall). Its clips are then freed
// unused: an expired upload is never registered.
void ExpireUploadIfOverdue(RegisterStyleReactor* reactor, absl::Time now,
                           std::vector<ExpiredCall>* expired);

// A style's description as the wire states it (StyleInfo).
void FillStyleInfo(const StyleRecord& r, const std::string& model_id,
                   v1::StyleInfo* out);

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_REGISTER_REACTOR_H_
