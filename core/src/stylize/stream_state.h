// The state of a stream session (stream_session.h) and its cascade: the
// buffers and stage positions a session keeps, and the steps that run each
// pushed frame through the model to the output frames (stream_state.cc).
// The session's own API (Create, Push, Finish, Pop) is stream_session.cc.
// Internal to core/src/stylize.
#ifndef GESTYLE_STYLIZE_STREAM_STATE_H_
#define GESTYLE_STYLIZE_STREAM_STATE_H_

#include <algorithm>
#include <cstdint>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/status/status.h"
#include "absl/types/span.h"
#include "gestyle/model/config.h"
#include "gestyle/model/layers.h"
#include "gestyle/model/model.h"
#include "gestyle/model/streaming.h"
#include "gestyle/model/tokens.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rig.h"
#include "gestyle/motion/skeleton.h"
#include "gestyle/stylize/anchor.h"
#include "gestyle/stylize/foot_lock.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/stylize/style.h"
#include "gestyle/stylize/transfer.h"
#include "rig_stage.h"

namespace gestyle::stylize {

// The model runs a token's worth of frames at a time. Every model output
// needs model input frames up to one where a raw token completes
// (ModelInputFor in latency.cc, TokenPhase: frame 8n + 15 of the padded
// stream, 8n + 12 in the causal geometry), so the model frames go to the
// encoder in batches that end on such a frame: no output waits for the
// batching, and the latency bound stays exact. Each batch
// then gives one raw token, one transferred token, two merged latents and
// eight decoded frames, so every product has a useful width.

struct StreamSession::State {
  using Quaterniond = Eigen::Quaterniond;
  using Vector3d = Eigen::Vector3d;
  using Mat = model::Mat;
  using Vec = model::Vec;

  static constexpr int64_t kUnknown = std::numeric_limits<int64_t>::max();
  // Raw content tokens: one band (2 omega + 1) plus the token that enters.
  static constexpr int kTokenRing = model::kMaxBandTokens + 1;
  // Model frames of edge padding before and after the content (pipeline.h).
  static constexpr int64_t kEdgePadding = kEdgePaddingFrames;
  static_assert(kEdgePadding > 0 &&
                kEdgePadding % model::kFramesPerTokenStride == 0);

  // Model frames (of the padded stream) after which a raw token completes,
  // modulo the token stride: 0 for the centered geometry (token n with frame
  // 8n + 15), 5 for the causal one (with frame 8n + 12). The encoder's batches
  // end there, so no output waits for the batching.
  static int64_t TokenPhase(model::Geometry g);

  // A stage of the cascade: `count` items made so far; `final` items in all
  // (kUnknown until Finish).
  struct Stage {
    int64_t count = 0;
    int64_t final = kUnknown;
  };

  // Model frames pushed to the encoder at once: one token stride, or the
  // start padding with the first token stride of content.
  static constexpr int kEncoderPush =
      kEdgePadding + model::kFramesPerTokenStride;
  // Merged latents pushed to the decoders at once (Finish releases up to
  // f + 3 tokens' worth).
  static constexpr int kDecoderPush = 2 * model::kTokenStride;

  State(std::shared_ptr<const model::Model> model_in,
        std::shared_ptr<const Style> style_in, const motion::Skeleton& skel,
        const motion::ProfileBinding& bind, const StreamOptions& opts,
        TokenTransfer transfer_in)
      : model(std::move(model_in)),
        style(std::move(style_in)),
        options(opts),
        skeleton(skel),
        binding(bind),
        transfer(std::move(transfer_in)),
        blend(*style, opts.method, opts.strength),
        lower_smoothing(model->geometry()),
        encoder(skeleton, binding, model->reference()),
        decoder(skeleton, binding, model->reference()),
        anchor(skeleton, binding, model->reference().upper[0], opts.lower_body),
        foot_lock(skeleton, binding, opts.input_fps),
        lock_feet(opts.foot_lock && opts.lower_body == LowerBody::kEstimated),
        geometry(model->geometry()),
        token_phase(TokenPhase(geometry)),
        first_content_token(FirstContentToken(geometry)),
        encoder_stack(model->encoder().stack(), kEncoderPush),
        token_stepper(encoder_stack.max_step(), kTokenRing),
        merge_stepper(geometry),
        upper_stack(model->upper_decoder().stack(), kDecoderPush),
        lower_stack(model->lower_decoder().stack(), kDecoderPush),
        stack_work_size(
            std::max({encoder_stack.work_size(), upper_stack.work_size(),
                      lower_stack.work_size()})) {}

