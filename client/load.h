// Load generator: N concurrent Stylize streams on the callback API, paced
// by one thread with a 1 ms tick (no thread or timer per stream), each
// looping a clip at a fixed frame rate for a fixed time, then half-closing
// and draining. Stream starts are spread evenly over a second by default (a
// whole number of message periods), as independent streams' would be, so
// neither their messages nor a server's per-token work bunch in time.
// Reports per-frame latency beyond the algorithmic one.
//
// Streams spread over the endpoints (several replicas, or one round_robin
// target). A stream whose call breaks (replica killed or drained) resumes
// on another endpoint, resending the input its band needs (see resume.h);
// one that meets a replica without its style re-registers the style clip
// there and retries. The report says, per stream, whether every output
// frame arrived once and in order.
#ifndef GESTYLE_CLIENT_LOAD_H_
#define GESTYLE_CLIENT_LOAD_H_

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "endpoints.h"
#include "gestyle/v1/gestyle.pb.h"
#include "latency.h"
#include "resume.h"
#include "server_metrics.h"
#include "style_library.h"
#include "wire.h"

namespace gestyle::client {

inline constexpr int kMaxLoadStreams = 10'000;
inline constexpr double kMaxLoadSeconds = 3600;
inline constexpr int kMaxChunkFrames = 4096;  // the server's block limit

struct LoadOptions {
  ConnectOptions connect;        // --server and its TLS and token
  int streams = 1;               // 1..kMaxLoadStreams
  double duration_seconds = 10;  // (0, kMaxLoadSeconds]
  double fps = 60;               // send rate and the streams' input_fps
  int chunk = 1;                 // frames per message
  // Stream starts are spread evenly over this long, rounded up to whole
  // message periods (at least one period).
  double start_spread_seconds = 1.0;
  int channels = 1;  // TCP connections per address the streams spread on
  std::string style_id;
  // The style's clips (and composed styles), registered again on a replica
  // that answers NOT_FOUND; empty: such a stream fails.
  StyleLibrary style_library;
  v1::Method method = v1::METHOD_SOFT_SWAP;
  std::optional<float> strength;  // StreamConfig.strength; unset: default
  uint32_t lookahead = 0;
  // After the last frame is sent, streams get this long to drain before
  // whatever is still open is cancelled.
  double grace_seconds = 10;
  std::string skeleton_bvh;  // StreamConfig.skeleton_bvh of every stream
  v1::RigOptions rig;        // StreamConfig.rig of every stream
  v1::LowerBody lower_body = v1::LOWER_BODY_ESTIMATED;  // and its lower_body
  std::string model;  // and its model (StreamConfig.model)
  // StreamConfig.quaternion_order: the clip's WireClip must be packed in it.
  v1::QuaternionOrder quaternion_order = v1::QUATERNION_ORDER_WXYZ;
  // Resume window in input frames, and the served model's band half-width,
  // rate and latency at `lookahead`, which size the resent context.
  int64_t resume_window = kDefaultResumeWindowFrames;
  int omega = 20;
  double model_fps = 60;
  int model_latency_frames = 21;  // ModelInfo.latency_frames_by_lookahead[f]
  // The server's /metrics (HOST:PORT of its --metrics-listen), read just
  // before the streams open and after they end; empty: not read.
  std::string server_metrics;
};

// One stream's delivery, as the application would see it.
struct StreamReport {
  int64_t frames_expected = 0;
  int64_t frames_received = 0;     // distinct output frames delivered in order
  int64_t duplicates_dropped = 0;  // repeated by a resumed call, not delivered
  // Blocks that would have left a hole (gaps) or went backwards within a
  // call (out_of_order); either ends the stream as a protocol error.
  int64_t gaps = 0;
  int64_t out_of_order = 0;
  int calls = 0;            // calls made: 1 + retries + resumes
  int resumes = 0;          // new calls after a call broke mid-stream
  int retries = 0;          // new calls after a call failed before its ready
  int reregistrations = 0;  // of them, after re-registering the style
  std::string status;       // "OK", a status code name, "PROTOCOL" or
                            // "CANCELLED_AFTER_GRACE"
  std::string message;
  std::vector<std::string> replicas;  // the address of each call, in order
};

// Figures as of one moment of a run (the progress callback's argument).
struct LoadProgress {
  double elapsed_seconds = 0;
  int64_t frames_sent = 0;
  int64_t frames_received = 0;
  int64_t open_streams = 0;
  int64_t failed_streams = 0;
  int64_t stalls = 0;
  HistogramSnapshot latency;  // whole run so far, microseconds
};

struct LoadReport {
  LoadOptions options;
  int64_t frames_per_stream = 0;
  double offered_frames_per_second = 0;
  int64_t frames_sent = 0;
  int64_t frames_received = 0;
  // The spans the rates are taken over: from the first scheduled send to
  // the last completed write, and to the last frame received less the
  // algorithmic latency; never shorter than the duration, so a run that
  // keeps up shows the offered rate and one that falls behind a lower one.
  double sent_window_seconds = 0;
  double received_window_seconds = 0;
  double wall_seconds = 0;  // whole run, drain included
  // Streams: started; sent ready; held for the whole duration (ready, then
  // every frame written and half-closed without the call breaking); ended
  // OK with all output; most open at once.
  int64_t streams_started = 0;
  int64_t streams_ready = 0;
  int64_t streams_held = 0;
  int64_t streams_ok = 0;
  int64_t peak_open_streams = 0;
  // Cancelled by the client because they had not drained within the grace.
  int64_t streams_cancelled_after_grace = 0;
  // The server's stated algorithmic latency (from the first ready).
  int64_t latency_frames = -1;
  double latency_seconds = 0;
  // Per output frame n: arrival minus the scheduled send time of input
  // frame n + latency_frames (the last frame's for the tail), microseconds.
  HistogramSnapshot latency;
  // Per frame, from input frame n's send time to output frame n's arrival
  // (the stated latency included), microseconds.
  HistogramSnapshot end_to_end;
  int64_t late_frames = 0;  // later than one frame period (1 / fps)
  // Arrived before their trigger was due (the stated latency is then an
  // upper bound for them); recorded as 0 in `latency`.
  int64_t early_frames = 0;
  double max_early_ms = 0;  // how far before
  // Streams that ended with a non-OK status, by code name, with the first
  // message seen for each code; client cancellations are not counted here.
  std::map<std::string, int64_t> errors;
  std::map<std::string, std::string> error_messages;
  // Streams whose output broke the protocol (gap, overlap, wrong size,
  // frames before ready, missing frames at a clean end); the client
  // cancelled those it caught mid-stream.
  int64_t protocol_errors = 0;
  std::string first_protocol_error;
  int64_t ticks = 0;
  int64_t stalls = 0;  // ticks where the pacing thread woke > 20 ms late
  double max_tick_lateness_ms = 0;
  // Frames that waited locally because the stream's previous write had not
  // completed when they were due (the server or network pushing back).
  int64_t frames_queued_behind_write = 0;
  // True when some reactor never reported OnDone even after cancellation;
  // its memory is then deliberately not freed.
  bool leaked_streams = false;

