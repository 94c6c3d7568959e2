// One bidirectional Stylize stream: read -> infer (on the worker pool) ->
// write, with one write in flight, outputs coalesced while a write is
// pending, Finish exactly once after the last write, deleted in OnDone.
//
// Backpressure: once more than ServiceOptions::max_unsent_bytes of output
// wait to be written, the next message is not read until half of it has
// gone out, so a client that stops reading stops the server reading (its
// input then waits in the HTTP/2 window). A stream whose write makes no
// progress for --idle-timeout is cancelled with RESOURCE_EXHAUSTED "client
// stopped reading", which frees its slot and its queued output. A pose block
// whose bytes and output pass ServiceOptions::max_stream_bytes is refused
// before any work, and each block is freed as soon as it is processed, so a
// stream holds at most about max_unsent_bytes + max_stream_bytes.
#ifndef GESTYLE_SERVER_STYLIZE_REACTOR_H_
#define GESTYLE_SERVER_STYLIZE_REACTOR_H_

#include <cstdint>
#include <deque>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Geometry"
#include "absl/base/thread_annotations.h"
#include "absl/container/inlined_vector.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/v1/gestyle.grpc.pb.h"
#include "gestyle/wire/stream.h"

namespace gestyle::server {

class GestyleServiceImpl;
struct ExpiredCall;  // service.h
struct NamedModel;

// Runs of output frames whose input arrived together: (arrival, frames).
using FrameArrivals = absl::InlinedVector<std::pair<absl::Time, int64_t>, 2>;

class StylizeReactor final
    : public grpc::ServerBidiReactor<v1::StylizeRequest, v1::StylizeResponse> {
 public:
  StylizeReactor(GestyleServiceImpl* service,
                 grpc::CallbackServerContext* context);

  void Start();  // begins reading the config
  void Reject(
      const grpc::Status& why);  // finishes at once (e.g. too many streams)
  // Called by the service's reaper, under its lock. Finishes the stream
  // with DEADLINE_EXCEEDED if it has received nothing for `timeout` with no
  // output pending (on a worker), and has it cancelled with
  // RESOURCE_EXHAUSTED if a write has made no progress for `timeout` (the
  // client stopped reading): that call goes to `cancels`, which the reaper
  // cancels once it has released its lock (ExpiredCall, service.h). No call
  // is ended on the reaper's thread here.
  void ExpireIfIdle(absl::Time now, absl::Duration timeout,
                    std::vector<ExpiredCall>* cancels);

  void OnReadDone(bool ok) override;
  void OnWriteDone(bool ok) override;
  void OnCancel() override;
  void OnDone() override;

 private:
  // Run on the worker pool; each ends by reading the next message or
  // finishing. At most one of {a read, a task} is outstanding, so request_
  // and session_ are never touched concurrently.
  void Configure();
  void ProcessBlock();
  void FlushSegment();
  void FlushTail();
  // The end of a stream that went idle (ExpireIfIdle, which has claimed the
  // task slot): the frames the session holds go out first, edge-padded as
  // at a flush, and the DEADLINE_EXCEEDED status says how many (or how many
  // were dropped, and why, when they could not be made).
  void FlushIdle(std::string idle_message);

  // Configure's work: checks the config, opens the session (not in echo
  // mode) and queues the ready message; an error is the status the stream
  // finishes with. OpenSession resolves the style and creates the session.
  absl::Status ApplyConfig();
  absl::Status OpenSession(const v1::StreamConfig& config,
                           const wire::StreamSettings& settings);

  // Appends output frames to the write queue; `block` must be contiguous
  // with anything already queued.
  void Enqueue(v1::StylizeResponse response);
  void RequestFinish(const grpc::Status& status);
  void ReadNext();
  // Starts the read of the next message; the caller has counted itself in
  // reads_starting_ under mu_, which holds off every Finish until the read
  // has started.
  void StartReadGuarded();
  // Queues `task` on the stream pool, recording the queue's depth.
  void Submit(void (StylizeReactor::*task)());
  // Starts the write of writes_.front(); under mu_, with the write then
  // started by the caller once mu_ is released.
  const v1::StylizeResponse* BeginWriteLocked()
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Copies every ready frame of the session into `out` (wire joint order).
  void DrainSession(v1::PoseBlock* out);
  // Echo mode: holds the block's frames and moves each finished batch of
  // model::kFramesPerTokenStride frames into `out`, so that echo writes the
  // messages a real stream at the model rate would (one batch per token
  // stride, its first frame held kFramesPerTokenStride - 1 frames: the
  // latency echo states), only without the model work.
  void EchoBlock(const v1::PoseBlock& block, v1::PoseBlock* out);
  void ReleaseEcho(v1::PoseBlock* out);  // the frames held, at the end
  // Echo mode: ServiceOptions::echo_work_us of CPU for each of `frames`.
  void SpendEchoWork(int64_t frames) const;

  GestyleServiceImpl* const service_;
  grpc::CallbackServerContext* const context_;
  const std::string peer_;  // for the log lines
  const int64_t stream_id_;
  const absl::Time started_;
  std::string style_id_;  // set by Configure
  // The model the stream runs (StreamConfig.model), set by OpenSession.
  const NamedModel* model_ = nullptr;
  std::string request_id_;  // StreamConfig.request_id, for the log lines
  double input_fps_ = 0;    // the stream's rate, for the time codes

  v1::StylizeRequest request_;
  std::optional<stylize::StreamSession> session_;
  std::vector<int> wire_to_joint_;  // wire joint i -> skeleton joint
  // Output wire joint i -> output skeleton joint: the input's, then any
  // joints the session adds (wire::SetOutputLayout).
  std::vector<int> out_wire_to_joint_;
  // StreamConfig.quaternion_order, for every block in and out.
  v1::QuaternionOrder quaternion_order_ = v1::QUATERNION_ORDER_WXYZ;
  std::vector<Eigen::Quaterniond> frame_rotations_;
  v1::PoseBlock echo_held_;  // echo mode: frames of the batch not yet due
  int num_joints_ = 0;
  int64_t next_input_frame_ = 0;  // absolute (StreamConfig.start_frame)
  int64_t first_frame_ = 0;       // StreamConfig.start_frame
  int64_t frames_sent_ = 0;       // output frames drained, for the log
  // Absolute index of the current segment's first frame: first_frame_, then
  // the frame after each Flush (the session restarts there).
  int64_t segment_first_ = 0;
  absl::Time block_received_;  // of the message being processed
  // For gestyle_frame_residence_seconds: the input blocks whose frames have
  // no output yet, as (one past the block's last absolute frame, its
  // arrival), oldest first; and the runs of output frames drained since the
  // last Enqueue, as (arrival of their input, frame count). Both are the
  // stream's tasks' own (tasks never overlap), so unguarded.
  std::deque<std::pair<int64_t, absl::Time>> arrivals_;
  FrameArrivals drained_arrivals_;
  bool configured_ = false;

  // A message waiting to be written (the front one: being written).
  struct PendingWrite {
    v1::StylizeResponse response;
    int64_t bytes = 0;          // serialized size counted in unsent_bytes_
    absl::Time handed_over;     // first enqueued
    absl::Time first_received;  // read of the oldest block it holds output of
    FrameArrivals arrivals;     // of the input of each frame it holds
  };

  absl::Mutex mu_;
  std::deque<PendingWrite> writes_ ABSL_GUARDED_BY(mu_);
  int64_t unsent_bytes_ ABSL_GUARDED_BY(mu_) = 0;  // sum of writes_' bytes
  absl::Time write_started_ ABSL_GUARDED_BY(mu_);  // of the front write
  // No read outstanding because unsent_bytes_ passed the bound; OnWriteDone
  // resumes reading.
  bool read_paused_ ABSL_GUARDED_BY(mu_) = false;
  bool stall_cancelled_ ABSL_GUARDED_BY(mu_) = false;
  // When the write in flight started, or the last one completed.
  absl::Time last_write_progress_ ABSL_GUARDED_BY(mu_);
  bool write_in_flight_ ABSL_GUARDED_BY(mu_) = false;
  bool task_running_ ABSL_GUARDED_BY(mu_) = false;
  // Threads between deciding to read and StartRead returning (a count: the
  // read it starts may complete, and the next be started, before the first
  // thread retakes mu_). No Finish while it is above 0.
  int reads_starting_ ABSL_GUARDED_BY(mu_) = 0;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  bool finish_pending_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  grpc::Status final_status_ ABSL_GUARDED_BY(mu_);
  grpc::Status sent_status_ ABSL_GUARDED_BY(mu_);  // what Finish was given
  absl::Time last_activity_ ABSL_GUARDED_BY(mu_);
};

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_STYLIZE_REACTOR_H_