  // --- Configuration, fixed at Create.
  std::shared_ptr<const model::Model> model;
  std::shared_ptr<const Style> style;
  StreamOptions options;
  // `encoder`, `decoder` and `anchor` point at it: State never moves.
  motion::Skeleton skeleton;
  motion::ProfileBinding binding;
  int joints = 0;
  int hips = 0;
  bool resample = false;  // input_fps is not the model rate
  double step_in = 1.0;   // input frames per model frame
  double step_out = 1.0;  // model frames per input frame
  int latency = 0;        // input frames
  int64_t max_pending = 0;
  // Absolute position of content token 0 (StreamOptions::start_frame).
  int64_t first_token_position = 0;

  // The stream skeleton's rig; `rig` is set for a rig other than the
  // model's, and `skeleton` is then its proxy.
  motion::RigInfo rig_info;
  std::unique_ptr<RigStage> rig;
  // Output joint of each stream joint (the identity but for added legs).
  std::vector<int> output_joint_of_input;

  TokenTransfer transfer;
  UpperBlend blend;                // fed each decoded content frame, in order
  LowerSmoothing lower_smoothing;  // likewise
  motion::RepresentationEncoder encoder;
  motion::RepresentationDecoder decoder;
  ContentAnchor anchor;
  FootLock foot_lock;  // fed each anchored output frame, in order
  bool lock_feet;
  model::Geometry geometry;
  int64_t token_phase;          // TokenPhase(geometry)
  int64_t first_content_token;  // FirstContentToken(geometry)
  model::StackStepper encoder_stack;
  model::TokenStepper token_stepper;
  model::MergeStepper merge_stepper;
  model::StackStepper upper_stack;
  model::StackStepper lower_stack;
  // Floats of work memory the three stacks (which run one at a time) need.
  int64_t stack_work_size;
  // The caller's StreamWorkspace while a Push or Finish runs (InWorkspace),
  // null otherwise: the cascade's stacks and transfer work in it.
  StreamWorkspace* work = nullptr;
  // The workspace of the Push and Finish without one, made on the first.
  std::unique_ptr<StreamWorkspace> own_work;

  // --- Stream position.
  bool finished = false;
  absl::Status error;
  Stage in;  // input frames
  // From `frames` to `decoder_frames` the stages index the edge-padded
  // stream (item 0 is the first padding frame); `decoded` and `out` the
  // content.
  Stage frames;          // model frames (content at 60 fps)
  Stage transferred;     // transferred tokens
  Stage merged;          // merged latents
  Stage decoder_frames;  // frames out of the decoder stacks
  Stage decoded;         // model output frames
  Stage out;             // output frames at the input rate
  // Last token of the padded stream that starts on a content frame
  // (EdgeTokenSource), known at Finish.
  int64_t last_content_token = kUnknown;
  int64_t resampled_final = kUnknown;  // output frames resampled, the rest
                                       // hold the last one
  int64_t popped = 0;

