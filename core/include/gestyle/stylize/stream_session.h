// Per-stream stylization state: the streaming counterpart of StylizeOffline.
//
// Frames go in one at a time at the stream's rate; stylized frames come out
// in order, each as soon as every value it depends on exists. Memory is
// O(omega + latency): rings of input frames, content frames, encoder
// activations, latents, tokens, decoder activations and ready output frames,
// sized at creation, independent of the stream's length; no allocation per
// frame. With lookahead f the output equals StylizeOffline of the same clip
// with the same method and f (to float rounding: <= 1e-4 rad).
//
// The steps are StylizeOffline's, composed from the same parts: input frames
// resampled to 60 fps with Resample's arithmetic; representation (one
// encoder per stream, so hemisphere continuity runs across the whole
// stream); the edge padding of pipeline.h (kEdgePaddingFrames copies of the
// first frame as soon as it arrives, of the last on Finish), so that the
// start padding is in the past and costs no latency; the encoder, tokens,
// merge and both decoders as the steppers of model/streaming.h, which walk
// the layers of Encoder::stack() and Decoder::stack() as the offline pass
// does (zero padding at the padded stream's start, and at its end on
// Finish); TokenTransfer of token n once tokens up to n + f exist;
// DecodeFrame onto the content frame with its yaw; resampling back to the
// input rate; then each output frame anchored to its input frame by the
// pipeline's own step (anchor.h: translations and non-profile rotations
// from it, Hips yaw turned to its yaw, Hips height so that the lowest foot
// joint is as high as the input's) and the foot lock (foot_lock.h, causal);
// the padding is never decoded. The
// transfer sees the content tokens only (pipeline.h), and their positions
// are absolute from the first of them, as offline. The model runs a token
// stride (8 model frames) at a time, the granularity at which its outputs
// become computable, so the batching adds no latency.
#ifndef GESTYLE_STYLIZE_STREAM_SESSION_H_
#define GESTYLE_STYLIZE_STREAM_SESSION_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/model/model.h"
#include "gestyle/model/streaming.h"
#include "gestyle/motion/rig.h"
#include "gestyle/motion/skeleton.h"
#include "gestyle/stylize/anchor.h"
#include "gestyle/stylize/style.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle::stylize {

// StreamOptions::max_unpopped_frames: the default, and the largest.
inline constexpr int kDefaultUnpoppedFrames = 128;
inline constexpr int kMaxUnpoppedFrames = 4096;
// What a caller that pops after every push (the server's reactor) sets: a
// token stride, ample for it, with the output ring no larger than it needs.
inline constexpr int kPopEachPushUnpoppedFrames = model::kFramesPerTokenStride;

struct StreamOptions {
  Method method = Method::kSoft;
  int lookahead_tokens = model::kMaxLookahead;
  float strength = kDefaultStrength;  // 0..1, transfer.h
  double input_fps = model::kModelFps;
  // Absolute index of the first input frame (a stream resumed on another
  // replica): token positions count from it, as if the stream had run from
  // frame 0, so once the attention window and the receptive fields hold
  // only resumed frames the output equals the uninterrupted stream's. Exact
  // when start_frame falls on a token boundary (a multiple of 8 model
  // frames, e.g. of 4 frames at 30 fps); otherwise positions count from the
  // token it falls in. Output indices stay relative to the first frame
  // pushed. 0..kMaxStartFrame.
  int64_t start_frame = 0;
  // Input frames a caller may push beyond latency_frames() before it must
  // pop (Push refuses the next with ResourceExhausted), 1..kMaxUnpoppedFrames.
  // The output ring holds that many frames more than the latency, so a
  // caller that pops after every push (the server) sets a small value and
  // each session holds and cycles through less memory.
  int max_unpopped_frames = kDefaultUnpoppedFrames;
  // The stream skeleton's rig (motion/rig.h), detected by default: a rig
  // other than the model's is retargeted frame by frame, and the output is
  // in the stream's own rig, units and axes (joints outside the model keep
  // the input's rotations).
  motion::RigOptions rig = {};
  // As StylizeOptions (pipeline.h).
  LowerBody lower_body = LowerBody::kEstimated;
  bool foot_lock = true;
};

// Largest StreamOptions::start_frame (about 2 years at 1000 fps).
inline constexpr int64_t kMaxStartFrame = int64_t{1} << 36;

// Exact algorithmic latency in model frames for lookahead f (clamped to
// 0..omega): model output frame t is complete once model input frame
// t + ModelLatencyFrames(f) has been seen, and for the worst t mod 8 not
// before. Equals 21 + 8 f for the paper's geometry and 4 + 8 f for the
// causal one (the real-time model), composed from the layers' and the
// tokens' receptive fields (LayerShape::LastInput, tokens.h).
int ModelLatencyFrames(int lookahead_tokens,
                       model::Geometry geometry = model::Geometry::kCentered);
// The same in input frames at `fps` (the resampling's own delay included);
// StreamSession::latency_frames() of a session with that model.
int InputLatencyFrames(int lookahead_tokens, double fps,
                       model::Geometry geometry = model::Geometry::kCentered);

struct OutputFrame {
  int64_t index = 0;  // input frame index
  // Local rotation of every skeleton joint, and the Hips local translation.
  absl::Span<const Eigen::Quaterniond> rotations;
  Eigen::Vector3d hips_translation;
};

