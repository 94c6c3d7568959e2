// `gestyle-client stylize`: streams a BVH clip through a Stylize stream and
// writes the stylized clip, reporting the per-frame latency it measured.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "commands.h"
#include "flags.h"
#include "gestyle/motion/bvh.h"
#include "rpc.h"
#include "wire.h"

namespace gestyle::client {
namespace {

using Clock = std::chrono::steady_clock;

constexpr char kSynopsis[] =
    "gestyle-client stylize --server ADDR --in CONTENT.bvh "
    "(--style ID | --style-bvh STYLE.bvh) -o OUT.bvh [--lookahead F] "
    "[--method soft|hard|avatarnet|adain] [--realtime] [--chunk K]";

const FlagSpec kSpecs[] = {
    {"server", "ADDR", "server address (default 127.0.0.1:50051)"},
    {"in", "FILE", "content clip (BVH)"},
    {"style", "ID", "a registered style id"},
    {"style-bvh", "FILE", "a style clip, registered first (idempotent)"},
    {"out", "FILE", "where to write the stylized clip (also -o)"},
    {"lookahead", "F",
     "lookahead tokens 0..20 (default 0: lowest latency; "
     "20 gives the offline result)"},
    {"method", "NAME", "soft (default), hard, avatarnet or adain"},
    {"realtime", "", "send frames at the clip's rate instead of at once"},
    {"chunk", "K", "frames per message, 1..4096 (default 1)"},
    {"timeout", "SECONDS",
     "give up this long after the clip's duration (default 60)"},
    {"help", "", "show this help"},
};

double Millis(Clock::duration d) {
  return std::chrono::duration<double, std::milli>(d).count();
}

// The value below which a share q of `sorted` lies (nearest rank).
double Quantile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return 0;
  const size_t rank = static_cast<size_t>(
      std::max(1.0, std::ceil(q * static_cast<double>(sorted.size()))));
  return sorted[std::min(rank, sorted.size()) - 1];
}

struct StreamPlan {
  std::string server;
  std::string style_id;
  v1::Method method = v1::METHOD_SOFT_SWAP;
  uint32_t lookahead = 0;
  bool realtime = false;
  int chunk = 1;
  double timeout_seconds = 60;
};

struct StreamResult {
  motion::Motion output;
  v1::StreamReady ready;
  std::vector<double> latency_ms;  // per output frame, in order
};

absl::StatusOr<StreamResult> Stream(v1::GestyleService::Stub& stub,
                                    const StreamPlan& plan,
                                    const motion::Motion& content,
                                    const std::string& skeleton_header) {
  absl::StatusOr<WireClip> wire = ToWire(content);
  if (!wire.ok()) return wire.status();
  const int num_frames = content.num_frames;

  grpc::ClientContext context;
  SetTimeout(&context, plan.timeout_seconds + content.duration_seconds());
  std::unique_ptr<
      grpc::ClientReaderWriter<v1::StylizeRequest, v1::StylizeResponse>>
      stream = stub.Stylize(&context);

  // Written by the sender thread only, read after it is joined.
  std::vector<Clock::time_point> sent(num_frames);
  Clock::time_point half_closed;
  std::thread sender([&] {
    v1::StylizeRequest request;
    v1::StreamConfig* config = request.mutable_config();
    config->set_style_id(plan.style_id);
    config->set_input_fps(content.fps);
    config->set_method(plan.method);
    config->set_lookahead_tokens(plan.lookahead);
    config->set_skeleton_bvh(skeleton_header);
    bool open = stream->Write(request);
    const Clock::time_point start = Clock::now();
    for (int first = 0; open && first < num_frames; first += plan.chunk) {
      const int count = std::min(plan.chunk, num_frames - first);
      if (plan.realtime) {
        // A live source has frame k at start + k / fps; a block leaves once
        // its last frame exists.
        std::this_thread::sleep_until(
            start + std::chrono::duration_cast<Clock::duration>(
                        std::chrono::duration<double>((first + count - 1) /
                                                      content.fps)));
      }
      request.Clear();
      v1::PoseBlock* block = request.mutable_poses();
      block->set_first_frame(first);
      AppendFrames(*wire, first, count, block);
      const Clock::time_point now = Clock::now();
      std::fill(sent.begin() + first, sent.begin() + first + count, now);
      // A failed write means the call is over; Finish says why.
      open = stream->Write(request);
    }
    half_closed = Clock::now();
    if (open) stream->WritesDone();
  });

  StreamResult result;
  absl::Status protocol;
  std::vector<Clock::time_point> received;
  received.reserve(num_frames);
  std::optional<OutputCollector> collector;
  std::vector<int> wire_to_joint;
  v1::StylizeResponse response;
  while (protocol.ok() && stream->Read(&response)) {
    const Clock::time_point now = Clock::now();
    if (response.has_ready()) {
      if (collector) {
        protocol =
            absl::InternalError("the server sent a second ready message");
        break;
      }
      result.ready = response.ready();
      absl::StatusOr<std::vector<int>> map =
          MapJoints(result.ready.joint_names(), content.skeleton);
      if (!map.ok()) {
        protocol = map.status();
        break;
      }
      wire_to_joint = *std::move(map);
      collector.emplace(content.num_joints(), num_frames);
    } else if (response.has_frames()) {
      if (!collector) {
        protocol = absl::InternalError("the server sent frames before ready");
        break;
      }
      protocol = collector->Add(response.frames());
      received.insert(received.end(), response.frames().frame_count(), now);
    }
  }
  if (!protocol.ok()) context.TryCancel();
  sender.join();
  const grpc::Status status = stream->Finish();
  if (!protocol.ok()) {
    return absl::Status(protocol.code(),
                        absl::StrCat("Stylize: ", protocol.message()));
  }
  if (absl::Status s = FromGrpc("Stylize", status); !s.ok()) return s;
  if (!collector) {
    return absl::InternalError("Stylize: the stream ended without ready");
  }
  absl::StatusOr<motion::Motion> output =
      collector->Assemble(content, wire_to_joint);
  if (!output.ok()) {
    return absl::Status(output.status().code(),
                        absl::StrCat("Stylize: ", output.status().message()));
  }
  result.output = *std::move(output);

  // Output n is due once input n + latency has arrived, or at half-close for
  // the tail.
  const int64_t latency = result.ready.latency_frames();
  result.latency_ms.reserve(received.size());
  for (size_t n = 0; n < received.size(); ++n) {
    const int64_t trigger = static_cast<int64_t>(n) + latency;
    const Clock::time_point from =
        trigger < num_frames ? sent[trigger] : half_closed;
    result.latency_ms.push_back(Millis(received[n] - from));
  }
  return result;
}

}  // namespace