  // --- Buffers, all sized in Create.
  // Input frames (ring): rotations per joint and the Hips translation.
  std::vector<Quaterniond> in_rotations;
  std::vector<Vector3d> in_hips;
  std::vector<double> in_norms;  // per joint, of the frame being pushed
  int64_t in_capacity = 0;
  // Content at the model rate (ring): rotations per joint and Hips yaw.
  // At the model rate the content is the input itself, so its rotations are
  // the input ring's (content_rotations stays empty; the two rings would
  // hold the same frames, and the input ring holds them as long).
  std::vector<Quaterniond> content_rotations;
  std::vector<double> content_yaw;
  // Its upper body's representation (the encoder's input), for UpperBlend.
  std::vector<float> content_upper;
  int64_t content_capacity = 0;
  // Model frames for the encoder (representation, a column each).
  Mat staged;
  Eigen::Index staged_count = 0;
  // The transferred token, and merged latents for the decoders.
  Vec transferred_token = Vec::Zero(model::kTokenDim);
  Mat merged_staged;
  Eigen::Index merged_staged_count = 0;
  // Decoder outputs (rings, a column per content frame) not yet decoded
  // onto their content frame: in the causal geometry the decoders make a
  // frame up to 3 frames before that content frame comes in (the stated
  // latency is the worse of the two).
  Mat pending_upper;
  Mat pending_lower;
  int64_t pending_capacity = 0;
  int64_t pending_end = 0;     // content frames the decoders have made
  int64_t content_staged = 0;  // content frames in the content rings
  // Stylized model frames (ring) before resampling back. At the model rate
  // decoded frame t is output frame t, so it is decoded straight into the
  // output ring (decoded_rotations stays empty) and anchored there.
  std::vector<Quaterniond> decoded_rotations;
  int64_t decoded_capacity = 0;
  // The last output frame before anchoring (the tail past the resampled
  // frames holds it, as the offline pipeline does).
  std::vector<Quaterniond> resampled;
  // The input frame's translations (the skeleton's offsets, the Hips' from
  // the input) and the output frame's while it is anchored.
  std::vector<Vector3d> content_translations;
  std::vector<Vector3d> pose_translations;
  // Output frames ready to pop (ring).
  std::vector<Quaterniond> ready_rotations;
  std::vector<Vector3d> ready_hips;
  int64_t ready_capacity = 0;

  // Grows `w` to what this session needs and makes it the work memory of
  // the cascade's steps that follow, until Release.
  void Use(StreamWorkspace& w) {
    w.Reserve(stack_work_size, style->bank->size());
    work = &w;
  }
  void Release() { work = nullptr; }
  StreamWorkspace& OwnWorkspace() {
    if (own_work == nullptr) own_work = std::make_unique<StreamWorkspace>();
    return *own_work;
  }

  void Allocate();
  void Reset();
  std::vector<int64_t> Capacities() const;

  Quaterniond* InRotations(int64_t i) {
    return in_rotations.data() + (i % in_capacity) * joints;
  }
  Quaterniond* ContentRotations(int64_t i) {
    if (!resample) return InRotations(i);
    return content_rotations.data() + (i % content_capacity) * joints;
  }
  float* ContentUpper(int64_t i) {
    return content_upper.data() +
           (i % content_capacity) * motion::kUpperChannels;
  }
  Quaterniond* DecodedRotations(int64_t i) {
    if (!resample) return ReadyRotations(i);
    return decoded_rotations.data() + (i % decoded_capacity) * joints;
  }
  Quaterniond* ReadyRotations(int64_t i) {
    return ready_rotations.data() + (i % ready_capacity) * joints;
  }

  // The cascade, in order; each step runs the next as far as it can.
  void Run();
  bool ModelFrame();
  void FlushEncoder();
  void AddLatents(const model::ConstMatRef& new_latents, bool last = false);
  bool Transfer();
  void AddMerged(const model::ConstMatRef& new_latents);
  void FlushDecoders();
  void AddDecoded(const model::ConstMatRef& upper,
                  const model::ConstMatRef& lower);
  void DecodePending();
  bool Emit();
  void Anchor(int64_t n);
  void Fail(absl::Status status) {
    if (error.ok()) error = std::move(status);
  }

  // Sample k of a resampling by `step` (Resample's arithmetic: a copy or a
  // per-joint slerp of the poses it reads) of the poses of `stage`, pose(i)
  // holding pose i, into `out`; false while a pose it reads is still to
  // come.
  template <typename PoseAt>
  bool Sample(int64_t k, double step, const Stage& stage, PoseAt pose,
              Quaterniond* out) const {
    const motion::ResampleTap tap = motion::ResampleTapAt(
        k, step, stage.final == kUnknown ? kUnknown : stage.final - 1);
    if (tap.first + (tap.alpha > 0.0 ? 1 : 0) >= stage.count) return false;
    const Quaterniond* a = pose(tap.first);
    if (tap.alpha == 0.0) {
      std::copy_n(a, joints, out);
      return true;
    }
    const Quaterniond* b = pose(tap.first + 1);
    for (int j = 0; j < joints; ++j) {
      out[j] = motion::ResampleSlerp(a[j], b[j], tap.alpha);
    }
    return true;
  }
};

}  // namespace gestyle::stylize

#endif  // GESTYLE_STYLIZE_STREAM_STATE_H_
