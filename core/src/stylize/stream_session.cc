#include "gestyle/stylize/stream_session.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "gestyle/model/autoencoder.h"
#include "gestyle/model/config.h"
#include "gestyle/model/layers.h"
#include "gestyle/model/streaming.h"
#include "gestyle/model/tokens.h"
#include "gestyle/model/transformer.h"
#include "gestyle/motion/reference_skeleton.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rig.h"
#include "gestyle/stylize/anchor.h"
#include "gestyle/stylize/foot_lock.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/transfer.h"
#include "rig_stage.h"

namespace gestyle::stylize {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using model::Conv1d;
using model::Mat;
using model::Vec;

constexpr int64_t kUnknown = std::numeric_limits<int64_t>::max();

// Raw content tokens: one band (2 omega + 1) plus the token that enters.
constexpr int kTokenRing = model::kMaxBandTokens + 1;

// Model frames of edge padding before and after the content (pipeline.h).
constexpr int64_t kEdgePadding = kEdgePaddingFrames;
static_assert(kEdgePadding > 0 &&
              kEdgePadding % model::kFramesPerTokenStride == 0);

// ---------------------------------------------------------------- latency
//
// ModelInputFor, ModelLag and the latency they make are in latency.cc.

// Model frames (of the padded stream) after which a raw token completes,
// modulo the token stride: 0 for the centered geometry (token n with frame
// 8n + 15), 5 for the causal one (with frame 8n + 12). The encoder's batches
// end there, so no output waits for the batching.
int64_t TokenPhase(model::Geometry g) {
  const auto encoder = model::Encoder::StackShapes(g);
  return (model::StackLastInput(encoder, model::LastLatentOfToken(0)) + 1) %
         model::kFramesPerTokenStride;
}

// ------------------------------------------------------------------ stages

// A stage of the cascade: `count` items made so far; `final` items in all
// (kUnknown until Finish).
struct Stage {
  int64_t count = 0;
  int64_t final = kUnknown;
};

}  // namespace

// --------------------------------------------------------------- the state
//
// The model runs a token's worth of frames at a time. Every model output
// needs model input frames up to one where a raw token completes
// (ModelInputFor, TokenPhase: frame 8n + 15 of the padded stream, 8n + 12 in
// the causal geometry), so the model frames go to the encoder in batches
// that end on such a frame: no output
// waits for the batching, and the latency bound stays exact. Each batch
// then gives one raw token, one transferred token, two merged latents and
// eight decoded frames, so every product has a useful width.

// The rig stage (a stream on another rig than the model's) is rig_stage.h.

