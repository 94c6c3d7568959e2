// `gestyle-client stylize`: streams a BVH clip through a Stylize stream and
// writes the stylized clip, reporting the per-frame latency it measured.
// When the call breaks (replica killed or drained) the stream resumes on
// another address; a replica without the style gets it registered again.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "commands.h"
#include "endpoints.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/progress/progress.h"
#include "gestyle/stylize/transfer.h"
#include "gestyle/wire/joints.h"
#include "resume.h"
#include "rig_flags.h"
#include "rpc.h"
#include "style_library.h"
#include "usage.h"
#include "wire.h"

namespace gestyle::client {
namespace {

using Clock = std::chrono::steady_clock;

constexpr char kSynopsis[] =
    "gestyle-client stylize --server ADDR[,ADDR...] --in CONTENT.bvh "
    "(--style ID | --style STYLE.bvh ... | --style-dir DIR ...) "
    "[--compose ID ...] -o OUT.bvh [--strength S] [--lookahead F] "
    "[--method soft|hard|avatarnet|adain] [--realtime] [--chunk K] "
    "[--flush-every N] [--flush-at F[,F...]] "
    "[--rig auto|NAME|FILE.json] [--units auto|cm|m] [--up auto|y|z] "
    "[--quaternion-order wxyz|xyzw] [--progress | --quiet]";

const std::vector<options::Option>& Specs() {
  static const std::vector<options::Option>* const specs = [] {
    std::vector<options::Option> own = {{"in", "FILE", "content clip (BVH)"}};
    // Clips are registered first (idempotent) and again on a replica that
    // lacks the style.
    for (options::Option& f : StyleFlagSpecs()) own.push_back(std::move(f));
    own.insert(
        own.end(),
        {
            {.name = "out",
             .value_name = "FILE",
             .help = "where to write the stylized clip",
             .short_name = 'o'},
            {.name = "lookahead",
             .value_name = "F",
             .help = "lookahead tokens 0..20 (0: lowest latency; 20 gives "
                     "the offline result)",
             .default_value = absl::StrCat(stylize::kDefaultLookahead)},
            {.name = "method",
             .value_name = "NAME",
             .help = "soft, hard, avatarnet or adain",
             .default_value = "soft"},
            {.name = "realtime",
             .help = "send frames at the clip's rate instead of at once"},
            {.name = "chunk",
             .value_name = "K",
             .help = "frames per message, 1..4096",
             .default_value = "1"},
            {.name = "flush-every",
             .value_name = "N",
             .help = "end an utterance every N input frames: a Flush after "
                     "frames N, 2N, ... (each N-frame stretch stylized as a "
                     "stream of its own, its last frames out at once)"},
            {.name = "flush-at",
             .value_name = "F[,F...]",
             .help = "end an utterance before input frame F (a Flush once "
                     "frames 0..F-1 are sent), e.g. at the gaps of a "
                     "dialogue; with --flush-every, both"},
            {.name = "resume-window",
             .value_name = "FRAMES",
             .help = "input frames kept for a resume; a clip no longer than "
                     "this resumes exactly",
             .default_value = absl::StrCat(kDefaultResumeWindowFrames)},
            {.name = "timeout",
             .value_name = "SECONDS",
             .help = "give up this long after the clip's duration",
             .default_value = "60"},
        });
    for (options::Option& o : RigFlagSpecs()) own.push_back(std::move(o));
    for (options::Option& o : progress::Options(
             "no progress line while streaming (the summary still prints)")) {
      own.push_back(std::move(o));
    }
    return new std::vector<options::Option>(
        WithConnectionFlags(std::move(own)));
  }();
  return *specs;
}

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
  std::string style_id;
  // When not empty: registered again (all of its clips) on NOT_FOUND.
  StyleLibrary library;
  v1::Method method = v1::METHOD_SOFT_SWAP;
  std::optional<float> strength;  // unset: the server's default
  uint32_t lookahead = 0;
  v1::RigOptions rig;  // StreamConfig.rig
  v1::LowerBody lower_body = v1::LOWER_BODY_ESTIMATED;
  std::string model;  // StreamConfig.model
  // The content's Hips joint and StreamConfig.quaternion_order.
  WireLayout layout;
  bool realtime = false;
  progress::Show show = progress::Show::kAuto;
  int chunk = 1;
  double timeout_seconds = 60;
  int64_t resume_window = kDefaultResumeWindowFrames;
  int omega = 20;
  double model_fps = 60;
  int model_latency_frames = 21;
  // One token of lookahead in model frames (0: unknown), from the model's
  // latency table.
  int token_model_frames = 0;
  // Input frames a Flush is sent before (sorted, each in 1..frames-1).
  std::vector<int64_t> flushes;
};

// The last flush point at or before `frame` (0 when none): a segment
// starts there.
int64_t SegmentStart(const std::vector<int64_t>& flushes, int64_t frame) {
  const auto it = std::upper_bound(flushes.begin(), flushes.end(), frame);
  return it == flushes.begin() ? 0 : *std::prev(it);
}

// --flush-every and --flush-at as flush points for a clip of `frames`
// frames; InvalidArgument naming the flag for a value that is not a frame
// index or count.
absl::StatusOr<std::vector<int64_t>> FlushPoints(const options::Values& flags,
                                                 int64_t frames) {
  std::vector<int64_t> points;
  if (flags.Has("flush-every")) {
    absl::StatusOr<int64_t> every =
        flags.GetInt("flush-every", 0, 1, int64_t{1} << 40);
    if (!every.ok()) return every.status();
    for (int64_t f = *every; f < frames; f += *every) points.push_back(f);
  }
  if (const std::optional<std::string> at = flags.Get("flush-at")) {
    for (absl::string_view part : absl::StrSplit(*at, ',')) {
      int64_t f = 0;
      if (!absl::SimpleAtoi(part, &f) || f < 1 || f >= frames) {
        return absl::InvalidArgumentError(absl::StrCat(
            "option --flush-at: \"", part, "\" is not an input frame in 1..",
            frames - 1, " (the clip has ", frames, " frames)"));
      }
      points.push_back(f);
    }
  }
  std::sort(points.begin(), points.end());
  points.erase(std::unique(points.begin(), points.end()), points.end());
  return points;
}

struct Resume {
  std::string from;  // address of the broken call
  std::string to;
  int64_t at_output = 0;    // first output frame the new call had to give
  int64_t resent_from = 0;  // input frame the new call started at
  double ms = 0;            // from the break to the next new output frame
};

struct StreamResult {
  motion::Motion output;
  v1::StreamReady ready;
  // Per output frame n, in order: from input n + latency sent (input end
  // for the tail) to output n received, and from input n sent.
  std::vector<double> latency_ms;
  std::vector<double> end_to_end_ms;
  std::vector<Resume> resumes;
  int retries = 0;
  int reregistrations = 0;
};

// One call of the stream: resends from `offset`, delivers what is new.
struct CallOutcome {
  grpc::Status status;
  absl::Status protocol;
  bool had_ready = false;
  bool delivered = false;
};

// `content` on the output skeleton a server sent (its joints found by
// name, the added ones at their rest pose), for the output to be written
// on. InvalidArgument when the text is not BVH or lacks a content joint.
absl::StatusOr<motion::Motion> ContentOnOutputSkeleton(
    const motion::Motion& content, const std::string& bvh) {
  absl::StatusOr<motion::Motion> parsed =
      motion::ParseBvh(bvh, "ready.output_skeleton_bvh");
  if (!parsed.ok()) return parsed.status();
  motion::Motion out;
  out.skeleton = parsed->skeleton;
  out.fps = content.fps;
  out.Resize(content.num_frames);
  for (int j = 0; j < content.num_joints(); ++j) {
    const std::string& name = content.skeleton.joint(j).name;
    const std::optional<int> o = out.skeleton.Find(name);
    if (!o.has_value()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "ready.output_skeleton_bvh: no joint '", name, "' of the content"));
    }
    for (int f = 0; f < content.num_frames; ++f) {
      out.rotation(f, *o) = content.rotation(f, j);
      out.translation(f, *o) = content.translation(f, j);
    }
  }
  return out;
}

