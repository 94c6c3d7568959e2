#include "gestyle/stylize/pipeline.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "Eigen/Geometry"
#include "absl/strings/str_cat.h"
#include "gestyle/model/config.h"
#include "gestyle/model/tokens.h"
#include "gestyle/model/transformer.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/reference_skeleton.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rig.h"
#include "gestyle/stylize/anchor.h"
#include "gestyle/stylize/foot_lock.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle::stylize {
namespace {

absl::Status ContentError(const absl::Status& status) {
  return absl::InvalidArgumentError(
      absl::StrCat("content clip: ", status.message()));
}

constexpr uint64_t kExponentBits = 0x7ff0000000000000;

// 1 when x is an infinity or a NaN (exponent bits all ones), else 0.
inline uint64_t NonFinite(double x) {
  return static_cast<uint64_t>((std::bit_cast<uint64_t>(x) & kExponentBits) ==
                               kExponentBits);
}

// Whether every rotation and translation of `m` is finite: a branch-free
// pass over the coefficients (Eigen's quaternions and vectors are plain
// arrays of doubles) that vectorises, so that the common case costs a
// fraction of the per-sample checks that name the culprit.
bool AllFinite(const motion::Motion& m) {
  static_assert(sizeof(Eigen::Quaterniond) == 4 * sizeof(double) &&
                sizeof(Eigen::Vector3d) == 3 * sizeof(double));
  auto none_bad = [](const double* p, size_t n) {
    uint64_t bad = 0;
    for (size_t i = 0; i < n; ++i) bad |= NonFinite(p[i]);
    return bad == 0;
  };
  return (m.rotations.empty() || none_bad(m.rotations.front().coeffs().data(),
                                          4 * m.rotations.size())) &&
         (m.translations.empty() ||
          none_bad(m.translations.front().data(), 3 * m.translations.size()));
}

// Transferred tokens of the whole clip by `method`. Soft and hard swaps run
// the whole-sequence transformer, which equals TokenTransfer per token to
// GEMM rounding; the baselines run TokenTransfer itself.
absl::Status TransferTokens(const model::Model& model, const Style& style,
                            const model::Mat& tokens,
                            const StylizeOptions& options, model::Mat* out) {
  out->resize(model::kTokenDim, tokens.cols());
  if (absl::Status s = CheckStrength(options.strength, "stylize"); !s.ok()) {
    return s;
  }
  if (options.strength == 0.f) {  // as TokenTransfer: no method runs
    *out = tokens;
    return absl::OkStatus();
  }
  if (options.method == Method::kSoft || options.method == Method::kHard) {
    absl::Status s =
        SwapClipTokens(model.transformer(), *style.bank, options.method, tokens,
                       options.lookahead_tokens, *out);
    if (!s.ok() || options.strength == 1.f) return s;
    // TokenTransfer::Transfer's blend, so that a stream rounds as this does.
    for (Eigen::Index n = 0; n < tokens.cols(); ++n) {
      BlendTokenStrength(options.strength, tokens.col(n), out->col(n));
    }
    return absl::OkStatus();
  }
  // Non-owning handles: `transfer` does not outlive this call.
  absl::StatusOr<TokenTransfer> transfer = TokenTransfer::Create(
      std::shared_ptr<const model::Model>(std::shared_ptr<const void>(),
                                          &model),
      std::shared_ptr<const Style>(std::shared_ptr<const void>(), &style),
      options.method, options.lookahead_tokens, options.strength);
  if (!transfer.ok()) return transfer.status();
  TransferWorkspace work(style.bank->size());
  for (Eigen::Index n = 0; n < tokens.cols(); ++n) {
    absl::Status s = transfer->Transfer(tokens, 0, n, work, out->col(n));
    if (!s.ok()) return s;
  }
  return absl::OkStatus();
}

// The content clip checked before any model work (each refusal says what is
// wrong and where), and its binding to the model's profile.
absl::StatusOr<motion::ProfileBinding> CheckContent(
    const motion::Motion& content) {
  if (absl::Status s = content.skeleton.Validate(); !s.ok()) {
    return ContentError(s);
  }
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(content.skeleton);
  if (!binding.ok()) return ContentError(binding.status());
  if (absl::Status s = ContentAnchor::CheckSkeleton(content.skeleton, *binding);
      !s.ok()) {
    return ContentError(s);
  }
  if (content.num_frames <= 0) {
    return absl::InvalidArgumentError("content clip: the clip has no frames");
  }
  const size_t samples = static_cast<size_t>(content.num_frames) *
                         static_cast<size_t>(content.num_joints());
  if (content.rotations.size() != samples ||
      content.translations.size() != samples) {
    return absl::InvalidArgumentError(absl::StrCat(
        "content clip: ", content.rotations.size(), " rotations and ",
        content.translations.size(), " translations for ", content.num_frames,
        " frames of ", content.num_joints(), " joints"));
  }
  if (!std::isfinite(content.fps) || content.fps <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "content clip: frame rate ", content.fps, " is not a positive number"));
  }
  if (!AllFinite(content)) {
    for (int f = 0; f < content.num_frames; ++f) {
      for (int j = 0; j < content.num_joints(); ++j) {
        if (!content.rotation(f, j).coeffs().allFinite() ||
            !content.translation(f, j).allFinite()) {
          return absl::InvalidArgumentError(
              absl::StrCat("content clip: frame ", f, ", joint \"",
                           content.skeleton.joint(j).name, "\" is not finite"));
        }
      }
    }
  }
  return binding;
}

