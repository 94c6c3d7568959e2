// Resuming a Stylize stream on another replica when its call breaks.
//
// A stream's output depends on a bounded band of its input: output frame n
// needs input frames from about n - (8 omega + 32) model frames on (the
// band's left context) to n + latency. So when a call breaks, the client
// opens a new one, resends input from shortly before the first output frame
// it still misses, maps the new call's frame indices (which count from its
// start_frame) back to the stream's, and drops the outputs it already has.
//
// Exactness: a call that starts at 0 gives exactly the same output; the
// client does that as long as the whole stream so far fits its resume
// window, and falls back to the band's left context beyond (a bounded
// window, whatever the stream's length). A call that starts at input frame
// S > 0 says so in StreamConfig.start_frame (CallStartFrame), so its token
// positions continue the uninterrupted stream's instead of restarting at 0
// (issue 29 item 10), and numbers its blocks from it; the resume points lie
// on the token grid, where that is exact once the resent context fills
// the band.
#ifndef GESTYLE_CLIENT_RESUME_H_
#define GESTYLE_CLIENT_RESUME_H_

#include <chrono>
#include <cstdint>

#include "absl/status/statusor.h"
#include "gestyle/v1/gestyle.pb.h"
#include "grpcpp/grpcpp.h"

namespace gestyle::client {

// The resume constants (kDefaultResumeWindowFrames, kMaxStreamAttempts,
// kMaxFailuresWithoutProgress, the token grid, the receptive margin, the
// retry delays) have one home shared with the Python client, which ships
// and parses the same file: python/gestyle/resume_constants.def.
#define GESTYLE_RESUME_CONSTANT(type, name, value) \
  inline constexpr type name = value;
#include "python/gestyle/resume_constants.def"
#undef GESTYLE_RESUME_CONSTANT

struct ResumePolicy {
  // Input frames resent before the first missing output frame (the band's
  // left context, rounded up to the grid).
  int64_t context_frames = 0;
  // Resume points are multiples of this many input frames, which span a
  // whole number of tokens (8 model frames), so a resumed call cuts tokens
  // and resamples on the same grid as the original.
  int64_t grid_frames = 1;
  // The most recent input frames the client keeps for a resume.
  int64_t window_frames = kDefaultResumeWindowFrames;
};

// For a stream at `input_fps` sent `chunk` frames per message against a
// model at `model_fps` with band half-width `omega` and algorithmic latency
// `model_latency_frames` at the model rate (ModelInfo.model_fps, .omega,
// .latency_frames_by_lookahead[f]). The window is at least the context plus
// the input a stream holds ahead of its output (the latency, two chunks and
// 64 frames in flight), since less could not resume at all.
ResumePolicy MakeResumePolicy(double input_fps, double model_fps, int omega,
                              int model_latency_frames, int chunk,
                              int64_t window_frames);

// The input frame a new call resumes from, once `frames_sent` input frames
// have been handed over and output frames [0, next_output) received: 0
// while frames_sent <= window_frames (the output then continues exactly);
// otherwise next_output - context_frames rounded down to the grid, but no
// earlier than the oldest frame still kept (frames_sent - window_frames).
// FailedPrecondition when the window no longer holds frame next_output.
absl::StatusOr<int64_t> ResumeStart(const ResumePolicy& policy,
                                    int64_t next_output, int64_t frames_sent);

// StreamConfig.start_frame of a call that resends from stream frame
// `offset` in the segment that began at stream frame `segment_start` (the
// last Flush at or before `offset`; 0 without flushes): the frame's index
// in its segment, since a Flush restarts positions as a fresh stream would.
// The call numbers its input blocks, and the server its output, from it.
int64_t CallStartFrame(int64_t offset, int64_t segment_start);

// What to do when a call of a stream ends with `code` (not OK).
enum class Recovery {
  kFail,             // report the error
  kRetryElsewhere,   // open a new call on another endpoint and resume
  kRegisterAndRetry  // register the style there, then retry (NOT_FOUND)
};
// UNAVAILABLE (replica gone, unreachable or draining) and CANCELLED that
// the client did not ask for (a replica cancels what is left when its drain
// deadline passes) resume elsewhere; before the stream's ready,
// RESOURCE_EXHAUSTED (replica full) does too, and NOT_FOUND (replica lacks
// the style) re-registers. Everything else fails.
Recovery Classify(grpc::StatusCode code, bool had_ready,
                  bool cancelled_by_client);

// Pause before a retry after `failures` calls in a row ended without a new
// output frame: none for the first (a mid-stream failure resumes at once),
// then 25 ms doubling up to 1 s.
std::chrono::milliseconds RetryDelay(int failures);

// Puts the output of one logical stream's successive calls back in order:
// call k resends from input frame offset_k, numbered from its start_frame
// s_k, so its block with first_frame j stands for frame offset_k + j - s_k.
// Frames already delivered are dropped; a block that would leave a hole or
// goes backwards within its call is refused.
class OutputSequencer {
 public:
  // `expected_frames`: the stream's length, or -1 when not known.
  explicit OutputSequencer(int64_t expected_frames);

  // A new call whose first frame, numbered `start_frame` in the call (its
  // StreamConfig.start_frame), is the stream's frame `offset`
  // (offset <= next_output()).
  void BeginCall(int64_t offset, int64_t start_frame = 0);

  // The part of a block that is new: block frames [skip, skip + count)
  // are stream frames [first, first + count); count may be 0.
  struct Accepted {
    int64_t skip = 0;
    int64_t count = 0;
    int64_t first = 0;
  };
  // Internal error, counted in out_of_order() or gaps(), when the block
  // does not continue its call's output, would skip stream frames, or goes
  // past expected_frames.
  absl::StatusOr<Accepted> Add(int64_t first_frame, int64_t count);

  int64_t next_output() const { return next_output_; }
  bool complete() const { return expected_ >= 0 && next_output_ == expected_; }
  int calls() const { return calls_; }
  int64_t duplicates() const { return duplicates_; }
  int64_t gaps() const { return gaps_; }
  int64_t out_of_order() const { return out_of_order_; }

 private:
  int64_t expected_;
  int64_t offset_ = 0;  // the stream frame the call's index 0 stands for
  int64_t next_local_ = 0;
  int64_t next_output_ = 0;
  int calls_ = 0;
  int64_t duplicates_ = 0;
  int64_t gaps_ = 0;
  int64_t out_of_order_ = 0;
};

// Frames [skip, skip + count) of `block` as a block starting at `first`;
// `num_joints` rotations per frame.
v1::PoseBlock SliceBlock(const v1::PoseBlock& block, int64_t skip,
                         int64_t count, int64_t first, int num_joints);

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_RESUME_H_
