#include "output_queue.h"

#include <utility>

namespace gestyle::server {

void AppendPoseBlock(v1::PoseBlock&& from, v1::PoseBlock* to) {
  if (from.frame_count() == 0) return;
  if (to->frame_count() == 0) {
    to->Swap(&from);
    return;
  }
  to->set_frame_count(to->frame_count() + from.frame_count());
  to->mutable_rotations()->Add(from.rotations().begin(),
                               from.rotations().end());
  to->mutable_hips_translations()->Add(from.hips_translations().begin(),
                                       from.hips_translations().end());
  to->mutable_time_codes()->Add(from.time_codes().begin(),
                                from.time_codes().end());
  from.Clear();
}

OutputQueue::OutputQueue(int64_t max_unsent_bytes, int max_coalesced_frames)
    : max_unsent_bytes_(max_unsent_bytes),
      max_coalesced_frames_(max_coalesced_frames) {}

bool OutputQueue::Push(v1::StylizeResponse response, absl::Time now,
                       absl::Time first_received, FrameArrivals arrivals) {
  if (closed_) return false;
  const int64_t bytes = static_cast<int64_t>(response.ByteSizeLong());
  unsent_bytes_ += bytes;
  // The message being written is in gRPC's hands: never coalesce into it.
  const size_t writing = in_flight_ ? 1 : 0;
  if (response.has_frames() && writes_.size() > writing &&
      writes_.back().response.has_frames() &&
      static_cast<int>(writes_.back().response.frames().frame_count()) <
          max_coalesced_frames_) {
    PendingWrite& back = writes_.back();
    back.bytes += bytes;
    AppendPoseBlock(std::move(*response.mutable_frames()),
                    back.response.mutable_frames());
    back.arrivals.insert(back.arrivals.end(), arrivals.begin(), arrivals.end());
    return true;
  }
  writes_.push_back(
      {std::move(response), bytes, now, first_received, std::move(arrivals)});
  return true;
}

const PendingWrite* OutputQueue::StartNext() {
  if (in_flight_ || writes_.empty()) return nullptr;
  in_flight_ = true;
  return &writes_.front();
}

PendingWrite OutputQueue::CompleteWrite() {
  PendingWrite done = std::move(writes_.front());
  writes_.pop_front();
  unsent_bytes_ -= done.bytes;
  in_flight_ = false;
  return done;
}

void OutputQueue::DropWaiting() {
  const size_t keep = in_flight_ ? 1 : 0;
  while (writes_.size() > keep) {
    unsent_bytes_ -= writes_.back().bytes;
    writes_.pop_back();
  }
}

}  // namespace gestyle::server