int RunStylize(absl::Span<char* const> args) {
  absl::StatusOr<Flags> flags = Flags::Parse(args, kSpecs);
  if (!flags.ok()) {
    return UsageError(flags.status().message(), kSynopsis, kSpecs);
  }
  if (flags->Has("help")) return PrintUsage(kSynopsis, kSpecs);
  if (!flags->positional().empty()) {
    return UsageError(
        absl::StrCat("unexpected argument '", flags->positional()[0], "'"),
        kSynopsis, kSpecs);
  }
  const std::optional<std::string> in = flags->Get("in");
  const std::optional<std::string> out = flags->Get("out");
  if (!in || !out) {
    return UsageError(in ? "--out is required" : "--in is required", kSynopsis,
                      kSpecs);
  }
  if (flags->Has("style") == flags->Has("style-bvh")) {
    return UsageError("give exactly one of --style and --style-bvh", kSynopsis,
                      kSpecs);
  }
  StreamPlan plan;
  plan.server = flags->GetOr("server", kDefaultServer);
  plan.realtime = flags->Has("realtime");
  absl::StatusOr<int64_t> lookahead = flags->GetInt("lookahead", 0, 0, 1000);
  absl::StatusOr<int64_t> chunk = flags->GetInt("chunk", 1, 1, 4096);
  absl::StatusOr<double> timeout = flags->GetDouble("timeout", 60, 0.1, 1e6);
  absl::StatusOr<v1::Method> method =
      ParseMethod(flags->GetOr("method", "soft"));
  for (const absl::Status& s : {lookahead.status(), chunk.status(),
                                timeout.status(), method.status()}) {
    if (!s.ok()) return UsageError(s.message(), kSynopsis, kSpecs);
  }
  plan.lookahead = static_cast<uint32_t>(*lookahead);
  plan.chunk = static_cast<int>(*chunk);
  plan.timeout_seconds = *timeout;
  plan.method = *method;

  absl::StatusOr<std::string> text =
      ReadFileText(*in, motion::BvhLimits().max_file_bytes);
  if (!text.ok()) return Failure(text.status());
  absl::StatusOr<motion::Motion> content = motion::ParseBvh(*text, *in);
  if (!content.ok()) return Failure(content.status());
  absl::StatusOr<std::string> header = SkeletonHeader(*text, *in);
  if (!header.ok()) return Failure(header.status());
  text->clear();
  text->shrink_to_fit();

  std::shared_ptr<grpc::Channel> channel = MakeChannel(plan.server);
  std::unique_ptr<v1::GestyleService::Stub> stub =
      v1::GestyleService::NewStub(channel);
  if (const std::optional<std::string> style_bvh = flags->Get("style-bvh")) {
    absl::StatusOr<v1::StyleInfo> info =
        RegisterStyleFile(*stub, *style_bvh, "", plan.timeout_seconds);
    if (!info.ok()) return Failure(info.status());
    plan.style_id = info->style_id();
    std::printf("style %s (%s, %s)\n", info->style_id().c_str(),
                info->name().c_str(),
                info->newly_created() ? "registered" : "already registered");
  } else {
    plan.style_id = *flags->Get("style");
  }

  absl::StatusOr<StreamResult> result = Stream(*stub, plan, *content, *header);
  if (!result.ok()) return Failure(result.status());
  if (absl::Status s = motion::WriteBvhFile(result->output, *out); !s.ok()) {
    return Failure(s);
  }

  std::vector<double> sorted = result->latency_ms;
  std::sort(sorted.begin(), sorted.end());
  const v1::StreamReady& ready = result->ready;
  std::printf("stylized %d frames at %g fps (method %s, lookahead %u) -> %s\n",
              result->output.num_frames, content->fps,
              MethodName(ready.method()).c_str(), ready.lookahead_tokens(),
              out->c_str());
  std::printf("server latency: %u frames (%.1f ms)\n", ready.latency_frames(),
              ready.latency_seconds() * 1e3);
  std::printf(
      "measured latency per frame (input n+%u sent -> output n received): "
      "p50 %.2f ms, p99 %.2f ms, max %.2f ms%s\n",
      ready.latency_frames(), Quantile(sorted, 0.5), Quantile(sorted, 0.99),
      sorted.empty() ? 0.0 : sorted.back(),
      plan.realtime ? "" : " (sent as fast as possible: includes queueing)");
  if (!sorted.empty() && sorted.front() < 0) {
    std::printf(
        "  (negative: output n arrived before input n+%u was sent; the "
        "stated latency is an upper bound)\n",
        ready.latency_frames());
  }
  return 0;
}

}  // namespace gestyle::client