struct StreamSession::State {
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
        lower_stack(model->lower_decoder().stack(), kDecoderPush) {}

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

void StreamSession::State::Allocate() {
  joints = skeleton.num_joints();
  hips = binding.hips;

  resample = !IsModelRate(options.input_fps);
  step_in = options.input_fps / model::kModelFps;
  step_out = model::kModelFps / options.input_fps;
  latency =
      InputLatencyFrames(options.lookahead_tokens, options.input_fps, geometry);
  max_pending = latency + options.max_unpopped_frames;
  first_token_position =
      static_cast<int64_t>(std::floor(static_cast<double>(options.start_frame) *
                                      step_out / model::kFramesPerTokenStride));

  const size_t nj = static_cast<size_t>(joints);
  // The oldest input frame still needed is that of the oldest output frame
  // not yet made, at most `latency` + 1 frames back.
  in_capacity = latency + 4;
  in_rotations.assign(static_cast<size_t>(in_capacity) * nj,
                      Quaterniond::Identity());
  in_hips.assign(static_cast<size_t>(in_capacity), Vector3d::Zero());
  in_norms.assign(nj, 1.0);
  // A model frame is decoded at most ModelLatencyFrames after it came in.
  content_capacity = ModelLatencyFrames(options.lookahead_tokens, geometry) + 4;
  if (resample) {
    content_rotations.assign(static_cast<size_t>(content_capacity) * nj,
                             Quaterniond::Identity());
  } else {
    // The input ring's (ContentRotations), which is as long at this rate.
    assert(content_capacity == in_capacity && "content ring is the input's");
    content_rotations.clear();
  }
  content_yaw.assign(static_cast<size_t>(content_capacity), 0.0);
  content_upper.assign(
      static_cast<size_t>(content_capacity) * motion::kUpperChannels, 0.f);

  staged = Mat::Zero(motion::kUpperChannels, kEncoderPush);
  merged_staged = Mat::Zero(model::kLatentDim, kDecoderPush);

  // A decoder push adds at most max_step frames; the output frame being
  // resampled reads the one before.
  decoded_capacity = upper_stack.max_step() + 2;
  // A decoder push adds at most max_step frames, which wait for at most a
  // token stride of content frames.
  pending_capacity = upper_stack.max_step() + model::kFramesPerTokenStride;
  pending_upper = Mat::Zero(motion::kUpperChannels, pending_capacity);
  pending_lower = Mat::Zero(motion::kLowerChannels, pending_capacity);
  if (resample) {
    decoded_rotations.assign(static_cast<size_t>(decoded_capacity) * nj,
                             Quaterniond::Identity());
  } else {
    // The output ring's (DecodedRotations): a decoded frame never comes
    // before its input frame, and at most max_pending input frames are
    // ahead of the popped output, so it never overwrites an unpopped one.
    decoded_rotations.clear();
  }
  resampled.assign(nj, Quaterniond::Identity());
  content_translations.resize(nj);
  pose_translations.resize(nj);
  for (int j = 0; j < joints; ++j) {
    content_translations[static_cast<size_t>(j)] = skeleton.joint(j).offset;
  }
  // Output frames never outnumber input frames, and at most max_pending
  // input frames are ahead of the popped output.
  ready_capacity = max_pending + 2;
  ready_rotations.assign(static_cast<size_t>(ready_capacity) * nj,
                         Quaterniond::Identity());
  ready_hips.assign(static_cast<size_t>(ready_capacity), Vector3d::Zero());
}

void StreamSession::State::Reset() {
  finished = false;
  error = absl::OkStatus();
  for (Stage* s :
       {&in, &frames, &transferred, &merged, &decoder_frames, &decoded, &out}) {
    *s = Stage();
  }
  last_content_token = kUnknown;
  resampled_final = kUnknown;
  popped = 0;
  staged_count = 0;
  merged_staged_count = 0;
  pending_end = 0;
  content_staged = 0;
  encoder.Reset();
  encoder_stack.Reset();
  token_stepper.Reset();
  merge_stepper.Reset();
  upper_stack.Reset();
  lower_stack.Reset();
  foot_lock.Reset();
  blend = UpperBlend(*style, options.method, options.strength);
  lower_smoothing.Reset();
}

std::vector<int64_t> StreamSession::State::Capacities() const {
  std::vector<int64_t> c = {
      static_cast<int64_t>(in_rotations.capacity()),
      static_cast<int64_t>(in_hips.capacity()),
      static_cast<int64_t>(in_norms.capacity()),
      static_cast<int64_t>(content_rotations.capacity()),
      static_cast<int64_t>(content_yaw.capacity()),
      static_cast<int64_t>(content_upper.capacity()),
      static_cast<int64_t>(decoded_rotations.capacity()),
      static_cast<int64_t>(pending_upper.size() + pending_lower.size()),
      static_cast<int64_t>(resampled.capacity()),
      static_cast<int64_t>(pose_translations.capacity()),
      static_cast<int64_t>(content_translations.capacity()),
      static_cast<int64_t>(ready_rotations.capacity()),
      static_cast<int64_t>(ready_hips.capacity()),
      encoder_stack.buffer_size(),
      token_stepper.buffer_size(),
      merge_stepper.buffer_size(),
      upper_stack.buffer_size(),
      lower_stack.buffer_size(),
  };
  for (const Mat* m : {&staged, &merged_staged}) c.push_back(m->size());
  c.push_back(transferred_token.size());
  if (rig != nullptr) {
    for (int64_t r : rig->Capacities()) c.push_back(r);
  }
  return c;
}

// Makes every model frame whose input frames exist (the encoder, the tokens
// and the decoders follow from each batch), then every output frame.
void StreamSession::State::Run() {
  while (error.ok() && ModelFrame()) {
  }
  while (error.ok() && Emit()) {
  }
}

// Model frame k of the edge-padded stream (kEdgePaddingFrames copies of the
// first content frame, the content, as many copies of the last): the
// content resampled to 60 fps (Resample's arithmetic) and its
// representation, staged for the encoder. The first content frame is made
// for k = 0, as soon as it arrives: the start padding costs no latency. The
// end padding follows once Finish has fixed the content's length.
bool StreamSession::State::ModelFrame() {
  const int64_t k = frames.count;
  if (k >= frames.final) return false;
  const int64_t content_frames =
      frames.final == kUnknown ? kUnknown : frames.final - 2 * kEdgePadding;
  auto column = staged.col(staged_count);
  if (k > 0 && (k <= kEdgePadding || k - kEdgePadding >= content_frames)) {
    // A copy of the frame before (staged, or kept in the last column by
    // FlushEncoder).
    column = staged_count > 0 ? staged.col(staged_count - 1)
                              : staged.col(kEncoderPush - 1);
  } else {
    // Content frame r, in the content's own indices (as the content ring).
    const int64_t r = k == 0 ? 0 : k - kEdgePadding;
    Quaterniond* content = ContentRotations(r);
    if (!resample) {
      if (r >= in.count) return false;  // the input frame itself, to come
    } else if (!Sample(
                   r, step_in, in, [this](int64_t i) { return InRotations(i); },
                   content)) {
      return false;
    }
    content_yaw[static_cast<size_t>(r % content_capacity)] =
        encoder.EncodeUpperFrame(
            absl::MakeConstSpan(content, static_cast<size_t>(joints)),
            absl::MakeSpan(column.data(), motion::kUpperChannels));
    std::copy_n(column.data(), motion::kUpperChannels, ContentUpper(r));
    content_staged = r + 1;
    if (pending_end > decoded.count) DecodePending();
  }
  ++staged_count;
  ++frames.count;
  if (frames.count % model::kFramesPerTokenStride == token_phase ||
      staged_count == kEncoderPush || frames.count == frames.final) {
    FlushEncoder();
  }
  return true;
}

void StreamSession::State::FlushEncoder() {
  if (staged_count == 0) return;
  const Eigen::Index n = staged_count;
  staged_count = 0;
  AddLatents(encoder_stack.Push(staged.leftCols(n)));
  // The last staged frame stays in place for a padding frame to copy.
  if (n != kEncoderPush) staged.col(kEncoderPush - 1) = staged.col(n - 1);
}

// New latents make new tokens (the last ones: the remaining tokens too), and
// each token (with the lookahead after it) a transferred token.
void StreamSession::State::AddLatents(const model::ConstMatRef& new_latents,
                                      bool last) {
  if (new_latents.cols() > 0) token_stepper.Push(new_latents);
  if (last) token_stepper.Finish();
  while (error.ok() && Transfer()) {
  }
  FlushDecoders();
}

// Transferred token m: the transfer of its source m' = EdgeTokenSource(m)
// over the content tokens only (pipeline.h), once the band
// AttentionBand(m', f) in content-token indices, clamped to the content
// tokens, is complete. For the start padding that is the band of the first
// content token, which output frame 0 needs in any case; the end padding
// follows Finish.
bool StreamSession::State::Transfer() {
  const int64_t m = transferred.count;
  if (m >= transferred.final) return false;
  const int64_t source =
      EdgeTokenSource(m, last_content_token, geometry) - first_content_token;
  const model::TokenBand band =
      model::AttentionBand(source, options.lookahead_tokens);
  const int64_t lo = std::max<int64_t>(band.first, 0);
  const int64_t hi =
      last_content_token == kUnknown
          ? band.last
          : std::min(band.last, last_content_token - first_content_token);
  if (hi + first_content_token >= token_stepper.tokens()) return false;
  const model::ConstMatRef window =
      token_stepper.Tokens(lo + first_content_token, hi - lo + 1);
  // Positions are absolute (StreamOptions::start_frame); tokens before the
  // first one pushed do not exist, so the band is clamped there.
  const int64_t p = first_token_position;
  absl::Status s =
      transfer.Transfer(window, lo + p, source + p, transferred_token, p);
  if (!s.ok()) {
    Fail(absl::InternalError(absl::StrCat("stream session: transfer of token ",
                                          m, ": ", s.message())));
    return false;
  }
  ++transferred.count;
  AddMerged(merge_stepper.Push(transferred_token, token_stepper.latents()));
  return true;
}

// Merged latents, staged for the decoders.
void StreamSession::State::AddMerged(const model::ConstMatRef& new_latents) {
  for (Eigen::Index c = 0; c < new_latents.cols(); ++c) {
    merged_staged.col(merged_staged_count++) = new_latents.col(c);
    ++merged.count;
    if (merged_staged_count == kDecoderPush) FlushDecoders();
  }
}

void StreamSession::State::FlushDecoders() {
  if (merged_staged_count == 0 || !error.ok()) return;
  const auto batch = merged_staged.leftCols(merged_staged_count);
  merged_staged_count = 0;
  const model::ConstMatRef upper = upper_stack.Push(batch);
  AddDecoded(upper, lower_stack.Push(batch));
}

// Frames out of both decoder stacks (the same geometry, so the same
// frames), kept until their content frame is in (DecodePending). The
// padding is dropped: content frame t is frame t + kEdgePadding of the
// padded stream.
void StreamSession::State::AddDecoded(const model::ConstMatRef& upper,
                                      const model::ConstMatRef& lower) {
  assert(upper.cols() == lower.cols() && "decoder stacks out of step");
  for (Eigen::Index c = 0; c < upper.cols(); ++c) {
    const int64_t t = decoder_frames.count++ - kEdgePadding;
    if (t < 0 || t >= decoded.final) continue;
    if (t - decoded.count >= pending_capacity) {
      Fail(absl::InternalError(absl::StrCat("stream session: decoded frame ", t,
                                            " waits beyond its ring")));
      return;
    }
    const auto slot = static_cast<Eigen::Index>(t % pending_capacity);
    pending_upper.col(slot) = upper.col(c);
    pending_lower.col(slot) = lower.col(c);
    pending_end = t + 1;
  }
  DecodePending();
}

// Each decoded content frame t whose content frame is in, decoded onto it
// with its yaw (as motion::DecodeClip), then every output frame they
// complete.
void StreamSession::State::DecodePending() {
  for (; error.ok() && decoded.count < pending_end &&
         decoded.count < content_staged;
       ++decoded.count) {
    const int64_t t = decoded.count;
    if (t < frames.count - kEdgePadding - content_capacity) {
      Fail(absl::InternalError(absl::StrCat("stream session: content frame ", t,
                                            " left the ring before decoding")));
      return;
    }
    const auto slot = static_cast<Eigen::Index>(t % pending_capacity);
    Quaterniond* pose = DecodedRotations(t);
    std::copy_n(ContentRotations(t), joints, pose);
    std::array<float, motion::kUpperChannels> stylized;
    std::copy_n(pending_upper.col(slot).data(), motion::kUpperChannels,
                stylized.begin());
    blend.Frame(absl::MakeConstSpan(ContentUpper(t), motion::kUpperChannels),
                absl::MakeSpan(stylized));
    std::array<float, motion::kLowerChannels> lower;
    std::copy_n(pending_lower.col(slot).data(), motion::kLowerChannels,
                lower.begin());
    lower_smoothing.Frame(absl::MakeSpan(lower));
    decoder.DecodeFrame(absl::MakeConstSpan(stylized),
                        absl::MakeConstSpan(lower),
                        content_yaw[static_cast<size_t>(t % content_capacity)],
                        absl::MakeSpan(pose, static_cast<size_t>(joints)));
  }
  // Before the next batch overwrites the ring.
  while (error.ok() && Emit()) {
  }
}

// Output frame n: the stylized frames resampled to the input rate
// (Resample's arithmetic), anchored to input frame n.
bool StreamSession::State::Emit() {
  const int64_t n = out.count;
  if (n >= out.final || n >= in.count) return false;
  // At the model rate the frame was decoded in place in the output ring
  // (DecodedRotations); else it is resampled, and past the resampled frames
  // the last one holds (as offline).
  if (!resample) {
    if (n >= decoded.count) return false;
  } else if (n < resampled_final &&
             !Sample(
                 n, step_out, decoded,
                 [this](int64_t i) { return DecodedRotations(i); },
                 resampled.data())) {
    return false;
  }
  if (n < in.count - in_capacity) {
    Fail(absl::InternalError(absl::StrCat("stream session: input frame ", n,
                                          " is not in the ring")));
    return false;
  }
  if (n - popped >= ready_capacity) {
    Fail(absl::InternalError("stream session: output queue overflow"));
    return false;
  }
  if (resample) {
    std::copy(resampled.begin(), resampled.end(), ReadyRotations(n));
  }
  Anchor(n);
  ++out.count;
  return true;
}

// The offline pipeline's per-frame anchoring (anchor.h) to input frame n,
// in place in the output ring.
void StreamSession::State::Anchor(int64_t n) {
  const size_t nj = static_cast<size_t>(joints);
  const auto input = absl::MakeConstSpan(InRotations(n), nj);
  const auto pose = absl::MakeSpan(ReadyRotations(n), nj);
  content_translations[static_cast<size_t>(hips)] =
      in_hips[static_cast<size_t>(n % in_capacity)];
  const auto translations = absl::MakeConstSpan(content_translations);
  anchor.CopyContent(input, translations, pose,
                     absl::MakeSpan(pose_translations));
  anchor.Anchor(input, translations, pose, absl::MakeSpan(pose_translations));
  if (lock_feet) foot_lock.Apply(pose, absl::MakeSpan(pose_translations));
  ready_hips[static_cast<size_t>(n % ready_capacity)] =
      pose_translations[static_cast<size_t>(hips)];
}

// ----------------------------------------------------------------- session

StreamSession::StreamSession(std::unique_ptr<State> state)
    : state_(std::move(state)) {}
StreamSession::StreamSession(StreamSession&&) noexcept = default;
StreamSession& StreamSession::operator=(StreamSession&&) noexcept = default;
StreamSession::~StreamSession() = default;

absl::StatusOr<StreamSession> StreamSession::Create(
    std::shared_ptr<const model::Model> model,
    std::shared_ptr<const Style> style, const motion::Skeleton& skeleton,
    const StreamOptions& options) {
  if (absl::Status s = CheckTransferArguments(
          model.get(), style.get(), options.lookahead_tokens, "stream session");
      !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckInputFps(options.input_fps, "stream session");
      !s.ok()) {
    return s;
  }
  if (options.start_frame < 0 || options.start_frame > kMaxStartFrame) {
    return absl::InvalidArgumentError(
        absl::StrCat("stream session: start frame ", options.start_frame,
                     " is outside 0..", kMaxStartFrame));
  }
  if (options.max_unpopped_frames < 1 ||
      options.max_unpopped_frames > kMaxUnpoppedFrames) {
    return absl::InvalidArgumentError(absl::StrCat(
        "stream session: max unpopped frames ", options.max_unpopped_frames,
        " is outside 1..", kMaxUnpoppedFrames));
  }
  if (absl::Status s = skeleton.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("stream session: skeleton: ", s.message()));
  }
  absl::StatusOr<motion::RigInfo> rig =
      motion::DescribeRig(skeleton, options.rig);
  if (!rig.ok()) {
    return absl::Status(
        rig.status().code(),
        absl::StrCat("stream session: skeleton: ", rig.status().message()));
  }
  std::unique_ptr<RigStage> rig_stage;
  if (!rig->is_model_rig) {
    // A legless rig gets the estimated legs added to its output.
    absl::StatusOr<motion::Retargeter> retargeter = motion::Retargeter::Create(
        skeleton, *rig, motion::BandaiReferenceSkeleton(), model->reference(),
        options.lower_body == LowerBody::kEstimated);
    if (!retargeter.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "stream session: skeleton: ", retargeter.status().message()));
    }
    rig_stage = std::make_unique<RigStage>(*std::move(retargeter));
  }
  const motion::Skeleton& model_skeleton =
      rig_stage != nullptr ? rig_stage->retargeter.proxy() : skeleton;
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(model_skeleton);
  if (!binding.ok()) {
    return absl::Status(
        binding.status().code(),
        absl::StrCat("stream session: skeleton: ", binding.status().message()));
  }
  if (absl::Status s = ContentAnchor::CheckSkeleton(model_skeleton, *binding);
      !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("stream session: skeleton: ", s.message()));
  }
  absl::StatusOr<TokenTransfer> transfer = TokenTransfer::Create(
      model, style, options.method, options.lookahead_tokens, options.strength);
  if (!transfer.ok()) return transfer.status();
  auto state = std::make_unique<State>(std::move(model), std::move(style),
                                       model_skeleton, *binding, options,
                                       *std::move(transfer));
  state->Allocate();
  state->rig_info = *std::move(rig);
  if (rig_stage != nullptr) {
    rig_stage->Allocate(state->max_pending);
    state->in_norms.assign(
        std::max<size_t>(state->in_norms.size(), rig_stage->joints), 1.0);
    state->rig = std::move(rig_stage);
  }
  if (state->rig != nullptr) {
    const absl::Span<const int> map =
        state->rig->retargeter.output_joint_of_rig();
    state->output_joint_of_input.assign(map.begin(), map.end());
  } else {
    state->output_joint_of_input.resize(skeleton.num_joints());
    for (int j = 0; j < skeleton.num_joints(); ++j) {
      state->output_joint_of_input[j] = j;
    }
  }
  return StreamSession(std::move(state));
}