class ResumableStream {
 public:
  ResumableStream(const Endpoints& endpoints, const StreamPlan& plan,
                  const motion::Motion& content, const WireClip& wire,
                  const std::string& skeleton_header)
      : endpoints_(endpoints),
        plan_(plan),
        content_(content),
        wire_(wire),
        header_(skeleton_header),
        policy_(MakeResumePolicy(content.fps, plan.model_fps, plan.omega,
                                 plan.model_latency_frames, plan.chunk,
                                 plan.resume_window)),
        sequencer_(content.num_frames),
        first_sent_(content.num_frames),
        received_(content.num_frames),
        bar_({.label = "stylize",
              .total = static_cast<double>(content.num_frames),
              .unit = "received",
              .show = plan.show}) {}

  absl::StatusOr<StreamResult> Run() {
    const int num_frames = content_.num_frames;
    start_ = Clock::now();
    deadline_ = std::chrono::system_clock::now() +
                std::chrono::duration_cast<std::chrono::system_clock::duration>(
                    std::chrono::duration<double>(plan_.timeout_seconds +
                                                  content_.duration_seconds()));
    int endpoint = 0;
    int failures_without_progress = 0;
    bool resuming = false;
    Clock::time_point broken_at;
    size_t pending_resume = 0;
    for (;;) {
      absl::StatusOr<int64_t> offset =
          ResumeStart(policy_, sequencer_.next_output(), written_.load());
      if (!offset.ok()) return offset.status();
      // Frames before the segment the next output is in are not its
      // context: the server stylized its segment afresh from its start, so
      // a resume from there is exact.
      *offset = std::max(*offset,
                         SegmentStart(plan_.flushes, sequencer_.next_output()));
      if (resuming) {
        result_.resumes.back().to = endpoints_.address(endpoint);
        result_.resumes.back().resent_from = *offset;
      }
      const int64_t start_frame =
          CallStartFrame(*offset, SegmentStart(plan_.flushes, *offset));
      sequencer_.BeginCall(*offset, start_frame);
      const int64_t before = sequencer_.next_output();
      const CallOutcome out = Call(endpoint, *offset, start_frame);
      if (resuming && sequencer_.next_output() > before) {
        result_.resumes[pending_resume].ms = Millis(first_new_ - broken_at);
        resuming = false;
      }
      if (!out.protocol.ok()) {
        return absl::Status(out.protocol.code(),
                            absl::StrCat("Stylize: ", out.protocol.message()));
      }
      if (out.status.ok()) {
        if (!sequencer_.complete()) {
          return absl::InternalError(absl::StrCat(
              "Stylize: the stream ended OK after ", sequencer_.next_output(),
              " of ", num_frames, " output frames"));
        }
        break;
      }
      failures_without_progress =
          out.delivered ? 0 : failures_without_progress + 1;
      const Recovery recovery =
          Classify(out.status.error_code(), out.had_ready, false);
      const bool budget =
          sequencer_.calls() < kMaxStreamAttempts &&
          failures_without_progress <= kMaxFailuresWithoutProgress;
      if (recovery == Recovery::kFail || !budget ||
          (recovery == Recovery::kRegisterAndRetry && plan_.library.empty())) {
        return CallFailed(out.status, endpoint);
      }
      if (out.had_ready) {
        if (!resuming) {
          resuming = true;
          broken_at = Clock::now();
          result_.resumes.push_back({endpoints_.address(endpoint), "",
                                     sequencer_.next_output(), 0, 0});
          pending_resume = result_.resumes.size() - 1;
        }
      } else {
        ++result_.retries;
      }
      endpoint = Recover(recovery, endpoint, failures_without_progress);
    }
    return Result();
  }

