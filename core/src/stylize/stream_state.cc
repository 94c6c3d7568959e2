// The cascade of a stream session's state (stream_state.h).
#include "stream_state.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "gestyle/model/autoencoder.h"
#include "gestyle/model/config.h"
#include "gestyle/model/streaming.h"
#include "gestyle/model/tokens.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle::stylize {

int64_t StreamSession::State::TokenPhase(model::Geometry g) {
  const auto encoder = model::Encoder::StackShapes(g);
  return (model::StackLastInput(encoder, model::LastLatentOfToken(0)) + 1) %
         model::kFramesPerTokenStride;
}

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
  AddLatents(encoder_stack.Push(staged.leftCols(n), work->stack()));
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
  absl::Status s = transfer.Transfer(window, lo + p, source + p,
                                     work->transfer(), transferred_token, p);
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
  const model::ConstMatRef upper = upper_stack.Push(batch, work->stack());
  AddDecoded(upper, lower_stack.Push(batch, work->stack()));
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

}  // namespace gestyle::stylize
