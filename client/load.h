// Load generator: N concurrent Stylize streams on the callback API, paced
// by one thread with a 1 ms tick (no thread or timer per stream), each
// looping a clip at a fixed frame rate for a fixed time, then half-closing
// and draining. Reports per-frame latency beyond the algorithmic one.
#ifndef GESTYLE_CLIENT_LOAD_H_
#define GESTYLE_CLIENT_LOAD_H_

#include <cstdint>
#include <functional>
#include <map>
#include <string>

#include "absl/status/statusor.h"
#include "gestyle/v1/gestyle.pb.h"
#include "latency.h"
#include "wire.h"

namespace gestyle::client {

inline constexpr int kMaxLoadStreams = 10'000;
inline constexpr double kMaxLoadSeconds = 3600;
inline constexpr int kMaxChunkFrames = 4096;  // the server's block limit

struct LoadOptions {
  std::string server;
  int streams = 1;               // 1..kMaxLoadStreams
  double duration_seconds = 10;  // (0, kMaxLoadSeconds]
  double fps = 60;               // send rate and the streams' input_fps
  int chunk = 1;                 // frames per message
  int channels = 1;              // TCP connections the streams are spread on
  std::string style_id;
  v1::Method method = v1::METHOD_SOFT_SWAP;
  uint32_t lookahead = 0;
  // After the last frame is sent, streams get this long to drain before
  // whatever is still open is cancelled.
  double grace_seconds = 10;
  std::string skeleton_bvh;  // StreamConfig.skeleton_bvh of every stream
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
};

// Runs the load test against options.server with `clip` (looped). Calls
// `progress` about once a second from the calling thread. InvalidArgument
// for out-of-range options; otherwise the report, whatever the streams did.
absl::StatusOr<LoadReport> RunLoadTest(
    const LoadOptions& options, const WireClip& clip,
    const std::function<void(const LoadProgress&)>& progress);

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_LOAD_H_