 private:
  using Stream =
      grpc::ClientReaderWriter<v1::StylizeRequest, v1::StylizeResponse>;

  // The error a call that is not retried ends the stream with, naming the
  // replica when there are several.
  absl::Status CallFailed(const grpc::Status& status, int endpoint) const {
    absl::Status failed = FromGrpc("Stylize", status);
    if (endpoints_.size() > 1) {
      failed = absl::Status(failed.code(),
                            absl::StrCat(failed.message(), " (replica ",
                                         endpoints_.address(endpoint), ")"));
    }
    return failed;
  }

  // Before the next call after a failed one: the style registered again
  // (staying on `endpoint` when that worked), or a pause and the next
  // replica. The endpoint the next call goes to.
  int Recover(Recovery recovery, int endpoint, int failures_without_progress) {
    if (recovery == Recovery::kRegisterAndRetry) {
      ++result_.reregistrations;
      absl::StatusOr<v1::StyleInfo> info =
          RegisterStyle(endpoints_, endpoint, plan_.library,
                        plan_.timeout_seconds, plan_.style_id);
      if (!info.ok() || info->style_id() != plan_.style_id) {
        return endpoints_.After(endpoint);
      }
      return endpoint;
    }
    const int next = endpoints_.After(endpoint);
    std::this_thread::sleep_for(RetryDelay(failures_without_progress));
    return next;
  }

