// Streaming execution of the auto-encoder's layer stacks (layers.h,
// Encoder::stack(), Decoder::stack()).
//
// A LayerStepper runs one layer over a sequence whose columns arrive in
// batches: it keeps the padded input columns that outputs still to come
// read, in a buffer sized at construction, and each Step makes every output
// whose receptive field has arrived, as one call of the layer's kernel over
// their windows. So a stack stepped over a whole sequence, in any batching,
// computes what ForwardStack computes (the same kernels on the same
// windows; a GEMM of another width may round the last bit differently), and
// output i exists as soon as input LastInput(i) has been pushed (or the
// input has ended), never later. Nothing allocates after construction; a
// stack works in its owner's StackWorkspace, sized once by the owner.
#ifndef GESTYLE_MODEL_STREAMING_H_
#define GESTYLE_MODEL_STREAMING_H_

#include <cstdint>
#include <vector>

#include "absl/types/span.h"
#include "gestyle/model/config.h"
#include "gestyle/model/layers.h"

namespace gestyle::model {

class LayerStepper {
 public:
  // `max_push`: the most columns one Push adds (>= 1). `feeds_next`: its
  // outputs only ever go to another stepper (StepInto), so it keeps no
  // output buffer, and Step without a `next` may not be called.
  LayerStepper(const Layer& layer, int64_t max_push, bool feeds_next = false);

  const LayerShape& shape() const { return layer_.shape; }
  // Receptive field and delay (LayerShape::LastInput, Delay).
  int64_t LastInput(int64_t out) const { return shape().LastInput(out); }
  int Delay() const { return shape().Delay(); }
  // Most outputs one Step makes.
  int64_t max_step() const { return max_step_; }

  // Appends input columns: in_channels x n with 1 <= n <= max_push.
  // Preconditions (asserted): not finished; Step was called since the last
  // Push.
  void Push(const ConstMatRef& columns);
  // Push in two steps, for a producer that writes the columns in place:
  // where the next n input columns go (in_channels x n, same preconditions),
  // then Commit(n) once they are written.
  MatRef PushSlot(int64_t n);
  void Commit(int64_t n);
  // The input ends: the trailing padding follows and every remaining output
  // becomes ready.
  void Finish();
  // Whether Step would make an output.
  bool Ready() const;
  // Makes every output that can be made (possibly none); returns how many.
  int64_t Step();
  // Step, with the outputs written straight into `next` as its next input
  // (PushSlot, Commit) instead of into made(), which is then empty; null:
  // Step.
  int64_t StepInto(LayerStepper* next);
  // The outputs the last Step made: out_channels x n, valid until the next
  // call on the stepper.
  ConstMatRef made() const { return out_.leftCols(made_); }
  // Back to the state after construction.
  void Reset();

  int64_t inputs() const { return inputs_; }
  int64_t outputs() const { return outputs_; }
  bool finished() const { return finished_; }
  // Sizes of the buffers (the bounded-memory test).
  int64_t buffer_size() const { return buffer_.size() + out_.size(); }

  // Floats of the input buffer (MoveBuffer's work memory).
  int64_t work_size() const { return buffer_.size(); }
  // Moves the input buffer's contents (the columns kept between Steps) to
  // `work`, work_size() floats, which the stepper then works in; null moves
  // them back into its own buffer. A StackStepper works in a StackWorkspace
  // that every stack of its owner shares (a stream's encoder and decoders),
  // so that the columns a step writes and reads are the same few lines
  // whichever stack runs, and only the few it keeps are the stack's own.
  void MoveBuffer(float* work);

 private:
  // The buffer in use: its own, or the work memory MoveBuffer gave.
  Eigen::Map<Mat> Buffer() {
    return Eigen::Map<Mat>(work_ != nullptr ? work_ : buffer_.data(),
                           buffer_.rows(), buffer_.cols());
  }

  // Padded columns that exist (the lead once an input has arrived, the
  // inputs, the trail after Finish).
  int64_t Available() const;
  // Outputs in all (unknown, so unbounded, before Finish).
  int64_t Total() const;
  bool Makes(int64_t out) const;

  Layer layer_;
  Mat buffer_;             // padded columns [first_, first_ + size_)
  float* work_ = nullptr;  // MoveBuffer; null: buffer_
  int64_t first_ = 0;      // padded index of buffer_ column 0
  int64_t size_ = 0;       // columns of buffer_ in use
  int64_t inputs_ = 0;     // input columns pushed
  int64_t outputs_ = 0;    // outputs made
  bool finished_ = false;
  bool stepped_ = true;
  int64_t made_ = 0;
  int64_t max_step_ = 0;
  Mat out_;  // max_step_ columns, none when feeding the next stepper
};

// Tokenize (tokens.h) over latents that arrive in batches: token n is made
// once latents up to LastLatentOfToken(n) exist, or once the latents have
// ended (the last one then repeats). Keeps the newest `window` tokens,
// mirrored so that any run of them is one contiguous block (an attention
// band).
class TokenStepper {
 public:
  // `max_push`: the most latents one Push adds; `window` >= 1.
  TokenStepper(int64_t max_push, int window);

