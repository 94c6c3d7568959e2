// `gestyle-client styles ...` and `gestyle-client model-info`.
#include <algorithm>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "commands.h"
#include "endpoints.h"
#include "google/protobuf/util/json_util.h"
#include "rpc.h"
#include "style_library.h"
#include "usage.h"

namespace gestyle::client {
namespace {

constexpr char kStylesSynopsis[] =
    "gestyle-client styles (register [FILE.bvh ...] [--style FILE|ID ...] "
    "[--style-dir DIR ...] [--compose ID ...] [--name N] | list | get ID|NAME "
    "| "
    "delete ID|NAME) --server ADDR [--json]";
constexpr char kModelInfoSynopsis[] =
    "gestyle-client model-info --server ADDR [--model NAME] [--json]";

// The flags every unary command here takes: --json and --timeout.
options::Option JsonFlag() {
  return {.name = "json",
          .help = "print the response as JSON (proto3 mapping)"};
}
options::Option TimeoutFlag() {
  return {.name = "timeout",
          .value_name = "SECONDS",
          .help = "deadline of the call",
          .default_value = "60"};
}

const std::vector<options::Option>& StylesSpecs() {
  static const std::vector<options::Option>* const specs = [] {
    // register: every clip given makes one style library.
    std::vector<options::Option> own;
    for (options::Option& f : StyleFlagSpecs()) {
      if (f.name != "strength") own.push_back(std::move(f));
    }
    own.push_back(JsonFlag());
    own.push_back(TimeoutFlag());
    return new std::vector<options::Option>(
        WithConnectionFlags(std::move(own)));
  }();
  return *specs;
}
const std::vector<options::Option>& ModelInfoSpecs() {
  static const std::vector<options::Option>* const specs =
      new std::vector<options::Option>(WithConnectionFlags({
          JsonFlag(),
          {.name = "model",
           .value_name = "NAME",
           .help = "the served model to describe (default, realtime, or an "
                   "id)",
           .default_value = "default"},
          TimeoutFlag(),
      }));
  return *specs;
}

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
      "style_id  %s\nname      %s\nclips     %u\n"
      "frames    %u at %g fps (%.2f s)\ntokens    %u\nbank      %llu "
      "bytes\nmodel     %s\n",
      s.style_id().c_str(), s.name().c_str(), std::max<uint32_t>(1, s.clips()),
      s.frames(), s.fps(), s.duration_seconds(), s.tokens(),
      static_cast<unsigned long long>(s.bank_bytes()), s.model_id().c_str());
}

struct Common {
  std::unique_ptr<Endpoints> endpoints;
  bool json = false;
  double timeout = 60;
};

absl::StatusOr<Common> Connect(const options::Values& flags) {
  absl::StatusOr<double> timeout = flags.GetDouble("timeout", 60, 0.1, 1e6);
  if (!timeout.ok()) return timeout.status();
  absl::StatusOr<ConnectOptions> options = ConnectOptionsFromFlags(flags);
  if (!options.ok()) return options.status();
  absl::StatusOr<std::unique_ptr<Endpoints>> endpoints =
      Endpoints::Create(*options);
  if (!endpoints.ok()) return endpoints.status();
  Common c;
  c.endpoints = *std::move(endpoints);
  c.json = flags.Has("json");
  c.timeout = *timeout;
  return c;
}

// Registers on every address given (replicas that do not share a bank
// directory each need the clip; a round_robin target reaches one of its
// backends, and streams register again where the style is missing).
int Register(Common& c, const StyleLibrary& library) {
  std::optional<v1::StyleInfo> first;
  for (int e = 0; e < c.endpoints->addresses(); ++e) {
    absl::StatusOr<v1::StyleInfo> info =
        RegisterStyle(*c.endpoints, e, library, c.timeout);
    if (!info.ok()) {
      return Failure(absl::Status(info.status().code(),
                                  absl::StrCat(c.endpoints->address(e), ": ",
                                               info.status().message())));
    }
    if (!first) first = *std::move(info);
  }
  if (c.json) {
    PrintJson(*first);
  } else {
    if (first->renamed()) {
      std::printf("renamed style %s from '%s' to '%s'\n",
                  first->style_id().c_str(), first->previous_name().c_str(),
                  first->name().c_str());
    } else {
      std::printf("%s style %s\n",
                  first->newly_created() ? "registered" : "already registered:",
                  first->style_id().c_str());
    }
    PrintStyle(*first);
    if (c.endpoints->addresses() > 1) {
      std::printf("on %d replicas\n", c.endpoints->addresses());
    }
  }
  return 0;
}

