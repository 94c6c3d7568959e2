#include "reactor_session.h"

#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "gestyle/wire/poses.h"

namespace gestyle::server {

absl::Status ReactorSession::EndSegment(absl::Time received,
                                        stylize::StreamWorkspace& work,
                                        v1::PoseBlock* out) {
  absl::Status status = FlushSegment(received, work, out);
  segment_first_ = next_frame_;
  return status;
}

ModelSession::ModelSession(stylize::StreamSession session, int64_t start_frame,
                           double input_fps, int num_joints,
                           std::vector<int> wire_to_joint,
                           std::vector<int> out_wire_to_joint,
                           v1::QuaternionOrder order,
                           LatencyHistogram* frame_latency)
    : ReactorSession(start_frame, input_fps),
      session_(std::move(session)),
      wire_to_joint_(std::move(wire_to_joint)),
      out_wire_to_joint_(std::move(out_wire_to_joint)),
      order_(order),
      frame_latency_(frame_latency),
      frame_rotations_(num_joints, Eigen::Quaterniond::Identity()) {}

absl::Status ModelSession::PushBlock(const v1::PoseBlock& block,
                                     absl::Time received,
                                     stylize::StreamWorkspace& work,
                                     v1::PoseBlock* out) {
  const int64_t count = block.frame_count();
  arrivals_.emplace_back(next_frame_ + count, received);
  for (int64_t k = 0; k < count; ++k) {
    const Eigen::Vector3d hips = wire::ReadFrame(
        block, k, wire_to_joint_, absl::MakeSpan(frame_rotations_), order_);
    if (absl::Status status = session_.Push(frame_rotations_, hips, work);
        !status.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("poses frame ", next_frame_, ": ", status.message()));
    }
    ++next_frame_;
    Drain(received, out);
  }
  return absl::OkStatus();
}

absl::Status ModelSession::FlushSegment(absl::Time received,
                                        stylize::StreamWorkspace& work,
                                        v1::PoseBlock* out) {
  if (next_frame_ == segment_first_) return absl::OkStatus();  // none held
  absl::Status status = session_.Finish(work);
  Drain(received, out);
  session_.Reset();
  return status;
}

absl::Status ModelSession::EndStream(absl::Time received,
                                     stylize::StreamWorkspace& work,
                                     v1::PoseBlock* out) {
  // A stream that ends right after a Flush has nothing left to finish (a
  // stream with no frames at all is still refused by Finish).
  if (next_frame_ == segment_first_ && segment_first_ != first_frame_) {
    return absl::OkStatus();
  }
  absl::Status status = session_.Finish(work);
  Drain(received, out);
  return status;
}

absl::Status ModelSession::EndIdle(absl::Time received,
                                   stylize::StreamWorkspace& work,
                                   v1::PoseBlock* out, int64_t* held) {
  // The input frames of this segment whose output was not sent yet.
  *held = next_frame_ - segment_first_ - session_.frames_out();
  if (*held <= 0) return absl::OkStatus();
  absl::Status made = session_.Finish(work);
  if (made.ok()) Drain(received, out);
  return made;
}

FrameArrivals ModelSession::TakeArrivals() {
  FrameArrivals taken = std::move(drained_arrivals_);
  drained_arrivals_.clear();
  return taken;
}

void ModelSession::DescribeLoss(std::string* message) const {
  if (frames_in() > frames_out_) {
    absl::StrAppend(message, " (the stream ends: the output of frames ",
                    first_frame_ + frames_out_, "..", next_frame_ - 1,
                    ", which were accepted and held, is not sent)");
  }
}

void ModelSession::Drain(absl::Time received, v1::PoseBlock* out) {
  const int64_t ready = session_.ready_frames();
  if (ready == 0) return;
  // Room for every frame at once, not one regrowth of each field per
  // doubling as AppendFrame adds them.
  wire::ReserveFrames(static_cast<int>(ready),
                      static_cast<int>(out_wire_to_joint_.size()), out);
  stylize::OutputFrame frame;
  uint64_t popped = 0;
  while (session_.Pop(&frame)) {
    ++popped;
    const int64_t index = segment_first_ + frame.index;
    if (out->frame_count() == 0) out->set_first_frame(index);
    // The arrival of this frame's input, for its residence time.
    while (arrivals_.size() > 1 && arrivals_.front().first <= index) {
      arrivals_.pop_front();
    }
    if (!arrivals_.empty()) {
      const absl::Time arrived = arrivals_.front().second;
      if (!drained_arrivals_.empty() &&
          drained_arrivals_.back().first == arrived) {
        ++drained_arrivals_.back().second;
      } else {
        drained_arrivals_.emplace_back(arrived, 1);
      }
    }
    out->add_time_codes(TimeCode(index));
    wire::AppendFrame(frame.rotations, frame.hips_translation,
                      out_wire_to_joint_, out, order_);
  }
  frames_out_ += static_cast<int64_t>(popped);
  // One clock read and one histogram update per drain, not per frame: the
  // frames of a drain became ready together, microseconds apart.
  if (popped > 0) {
    frame_latency_->Observe(absl::ToDoubleSeconds(absl::Now() - received),
                            popped);
  }
}

}  // namespace gestyle::server