// The scratch a StreamSession's Push and Finish work in: the work memory
// of the model's stacks (model::StackWorkspace) and of the token transfer
// (TransferWorkspace). Nothing in it is carried from one call to the next,
// so one workspace serves any number of sessions, one call at a time: whoever
// drives the sessions owns it (a server worker thread, one for all the
// streams it runs), and with many streams taking turns the scratch is the
// same warm memory whichever stream runs. Never used by two threads at once.
// A call grows it to what its session needs (the session's model stacks and
// style bank) and it never shrinks, so once it has served a session of a
// model and bank size, Push and Finish with it allocate nothing.
class StreamWorkspace {
 public:
  StreamWorkspace() = default;

  // Grows to serve stacks of `stack_floats` floats of work memory and style
  // banks of `style_tokens` tokens.
  void Reserve(int64_t stack_floats, int64_t style_tokens);

  model::StackWorkspace& stack() { return stack_; }
  TransferWorkspace& transfer() { return transfer_; }

 private:
  model::StackWorkspace stack_;
  TransferWorkspace transfer_{0};
};

class StreamSession {
 public:
  // `skeleton` is the stream's skeleton (it must contain the model joints);
  // the session keeps a copy, and its joint offsets are the local
  // translations of every joint but the Hips. Errors: NotFound naming the
  // joint when the skeleton lacks a profile joint; FailedPrecondition when
  // `style` was built with another model; InvalidArgument for a null model
  // or style, an invalid skeleton or one whose foot joints do not descend
  // from the Hips (naming the foot), a lookahead outside 0..omega, or an
  // input_fps that is not finite or outside [1, 1000], or a start_frame
  // outside 0..kMaxStartFrame, or a max_unpopped_frames outside
  // 1..kMaxUnpoppedFrames.
  static absl::StatusOr<StreamSession> Create(
      std::shared_ptr<const model::Model> model,
      std::shared_ptr<const Style> style, const motion::Skeleton& skeleton,
      const StreamOptions& options);

  StreamSession(StreamSession&&) noexcept;
  StreamSession& operator=(StreamSession&&) noexcept;
  StreamSession(const StreamSession&) = delete;
  StreamSession& operator=(const StreamSession&) = delete;
  ~StreamSession();

  // Latency in input frames: output frame n is available once input frame
  // n + latency_frames() has been pushed (or after Finish()). Tight at 60
  // fps and at rates whose resampling steps are exact in double (30, 120,
  // 15 fps...); otherwise the supremum over a long stream, which can exceed
  // the need by one frame at rates whose samples hit input frames exactly.
  int latency_frames() const;

  // One input frame: a local rotation per skeleton joint (unit quaternion,
  // normalised here) and the Hips local translation. A refused frame leaves
  // the session unchanged. InvalidArgument for a span whose size is not the
  // skeleton's joint count, a non-finite translation, or naming the joint for
  // a non-finite quaternion or one with |norm - 1| >= 0.1 (closer ones are
  // normalised);
  // FailedPrecondition after Finish(); ResourceExhausted when
  // latency_frames() + options.max_unpopped_frames input frames are already
  // waiting for their output to be popped (pop after every push and this
  // never happens).
  //
  // It works in `work` (StreamWorkspace), which it grows if this session
  // needs more; the overload without one uses a workspace of the session's
  // own, made on its first such call (tools and tests).
  absl::Status Push(absl::Span<const Eigen::Quaterniond> local_rotations,
                    const Eigen::Vector3d& hips_translation,
                    StreamWorkspace& work);
  absl::Status Push(absl::Span<const Eigen::Quaterniond> local_rotations,
                    const Eigen::Vector3d& hips_translation);

  // Ends the input: the remaining frames become available (as many output
  // frames as input frames in all). A stream shorter than a token
  // (model::kMinFrames at the model rate), down to one frame, is stylized
  // like any other: the edge padding gives the model what it needs, and all
  // of its output comes here. InvalidArgument, and no output, when no frame
  // was pushed; FailedPrecondition on a second call. `work` as for Push.
  absl::Status Finish(StreamWorkspace& work);
  absl::Status Finish();

  // The next output frame, if one is ready. The spans stay valid until the
  // next call on the session.
  bool Pop(OutputFrame* frame);

  // The stream skeleton's rig as Create resolved it (options.rig).
  const motion::RigInfo& rig() const;
  // The skeleton the output frames are on: the stream's, or a legless
  // rig's with the model's estimated legs added under its hips (lower_body
  // estimated; motion::Retargeter::output_rig). Output joint of each stream
  // joint, and the added joints (empty when none are).
  const motion::Skeleton& output_skeleton() const;
  absl::Span<const int> output_joint_of_input() const;
  absl::Span<const int> added_joints() const;
  int64_t frames_in() const;   // frames accepted by Push
  int64_t frames_out() const;  // frames returned by Pop
  // Frames Pop would return now, one after another.
  int64_t ready_frames() const;

  // Back to the state after Create (same model, style and options).
  void Reset();

 private:
  struct State;
  friend class StreamSessionTestPeer;
  explicit StreamSession(std::unique_ptr<State> state);
  // Sizes of every buffer the session holds, for the bounded-memory test.
  std::vector<int64_t> BufferCapacities() const;
  std::unique_ptr<State> state_;
};

}  // namespace gestyle::stylize

#endif  // GESTYLE_STYLIZE_STREAM_SESSION_H_