int StreamSession::latency_frames() const { return state_->latency; }

absl::Status StreamSession::Push(
    absl::Span<const Eigen::Quaterniond> local_rotations,
    const Eigen::Vector3d& hips_translation) {
  State& st = *state_;
  if (st.finished) {
    return absl::FailedPreconditionError(
        "stream session: Push after Finish (Reset to start a new stream)");
  }
  if (!st.error.ok()) return st.error;
  const int64_t index = st.in.count;
  // The stream's own skeleton: the rig's when it is retargeted.
  const motion::Skeleton& input_skeleton =
      st.rig != nullptr ? st.rig->retargeter.rig() : st.skeleton;
  if (absl::Status s =
          CheckInputFrame(input_skeleton, index, local_rotations,
                          hips_translation, absl::MakeSpan(st.in_norms));
      !s.ok()) {
    return s;
  }
  if (index - st.popped >= st.max_pending) {
    return absl::ResourceExhaustedError(absl::StrFormat(
        "stream session: %d input frames are waiting for their output to be "
        "popped (at most %d); Pop before pushing more",
        index - st.popped, st.max_pending));
  }
  const auto norms = absl::MakeConstSpan(st.in_norms);
  Quaterniond* model_rotations = st.InRotations(index);
  Vector3d& model_hips =
      st.in_hips[static_cast<size_t>(index % st.in_capacity)];
  if (st.rig != nullptr) {
    model_hips = st.rig->ToModel(
        index, local_rotations, norms, hips_translation,
        absl::MakeSpan(model_rotations, static_cast<size_t>(st.joints)));
  } else {
    NormalizeInputFrame(local_rotations, norms, model_rotations);
    model_hips = hips_translation;
  }
  ++st.in.count;
  st.Run();
  return st.error;
}

