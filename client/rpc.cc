#include "rpc.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "gestyle/stylize/style.h"
#include "gestyle/wire/fields.h"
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
  // The proto's own names too ("METHOD_SOFT_SWAP"), in any case.
  v1::Method method;
  if (v1::Method_Parse(absl::AsciiStrToUpper(name), &method) &&
      method != v1::METHOD_UNSPECIFIED) {
    return method;
  }
  // The words are core's (stylize::ParseMethod), the mapping the wire's.
  absl::StatusOr<stylize::Method> parsed =
      stylize::ParseMethod(absl::AsciiStrToLower(name));
  if (!parsed.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--method: '", name, "' is not one of soft, hard, avatarnet, adain"));
  }
  return wire::MethodToWire(*parsed);
}

std::string MethodName(v1::Method method) {
  if (method == v1::METHOD_UNSPECIFIED) return "default";
  absl::StatusOr<stylize::Method> m = wire::MethodFromWire(method, "method");
  if (!m.ok()) return absl::StrCat("method ", static_cast<int>(method));
  return std::string(stylize::MethodName(*m));
}

absl::StatusOr<v1::StyleInfo> RegisterStyle(const Endpoints& endpoints,
                                            int endpoint,
                                            absl::string_view name,
                                            absl::string_view bvh_text,
                                            double timeout_seconds,
                                            absl::string_view style_id) {
  StyleLibrary library;
  library.name = std::string(name);
  library.clips.emplace_back(bvh_text);
  return RegisterStyle(endpoints, endpoint, library, timeout_seconds, style_id);
}

void ForEachRegisterStyleRequest(
    const StyleLibrary& library,
    absl::FunctionRef<bool(const v1::RegisterStyleRequest&)> send) {
  v1::RegisterStyleRequest request;
  v1::RegisterStyleRequest::Header* header = request.mutable_header();
  header->set_name(library.name);
  header->set_name_is_default(library.name_is_default);
  header->set_total_bytes(library.total_bytes());
  for (const std::string& id : library.compose_style_ids) {
    header->add_compose_style_ids(id);
  }
  bool sent = false;
  for (size_t c = 0; c < library.clips.size(); ++c) {
    const absl::string_view text = library.clips[c];
    for (size_t offset = 0; offset < text.size(); offset += kStyleChunkBytes) {
      request.set_bvh_chunk(std::string(text.substr(offset, kStyleChunkBytes)));
      request.set_clip_start(c > 0 && offset == 0);
      sent = true;
      if (!send(request)) return;
      request.clear_header();
    }
  }
  // Composed styles only: the header alone.
  if (!sent) send(request);
}

absl::StatusOr<v1::StyleInfo> RegisterStyle(const Endpoints& endpoints,
                                            int endpoint,
                                            const StyleLibrary& library,
                                            double timeout_seconds,
                                            absl::string_view style_id) {
  if (library.empty()) {
    return absl::InvalidArgumentError(
        "a style needs a clip or a style to compose");
  }
  for (size_t c = 0; c < library.clips.size(); ++c) {
    if (library.clips[c].empty()) {
      return absl::InvalidArgumentError(absl::StrCat(
          c < library.clip_paths.size() ? library.clip_paths[c]
                                        : absl::StrCat("style clip ", c),
          ": the style clip is empty"));
    }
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
  // A failed write means the call is over; Finish says why.
  ForEachRegisterStyleRequest(library,
                              [&](const v1::RegisterStyleRequest& request) {
                                return writer->Write(request);
                              });
  writer->WritesDone();
  if (absl::Status s = FromGrpc("RegisterStyle", writer->Finish()); !s.ok()) {
    return s;
  }
  return info;
}

void PrintRegisteredStyle(const v1::StyleInfo& info) {
  const uint32_t clips = std::max<uint32_t>(1, info.clips());
  const std::string how =
      info.renamed() ? absl::StrCat("renamed from '", info.previous_name(), "'")
      : info.newly_created() ? "registered"
                             : "already registered";
  std::printf("style %s (%s, %s): %u clip%s, %u tokens\n",
              info.style_id().c_str(), info.name().c_str(), how.c_str(), clips,
              clips == 1 ? "" : "s", info.tokens());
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
                                             double timeout_seconds,
                                             const std::string& model) {
  v1::GetModelInfoRequest request;
  request.set_model(model);
  return OnAnyAddress<v1::ModelInfo>(
      endpoints, [&](int e) -> absl::StatusOr<v1::ModelInfo> {
        grpc::ClientContext context;
        SetTimeout(&context, timeout_seconds);
        endpoints.Prepare(&context);
        v1::ModelInfo info;
        if (absl::Status s = FromGrpc(
                "GetModelInfo",
                endpoints.stub(e).GetModelInfo(&context, request, &info));
            !s.ok()) {
          return s;
        }
        return info;
      });
}

}  // namespace gestyle::client
