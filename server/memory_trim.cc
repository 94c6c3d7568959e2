#include "memory_trim.h"

#include <malloc.h>

#include <algorithm>
#include <utility>

#include "absl/time/clock.h"
#include "log.h"

namespace gestyle::server {

MemoryTrimmer::MemoryTrimmer(absl::Duration interval,
                             absl::AnyInvocable<int64_t() const> open_streams)
    : interval_(interval),
      open_streams_(std::move(open_streams)),
      thread_([this] { Loop(); }) {}

MemoryTrimmer::~MemoryTrimmer() {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  thread_.join();
  absl::MutexLock lock(&mu_);
  LogEvent("memory_trims",
           {{"trims", trims_},
            {"interval_seconds", absl::ToDoubleSeconds(interval_)},
            {"longest_ms", absl::ToDoubleMilliseconds(longest_)}});
}

int64_t MemoryTrimmer::checks() const {
  absl::MutexLock lock(&mu_);
  return checks_;
}

int64_t MemoryTrimmer::trims() const {
  absl::MutexLock lock(&mu_);
  return trims_;
}

void MemoryTrimmer::Loop() {
  // Streams ran since the last trim: the next idle reading trims.
  bool busy = false;
  absl::MutexLock lock(&mu_);
  while (!stopping_) {
    mu_.AwaitWithTimeout(absl::Condition(&stopping_), interval_);
    if (stopping_) break;
    ++checks_;
    if (open_streams_() > 0) {
      busy = true;
      continue;
    }
    if (!busy) continue;
    busy = false;
    // Not under mu_, so that the destructor waits for one trim at most.
    mu_.Unlock();
    const absl::Time start = absl::Now();
    malloc_trim(0);
    const absl::Duration took = absl::Now() - start;
    mu_.Lock();
    ++trims_;
    longest_ = std::max(longest_, took);
  }
}

}  // namespace gestyle::server
