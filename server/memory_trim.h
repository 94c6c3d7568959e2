// Gives the heap's free pages back to the kernel once the server's streams
// have ended (issue 29 item 10).
//
// The server keeps freed memory for reuse (gestyle::KeepFreedMemory,
// gestyle/memory.h: glibc's trim threshold at 512 MiB), so that a request
// does not fault its buffers in afresh; glibc then never returns a page.
// Under a soak of 1000 streams opened and closed every minute, the resident
// size rose 7-13% in ten minutes while the heap in use between the runs
// stayed at 3.5 MB (glibc's malloc_stats; heaptrack: 164 KB not freed at
// exit, none of it per stream): not a leak, but each run's streams
// landing on pages the previous runs left scattered through glibc's
// arenas. Fewer arenas (MALLOC_ARENA_MAX=2) grew as much. A malloc_trim
// while streams run gave little back and held the arenas' locks up to
// 58 ms; one each time the server has gone idle costs no running stream
// anything, and the next load then starts from a compact heap (peak RSS
// -0.03% over six 400-stream runs of bench/soak.sh, +4.5% untrimmed).
#ifndef GESTYLE_SERVER_MEMORY_TRIM_H_
#define GESTYLE_SERVER_MEMORY_TRIM_H_

#include <cstdint>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/functional/any_invocable.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"

namespace gestyle::server {

class MemoryTrimmer {
 public:
  // Every `interval` (> 0), on a thread of its own, reads `open_streams`;
  // when it is 0 and was not at some reading since the last trim, calls
  // malloc_trim(0) (every whole free page back, the arenas' middle too;
  // the chunks stay for reuse). The destructor logs `memory_trims`: how
  // many, and the longest one's time.
  MemoryTrimmer(absl::Duration interval,
                absl::AnyInvocable<int64_t() const> open_streams);
  ~MemoryTrimmer();
  MemoryTrimmer(const MemoryTrimmer&) = delete;
  MemoryTrimmer& operator=(const MemoryTrimmer&) = delete;

  int64_t checks() const ABSL_LOCKS_EXCLUDED(mu_);  // readings so far
  int64_t trims() const ABSL_LOCKS_EXCLUDED(mu_);   // trims so far

 private:
  void Loop();

  const absl::Duration interval_;
  const absl::AnyInvocable<int64_t() const> open_streams_;
  mutable absl::Mutex mu_;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  int64_t checks_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t trims_ ABSL_GUARDED_BY(mu_) = 0;
  absl::Duration longest_ ABSL_GUARDED_BY(mu_);
  std::thread thread_;  // last: it starts once the rest is set
};

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_MEMORY_TRIM_H_
