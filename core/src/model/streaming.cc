#include "gestyle/model/streaming.h"

#include <algorithm>
#include <cassert>
#include <cstdint>
#include <vector>

#include "gestyle/model/tokens.h"

namespace gestyle::model {

LayerStepper::LayerStepper(const Layer& layer, int64_t max_push,
                           bool feeds_next)
    : layer_(layer) {
  assert(max_push >= 1 && "LayerStepper max_push");
  const LayerShape& s = layer.shape;
  // After a Step, the columns kept are those of the first output not made,
  // which is not ready: fewer than its window. A Push adds at most max_push
  // and Finish the trail; the lead comes with the first Push.
  const int64_t columns = s.lead() + s.Window() + max_push + s.trail();
  buffer_ = Mat::Zero(s.in_channels, columns);
  max_step_ = s.upsample() ? 2 * columns : columns / s.stride + 1;
  out_ = Mat::Zero(s.out_channels, feeds_next ? 0 : max_step_);
}

int64_t LayerStepper::Available() const {
  if (inputs_ == 0) return 0;
  return shape().lead() + inputs_ + (finished_ ? shape().trail() : 0);
}

int64_t LayerStepper::Total() const {
  return finished_ ? shape().OutputLength(inputs_) : INT64_MAX;
}

bool LayerStepper::Makes(int64_t out) const {
  return out < Total() &&
         shape().FirstPadded(out) + shape().Window() <= Available();
}

void LayerStepper::Push(const ConstMatRef& columns) {
  assert(columns.rows() == shape().in_channels && "LayerStepper::Push");
  PushSlot(columns.cols()) = columns;
  Commit(columns.cols());
}

MatRef LayerStepper::PushSlot(int64_t n) {
  assert(!finished_ && stepped_ && n >= 1 && "LayerStepper::PushSlot");
  if (inputs_ == 0) {
    first_ = 0;
    size_ = shape().lead();
  }
  assert(size_ + n + shape().trail() <= buffer_.cols() &&
         "LayerStepper buffer");
  return Buffer().middleCols(size_, n);
}

void LayerStepper::Commit(int64_t n) {
  if (inputs_ == 0) layer_.FillLead(Buffer());
  size_ += n;
  inputs_ += n;
  stepped_ = false;
}

void LayerStepper::Finish() {
  assert(!finished_ && "LayerStepper::Finish twice");
  finished_ = true;
  if (inputs_ == 0) return;
  // The trail follows the last input, which is still buffered: the output
  // that reads it is not made yet (its window reaches into the trail).
  layer_.FillTrail(Buffer(), size_);
  size_ += shape().trail();
}

bool LayerStepper::Ready() const { return Makes(outputs_); }

int64_t LayerStepper::Step() { return StepInto(nullptr); }

int64_t LayerStepper::StepInto(LayerStepper* next) {
  stepped_ = true;
  made_ = 0;
  while (Makes(outputs_ + made_)) ++made_;
  if (made_ == 0) return 0;
  assert(made_ <= max_step_ && (next != nullptr || made_ <= out_.cols()) &&
         "LayerStepper output buffer");
  const LayerShape& s = shape();
  const int64_t from = s.FirstPadded(outputs_) - first_;
  const int64_t to = s.FirstPadded(outputs_ + made_ - 1) + s.Window() - first_;
  Eigen::Map<Mat> buffer = Buffer();
  const auto window = buffer.middleCols(from, to - from);
  if (next != nullptr) {
    assert(next->shape().in_channels == s.out_channels && "StepInto");
    layer_.Forward(window, outputs_, next->PushSlot(made_));
    next->Commit(made_);
  } else {
    layer_.Forward(window, outputs_, out_.leftCols(made_));
  }
  outputs_ += made_;
  // Drop the columns no output still to come reads (a few: the rest of the
  // next output's window).
  const int64_t drop = std::min(s.FirstPadded(outputs_) - first_, size_);
  if (drop > 0) {
    const int64_t keep = size_ - drop;
    for (int64_t c = 0; c < keep; ++c) buffer.col(c) = buffer.col(drop + c);
    first_ += drop;
    size_ = keep;
  }
  const int64_t made = made_;
  if (next != nullptr) made_ = 0;  // they are next's input, not made()
  return made;
}

void LayerStepper::MoveBuffer(float* work) {
  float* const from = Buffer().data();
  float* const to = work != nullptr ? work : buffer_.data();
  if (to == from) return;
  // Columns [0, size_) are the kept ones, contiguous (column-major).
  std::copy_n(from, size_ * buffer_.rows(), to);
  work_ = work;
}

void LayerStepper::Reset() {
  first_ = 0;
  size_ = 0;
  inputs_ = 0;
  outputs_ = 0;
  finished_ = false;
  stepped_ = true;
  made_ = 0;
}

TokenStepper::TokenStepper(int64_t max_push, int window)
    : latents_(Mat::Zero(kLatentDim, max_push + kTokenLatents)),
      ring_(Mat::Zero(kTokenDim, 2 * window)),
      window_(window) {
  assert(max_push >= 1 && window >= 1 && "TokenStepper sizes");
}

void TokenStepper::Push(const ConstMatRef& latents) {
  assert(!finished_ && latents.rows() == kLatentDim &&
         latents.cols() + kTokenLatents <= latents_.cols() &&
         "TokenStepper::Push");
  const Eigen::Index ring = latents_.cols();
  for (Eigen::Index c = 0; c < latents.cols(); ++c) {
    // The oldest latent still read is the next token's first.
    assert(latents_in_ - tokens_ * kTokenStride < ring &&
           "TokenStepper latent ring");
    latents_.col(static_cast<Eigen::Index>(latents_in_++ % ring)) =
        latents.col(c);
  }
  Make();
}

void TokenStepper::Finish() {
  finished_ = true;
  Make();
}

void TokenStepper::Make() {
  const int64_t total = finished_ ? TokenCount(latents_in_) : INT64_MAX;
  const Eigen::Index ring = latents_.cols();
  while (tokens_ < total) {
    const int64_t n = tokens_;
    const int64_t last = finished_
                             ? std::min(LastLatentOfToken(n), latents_in_ - 1)
                             : LastLatentOfToken(n);
    if (last >= latents_in_) return;
    const auto slot = static_cast<Eigen::Index>(n % window_);
    auto token = ring_.col(slot);
    for (int j = 0; j < kTokenLatents; ++j) {
      const int64_t idx = std::min(n * kTokenStride + j, last);
      token.segment(j * kLatentDim, kLatentDim) =
          latents_.col(static_cast<Eigen::Index>(idx % ring));
    }
    ring_.col(slot + window_) = token;
    ++tokens_;
  }
}

ConstMatRef TokenStepper::Tokens(int64_t first, int64_t n) const {
  assert(n >= 1 && first >= 0 && first + n <= tokens_ &&
         tokens_ - first <= window_ && "TokenStepper::Tokens");
  return ring_.middleCols(static_cast<Eigen::Index>(first % window_),
                          static_cast<Eigen::Index>(n));
}

void TokenStepper::Reset() {
  latents_in_ = 0;
  finished_ = false;
  tokens_ = 0;
}

MergeStepper::MergeStepper(Geometry geometry)
    : geometry_(geometry),
      ring_(Mat::Zero(kTokenDim, kRing)),
      window_(Mat::Zero(kTokenDim, 2)),
      merged_(Mat::Zero(kLatentDim, 2 * kTokenStride + 1)),
      out_(Mat::Zero(kLatentDim, kTokenLatents)) {}

ConstMatRef MergeStepper::Push(const ConstMatRef& token, int64_t latents) {
  assert(final_tokens_ < 0 && token.rows() == kTokenDim && token.cols() == 1 &&
         "MergeStepper::Push");
  ring_.col(static_cast<Eigen::Index>(tokens_ % kRing)) = token;
  ++tokens_;
  // Latents whose last token (LastTokenOfLatent) this one is.
  const int64_t end = geometry_ == Geometry::kCausal
                          ? tokens_ * kTokenStride + kTokenStride
                          : tokens_ * kTokenStride;
  return Make(std::min(end, latents));
}

ConstMatRef MergeStepper::Finish(int64_t latents) {
  assert(TokenCount(latents) == tokens_ && "MergeStepper::Finish");
  final_tokens_ = tokens_;
  return Make(latents);
}

ConstMatRef MergeStepper::Make(int64_t end) {
  const int64_t first_made = made_;
  for (; made_ < end; ++made_) {
    const int64_t k = made_;
    // Tokens covering latent k: ceil((k - 3) / 2) .. floor(k / 2), clamped
    // to those that exist (the causal geometry reads the first alone).
    const int64_t first = FirstTokenOfLatent(k);
    const auto slot = static_cast<Eigen::Index>(first % kRing);
    if (geometry_ == Geometry::kCausal) {
      // Merge's causal latent: the oldest covering token's slot, as is.
      const auto j = static_cast<Eigen::Index>(k - first * kTokenStride);
      out_.col(static_cast<Eigen::Index>(k - first_made)) =
          ring_.col(slot).segment(j * kLatentDim, kLatentDim);
      continue;
    }
    const int64_t last = std::min(tokens_ - 1, LastTokenOfLatent(k));
    const auto w = static_cast<Eigen::Index>(last - first + 1);
    for (Eigen::Index i = 0; i < w; ++i) {
      window_.col(i) =
          ring_.col(static_cast<Eigen::Index>((first + i) % kRing));
    }
    const auto local = static_cast<Eigen::Index>(k - first * kTokenStride);
    const Eigen::Index length =
        local < kTokenStride * w ? kTokenStride * w : kTokenStride * w + 1;
    Merge(window_.leftCols(w), merged_.leftCols(length), geometry_);
    out_.col(static_cast<Eigen::Index>(k - first_made)) = merged_.col(local);
  }
  return out_.leftCols(static_cast<Eigen::Index>(made_ - first_made));
}

void MergeStepper::Reset() {
  tokens_ = 0;
  final_tokens_ = -1;
  made_ = 0;
}

class StackStepper::InWorkMemory {
 public:
  InWorkMemory(std::vector<LayerStepper>& layers, int64_t floats,
               StackWorkspace& memory)
      : layers_(layers) {
    memory.Reserve(floats);
    float* work = memory.data();
    for (LayerStepper& l : layers_) {
      l.MoveBuffer(work);
      work += l.work_size();
    }
  }
  ~InWorkMemory() {
    for (LayerStepper& l : layers_) l.MoveBuffer(nullptr);
  }
  InWorkMemory(const InWorkMemory&) = delete;
  InWorkMemory& operator=(const InWorkMemory&) = delete;