// The model's stylized channels for every frame of `base` (the content at
// the model rate), and the Hips yaw of each frame, kept for decoding.
struct StylizedChannels {
  std::vector<double> yaw;
  model::Mat upper;
  model::Mat lower;
};

// The model, from the content's representation at the model rate (the
// upper body, all the model reads) to the stylized channels. Its temporaries
// are freed (on return) before the output is made.
// The auto-encoder runs on the clip edge-padded (kEdgePaddingFrames copies
// of its first frame before it, as many of its last after it) and the
// padding is cropped from its output, so that the zero padding of the
// convolutions and the short end tokens distort only the padding; the
// transfer sees the content tokens alone (pipeline.h).
absl::StatusOr<StylizedChannels> RunModel(const model::Model& model,
                                          const Style& style,
                                          const motion::Motion& content,
                                          const motion::ProfileBinding& binding,
                                          const motion::Motion& base,
                                          const StylizeOptions& options) {
  const int frames = base.num_frames;
  StylizedChannels out;
  out.yaw.resize(static_cast<size_t>(frames));
  constexpr int kPad = kEdgePaddingFrames;
  const int padded = frames + 2 * kPad;
  Eigen::MatrixXf upper(motion::kUpperChannels, padded);
  motion::RepresentationEncoder encoder(content.skeleton, binding,
                                        model.reference());
  for (int f = 0; f < frames; ++f) {
    out.yaw[static_cast<size_t>(f)] = encoder.EncodeUpperFrame(
        motion::FrameRotations(base, f),
        absl::MakeSpan(upper.col(kPad + f).data(), motion::kUpperChannels));
  }
  upper.leftCols(kPad).colwise() = upper.col(kPad);
  upper.rightCols(kPad).colwise() = upper.col(kPad + frames - 1);
  const model::Mat latents = model.encoder().Forward(upper);
  const model::Mat tokens = model::Tokenize(latents);
  const int64_t first = FirstContentToken(model.geometry());
  const int64_t last = LastContentToken(frames);
  const model::Mat content_tokens = tokens.middleCols(first, last - first + 1);
  model::Mat content_transferred;
  if (absl::Status s = TransferTokens(model, style, content_tokens, options,
                                      &content_transferred);
      !s.ok()) {
    return s;
  }
  model::Mat transferred(model::kTokenDim, tokens.cols());
  for (Eigen::Index n = 0; n < tokens.cols(); ++n) {
    transferred.col(n) = content_transferred.col(static_cast<Eigen::Index>(
        EdgeTokenSource(n, last, model.geometry()) - first));
  }
  const model::Mat merged =
      model::Merge(transferred, latents.cols(), model.geometry());
  out.upper =
      model.upper_decoder().Decode(merged, padded).middleCols(kPad, frames);
  out.lower =
      model.lower_decoder().Decode(merged, padded).middleCols(kPad, frames);
  LowerSmoothing smoothing(model.geometry());
  for (int f = 0; f < frames; ++f) {
    smoothing.Frame(
        absl::MakeSpan(out.lower.col(f).data(), motion::kLowerChannels));
  }
  UpperBlend blend(style, options.method, options.strength);
  for (int f = 0; f < frames && !options.raw_decoder_output; ++f) {
    blend.Frame(
        absl::MakeConstSpan(upper.col(kPad + f).data(), motion::kUpperChannels),
        absl::MakeSpan(out.upper.col(f).data(), motion::kUpperChannels));
  }
  return out;
}