  // Once every output frame has arrived: the output motion and each
  // frame's latencies.
  absl::StatusOr<StreamResult> Result() {
    const int num_frames = content_.num_frames;
    absl::StatusOr<motion::Motion> output = collector_->Assemble(
        output_content_.has_value() ? *output_content_ : content_,
        wire_to_joint_, plan_.layout);
    if (!output.ok()) {
      return absl::Status(output.status().code(),
                          absl::StrCat("Stylize: ", output.status().message()));
    }
    bar_.Finish(static_cast<double>(num_frames),
                absl::StrFormat("sent %d", num_frames));
    result_.output = *std::move(output);
    // Output n is due once input n + latency has arrived, or once the
    // input ended for the tail.
    const int64_t latency = result_.ready.latency_frames();
    result_.latency_ms.reserve(num_frames);
    result_.end_to_end_ms.reserve(num_frames);
    for (int n = 0; n < num_frames; ++n) {
      const int64_t trigger = n + latency;
      const Clock::time_point from =
          trigger < num_frames ? first_sent_[trigger] : input_ended_;
      result_.latency_ms.push_back(Millis(received_[n] - from));
      result_.end_to_end_ms.push_back(Millis(received_[n] - first_sent_[n]));
    }
    return std::move(result_);
  }

  // One call resending from stream frame `offset`, which it numbers
  // `start_frame` (StreamConfig.start_frame).
  CallOutcome Call(int endpoint, int64_t offset, int64_t start_frame) {
    CallOutcome out;
    grpc::ClientContext context;
    context.set_deadline(deadline_);
    endpoints_.Prepare(&context);
    context.AddMetadata(kStyleIdHeader, plan_.style_id);
    std::unique_ptr<Stream> stream =
        endpoints_.stub(endpoint).Stylize(&context);

    std::atomic<bool> stop{false};
    std::thread sender(
        [&] { SendCall(stream.get(), offset, start_frame, stop); });
    ReadCall(stream.get(), endpoint, &out);
    stop.store(true);
    if (!out.protocol.ok()) context.TryCancel();
    sender.join();
    out.status = stream->Finish();
    return out;
  }

  // A call's first message: the stream's config, its frames numbered from
  // `start_frame`.
  v1::StylizeRequest ConfigRequest(int64_t start_frame) const {
    v1::StylizeRequest request;
    v1::StreamConfig* config = request.mutable_config();
    config->set_style_id(plan_.style_id);
    config->set_input_fps(content_.fps);
    config->set_method(plan_.method);
    config->set_lookahead_tokens(plan_.lookahead);
    if (plan_.strength) config->set_strength(*plan_.strength);
    config->set_skeleton_bvh(header_);
    *config->mutable_rig() = plan_.rig;
    config->set_lower_body(plan_.lower_body);
    config->set_model(plan_.model);
    config->set_quaternion_order(plan_.layout.quaternion_order);
    config->set_start_frame(static_cast<uint64_t>(start_frame));
    return request;
  }

  // The sender thread of a call: the config, then the frames from
  // `offset` on in blocks (a Flush at each flush point), until `stop` or
  // a write fails.
  void SendCall(Stream* stream, int64_t offset, int64_t start_frame,
                const std::atomic<bool>& stop) {
    const int num_frames = content_.num_frames;
    v1::StylizeRequest request = ConfigRequest(start_frame);
    bool open = stream->Write(request);
    for (int64_t first = offset; open && first < num_frames;) {
      // A block never crosses a flush point: the Flush goes between.
      const auto next_flush =
          std::upper_bound(plan_.flushes.begin(), plan_.flushes.end(), first);
      const int64_t segment_end =
          next_flush == plan_.flushes.end() ? num_frames : *next_flush;
      const int count =
          static_cast<int>(std::min<int64_t>(plan_.chunk, segment_end - first));
      if (plan_.realtime) {
        // A live source has frame k at start + k / fps; a block leaves
        // once its last frame exists (resent frames exist already).
        std::this_thread::sleep_until(
            start_ + std::chrono::duration_cast<Clock::duration>(
                         std::chrono::duration<double>((first + count - 1) /
                                                       content_.fps)));
      }
      if (stop.load()) break;
      request.Clear();
      v1::PoseBlock* block = request.mutable_poses();
      block->set_first_frame(
          static_cast<uint64_t>(first - offset + start_frame));
      AppendFrames(wire_, first, count, block);
      const Clock::time_point now = Clock::now();
      for (int64_t f = first; f < first + count; ++f) {
        if (f >= written_.load()) first_sent_[f] = now;
      }
      // A failed write means the call is over; Finish says why.
      open = stream->Write(request);
      if (open && first + count > written_.load()) {
        written_.store(first + count);
      }
      first += count;
      if (open && first == segment_end && first < num_frames) {
        request.Clear();
        request.mutable_flush();
        open = stream->Write(request);
      }
    }
    if (open && !stop.load()) {
      if (!input_ended_set_) {
        input_ended_ = Clock::now();
        input_ended_set_ = true;
      }
      stream->WritesDone();
    }
  }