// A guard against a server whose next_page_token never ends.
constexpr int kMaxListPages = 100000;

int List(Common& c) {
  absl::StatusOr<v1::ListStylesResponse> listed =
      OnAnyAddress<v1::ListStylesResponse>(
          *c.endpoints, [&](int e) -> absl::StatusOr<v1::ListStylesResponse> {
            // Every page from the same replica; the pages make one list.
            v1::ListStylesResponse all;
            v1::ListStylesRequest request;
            for (int pages = 0;; ++pages) {
              grpc::ClientContext context;
              SetTimeout(&context, c.timeout);
              c.endpoints->Prepare(&context);
              v1::ListStylesResponse page;
              if (absl::Status s =
                      FromGrpc("ListStyles", c.endpoints->stub(e).ListStyles(
                                                 &context, request, &page));
                  !s.ok()) {
                return s;
              }
              for (v1::StyleInfo& info : *page.mutable_styles()) {
                *all.add_styles() = std::move(info);
              }
              if (page.next_page_token().empty()) break;
              if (page.next_page_token() == request.page_token() ||
                  pages >= kMaxListPages) {
                return absl::InternalError(absl::StrCat(
                    "ListStyles: the server's pages do not end (page ",
                    pages + 1, ")"));
              }
              request.set_page_token(page.next_page_token());
            }
            return all;
          });
  if (!listed.ok()) return Failure(listed.status());
  const v1::ListStylesResponse& response = *listed;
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
  v1::GetStyleRequest request;
  request.set_style_id(id);
  absl::StatusOr<v1::StyleInfo> got = OnAnyAddress<v1::StyleInfo>(
      *c.endpoints, [&](int e) -> absl::StatusOr<v1::StyleInfo> {
        grpc::ClientContext context;
        SetTimeout(&context, c.timeout);
        c.endpoints->Prepare(&context);
        v1::StyleInfo info;
        if (absl::Status s = FromGrpc(
                "GetStyle",
                c.endpoints->stub(e).GetStyle(&context, request, &info));
            !s.ok()) {
          return s;
        }
        return info;
      });
  if (!got.ok()) return Failure(got.status());
  const v1::StyleInfo& info = *got;
  if (c.json) {
    PrintJson(info);
  } else {
    PrintStyle(info);
  }
  return 0;
}

// Deletes on every address given; NOT_FOUND only when no replica had it.
int Delete(Common& c, const std::string& id) {
  v1::DeleteStyleRequest request;
  request.set_style_id(id);
  v1::DeleteStyleResponse response;
  absl::Status missing;
  int deleted = 0;
  for (int e = 0; e < c.endpoints->addresses(); ++e) {
    grpc::ClientContext context;
    SetTimeout(&context, c.timeout);
    c.endpoints->Prepare(&context);
    absl::Status s = FromGrpc("DeleteStyle", c.endpoints->stub(e).DeleteStyle(
                                                 &context, request, &response));
    if (absl::IsNotFound(s)) {
      missing = s;
    } else if (!s.ok()) {
      return Failure(s);
    } else {
      ++deleted;
    }
  }
  if (deleted == 0) return Failure(missing);
  response.set_deleted(true);
  if (c.json) {
    PrintJson(response);
  } else {
    std::printf("deleted style %s\n", id.c_str());
  }
  return 0;
}

}  // namespace