// The per-frame steps after the model that both output paths share: a model
// frame's joints decoded onto an output frame, and the output frame anchored
// to its content frame and its feet locked. Frames must be anchored in order
// (the foot lock carries state from frame to frame).
class FrameFinisher {
 public:
  // `content`, `binding` and `channels` must outlive the finisher.
  FrameFinisher(const model::Model& model, const motion::Motion& content,
                const motion::ProfileBinding& binding,
                const StylizeOptions& options, const StylizedChannels& channels)
      : content_(content),
        channels_(channels),
        decoder_(content.skeleton, binding, model.reference()),
        anchor_(content.skeleton, binding, model.reference().upper[0],
                options.lower_body),
        lock_feet_(options.foot_lock &&
                   options.lower_body == LowerBody::kEstimated),
        foot_lock_(content.skeleton, binding, content.fps) {}

  // Model frame `f`'s joints written over `rotations` (their parents are
  // the content's).
  void Decode(int f, absl::Span<Eigen::Quaterniond> rotations) const {
    decoder_.DecodeFrame(absl::MakeConstSpan(channels_.upper.col(f).data(),
                                             motion::kUpperChannels),
                         absl::MakeConstSpan(channels_.lower.col(f).data(),
                                             motion::kLowerChannels),
                         channels_.yaw[static_cast<size_t>(f)], rotations);
  }

  // Content frame `f`'s translations and non-profile rotations copied over
  // the output frame.
  void CopyContent(int f, absl::Span<Eigen::Quaterniond> rotations,
                   absl::Span<Eigen::Vector3d> translations) const {
    anchor_.CopyContent(motion::FrameRotations(content_, f),
                        motion::FrameTranslations(content_, f), rotations,
                        translations);
  }

  // The output frame anchored to content frame `f`, then its feet locked.
  void Anchor(int f, absl::Span<Eigen::Quaterniond> rotations,
              absl::Span<Eigen::Vector3d> translations) {
    anchor_.Anchor(motion::FrameRotations(content_, f),
                   motion::FrameTranslations(content_, f), rotations,
                   translations);
    if (lock_feet_) foot_lock_.Apply(rotations, translations);
  }

 private:
  const motion::Motion& content_;
  const StylizedChannels& channels_;
  const motion::RepresentationDecoder decoder_;
  ContentAnchor anchor_;
  const bool lock_feet_;
  FootLock foot_lock_;
};

// The output of a clip at the model rate. Frame by frame: the content frame,
// the model's joints decoded onto it, anchored; each output frame is written
// once, while it is in cache.
motion::Motion OutputAtModelRate(const motion::Motion& content,
                                 FrameFinisher* finish) {
  const size_t n = static_cast<size_t>(content.num_joints());
  const size_t samples = static_cast<size_t>(content.num_frames) * n;
  motion::Motion out;
  out.skeleton = content.skeleton;
  out.fps = content.fps;
  out.num_frames = content.num_frames;
  out.rotations.resize(samples);
  out.translations.resize(samples);
  for (int f = 0; f < content.num_frames; ++f) {
    const size_t first = static_cast<size_t>(f) * n;
    const auto rotations = absl::MakeSpan(out.rotations.data() + first, n);
    const auto translations =
        absl::MakeSpan(out.translations.data() + first, n);
    std::copy_n(content.rotations.begin() + first, n, rotations.begin());
    std::copy_n(content.translations.begin() + first, n, translations.begin());
    finish->Decode(f, rotations);
    finish->Anchor(f, rotations, translations);
  }
  return out;
}