  // Appends latents (kLatentDim x n, 0 <= n <= max_push) and makes the
  // tokens they complete. Precondition: not finished.
  void Push(const ConstMatRef& latents);
  // The latents end: the remaining tokens (TokenCount(latents) in all).
  void Finish();
  void Reset();

  int64_t tokens() const { return tokens_; }
  int64_t latents() const { return latents_in_; }
  // Tokens [first, first + n) as kTokenDim x n, valid until the next Push.
  // Precondition: all among the newest `window` made.
  ConstMatRef Tokens(int64_t first, int64_t n) const;
  int64_t buffer_size() const { return latents_.size() + ring_.size(); }

 private:
  void Make();

  Mat latents_;  // ring of the latents tokens still read
  int64_t latents_in_ = 0;
  bool finished_ = false;
  Mat ring_;  // 2 window columns: token i at i % window and i % window + window
  int window_;
  int64_t tokens_ = 0;
};

// Merge (tokens.h) over tokens that arrive one at a time: merged latent k is
// made once tokens up to LastTokenOfLatent(k) exist (each token completes
// two; in the causal geometry the first completes four), by model::Merge on
// a window of the tokens covering it, the same cross-fade term for term as a
// whole-sequence Merge.
class MergeStepper {
 public:
  explicit MergeStepper(Geometry geometry = Geometry::kCentered);

  // Appends the next token; returns the latents it completes (kLatentDim x
  // up to 4), valid until the next call. `latents`: how many latents the
  // sequence is known to have so far (the encoder's), which bounds them: in
  // the causal geometry a token completes latents past its own last one,
  // and the sequence's last token may hold none that exist.
  ConstMatRef Push(const ConstMatRef& token, int64_t latents);
  // The tokens end, with `latents` latents in all (2N or 2N + 1 for N
  // tokens); returns the remaining one, if any.
  ConstMatRef Finish(int64_t latents);
  void Reset();

  int64_t buffer_size() const {
    return ring_.size() + window_.size() + merged_.size() + out_.size();
  }

 private:
  // Latents made_ .. end - 1 into out_.
  ConstMatRef Make(int64_t end);

  static constexpr int kRing = 4;
  Geometry geometry_;
  Mat ring_;  // the newest tokens, token i at column i % kRing
  int64_t tokens_ = 0;
  int64_t final_tokens_ = -1;  // known at Finish
  int64_t made_ = 0;
  Mat window_, merged_, out_;
};

// The work memory of StackSteppers (LayerStepper::MoveBuffer): the layers'
// buffers while a Push or Finish runs. Owned by the caller, one per stream
// (or offline run), shared by that caller's stacks, which run one at a time,
// and never by two threads at once; its contents between calls do not
// matter. Reserve it at creation for every stack it serves
// (StackStepper::work_size()) and no Push allocates.
class StackWorkspace {
 public:
  StackWorkspace() = default;
  explicit StackWorkspace(int64_t floats) { Reserve(floats); }
  // Grows to at least `floats` floats; never shrinks.
  void Reserve(int64_t floats) {
    if (memory_.size() < static_cast<size_t>(floats)) {
      memory_.resize(static_cast<size_t>(floats));
    }
  }
  int64_t size() const { return static_cast<int64_t>(memory_.size()); }
  float* data() { return memory_.data(); }

 private:
  std::vector<float> memory_;
};

// A stack of LayerSteppers, each feeding the next.
class StackStepper {
 public:
  StackStepper(absl::Span<const Layer> stack, int64_t max_push);

  // Last input column that output `out` of the stack reads.
  int64_t LastInput(int64_t out) const;
  // Most outputs one Push or Finish returns.
  int64_t max_step() const { return layers_.back().max_step(); }

  // Pushes columns (stack[0].in_channels x n, 1 <= n <= max_push) through
  // every layer; returns the stack outputs this made (possibly none), valid
  // until the next call. The layers work in `work` (LayerStepper::
  // MoveBuffer), which this grows to work_size() if it is smaller (the only
  // allocation; none once the owner has reserved it).
  ConstMatRef Push(const ConstMatRef& columns, StackWorkspace& work);
  // Ends the input; returns every remaining output.
  ConstMatRef Finish(StackWorkspace& work);
  void Reset();

  int64_t outputs() const { return layers_.back().outputs(); }
  int64_t buffer_size() const;
  // Floats of work memory a Push or Finish works in.
  int64_t work_size() const;

 private:
  // Moves every layer's buffer into the work memory for the scope, and back
  // after it.
  class InWorkMemory;

  std::vector<LayerStepper> layers_;
};

}  // namespace gestyle::model

#endif  // GESTYLE_MODEL_STREAMING_H_