 private:
  std::vector<LayerStepper>& layers_;
};

StackStepper::StackStepper(absl::Span<const Layer> stack, int64_t max_push) {
  layers_.reserve(stack.size());
  for (size_t i = 0; i < stack.size(); ++i) {
    // Every layer but the last writes into the next one's buffer (Push).
    layers_.emplace_back(stack[i], max_push,
                         /*feeds_next=*/i + 1 < stack.size());
    max_push = layers_.back().max_step();
  }
}

int64_t StackStepper::LastInput(int64_t out) const {
  for (size_t i = layers_.size(); i-- > 0;) out = layers_[i].LastInput(out);
  return out;
}

// Each layer writes its outputs straight into the next one's buffer
// (StepInto): no copy between layers, and with many streams no buffer
// between them to come in from memory at every token. A layer without new
// input makes nothing (its Step already made all it could), but stepping it
// clears what it made last time.
ConstMatRef StackStepper::Push(const ConstMatRef& columns,
                               StackWorkspace& work) {
  const InWorkMemory in_work_memory(layers_, work_size(), work);
  layers_[0].Push(columns);
  for (size_t i = 0; i < layers_.size(); ++i) {
    layers_[i].StepInto(i + 1 < layers_.size() ? &layers_[i + 1] : nullptr);
  }
  return layers_.back().made();
}

ConstMatRef StackStepper::Finish(StackWorkspace& work) {
  const InWorkMemory in_work_memory(layers_, work_size(), work);
  for (size_t i = 0; i < layers_.size(); ++i) {
    layers_[i].Finish();
    layers_[i].StepInto(i + 1 < layers_.size() ? &layers_[i + 1] : nullptr);
  }
  return layers_.back().made();
}

void StackStepper::Reset() {
  for (LayerStepper& l : layers_) l.Reset();
}

int64_t StackStepper::work_size() const {
  int64_t n = 0;
  for (const LayerStepper& l : layers_) n += l.work_size();
  return n;
}

int64_t StackStepper::buffer_size() const {
  int64_t n = 0;
  for (const LayerStepper& l : layers_) n += l.buffer_size();
  return n;
}

}  // namespace gestyle::model