  // The reading side of a call: the ready message, then the output frames
  // delivered as they come, until the stream ends or breaks the protocol.
  void ReadCall(Stream* stream, int endpoint, CallOutcome* call) {
    CallOutcome& out = *call;
    v1::StylizeResponse response;
    while (out.protocol.ok() && stream->Read(&response)) {
      const Clock::time_point now = Clock::now();
      if (response.has_ready()) {
        if (out.had_ready) {
          out.protocol =
              absl::InternalError("the server sent a second ready message");
          break;
        }
        out.had_ready = true;
        out.protocol = OnReady(response.ready(), endpoint);
      } else if (response.has_frames()) {
        if (!out.had_ready) {
          out.protocol =
              absl::InternalError("the server sent frames before ready");
          break;
        }
        const v1::PoseBlock& block = response.frames();
        absl::StatusOr<OutputSequencer::Accepted> a =
            sequencer_.Add(block.first_frame(), block.frame_count());
        if (!a.ok()) {
          out.protocol = a.status();
          break;
        }
        if (a->count == 0) continue;
        if (a->skip == 0 &&
            a->first == static_cast<int64_t>(block.first_frame())) {
          out.protocol = collector_->Add(block);
        } else {
          out.protocol =
              collector_->Add(SliceBlock(block, a->skip, a->count, a->first,
                                         result_.ready.joint_names_size()));
        }
        if (!out.had_ready || !out.protocol.ok()) break;
        if (!out.delivered) first_new_ = now;
        out.delivered = true;
        std::fill(received_.begin() + a->first,
                  received_.begin() + a->first + a->count, now);
        ShowProgress(a->first + a->count - 1, now);
      }
    }
  }

  // Frames sent and received, and the latency of the newest output frame
  // n: from input n + latency sent (the figure the summary reports) and
  // from input n sent. The sender thread has written first_sent_ below
  // written_ for good (a resumed call only writes the frames above it).
  void ShowProgress(int64_t n, Clock::time_point now) {
    if (!bar_.enabled()) return;
    const int64_t sent = written_.load();
    std::string detail = absl::StrFormat("sent %d", sent);
    const int64_t trigger = n + result_.ready.latency_frames();
    if (trigger < sent) {
      absl::StrAppendFormat(&detail, " | frame %d: %+.1f ms after input n+%u",
                            n, Millis(now - first_sent_[trigger]),
                            result_.ready.latency_frames());
    } else if (trigger < content_.num_frames) {
      absl::StrAppendFormat(&detail, " | frame %d: before input %d was sent", n,
                            trigger);
    }
    if (n < sent) {
      absl::StrAppendFormat(&detail, ", %.1f ms after input n",
                            Millis(now - first_sent_[n]));
    }
    bar_.Update(static_cast<double>(n + 1), detail);
  }