int RunStyles(absl::Span<char* const> args) {
  const std::vector<options::Option>& styles_specs = StylesSpecs();
  std::optional<options::Values> flags(std::in_place);
  if (std::optional<int> done =
          ParseOptionsOnly(args, styles_specs, kStylesSynopsis, &*flags,
                           "ACTION [OPERAND ...]")) {
    return *done;
  }
  const std::vector<std::string>& words = flags->positional();
  if (words.empty()) {
    return UsageError("give an action: register, list, get or delete",
                      kStylesSynopsis, styles_specs);
  }
  const std::string& action = words[0];
  const size_t operands = action == "list" ? 1 : 2;
  if (action != "register" && action != "list" && action != "get" &&
      action != "delete") {
    return UsageError(absl::StrCat("unknown action '", action, "'"),
                      kStylesSynopsis, styles_specs);
  }
  if (action != "register" && words.size() != operands) {
    return UsageError(absl::StrCat("styles ", action, " takes ",
                                   operands == 1          ? "no operand"
                                   : action == "register" ? "one FILE.bvh"
                                                          : "one style ID"),
                      kStylesSynopsis, styles_specs);
  }
  for (const char* only :
       {"name", "style", "style-bvh", "style-dir", "compose"}) {
    if (flags->Has(only) && action != "register") {
      return UsageError(absl::StrCat("--", only, " only applies to register"),
                        kStylesSynopsis, styles_specs);
    }
  }
  std::optional<StyleLibrary> library;
  if (action == "register") {
    const std::vector<std::string> files(words.begin() + 1, words.end());
    absl::StatusOr<StyleSelection> selection =
        StyleSelectionFromFlags(*flags, files, /*required=*/false);
    if (!selection.ok()) return Failure(selection.status());
    if (!selection->style_id.empty()) {
      // One registered style alone: a library of it is the style itself.
      selection->library.compose_style_ids.push_back(selection->style_id);
      selection->library.name = flags->GetOr("name", "composed");
    }
    if (selection->library.empty()) {
      return UsageError(
          "styles register takes FILE.bvh operands, --style, --style-dir or "
          "--compose",
          kStylesSynopsis, styles_specs);
    }
    library = std::move(selection->library);
  }
  absl::StatusOr<Common> c = Connect(*flags);
  if (!c.ok()) {
    return UsageError(c.status().message(), kStylesSynopsis, styles_specs);
  }
  if (action == "register") return Register(*c, *library);
  if (action == "list") return List(*c);
  if (action == "get") return Get(*c, words[1]);
  return Delete(*c, words[1]);
}

int RunModelInfo(absl::Span<char* const> args) {
  const std::vector<options::Option>& model_info_specs = ModelInfoSpecs();
  std::optional<options::Values> flags(std::in_place);
  if (std::optional<int> done = ParseOptionsOnly(args, model_info_specs,
                                                 kModelInfoSynopsis, &*flags)) {
    return *done;
  }
  absl::StatusOr<Common> c = Connect(*flags);
  if (!c.ok()) {
    return UsageError(c.status().message(), kModelInfoSynopsis,
                      model_info_specs);
  }
  absl::StatusOr<v1::ModelInfo> fetched =
      FetchModelInfo(*c->endpoints, c->timeout, flags->GetOr("model", ""));
  if (!fetched.ok()) return Failure(fetched.status());
  const v1::ModelInfo& info = *fetched;
  if (c->json) {
    PrintJson(info);
    return 0;
  }
  std::printf("model       %s (version %s), \"%s\" of %s\n",
              info.model_id().c_str(), info.version().c_str(),
              info.name().c_str(), absl::StrJoin(info.models(), ", ").c_str());
  std::printf("geometry    %s\n", info.geometry().c_str());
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
  if (info.rig_profiles_size() > 0) {
    std::printf("rigs        %s (--rig NAME, or a profile FILE.json)\n",
                absl::StrJoin(info.rig_profiles(), ", ").c_str());
  }
  std::printf(
      "latency by lookahead (model frames, ms; at 30 fps input frames, "
      "ms):\n");
  for (int f = 0; f < info.latency_frames_by_lookahead_size(); ++f) {
    const uint32_t frames = info.latency_frames_by_lookahead(f);
    std::printf("  f=%-2d %4u frames %8.1f ms", f, frames,
                info.model_fps() > 0 ? frames * 1e3 / info.model_fps() : 0.0);
    if (f < info.latency_frames_at_30fps_by_lookahead_size()) {
      const uint32_t at30 = info.latency_frames_at_30fps_by_lookahead(f);
      std::printf("  %4u frames %8.1f ms", at30, at30 * 1e3 / 30.0);
    }
    std::printf("\n");
  }
  return 0;
}

}  // namespace gestyle::client