absl::Status StreamSession::Finish() {
  State& st = *state_;
  if (st.finished) {
    return absl::FailedPreconditionError("stream session: Finish called twice");
  }
  st.finished = true;
  if (!st.error.ok()) return st.error;
  const int64_t inputs = st.in.count;
  const int64_t frames =
      st.resample ? motion::ResampledFrameCount(inputs, st.options.input_fps,
                                                model::kModelFps)
                  : inputs;
  if (inputs == 0) {
    return absl::InvalidArgumentError(
        "stream session: the stream ended before its first frame, so "
        "nothing is output");
  }
  // The model's stages run over the edge-padded stream; the decoded and
  // output frames are the content's. The padding alone gives the model
  // more than model::kMinFrames, so a stream shorter than one token (even
  // one frame) is stylized too: its output is made here, at the end.
  static_assert(1 + 2 * kEdgePadding >= model::kMinFrames);
  const int64_t padded = frames + 2 * kEdgePadding;
  const int64_t latents = model::LatentLength(padded);
  const int64_t tokens = model::TokenCount(latents);
  st.in.final = inputs;
  st.frames.final = padded;
  st.transferred.final = tokens;
  st.merged.final = latents;
  st.decoded.final = frames;
  st.last_content_token = LastContentToken(frames);
  st.resampled_final = st.resample
                           ? motion::ResampledFrameCount(
                                 frames, model::kModelFps, st.options.input_fps)
                           : frames;
  st.out.final = inputs;
  // The rest of the content and the end padding, then the trailing padding
  // of every layer.
  st.Run();
  if (st.error.ok()) st.AddLatents(st.encoder_stack.Finish(), /*last=*/true);
  if (st.error.ok()) st.AddMerged(st.merge_stepper.Finish(latents));
  if (st.error.ok() && st.merged.count != st.merged.final) {
    st.Fail(absl::InternalError(
        absl::StrCat("stream session: ", st.merged.count, " of ",
                     st.merged.final, " latents merged at the end")));
  }
  if (st.error.ok()) {
    const model::ConstMatRef upper = st.upper_stack.Finish();
    st.AddDecoded(upper, st.lower_stack.Finish());
  }
  return st.error;
}