  absl::Status OnReady(const v1::StreamReady& ready, int endpoint) {
    if (ready.quaternion_order() != plan_.layout.quaternion_order) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the server on ", endpoints_.address(endpoint),
          " answered with quaternion order ",
          v1::QuaternionOrder_Name(ready.quaternion_order()), ", not the ",
          v1::QuaternionOrder_Name(plan_.layout.quaternion_order),
          " asked for (a server that predates the option?)"));
    }
    if (!collector_) {
      // Both sides bind the rig with the same code; a server of another
      // version may not, and the output's Hips would then be another
      // joint's.
      if (const std::string& local =
              content_.skeleton.joint(plan_.layout.hips).name;
          !ready.hips_joint().empty() && ready.hips_joint() != local) {
        return absl::FailedPreconditionError(absl::StrCat(
            "the server on ", endpoints_.address(endpoint), " takes '",
            ready.hips_joint(), "' as the rig's hips, this client '", local,
            "': name the rig with --rig (a profile both read alike)"));
      }
      result_.ready = ready;
      if (!ready.output_skeleton_bvh().empty()) {
        // An upper-body rig gets the estimated legs added: the result is
        // written on the server's output skeleton.
        absl::StatusOr<motion::Motion> on_output =
            ContentOnOutputSkeleton(content_, ready.output_skeleton_bvh());
        if (!on_output.ok()) return on_output.status();
        output_content_ = *std::move(on_output);
      }
      const motion::Motion& target =
          output_content_.has_value() ? *output_content_ : content_;
      absl::StatusOr<std::vector<int>> map = wire::MapJoints(
          ready.joint_names(), target.skeleton, "ready.joint_names");
      if (!map.ok()) return map.status();
      wire_to_joint_ = *std::move(map);
      collector_.emplace(target.num_joints(), content_.num_frames);
      return absl::OkStatus();
    }
    // A resumed call must continue the same computation.
    const v1::StreamReady& first = result_.ready;
    if (ready.model_id() != first.model_id() ||
        ready.latency_frames() != first.latency_frames() ||
        ready.strength() != first.strength() ||
        ready.joint_names_size() != first.joint_names_size() ||
        !std::equal(ready.joint_names().begin(), ready.joint_names().end(),
                    first.joint_names().begin())) {
      return absl::FailedPreconditionError(absl::StrCat(
          "cannot resume on ", endpoints_.address(endpoint),
          ": it serves model ", ready.model_id(), " with latency ",
          ready.latency_frames(), " and strength ", ready.strength(),
          ", the stream started on model ", first.model_id(), " with latency ",
          first.latency_frames(), " and strength ", first.strength()));
    }
    return absl::OkStatus();
  }

  const Endpoints& endpoints_;
  const StreamPlan& plan_;
  const motion::Motion& content_;
  const WireClip& wire_;
  const std::string& header_;
  const ResumePolicy policy_;

  Clock::time_point start_;
  std::chrono::system_clock::time_point deadline_;
  OutputSequencer sequencer_;
  std::optional<OutputCollector> collector_;
  // The content on StreamReady.output_skeleton_bvh when the server adds
  // joints (the added ones at rest), else unset.
  std::optional<motion::Motion> output_content_;
  std::vector<int> wire_to_joint_;
  StreamResult result_;
  // Written by the sender thread of the current call, read after it is
  // joined (written_ also by the next call's resume point).
  std::vector<Clock::time_point> first_sent_;
  std::atomic<int64_t> written_{0};
  Clock::time_point input_ended_;
  bool input_ended_set_ = false;
  std::vector<Clock::time_point> received_;
  Clock::time_point first_new_;
  progress::ProgressBar bar_;
};

// The stream's settings from the flags (all but what the content, the
// server and the style decide), and the rig they name in `*rig`.
// `*usage_error` says whether an error is in the command line.
absl::StatusOr<StreamPlan> PlanFromFlags(const options::Values& flags,
                                         std::optional<float> strength,
                                         StreamRig* rig, bool* usage_error) {
  *usage_error = true;
  StreamPlan plan;
  plan.realtime = flags.Has("realtime");
  absl::StatusOr<progress::Show> show = progress::ShowFromValues(flags);
  if (!show.ok()) return show.status();
  plan.show = *show;
  absl::StatusOr<int64_t> lookahead =
      flags.GetInt("lookahead", stylize::kDefaultLookahead, 0, 1000);
  absl::StatusOr<int64_t> chunk = flags.GetInt("chunk", 1, 1, 4096);
  absl::StatusOr<double> timeout = flags.GetDouble("timeout", 60, 0.1, 1e6);
  absl::StatusOr<int64_t> window = flags.GetInt(
      "resume-window", kDefaultResumeWindowFrames, 0, int64_t{1} << 40);
  absl::StatusOr<v1::Method> method =
      ParseMethod(flags.GetOr("method", "soft"));
  for (const absl::Status& s :
       {lookahead.status(), chunk.status(), timeout.status(), window.status(),
        method.status()}) {
    if (!s.ok()) return s;
  }
  plan.lookahead = static_cast<uint32_t>(*lookahead);
  plan.chunk = static_cast<int>(*chunk);
  plan.timeout_seconds = *timeout;
  plan.resume_window = *window;
  plan.method = *method;
  plan.strength = strength;
  absl::StatusOr<StreamRig> stream_rig = StreamRigFromFlags(flags, usage_error);
  if (!stream_rig.ok()) return stream_rig.status();
  *rig = *std::move(stream_rig);
  plan.rig = rig->wire;
  plan.lower_body = rig->lower_body;
  plan.model = rig->model;
  plan.layout.quaternion_order = rig->quaternion_order;
  return plan;
}

