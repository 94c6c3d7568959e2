// What a Stylize stream does with its frames, behind one small interface
// the reactor drives: the model's StreamSession (ModelSession, here) or
// echo mode's transport-only copy (EchoSession, echo_session.h). The
// reactor checks each message (order, sizes, contiguity) and owns the
// call's state; a session only turns checked blocks into output frames.
//
// A session is touched by one task at a time (the reactor's phases never
// run two), so it needs no lock.
#ifndef GESTYLE_SERVER_REACTOR_SESSION_H_
#define GESTYLE_SERVER_REACTOR_SESSION_H_

#include <cstdint>
#include <deque>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Geometry"
#include "absl/status/status.h"
#include "absl/time/time.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/v1/gestyle.pb.h"
#include "metrics.h"
#include "output_queue.h"

namespace gestyle::server {

class ReactorSession {
 public:
  // `start_frame`: the absolute index of the stream's first frame
  // (StreamConfig.start_frame); `input_fps` for the time codes.
  ReactorSession(int64_t start_frame, double input_fps)
      : first_frame_(start_frame),
        next_frame_(start_frame),
        segment_first_(start_frame),
        input_fps_(input_fps) {}
  virtual ~ReactorSession() = default;
  ReactorSession(const ReactorSession&) = delete;
  ReactorSession& operator=(const ReactorSession&) = delete;

  // A block the reactor has checked (it starts at next_frame() and holds
  // whole frames of the stream's joints), read at `received`: its output
  // frames that are ready go to the end of `out`. An error names the frame;
  // the frames before it were taken. Every call that makes frames works in
  // `work`, the scratch of the thread running it (server::WorkerContext).
  virtual absl::Status PushBlock(const v1::PoseBlock& block,
                                 absl::Time received,
                                 stylize::StreamWorkspace& work,
                                 v1::PoseBlock* out) = 0;
  // A Flush message: every held frame out (edge-padded, as at the end of a
  // clip), and the next frame starts a new segment.
  absl::Status EndSegment(absl::Time received, stylize::StreamWorkspace& work,
                          v1::PoseBlock* out);
  // Half-close: every held frame out.
  virtual absl::Status EndStream(absl::Time received,
                                 stylize::StreamWorkspace& work,
                                 v1::PoseBlock* out) = 0;
  // The stream went idle: the held frames out as at a Flush, if they can be
  // made; `*held` says how many there were.
  virtual absl::Status EndIdle(absl::Time received,
                               stylize::StreamWorkspace& work,
                               v1::PoseBlock* out, int64_t* held) = 0;

  // For gestyle_frame_residence_seconds: the input arrivals of the frames
  // output since the last call.
  virtual FrameArrivals TakeArrivals() { return {}; }
  // What a stream that fails now loses, appended to its error (issue 32
  // item 4: never drop held frames silently).
  virtual void DescribeLoss(std::string* /*message*/) const {}

  int64_t next_frame() const { return next_frame_; }
  int64_t frames_in() const { return next_frame_ - first_frame_; }
  int64_t frames_out() const { return frames_out_; }

 protected:
  // EndSegment's work before the segment restarts.
  virtual absl::Status FlushSegment(absl::Time received,
                                    stylize::StreamWorkspace& work,
                                    v1::PoseBlock* out) = 0;
  double TimeCode(int64_t frame) const {
    return static_cast<double>(frame) / input_fps_;
  }

  const int64_t first_frame_;
  int64_t next_frame_;      // absolute index of the next input frame
  int64_t frames_out_ = 0;  // output frames made, for the log
  // Absolute index of the current segment's first frame: first_frame_, then
  // the frame after each Flush (the session restarts there).
  int64_t segment_first_;
  const double input_fps_;
};

// The model's path: each frame through a StreamSession.
class ModelSession final : public ReactorSession {
 public:
  // `num_joints`: of the stream's skeleton; `wire_to_joint`: input wire
  // joint -> skeleton joint; `out_wire_to_joint`:
  // output wire joint -> output skeleton joint (wire::SetOutputLayout).
  // `frame_latency` gets each drain's latency from its block's read.
  ModelSession(stylize::StreamSession session, int64_t start_frame,
               double input_fps, int num_joints, std::vector<int> wire_to_joint,
               std::vector<int> out_wire_to_joint, v1::QuaternionOrder order,
               LatencyHistogram* frame_latency);

  absl::Status PushBlock(const v1::PoseBlock& block, absl::Time received,
                         stylize::StreamWorkspace& work,
                         v1::PoseBlock* out) override;
  absl::Status EndStream(absl::Time received, stylize::StreamWorkspace& work,
                         v1::PoseBlock* out) override;
  absl::Status EndIdle(absl::Time received, stylize::StreamWorkspace& work,
                       v1::PoseBlock* out, int64_t* held) override;
  FrameArrivals TakeArrivals() override;
  void DescribeLoss(std::string* message) const override;

 private:
  absl::Status FlushSegment(absl::Time received, stylize::StreamWorkspace& work,
                            v1::PoseBlock* out) override;
  // Copies every ready frame of the session into `out` (wire joint order).
  void Drain(absl::Time received, v1::PoseBlock* out);

  stylize::StreamSession session_;
  const std::vector<int> wire_to_joint_;
  const std::vector<int> out_wire_to_joint_;
  const v1::QuaternionOrder order_;
  LatencyHistogram* const frame_latency_;
  std::vector<Eigen::Quaterniond> frame_rotations_;
  // The input blocks whose frames have no output yet, as (one past the
  // block's last absolute frame, its arrival), oldest first; and the runs
  // of output frames drained since the last TakeArrivals.
  std::deque<std::pair<int64_t, absl::Time>> arrivals_;
  FrameArrivals drained_arrivals_;
};

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_REACTOR_SESSION_H_
