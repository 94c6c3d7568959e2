#include "resume.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "gestyle/model/config.h"

namespace gestyle::client {
// The resume grid keeps whole tokens of the model the servers run.
static_assert(kTokenStrideFrames == model::kFramesPerTokenStride);

ResumePolicy MakeResumePolicy(double input_fps, double model_fps, int omega,
                              int model_latency_frames, int chunk,
                              int64_t window_frames) {
  ResumePolicy p;
  p.window_frames = std::max<int64_t>(0, window_frames);
  if (!(input_fps > 0) || !(model_fps > 0) || !std::isfinite(input_fps) ||
      !std::isfinite(model_fps)) {
    return p;
  }
  const double ratio = model_fps / input_fps;  // model frames per input frame
  for (int64_t l = 1; l <= kMaxGridFrames; ++l) {
    const double tokens = l * ratio / kTokenStrideFrames;
    if (std::abs(tokens - std::round(tokens)) < 1e-6 && tokens >= 0.5) {
      p.grid_frames = l;
      break;
    }
  }
  const double model_context =
      kTokenStrideFrames * std::max(0, omega) + kReceptiveMarginFrames;
  const int64_t frames =
      static_cast<int64_t>(std::ceil(model_context / ratio - 1e-6));
  p.context_frames =
      (frames + p.grid_frames - 1) / p.grid_frames * p.grid_frames;
  const int64_t ahead = static_cast<int64_t>(std::ceil(
                            std::max(0, model_latency_frames) / ratio)) +
                        2 * int64_t{std::max(1, chunk)} + kInFlightFrames;
  p.window_frames = std::max(p.window_frames, p.context_frames + ahead);
  return p;
}

absl::StatusOr<int64_t> ResumeStart(const ResumePolicy& policy,
                                    int64_t next_output, int64_t frames_sent) {
  if (frames_sent <= policy.window_frames) return 0;
  const int64_t oldest_kept = frames_sent - policy.window_frames;
  if (next_output < oldest_kept) {
    return absl::FailedPreconditionError(absl::StrCat(
        "cannot resume: output frame ", next_output,
        " is missing but the resume window (", policy.window_frames,
        " frames) starts at input frame ", oldest_kept));
  }
  int64_t start = std::max<int64_t>(0, next_output - policy.context_frames);
  start -= start % policy.grid_frames;
  if (start < oldest_kept) {
    // The window cuts the context short: keep the grid if that still fits.
    const int64_t aligned = (oldest_kept + policy.grid_frames - 1) /
                            policy.grid_frames * policy.grid_frames;
    start = aligned <= next_output ? aligned : oldest_kept;
  }
  return start;
}

int64_t CallStartFrame(int64_t offset, int64_t segment_start) {
  return std::max<int64_t>(0, offset - segment_start);
}

Recovery Classify(grpc::StatusCode code, bool had_ready,
                  bool cancelled_by_client) {
  if (cancelled_by_client) return Recovery::kFail;
  switch (code) {
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::CANCELLED:
      return Recovery::kRetryElsewhere;
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return had_ready ? Recovery::kFail : Recovery::kRetryElsewhere;
    case grpc::StatusCode::NOT_FOUND:
      return had_ready ? Recovery::kFail : Recovery::kRegisterAndRetry;
    default:
      return Recovery::kFail;
  }
}

std::chrono::milliseconds RetryDelay(int failures) {
  if (failures <= 0) return std::chrono::milliseconds(0);
  const int shift = std::min(failures - 1, kRetryMaxDoublings);
  return std::min(std::chrono::milliseconds(kRetryFirstDelayMs << shift),
                  std::chrono::milliseconds(kRetryMaxDelayMs));
}

OutputSequencer::OutputSequencer(int64_t expected_frames)
    : expected_(expected_frames) {}

void OutputSequencer::BeginCall(int64_t offset, int64_t start_frame) {
  offset_ = offset - start_frame;
  next_local_ = start_frame;
  ++calls_;
}

absl::StatusOr<OutputSequencer::Accepted> OutputSequencer::Add(
    int64_t first_frame, int64_t count) {
  if (first_frame != next_local_ || count < 0) {
    if (first_frame < next_local_) {
      ++out_of_order_;
    } else {
      ++gaps_;
    }
    return absl::InternalError(
        absl::StrCat("output block of ", count, " frames at frame ",
                     first_frame, " of this call, expected frame ", next_local_,
                     " (output must be contiguous)"));
  }
  const int64_t first = offset_ + first_frame;
  if (first > next_output_) {
    ++gaps_;
    return absl::InternalError(absl::StrCat("output resumes at frame ", first,
                                            " but frame ", next_output_,
                                            " was never received"));
  }
  Accepted a;
  a.skip = std::min(count, next_output_ - first);
  a.count = count - a.skip;
  a.first = first + a.skip;
  if (expected_ >= 0 && a.count > expected_ - next_output_) {
    return absl::InternalError(
        absl::StrCat("output block of ", count, " frames at frame ", first,
                     " goes past the ", expected_, " frames of the stream"));
  }
  next_local_ += count;
  duplicates_ += a.skip;
  next_output_ += a.count;
  return a;
}

v1::PoseBlock SliceBlock(const v1::PoseBlock& block, int64_t skip,
                         int64_t count, int64_t first, int num_joints) {
  v1::PoseBlock out;
  out.set_first_frame(static_cast<uint64_t>(first));
  out.set_frame_count(static_cast<uint32_t>(count));
  const int64_t per = int64_t{num_joints} * 4;
  if ((skip + count) * per <= block.rotations_size() &&
      (skip + count) * 3 <= block.hips_translations_size()) {
    out.mutable_rotations()->Add(
        block.rotations().begin() + skip * per,
        block.rotations().begin() + (skip + count) * per);
    out.mutable_hips_translations()->Add(
        block.hips_translations().begin() + skip * 3,
        block.hips_translations().begin() + (skip + count) * 3);
  }
  return out;
}

}  // namespace gestyle::client
