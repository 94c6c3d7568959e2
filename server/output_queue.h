// A stream's output waiting to be written: the queued responses, their
// bytes counted against --max-unsent-bytes, and which one may be written
// next (one write in flight per stream: gRPC's callback API allows no
// more). Frames queued while a write is in flight are coalesced into the
// last message not yet being written, so a slow client gets fewer, larger
// messages (see shared/notes/grpc-streaming.md: messages, not bytes, cost).
//
// Not thread-safe: the reactor guards its queue with its call's mutex. No
// gRPC here, so the accounting is tested on its own (output_queue_test).
#ifndef GESTYLE_SERVER_OUTPUT_QUEUE_H_
#define GESTYLE_SERVER_OUTPUT_QUEUE_H_

#include <cstdint>
#include <deque>
#include <utility>

#include "absl/container/inlined_vector.h"
#include "absl/time/time.h"
#include "gestyle/v1/gestyle.pb.h"

namespace gestyle::server {

// Runs of output frames whose input arrived together: (arrival, frames).
using FrameArrivals = absl::InlinedVector<std::pair<absl::Time, int64_t>, 2>;

// Moves the frames of `from` (count, rotations, translations, time codes)
// to the end of `to`; an empty `to` takes `from` whole, first_frame too.
// `from` must continue `to` (the caller's frames are contiguous).
void AppendPoseBlock(v1::PoseBlock&& from, v1::PoseBlock* to);

// A message waiting to be written (the front one may be being written).
struct PendingWrite {
  v1::StylizeResponse response;
  int64_t bytes = 0;          // its serialized size, counted in unsent_bytes
  absl::Time handed_over;     // first queued
  absl::Time first_received;  // read of the oldest block it holds output of
  FrameArrivals arrivals;     // of the input of each frame it holds
};

class OutputQueue {
 public:
  // Past `max_coalesced_frames` frames a queued message takes no more, so
  // no single message grows large.
  explicit OutputQueue(int64_t max_unsent_bytes,
                       int max_coalesced_frames = kMaxCoalescedFrames);

  static constexpr int kMaxCoalescedFrames = 512;

  // Queues `response`, coalescing frames into the last queued message that
  // is not being written. False (and `response` dropped) once Close()d.
  bool Push(v1::StylizeResponse response, absl::Time now,
            absl::Time first_received, FrameArrivals arrivals);

  // The message to write next, now in flight; nullptr while one is in
  // flight or nothing is queued.
  const PendingWrite* StartNext();
  // The write in flight completed: it leaves the queue (and its bytes the
  // count) and is returned, for the caller's metrics.
  PendingWrite CompleteWrite();

  // No more output is taken (the client went away, or stopped reading).
  void Close() { closed_ = true; }
  // Frees every message not being written.
  void DropWaiting();

  bool write_in_flight() const { return in_flight_; }
  bool empty() const { return writes_.empty(); }
  bool closed() const { return closed_; }
  size_t size() const { return writes_.size(); }
  const PendingWrite& back() const { return writes_.back(); }
  int64_t unsent_bytes() const { return unsent_bytes_; }
  int64_t max_unsent_bytes() const { return max_unsent_bytes_; }
  // Backpressure: past the bound the stream stops reading, and reads on
  // once half of it has gone out.
  bool over_limit() const { return unsent_bytes_ > max_unsent_bytes_; }
  bool drained() const { return unsent_bytes_ <= max_unsent_bytes_ / 2; }

 private:
  const int64_t max_unsent_bytes_;
  const int max_coalesced_frames_;
  std::deque<PendingWrite> writes_;
  int64_t unsent_bytes_ = 0;  // the sum of writes_' bytes
  bool in_flight_ = false;    // writes_.front() is being written
  bool closed_ = false;
};

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_OUTPUT_QUEUE_H_
