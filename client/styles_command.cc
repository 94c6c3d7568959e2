// `gestyle-client styles ...` and `gestyle-client model-info`.
#include <cstdio>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "commands.h"
#include "flags.h"
#include "google/protobuf/util/json_util.h"
#include "rpc.h"

namespace gestyle::client {
namespace {

constexpr char kStylesSynopsis[] =
    "gestyle-client styles (register FILE.bvh [--name N] | list | get ID | "
    "delete ID) --server ADDR [--json]";
constexpr char kModelInfoSynopsis[] =
    "gestyle-client model-info --server ADDR [--json]";

const FlagSpec kStylesSpecs[] = {
    {"server", "ADDR", "server address (default 127.0.0.1:50051)"},
    {"name", "N", "register: label of the style (default: the file's stem)"},
    {"json", "", "print the response as JSON (proto3 mapping)"},
    {"timeout", "SECONDS", "deadline of the call (default 60)"},
    {"help", "", "show this help"},
};
const FlagSpec kModelInfoSpecs[] = {
    {"server", "ADDR", "server address (default 127.0.0.1:50051)"},
    {"json", "", "print the response as JSON (proto3 mapping)"},
    {"timeout", "SECONDS", "deadline of the call (default 60)"},
    {"help", "", "show this help"},
};

void PrintJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = true;
  std::string out;
  // Only fails for messages with invalid Any or unknown enum encodings,
  // which the generated types here cannot hold.
  (void)google::protobuf::util::MessageToJsonString(message, &out, options);
  std::fputs(out.c_str(), stdout);
  if (out.empty() || out.back() != '\n') std::fputc('\n', stdout);
}

void PrintStyle(const v1::StyleInfo& s) {
  std::printf(
      "style_id  %s\nname      %s\nframes    %u at %g fps (%.2f s)\n"
      "tokens    %u\nbank      %llu bytes\nmodel     %s\n",
      s.style_id().c_str(), s.name().c_str(), s.frames(), s.fps(),
      s.duration_seconds(), s.tokens(),
      static_cast<unsigned long long>(s.bank_bytes()), s.model_id().c_str());
}

struct Common {
  std::unique_ptr<v1::GestyleService::Stub> stub;
  bool json = false;
  double timeout = 60;
};

absl::StatusOr<Common> Connect(const Flags& flags) {
  absl::StatusOr<double> timeout = flags.GetDouble("timeout", 60, 0.1, 1e6);
  if (!timeout.ok()) return timeout.status();
  Common c;
  c.stub = v1::GestyleService::NewStub(
      MakeChannel(flags.GetOr("server", kDefaultServer)));
  c.json = flags.Has("json");
  c.timeout = *timeout;
  return c;
}

int Register(Common& c, const std::string& path, const std::string& name) {
  absl::StatusOr<v1::StyleInfo> info =
      RegisterStyleFile(*c.stub, path, name, c.timeout);
  if (!info.ok()) return Failure(info.status());
  if (c.json) {
    PrintJson(*info);
  } else {
    std::printf("%s style %s\n",
                info->newly_created() ? "registered" : "already registered:",
                info->style_id().c_str());
    PrintStyle(*info);
  }
  return 0;
}

int List(Common& c) {
  grpc::ClientContext context;
  SetTimeout(&context, c.timeout);
  v1::ListStylesResponse response;
  if (absl::Status s = FromGrpc(
          "ListStyles",
          c.stub->ListStyles(&context, v1::ListStylesRequest(), &response));
      !s.ok()) {
    return Failure(s);
  }
  if (c.json) {
    PrintJson(response);
    return 0;
  }
  size_t id_width = 8;
  for (const v1::StyleInfo& s : response.styles()) {
    id_width = std::max(id_width, s.style_id().size());
  }
  std::printf("%-*s  %-28s %7s %6s %8s %6s %10s\n", static_cast<int>(id_width),
              "STYLE_ID", "NAME", "FRAMES", "FPS", "SECONDS", "TOKENS",
              "BANK_BYTES");
  for (const v1::StyleInfo& s : response.styles()) {
    std::printf("%-*s  %-28s %7u %6g %8.2f %6u %10llu\n",
                static_cast<int>(id_width), s.style_id().c_str(),
                s.name().c_str(), s.frames(), s.fps(), s.duration_seconds(),
                s.tokens(), static_cast<unsigned long long>(s.bank_bytes()));
  }
  std::printf("%d style%s\n", response.styles_size(),
              response.styles_size() == 1 ? "" : "s");
  return 0;
}

int Get(Common& c, const std::string& id) {
  grpc::ClientContext context;
  SetTimeout(&context, c.timeout);
  v1::GetStyleRequest request;
  request.set_style_id(id);
  v1::StyleInfo info;
  if (absl::Status s =
          FromGrpc("GetStyle", c.stub->GetStyle(&context, request, &info));
      !s.ok()) {
    return Failure(s);
  }
  if (c.json) {
    PrintJson(info);
  } else {
    PrintStyle(info);
  }
  return 0;
}

int Delete(Common& c, const std::string& id) {
  grpc::ClientContext context;
  SetTimeout(&context, c.timeout);
  v1::DeleteStyleRequest request;
  request.set_style_id(id);
  v1::DeleteStyleResponse response;
  if (absl::Status s = FromGrpc(
          "DeleteStyle", c.stub->DeleteStyle(&context, request, &response));
      !s.ok()) {
    return Failure(s);
  }
  if (c.json) {
    PrintJson(response);
  } else {
    std::printf("deleted style %s\n", id.c_str());
  }
  return 0;
}

}  // namespace

