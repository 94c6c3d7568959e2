#include "worker_pool.h"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <utility>

namespace gestyle::server {

WorkerPool::WorkerPool(int threads, int max_queued, int nice)
    : max_queued_(max_queued), nice_(nice) {
  threads_.reserve(threads);
  for (int i = 0; i < threads; ++i) threads_.emplace_back([this] { Loop(); });
}

WorkerPool::~WorkerPool() {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  for (std::thread& t : threads_) t.join();
}

int WorkerPool::Submit(Task task) {
  absl::MutexLock lock(&mu_);
  queue_.push_back(std::move(task));
  return static_cast<int>(queue_.size()) - 1;
}

// A task without a context, as one that ignores it.
static WorkerPool::Task IgnoringContext(absl::AnyInvocable<void() &&> task) {
  return
      [task = std::move(task)](WorkerContext&) mutable { std::move(task)(); };
}

int WorkerPool::Submit(absl::AnyInvocable<void() &&> task) {
  return Submit(IgnoringContext(std::move(task)));
}

bool WorkerPool::TrySubmit(absl::AnyInvocable<void() &&> task) {
  return TrySubmit(IgnoringContext(std::move(task)));
}

void WorkerPool::RunHere(absl::FunctionRef<void(WorkerContext&)> task) {
  std::unique_ptr<WorkerContext> context;
  {
    absl::MutexLock lock(&spare_mu_);
    if (!spare_.empty()) {
      context = std::move(spare_.back());
      spare_.pop_back();
    }
  }
  if (context == nullptr) context = std::make_unique<WorkerContext>();
  task(*context);
  absl::MutexLock lock(&spare_mu_);
  spare_.push_back(std::move(context));
}

bool WorkerPool::TrySubmit(Task task) {
  absl::MutexLock lock(&mu_);
  if (max_queued_ > 0 && static_cast<int>(queue_.size()) >= max_queued_) {
    return false;
  }
  queue_.push_back(std::move(task));
  return true;
}

void WorkerPool::Loop() {
  if (nice_ > 0) {
    // On Linux a thread's nice value is its own (PRIO_PROCESS with a tid).
    // Best effort: a failure leaves the thread at normal priority.
    setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), nice_);
  }
  // This thread's, lent to every task it runs.
  WorkerContext context;
  for (;;) {
    Task task;
    {
      absl::MutexLock lock(&mu_);
      auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        return stopping_ || !queue_.empty();
      };
      mu_.Await(absl::Condition(&ready));
      if (queue_.empty()) return;  // stopping and drained
      task = std::move(queue_.front());
      queue_.pop_front();
    }
    std::move(task)(context);
  }
}

}  // namespace gestyle::server