// What the model's info decides of the stream: its band and rate size what
// a resumed stream resends.
void ApplyModelInfo(const v1::ModelInfo& model, StreamPlan* plan) {
  plan->omega = static_cast<int>(model.omega());
  if (model.model_fps() > 0) plan->model_fps = model.model_fps();
  if (plan->lookahead <
      static_cast<uint32_t>(model.latency_frames_by_lookahead_size())) {
    plan->model_latency_frames =
        static_cast<int>(model.latency_frames_by_lookahead(plan->lookahead));
  }
  if (model.latency_frames_by_lookahead_size() >= 2) {
    plan->token_model_frames =
        static_cast<int>(model.latency_frames_by_lookahead(1)) -
        static_cast<int>(model.latency_frames_by_lookahead(0));
  }
}

// The style of the stream in `plan`: a style id, or the library of the
// style flags registered (and printed). Read before anything is streamed: a
// bad style file is the user's error.
absl::Status SelectStyle(const options::Values& flags,
                         const Endpoints& endpoints, StreamPlan* plan) {
  absl::StatusOr<StyleSelection> selection = StyleSelectionFromFlags(flags);
  if (!selection.ok()) return selection.status();
  if (!selection->library.empty()) {
    absl::StatusOr<v1::StyleInfo> info =
        OnAnyAddress<v1::StyleInfo>(endpoints, [&](int e) {
          return RegisterStyle(endpoints, e, selection->library,
                               plan->timeout_seconds);
        });
    if (!info.ok()) return info.status();
    plan->style_id = info->style_id();
    plan->library = std::move(selection->library);
    PrintRegisteredStyle(*info);
  } else {
    plan->style_id = selection->style_id;
  }
  return absl::OkStatus();
}

// What a finished stream prints: the result, the rig and added legs, the
// stated and measured latencies, and any resumes and retries.
void PrintStreamReport(const StreamResult& result, const StreamPlan& plan,
                       double content_fps, const std::string& out) {
  std::vector<double> sorted = result.latency_ms;
  std::sort(sorted.begin(), sorted.end());
  std::vector<double> end_to_end = result.end_to_end_ms;
  std::sort(end_to_end.begin(), end_to_end.end());
  const v1::StreamReady& ready = result.ready;
  const unsigned latency = ready.latency_frames();
  std::printf(
      "stylized %d frames at %g fps (method %s, lookahead %u, strength %g) -> "
      "%s\n",
      result.output.num_frames, content_fps, MethodName(ready.method()).c_str(),
      ready.lookahead_tokens(), ready.strength(), out.c_str());
  if (!ready.rig().profile().empty()) {
    std::printf("rig %s (%s, %s up)\n", ready.rig().profile().c_str(),
                ready.rig().units().c_str(), ready.rig().up().c_str());
  }
  if (ready.added_joint_names_size() > 0) {
    std::printf(
        "legs: the rig has none; the model's estimated legs were added "
        "under %s: %s (--lower-body content returns the rig without them)\n",
        ready.hips_joint().c_str(),
        absl::StrJoin(ready.added_joint_names(), ", ").c_str());
  }
  std::printf(
      "algorithmic latency (stated by the server): %u frames (%.1f ms): "
      "output frame n can need input frames up to n+%u, so it is due once "
      "they have arrived\n",
      latency, ready.latency_seconds() * 1e3, latency);
  std::printf(
      "measured per frame, beyond that (input n+%u sent -> output n "
      "received; input end for the last %u): p50 %.2f ms, p99 %.2f ms, max "
      "%.2f ms%s\n",
      latency, latency, Quantile(sorted, 0.5), Quantile(sorted, 0.99),
      sorted.empty() ? 0.0 : sorted.back(),
      plan.realtime ? ""
                    : " (sent as fast as possible, not at the clip's rate: "
                      "includes queueing; --realtime paces the input)");
  std::printf(
      "measured per frame, end to end (input n sent -> output n received): "
      "p50 %.2f ms, p99 %.2f ms, max %.2f ms\n",
      Quantile(end_to_end, 0.5), Quantile(end_to_end, 0.99),
      end_to_end.empty() ? 0.0 : end_to_end.back());
  if (!sorted.empty() && sorted.front() < 0) {
    const auto early = std::count_if(sorted.begin(), sorted.end(),
                                     [](double ms) { return ms < 0; });
    std::printf(
        "  negative (%lld of %zu frames): output n arrived before input n+%u "
        "was sent. The stated latency is the worst case over a token: the "
        "model completes its output a token (%s) at a time, so most frames "
        "need fewer than %u later input frames and leave earlier; for them "
        "the stated bound is conservative%s\n",
        static_cast<long long>(early), sorted.size(), latency,
        plan.token_model_frames > 0
            ? absl::StrCat(plan.token_model_frames, " model frames").c_str()
            : "several model frames",
        latency,
        plan.flushes.empty()
            ? ""
            : "; and a Flush sends the frames before it at once, without "
              "the input after them");
  }
  for (const Resume& r : result.resumes) {
    std::printf(
        "resumed: %s broke before output frame %lld; %s resent from input "
        "frame %lld; next new frame %.1f ms after the break\n",
        r.from.c_str(), static_cast<long long>(r.at_output), r.to.c_str(),
        static_cast<long long>(r.resent_from), r.ms);
  }
  if (result.retries > 0 || result.reregistrations > 0) {
    std::printf("retries: %d (%d after registering the style again)\n",
                result.retries, result.reregistrations);
  }
}

}  // namespace