  // Recovery: calls that broke mid-stream and were resumed, calls that
  // failed before their ready and were retried, style registrations made
  // for replicas that lacked the style, and the codes of the call failures
  // that were recovered from.
  int64_t resumes = 0;
  int64_t retries = 0;
  int64_t reregistrations = 0;
  std::map<std::string, int64_t> recovered_errors;
  // Input frames written again by resumed calls; output frames they
  // repeated, dropped by the client.
  int64_t frames_resent = 0;
  int64_t duplicates_dropped = 0;
  // Streams that received every frame exactly once and in order.
  int64_t streams_complete = 0;
  int64_t gaps = 0;
  int64_t out_of_order = 0;
  // Per resume, microseconds: from the broken call's end to the first new
  // output frame (resume), and from the last output frame before the break
  // to that frame (the stall the application saw).
  HistogramSnapshot resume_latency;
  HistogramSnapshot resume_stall;
  ResumePolicy resume_policy;  // at the streams' rate
  std::vector<StreamReport> per_stream;
  // CPU time this process used over the run (user + system), seconds.
  double client_cpu_seconds = 0;
  // From options.server_metrics: the server's stage latencies, queue
  // depths and CPU over the run.
  std::optional<ServerView> server;
};

// Runs the load test against options.connect with `clip` (looped). Calls
// `progress` about once a second from the calling thread. InvalidArgument
// for out-of-range options; otherwise the report, whatever the streams did.
absl::StatusOr<LoadReport> RunLoadTest(
    const LoadOptions& options, const WireClip& clip,
    const std::function<void(const LoadProgress&)>& progress);

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_LOAD_H_