bool StreamSession::Pop(OutputFrame* frame) {
  State& st = *state_;
  if (st.popped >= st.out.count) return false;
  const int64_t n = st.popped;
  frame->index = n;
  frame->rotations =
      absl::MakeConstSpan(st.ReadyRotations(n), static_cast<size_t>(st.joints));
  frame->hips_translation =
      st.ready_hips[static_cast<size_t>(n % st.ready_capacity)];
  if (st.rig != nullptr) st.rig->FromModel(frame);
  ++st.popped;
  return true;
}

const motion::RigInfo& StreamSession::rig() const { return state_->rig_info; }
const motion::Skeleton& StreamSession::output_skeleton() const {
  return state_->rig != nullptr ? state_->rig->retargeter.output_rig()
                                : state_->skeleton;
}
absl::Span<const int> StreamSession::output_joint_of_input() const {
  return state_->output_joint_of_input;
}
absl::Span<const int> StreamSession::added_joints() const {
  return state_->rig != nullptr ? state_->rig->retargeter.added_joints()
                                : absl::Span<const int>();
}
int64_t StreamSession::frames_in() const { return state_->in.count; }
int64_t StreamSession::frames_out() const { return state_->popped; }
int64_t StreamSession::ready_frames() const {
  return state_->out.count - state_->popped;
}

void StreamSession::Reset() { state_->Reset(); }

std::vector<int64_t> StreamSession::BufferCapacities() const {
  return state_->Capacities();
}

}  // namespace gestyle::stylize
