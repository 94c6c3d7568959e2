// Echo mode (--echo): the transport-only session for measuring the serving
// ceiling. Poses come back unchanged, with no model work, in the messages a
// real stream at the model rate would write: one batch per token stride
// (model::kFramesPerTokenStride frames counted from the segment's start),
// its first frame held kFramesPerTokenStride - 1 frames, the latency echo
// states. --echo-work-us stands in for the model's CPU per frame.
#ifndef GESTYLE_SERVER_ECHO_SESSION_H_
#define GESTYLE_SERVER_ECHO_SESSION_H_

#include <cstdint>

#include "reactor_session.h"

namespace gestyle::server {

class EchoSession final : public ReactorSession {
 public:
  // `num_joints`: the rotations per frame; `work_us`: CPU per frame echoed.
  EchoSession(int64_t start_frame, double input_fps, int num_joints,
              double work_us);

  // The latency echo states, in frames.
  static int LatencyFrames();

  absl::Status PushBlock(const v1::PoseBlock& block, absl::Time received,
                         stylize::StreamWorkspace& work,
                         v1::PoseBlock* out) override;
  absl::Status EndStream(absl::Time received, stylize::StreamWorkspace& work,
                         v1::PoseBlock* out) override;
  absl::Status EndIdle(absl::Time received, stylize::StreamWorkspace& work,
                       v1::PoseBlock* out, int64_t* held) override;

 private:
  absl::Status FlushSegment(absl::Time received, stylize::StreamWorkspace& work,
                            v1::PoseBlock* out) override;
  // The frames held out, after their work.
  void Release(v1::PoseBlock* out);
  // work_us_ of CPU for each of `frames`.
  void SpendWork(int64_t frames) const;

  const int num_joints_;
  const double work_us_;
  v1::PoseBlock held_;  // the frames of the batch not yet due
};

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_ECHO_SESSION_H_
