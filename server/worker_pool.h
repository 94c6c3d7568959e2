// A small fixed pool for model work, so that gRPC's two polling threads
// only move bytes (see shared/notes/grpc-streaming.md: work done inline in
// a reaction delays I/O for every stream).
//
// The service runs four: one for the streams' short per-message tasks; one
// for stream set-up (parsing a skeleton, building a style's bank); and two
// for batch work, whole clips (StylizeClip) and style registration, each
// with few threads, a bounded queue and a lower scheduling priority, so
// batch work can neither take the streams' threads nor their CPU.
#ifndef GESTYLE_SERVER_WORKER_POOL_H_
#define GESTYLE_SERVER_WORKER_POOL_H_

#include <deque>
#include <memory>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/any_invocable.h"
#include "absl/functional/function_ref.h"
#include "absl/synchronization/mutex.h"
#include "gestyle/stylize/stream_session.h"

namespace gestyle::server {

// What a pool thread owns and hands to each task it runs, as the task's
// argument (no thread_local: the task is given it): the scratch of the
// model's stream sessions, one per thread, so that every stream a thread
// runs works in the same warm memory (pure scratch, nothing in it outlives
// a call) and no stream carries its own.
struct WorkerContext {
  stylize::StreamWorkspace stream_work;
};

class WorkerPool {
 public:
  // `max_queued` bounds the tasks waiting for a thread (0: unbounded);
  // `nice` (0..19) lowers the threads' scheduling priority, as nice(1).
  explicit WorkerPool(int threads, int max_queued = 0, int nice = 0);
  ~WorkerPool();  // runs what is queued, then joins
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  using Task = absl::AnyInvocable<void(WorkerContext&) &&>;

  // Queues `task` (never refuses; for an unbounded pool), to run with its
  // thread's WorkerContext. Returns how many tasks were already waiting.
  int Submit(Task task);
  // Queues `task` unless max_queued tasks are already waiting; false (and
  // `task` dropped unrun) when the queue is full.
  bool TrySubmit(Task task);
  // The same for a task that needs no context.
  int Submit(absl::AnyInvocable<void() &&> task);
  bool TrySubmit(absl::AnyInvocable<void() &&> task);

  // Runs `task` now on the calling thread, one that does a short task
  // itself rather than wake a worker (a gRPC thread), with a context lent
  // from the pool's spares: one for each such thread running at once,
  // reused (the last returned first, so it is warm), never two tasks'.
  void RunHere(absl::FunctionRef<void(WorkerContext&)> task);

  int threads() const { return static_cast<int>(threads_.size()); }
  int max_queued() const { return max_queued_; }

 private:
  void Loop();

  const int max_queued_;
  const int nice_;
  absl::Mutex mu_;
  std::deque<Task> queue_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> threads_;
  // RunHere's contexts not lent now; apart from mu_, which the workers wait
  // on.
  absl::Mutex spare_mu_;
  std::vector<std::unique_ptr<WorkerContext>> spare_ ABSL_GUARDED_BY(spare_mu_);
};

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_WORKER_POOL_H_
