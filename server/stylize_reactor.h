// One bidirectional Stylize stream: read -> work (on the worker pool) ->
// write, with one write in flight, outputs coalesced while a write is
// pending (OutputQueue), Finish exactly once after the last write, deleted
// in OnDone. What the frames become is the session's (ReactorSession: the
// model's, or echo mode's); the reactor checks each message and keeps the
// call's state: one Phase, and Advance() under mu_ deciding what happens
// next (write, read or finish) after every event.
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
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/v1/gestyle.grpc.pb.h"
#include "gestyle/wire/stream.h"
#include "output_queue.h"
#include "reactor_session.h"
#include "worker_pool.h"

namespace gestyle::server {

class GestyleServiceImpl;
struct ExpiredCall;  // service.h
struct NamedModel;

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
  // The input side of the call. Output runs beside it (OutputQueue: one
  // write in flight); a requested end is final_status_, set once.
  enum class Phase {
    kReady,     // nothing outstanding: Advance reads next (or finishes)
    kReading,   // a read is outstanding or being started
    kWorking,   // a task owns request_ and the session (at most one runs)
    kPaused,    // backpressure: no read until the output has drained
    kFinished,  // Finish has been called: nothing more happens
  };
  // What Advance decided, done by Act once mu_ is released (gRPC's calls
  // are never made under mu_).
  struct Next {
    const v1::StylizeResponse* write = nullptr;  // to StartWrite
    bool read = false;  // StartReadGuarded (counted in reads_starting_)
    std::optional<grpc::Status> finish;  // to Finish with
  };
  // The one place that decides what happens next: the front write starts
  // when none is in flight; a requested end finishes once no write, task
  // or read start is outstanding; otherwise the next read starts when the
  // phase allows it.
  Next Advance() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Does `next`; `this` may be gone after a finish, so it is the last thing
  // its caller does.
  void Act(const Next& next) ABSL_LOCKS_EXCLUDED(mu_);

  // Tasks, run on the worker pool (or inline for a short block, with a
  // context the pool lends: WorkerPool::RunHere); each ends with Continue
  // (read on) or EndTask. The session's frames are made in the context's
  // StreamWorkspace.
  void Configure(WorkerContext& context);
  void ProcessBlock(WorkerContext& context);
  void FlushSegment(WorkerContext& context);
  void FlushTail(WorkerContext& context);
  // The end of a stream that went idle (ExpireIfIdle has set the phase to
  // kWorking): the frames the session holds go out first, edge-padded as at
  // a flush, and the DEADLINE_EXCEEDED status says how many (or how many
  // were dropped, and why, when they could not be made).
  void FlushIdle(WorkerContext& context, std::string idle_message);

  // The task is done with request_ (freed now, not at the next read: a
  // stream whose reads pause for backpressure would otherwise hold its last
  // input block too); the stream reads on.
  void Continue();
  // The task is done; with `finish`, the stream ends with it (unless an end
  // was requested before), as ToGrpc maps it.
  void EndTask(std::optional<absl::Status> finish);
  // Records the end `status` (the first one requested wins).
  void RequestEndLocked(const grpc::Status& status)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  bool ending() const ABSL_SHARED_LOCKS_REQUIRED(mu_) {
    return final_status_.has_value();
  }

  // Configure's work: checks the config, opens the session and queues the
  // ready message; an error is the status the stream finishes with.
  absl::Status ApplyConfig();
  // Resolves the model and the style and creates the model's session.
  absl::StatusOr<stylize::StreamSession> OpenModelSession(
      const v1::StreamConfig& config, const wire::StreamSettings& settings);

  // Queues a response (with the session's frames' arrivals) for writing.
  void Enqueue(v1::StylizeResponse response);
  // Starts the read of the next message; Advance has counted it in
  // reads_starting_, which holds off every Finish until the read has
  // started.
  void StartReadGuarded();
  // Queues `task` on the stream pool, recording the queue's depth.
  void Submit(void (StylizeReactor::*task)(WorkerContext&));

  GestyleServiceImpl* const service_;
  grpc::CallbackServerContext* const context_;
  const std::string peer_;  // for the log lines
  const int64_t stream_id_;
  const absl::Time started_;

  // The tasks' own (at most one runs, and none beside a read), so unguarded.
  std::string style_id_;  // set by Configure
  // The model the stream runs (StreamConfig.model), set by Configure.
  const NamedModel* model_ = nullptr;
  std::string request_id_;  // StreamConfig.request_id, for the log lines
  v1::StylizeRequest request_;
  std::unique_ptr<ReactorSession> session_;  // set once configured
  int num_joints_ = 0;                       // of the input skeleton
  absl::Time block_received_;                // of the message being processed

  absl::Mutex mu_;
  Phase phase_ ABSL_GUARDED_BY(mu_) = Phase::kReading;
  OutputQueue queue_ ABSL_GUARDED_BY(mu_);
  // Threads between deciding to read and StartRead returning (a count: the
  // read it starts may complete, and the next be started, before the first
  // thread retakes mu_). No Finish while it is above 0 (issue 29 item 1).
  int reads_starting_ ABSL_GUARDED_BY(mu_) = 0;
  std::optional<grpc::Status> final_status_ ABSL_GUARDED_BY(mu_);
  grpc::Status sent_status_ ABSL_GUARDED_BY(mu_);  // what Finish was given
  // Cancelled by the reaper because the client stopped reading: it sends
  // its own status.
  bool stall_cancelled_ ABSL_GUARDED_BY(mu_) = false;
  absl::Time write_started_ ABSL_GUARDED_BY(mu_);  // of the front write
  // When the write in flight started, or the last one completed.
  absl::Time last_write_progress_ ABSL_GUARDED_BY(mu_);
  absl::Time last_activity_ ABSL_GUARDED_BY(mu_);
};

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_STYLIZE_REACTOR_H_