// The output of a clip at another rate: decoded onto the content resampled
// to the model rate (`content60`) in place, resampled back, then anchored to
// the input frames: resampling interpolates the translations and other
// joints between the content's frames, so they are copied back.
absl::StatusOr<motion::Motion> OutputResampled(const motion::Motion& content,
                                               motion::Motion content60,
                                               FrameFinisher* finish) {
  const size_t n = static_cast<size_t>(content.num_joints());
  const size_t samples = static_cast<size_t>(content.num_frames) * n;
  for (int f = 0; f < content60.num_frames; ++f) {
    finish->Decode(f, absl::MakeSpan(content60.rotations.data() + f * n, n));
  }
  absl::StatusOr<motion::Motion> back =
      motion::Resample(content60, content.fps);
  if (!back.ok()) return back.status();
  motion::Motion out = *std::move(back);
  // The model-rate clip can end up to one model frame before the input's
  // last frame; the missing frames hold the last pose, as resampling does
  // at a clip's end.
  const int have = out.num_frames;
  out.rotations.resize(samples);
  out.translations.resize(samples);
  for (int f = have; f < content.num_frames; ++f) {
    std::copy_n(out.rotations.begin() + (have - 1) * n, n,
                out.rotations.begin() + f * n);
  }
  out.num_frames = content.num_frames;
  out.fps = content.fps;
  for (int f = 0; f < content.num_frames; ++f) {
    const auto rotations = absl::MakeSpan(out.rotations.data() + f * n, n);
    const auto translations =
        absl::MakeSpan(out.translations.data() + f * n, n);
    finish->CopyContent(f, rotations, translations);
    finish->Anchor(f, rotations, translations);
  }
  return out;
}

// StylizeOffline for a clip on the model's own rig (the Bandai profile).
absl::StatusOr<motion::Motion> StylizeModelRig(const model::Model& model,
                                               const Style& style,
                                               const motion::Motion& content,
                                               const StylizeOptions& options) {
  absl::StatusOr<motion::ProfileBinding> binding = CheckContent(content);
  if (!binding.ok()) return binding.status();
  const bool resample = !IsModelRate(content.fps);
  // The edge padding (RunModel) gives the model more than model::kMinFrames
  // even for a one-frame clip (which resamples to one frame), so a clip
  // shorter than one token is stylized as any other.
  static_assert(1 + 2 * kEdgePaddingFrames >= model::kMinFrames);

  motion::Motion content60;
  if (resample) {
    absl::StatusOr<motion::Motion> r =
        motion::Resample(content, model::kModelFps);
    if (!r.ok()) return ContentError(r.status());
    content60 = *std::move(r);
  }
  absl::StatusOr<StylizedChannels> channels = RunModel(
      model, style, content, *binding, resample ? content60 : content, options);
  if (!channels.ok()) return channels.status();
  FrameFinisher finish(model, content, *binding, options, *channels);
  if (!resample) return OutputAtModelRate(content, &finish);
  return OutputResampled(content, std::move(content60), &finish);
}

}  // namespace

absl::StatusOr<motion::Motion> StylizeOffline(const model::Model& model,
                                              const Style& style,
                                              const motion::Motion& content,
                                              const StylizeOptions& options) {
  if (absl::Status s = CheckTransferArguments(
          &model, &style, options.lookahead_tokens, "stylize");
      !s.ok()) {
    return s;
  }
  absl::StatusOr<motion::RigInfo> rig =
      motion::DescribeRig(content.skeleton, options.rig);
  if (!rig.ok()) return ContentError(rig.status());
  if (rig->is_model_rig) {
    return StylizeModelRig(model, style, content, options);
  }
  // A legless rig gets the estimated legs added to its output.
  absl::StatusOr<motion::Retargeter> retargeter = motion::Retargeter::Create(
      content.skeleton, *rig, motion::BandaiReferenceSkeleton(),
      model.reference(), options.lower_body == LowerBody::kEstimated);
  if (!retargeter.ok()) return ContentError(retargeter.status());
  absl::StatusOr<motion::Motion> on_model = retargeter->ToModel(content);
  if (!on_model.ok()) return ContentError(on_model.status());
  absl::StatusOr<motion::Motion> stylized =
      StylizeModelRig(model, style, *on_model, options);
  if (!stylized.ok()) return stylized.status();
  return retargeter->FromModel(*stylized, content);
}

}  // namespace gestyle::stylize
