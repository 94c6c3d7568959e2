#include "echo_session.h"

#include <time.h>

#include <utility>

#include "gestyle/model/config.h"

namespace gestyle::server {
namespace {

// CPU time the calling thread has used.
int64_t ThreadCpuNanos() {
  timespec now{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &now);
  return static_cast<int64_t>(now.tv_sec) * 1000000000 + now.tv_nsec;
}

}  // namespace

EchoSession::EchoSession(int64_t start_frame, double input_fps, int num_joints,
                         double work_us)
    : ReactorSession(start_frame, input_fps),
      num_joints_(num_joints),
      work_us_(work_us) {}

int EchoSession::LatencyFrames() { return model::kFramesPerTokenStride - 1; }

absl::Status EchoSession::PushBlock(const v1::PoseBlock& block,
                                    absl::Time /*received*/,
                                    stylize::StreamWorkspace& /*work*/,
                                    v1::PoseBlock* out) {
  const int64_t count = block.frame_count();
  const int rotation_floats = 4 * num_joints_;
  for (int64_t k = 0; k < count; ++k) {
    if (held_.frame_count() == 0) held_.set_first_frame(next_frame_);
    held_.set_frame_count(held_.frame_count() + 1);
    const auto rotations = block.rotations().begin() + k * rotation_floats;
    held_.mutable_rotations()->Add(rotations, rotations + rotation_floats);
    const auto hips = block.hips_translations().begin() + 3 * k;
    held_.mutable_hips_translations()->Add(hips, hips + 3);
    held_.add_time_codes(TimeCode(next_frame_));
    ++next_frame_;
    // A batch ends where the session's would: on the last frame of a token
    // stride, counted from the segment's start.
    if ((next_frame_ - segment_first_) % model::kFramesPerTokenStride == 0) {
      Release(out);
    }
  }
  return absl::OkStatus();
}

absl::Status EchoSession::FlushSegment(absl::Time /*received*/,
                                       stylize::StreamWorkspace& /*work*/,
                                       v1::PoseBlock* out) {
  Release(out);
  return absl::OkStatus();
}

absl::Status EchoSession::EndStream(absl::Time /*received*/,
                                    stylize::StreamWorkspace& /*work*/,
                                    v1::PoseBlock* out) {
  Release(out);
  return absl::OkStatus();
}

absl::Status EchoSession::EndIdle(absl::Time /*received*/,
                                  stylize::StreamWorkspace& /*work*/,
                                  v1::PoseBlock* out, int64_t* held) {
  *held = held_.frame_count();
  Release(out);
  return absl::OkStatus();
}

void EchoSession::Release(v1::PoseBlock* out) {
  SpendWork(held_.frame_count());
  frames_out_ += held_.frame_count();
  AppendPoseBlock(std::move(held_), out);
  held_.Clear();
}

void EchoSession::SpendWork(int64_t frames) const {
  if (work_us_ <= 0 || frames <= 0) return;
  // A busy loop, like the model's work: the thread stays on the CPU. It is
  // timed in the thread's CPU time, not wall time: a model's work is not cut
  // short when its thread is preempted, and on a loaded 2-core machine a
  // wall-clock loop would spend well under what it was asked to.
  const int64_t until =
      ThreadCpuNanos() +
      static_cast<int64_t>(work_us_ * 1000.0 * static_cast<double>(frames));
  while (ThreadCpuNanos() < until) {
  }
}

}  // namespace gestyle::server
