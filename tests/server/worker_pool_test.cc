// The worker pool's contexts (issue 33 item 3): each thread owns one and
// hands it to every task it runs, so the streams a thread runs share its
// scratch and two threads never do; RunHere lends a caller's thread one.
#include "worker_pool.h"

#include <set>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/time.h"
#include "gtest/gtest.h"

namespace gestyle::server {
namespace {

TEST(WorkerPoolTest, TheTasksOfAThreadGetItsContext) {
  std::vector<const WorkerContext*> seen;
  absl::Notification done;
  {
    WorkerPool pool(1);
    for (int i = 0; i < 3; ++i) {
      pool.Submit(
          [&seen](WorkerContext& context) { seen.push_back(&context); });
    }
    // A task without a context still runs, in order.
    pool.Submit([&done] { done.Notify(); });
  }  // runs what is queued, then joins
  EXPECT_TRUE(done.HasBeenNotified());
  ASSERT_EQ(seen.size(), 3u);
  EXPECT_EQ(seen[0], seen[1]);
  EXPECT_EQ(seen[1], seen[2]);
}

TEST(WorkerPoolTest, TwoThreadsNeverShareAContext) {
  absl::Mutex mu;
  std::set<const WorkerContext*> seen;
  absl::Notification started[2];  // outlives the pool's tasks
  {
    WorkerPool pool(2);
    // Both tasks run at once (each waits for the other to start), so on
    // two threads (the wait is bounded, so a pool that ran them on one
    // fails here rather than hangs).
    for (int i = 0; i < 2; ++i) {
      pool.Submit([&, i](WorkerContext& context) {
        {
          absl::MutexLock lock(&mu);
          seen.insert(&context);
        }
        started[i].Notify();
        started[1 - i].WaitForNotificationWithTimeout(absl::Seconds(30));
      });
    }
  }
  EXPECT_EQ(seen.size(), 2u);
}

TEST(WorkerPoolTest, RunHereLendsEachRunningCallerItsOwnContext) {
  WorkerPool pool(1);
  const WorkerContext* first = nullptr;
  const WorkerContext* inner = nullptr;
  pool.RunHere([&](WorkerContext& outer) {
    first = &outer;
    // A second caller while the first still holds its context.
    pool.RunHere([&](WorkerContext& context) { inner = &context; });
  });
  ASSERT_NE(first, nullptr);
  EXPECT_NE(inner, first);
  // Returned contexts are lent again, the last returned (the outer one)
  // first, so a caller's scratch stays warm instead of being made anew.
  const WorkerContext* again = nullptr;
  pool.RunHere([&](WorkerContext& context) { again = &context; });
  EXPECT_EQ(again, first);
}

}  // namespace
}  // namespace gestyle::server
