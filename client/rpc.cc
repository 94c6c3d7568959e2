#include "rpc.h"

#include <chrono>
#include <filesystem>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "wire.h"

namespace gestyle::client {

std::string StatusCodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return "OK";
    case grpc::StatusCode::CANCELLED:
      return "CANCELLED";
    case grpc::StatusCode::UNKNOWN:
      return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS:
      return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED:
      return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE:
      return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED:
      return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL:
      return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS:
      return "DATA_LOSS";
    case grpc::StatusCode::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    default:
      return absl::StrCat("CODE_", static_cast<int>(code));
  }
}

absl::Status FromGrpc(absl::string_view rpc, const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  // gRPC and absl share the canonical code numbering.
  return absl::Status(
      static_cast<absl::StatusCode>(status.error_code()),
      absl::StrCat(rpc, ": ", StatusCodeName(status.error_code()), ": ",
                   status.error_message()));
}

void SetTimeout(grpc::ClientContext* context, double seconds) {
  context->set_deadline(
      std::chrono::system_clock::now() +
      std::chrono::duration_cast<std::chrono::system_clock::duration>(
          std::chrono::duration<double>(seconds)));
}

absl::StatusOr<v1::Method> ParseMethod(absl::string_view name) {
  const std::string n = absl::AsciiStrToLower(name);
  if (n == "soft" || n == "method_soft_swap") return v1::METHOD_SOFT_SWAP;
  if (n == "hard" || n == "method_hard_swap") return v1::METHOD_HARD_SWAP;
  if (n == "avatarnet" || n == "method_avatar_net")
    return v1::METHOD_AVATAR_NET;
  if (n == "adain" || n == "method_adain") return v1::METHOD_ADAIN;
  return absl::InvalidArgumentError(absl::StrCat(
      "--method: '", name, "' is not one of soft, hard, avatarnet, adain"));
}

std::string MethodName(v1::Method method) {
  switch (method) {
    case v1::METHOD_SOFT_SWAP:
      return "soft";
    case v1::METHOD_HARD_SWAP:
      return "hard";
    case v1::METHOD_AVATAR_NET:
      return "avatarnet";
    case v1::METHOD_ADAIN:
      return "adain";
    case v1::METHOD_UNSPECIFIED:
      return "default";
    default:
      return absl::StrCat("method ", static_cast<int>(method));
  }
}

absl::StatusOr<v1::StyleInfo> RegisterStyle(const Endpoints& endpoints,
                                            int endpoint,
                                            absl::string_view name,
                                            absl::string_view bvh_text,
                                            double timeout_seconds,
                                            absl::string_view style_id) {
  if (bvh_text.empty()) {
    return absl::InvalidArgumentError("style clip is empty");
  }
  grpc::ClientContext context;
  SetTimeout(&context, timeout_seconds);
  endpoints.Prepare(&context);
  if (!style_id.empty()) {
    context.AddMetadata(kStyleIdHeader, std::string(style_id));
  }
  v1::StyleInfo info;
  std::unique_ptr<grpc::ClientWriter<v1::RegisterStyleRequest>> writer =
      endpoints.stub(endpoint).RegisterStyle(&context, &info);
  v1::RegisterStyleRequest request;
  request.mutable_header()->set_name(std::string(name));
  request.mutable_header()->set_total_bytes(bvh_text.size());
  for (size_t offset = 0; offset < bvh_text.size();
       offset += kStyleChunkBytes) {
    request.set_bvh_chunk(
        std::string(bvh_text.substr(offset, kStyleChunkBytes)));
    // A failed write means the call is over; Finish says why.
    if (!writer->Write(request)) break;
    request.clear_header();
  }
  writer->WritesDone();
  if (absl::Status s = FromGrpc("RegisterStyle", writer->Finish()); !s.ok()) {
    return s;
  }
  return info;
}

absl::StatusOr<StyleClip> ReadStyleClip(const std::string& path,
                                        absl::string_view name) {
  absl::StatusOr<std::string> text = ReadFileText(path, kMaxStyleFileBytes);
  if (!text.ok()) return text.status();
  StyleClip clip;
  clip.name = name.empty() ? std::filesystem::path(path).stem().string()
                           : std::string(name);
  clip.bvh_text = *std::move(text);
  return clip;
}

absl::StatusOr<v1::ModelInfo> FetchModelInfo(const Endpoints& endpoints,
                                             double timeout_seconds) {
  return OnAnyAddress<v1::ModelInfo>(
      endpoints, [&](int e) -> absl::StatusOr<v1::ModelInfo> {
        grpc::ClientContext context;
        SetTimeout(&context, timeout_seconds);
        endpoints.Prepare(&context);
        v1::ModelInfo info;
        if (absl::Status s =
                FromGrpc("GetModelInfo",
                         endpoints.stub(e).GetModelInfo(
                             &context, v1::GetModelInfoRequest(), &info));
            !s.ok()) {
          return s;
        }
        return info;
      });
}

}  // namespace gestyle::client