int RunStyles(absl::Span<char* const> args) {
  absl::StatusOr<Flags> flags = Flags::Parse(args, kStylesSpecs);
  if (!flags.ok()) {
    return UsageError(flags.status().message(), kStylesSynopsis, kStylesSpecs);
  }
  if (flags->Has("help")) return PrintUsage(kStylesSynopsis, kStylesSpecs);
  const std::vector<std::string>& words = flags->positional();
  if (words.empty()) {
    return UsageError("give an action: register, list, get or delete",
                      kStylesSynopsis, kStylesSpecs);
  }
  const std::string& action = words[0];
  const size_t operands = action == "list" ? 1 : 2;
  if (action != "register" && action != "list" && action != "get" &&
      action != "delete") {
    return UsageError(absl::StrCat("unknown action '", action, "'"),
                      kStylesSynopsis, kStylesSpecs);
  }
  if (words.size() != operands) {
    return UsageError(absl::StrCat("styles ", action, " takes ",
                                   operands == 1          ? "no operand"
                                   : action == "register" ? "one FILE.bvh"
                                                          : "one style ID"),
                      kStylesSynopsis, kStylesSpecs);
  }
  if (flags->Has("name") && action != "register") {
    return UsageError("--name only applies to register", kStylesSynopsis,
                      kStylesSpecs);
  }
  absl::StatusOr<Common> c = Connect(*flags);
  if (!c.ok()) {
    return UsageError(c.status().message(), kStylesSynopsis, kStylesSpecs);
  }
  if (action == "register")
    return Register(*c, words[1], flags->GetOr("name", ""));
  if (action == "list") return List(*c);
  if (action == "get") return Get(*c, words[1]);
  return Delete(*c, words[1]);
}

int RunModelInfo(absl::Span<char* const> args) {
  absl::StatusOr<Flags> flags = Flags::Parse(args, kModelInfoSpecs);
  if (!flags.ok()) {
    return UsageError(flags.status().message(), kModelInfoSynopsis,
                      kModelInfoSpecs);
  }
  if (flags->Has("help"))
    return PrintUsage(kModelInfoSynopsis, kModelInfoSpecs);
  if (!flags->positional().empty()) {
    return UsageError(
        absl::StrCat("unexpected argument '", flags->positional()[0], "'"),
        kModelInfoSynopsis, kModelInfoSpecs);
  }
  absl::StatusOr<Common> c = Connect(*flags);
  if (!c.ok()) {
    return UsageError(c.status().message(), kModelInfoSynopsis,
                      kModelInfoSpecs);
  }
  grpc::ClientContext context;
  SetTimeout(&context, c->timeout);
  v1::ModelInfo info;
  if (absl::Status s = FromGrpc(
          "GetModelInfo",
          c->stub->GetModelInfo(&context, v1::GetModelInfoRequest(), &info));
      !s.ok()) {
    return Failure(s);
  }
  if (c->json) {
    PrintJson(info);
    return 0;
  }
  std::printf("model       %s (version %s)\n", info.model_id().c_str(),
              info.version().c_str());
  std::printf("skeleton    %s, %d joints: %s\n", info.skeleton().c_str(),
              info.joint_names_size(),
              absl::StrJoin(info.joint_names(), " ").c_str());
  std::printf("upper body  %d joints, lower body %d joints\n",
              info.upper_joints_size(), info.lower_joints_size());
  std::printf("model rate  %g fps, omega %u, lookahead 0..%u tokens\n",
              info.model_fps(), info.omega(), info.max_lookahead_tokens());
  std::printf("parameters  %llu\n",
              static_cast<unsigned long long>(info.parameters()));
  if (!info.provenance().empty()) {
    std::printf("provenance  %s\n", info.provenance().c_str());
  }
  if (info.holdout_styles_size() > 0) {
    std::printf("held out    %s\n",
                absl::StrJoin(info.holdout_styles(), ", ").c_str());
  }
  std::printf("latency by lookahead (model frames, ms):\n");
  for (int f = 0; f < info.latency_frames_by_lookahead_size(); ++f) {
    const uint32_t frames = info.latency_frames_by_lookahead(f);
    std::printf("  f=%-2d %4u frames %8.1f ms\n", f, frames,
                info.model_fps() > 0 ? frames * 1e3 / info.model_fps() : 0.0);
  }
  return 0;
}

}  // namespace gestyle::client