int RunStylize(absl::Span<char* const> args) {
  const std::vector<options::Option>& specs = Specs();
  std::optional<options::Values> flags(std::in_place);
  if (std::optional<int> done =
          ParseOptionsOnly(args, specs, kSynopsis, &*flags)) {
    return *done;
  }
  const std::optional<std::string> in = flags->Get("in");
  const std::optional<std::string> out = flags->Get("out");
  if (!in || !out) {
    return UsageError(in ? "--out is required" : "--in is required", kSynopsis,
                      specs);
  }
  absl::StatusOr<std::optional<float>> strength = StrengthFromFlags(*flags);
  if (!strength.ok()) {
    return UsageError(strength.status().message(), kSynopsis, specs);
  }
  if (!flags->Has("style") && !flags->Has("style-bvh") &&
      !flags->Has("style-dir") && !flags->Has("compose")) {
    return UsageError(
        "give a style: --style FILE|ID, --style-bvh FILE, --style-dir DIR or "
        "--compose ID",
        kSynopsis, specs);
  }
  absl::StatusOr<ConnectOptions> connect = ConnectOptionsFromFlags(*flags);
  if (!connect.ok()) {
    return UsageError(connect.status().message(), kSynopsis, specs);
  }
  bool usage_error = false;
  StreamRig rig;
  absl::StatusOr<StreamPlan> planned =
      PlanFromFlags(*flags, *strength, &rig, &usage_error);
  if (!planned.ok()) {
    return usage_error
               ? UsageError(planned.status().message(), kSynopsis, specs)
               : Failure(planned.status());
  }
  StreamPlan& plan = *planned;

  absl::StatusOr<std::string> text =
      ReadFileText(*in, motion::BvhLimits().max_file_bytes);
  if (!text.ok()) return Failure(text.status());
  absl::StatusOr<motion::Motion> content = motion::ParseBvh(*text, *in);
  if (!content.ok()) return Failure(content.status());
  absl::StatusOr<std::string> header = SkeletonHeader(*text, *in);
  if (!header.ok()) return Failure(header.status());
  text->clear();
  text->shrink_to_fit();
  absl::StatusOr<int> hips = StreamHipsJoint(content->skeleton, rig.local);
  if (!hips.ok()) {
    return Failure(
        absl::Status(hips.status().code(),
                     absl::StrCat(*in, ": ", hips.status().message())));
  }
  plan.layout.hips = *hips;
  absl::StatusOr<std::vector<int64_t>> flushes =
      FlushPoints(*flags, content->num_frames);
  if (!flushes.ok()) {
    return UsageError(flushes.status().message(), kSynopsis, specs);
  }
  plan.flushes = *std::move(flushes);
  absl::StatusOr<WireClip> wire = ToWire(*content, plan.layout);
  if (!wire.ok()) {
    return Failure(absl::InvalidArgumentError(
        absl::StrCat(*in, ": ", wire.status().message())));
  }

  absl::StatusOr<std::unique_ptr<Endpoints>> endpoints =
      Endpoints::Create(*connect);
  if (!endpoints.ok()) {
    return UsageError(endpoints.status().message(), kSynopsis, specs);
  }
  absl::StatusOr<v1::ModelInfo> model =
      FetchModelInfo(**endpoints, plan.timeout_seconds);
  if (!model.ok()) return Failure(model.status());
  ApplyModelInfo(*model, &plan);
  if (absl::Status s = SelectStyle(*flags, **endpoints, &plan); !s.ok()) {
    return Failure(s);
  }

  ResumableStream stream(**endpoints, plan, *content, *wire, *header);
  absl::StatusOr<StreamResult> result = stream.Run();
  if (!result.ok()) return Failure(result.status());
  if (absl::Status s = motion::WriteBvhFile(result->output, *out); !s.ok()) {
    return Failure(s);
  }
  PrintStreamReport(*result, plan, content->fps, *out);
  return 0;
}

}  // namespace gestyle::client
