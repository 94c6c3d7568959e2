// The stream session's API (stream_session.h); its state and cascade are
// stream_state.h, its rig stage rig_stage.h, its latency latency.cc.
#include "gestyle/stylize/stream_session.h"

#include <algorithm>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "gestyle/model/config.h"
#include "gestyle/model/tokens.h"
#include "gestyle/motion/reference_skeleton.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rig.h"
#include "gestyle/stylize/anchor.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/transfer.h"
#include "rig_stage.h"
#include "stream_state.h"

namespace gestyle::stylize {

using Eigen::Quaterniond;
using Eigen::Vector3d;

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

void StreamWorkspace::Reserve(int64_t stack_floats, int64_t style_tokens) {
  stack_.Reserve(stack_floats);
  // A TransferWorkspace is sized once, for banks of up to its size.
  if (transfer_.ws.max_style_tokens() < style_tokens) {
    transfer_ = TransferWorkspace(style_tokens);
  }
}

int StreamSession::latency_frames() const { return state_->latency; }

absl::Status StreamSession::Push(
    absl::Span<const Eigen::Quaterniond> local_rotations,
    const Eigen::Vector3d& hips_translation) {
  return Push(local_rotations, hips_translation, state_->OwnWorkspace());
}

absl::Status StreamSession::Push(
    absl::Span<const Eigen::Quaterniond> local_rotations,
    const Eigen::Vector3d& hips_translation, StreamWorkspace& work) {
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
  st.Use(work);
  st.Run();
  st.Release();
  return st.error;
}

absl::Status StreamSession::Finish() { return Finish(state_->OwnWorkspace()); }

absl::Status StreamSession::Finish(StreamWorkspace& work) {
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
  static_assert(1 + 2 * State::kEdgePadding >= model::kMinFrames);
  const int64_t padded = frames + 2 * State::kEdgePadding;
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
  st.Use(work);
  st.Run();
  if (st.error.ok()) {
    st.AddLatents(st.encoder_stack.Finish(work.stack()), /*last=*/true);
  }
  if (st.error.ok()) st.AddMerged(st.merge_stepper.Finish(latents));
  if (st.error.ok() && st.merged.count != st.merged.final) {
    st.Fail(absl::InternalError(
        absl::StrCat("stream session: ", st.merged.count, " of ",
                     st.merged.final, " latents merged at the end")));
  }
  if (st.error.ok()) {
    const model::ConstMatRef upper = st.upper_stack.Finish(work.stack());
    st.AddDecoded(upper, st.lower_stack.Finish(work.stack()));
  }
  st.Release();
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
