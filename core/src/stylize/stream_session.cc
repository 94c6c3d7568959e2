#include "gestyle/stylize/stream_session.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "gestyle/model/autoencoder.h"
#include "gestyle/model/config.h"
#include "gestyle/model/layers.h"
#include "gestyle/model/tokens.h"
#include "gestyle/model/transformer.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/stylize/anchor.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle::stylize {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using model::Conv1d;
using model::Mat;
using model::Vec;

constexpr int64_t kUnknown = std::numeric_limits<int64_t>::max();

// Validation of pushed frames and of the stream rate.
constexpr double kUnitTolerance = 1e-3;
constexpr double kMinFps = 1.0;
constexpr double kMaxFps = 1000.0;

// Input frames a caller may push ahead of the frames it has popped, beyond
// the latency (see Push in the header). Bounds the output queue.
constexpr int64_t kPendingSlack = 128;

// Columns kept per convolution / upsampling stage: every column reads at
// most three consecutive columns of the stage before it, and the cascade
// consumes each column before the next one is made.
constexpr int kStageRing = 8;
// Raw content tokens: one band (2 omega + 1) plus the token that enters.
constexpr int kTokenRing = model::kMaxBandTokens + 1;

// Model frames of edge padding before and after the content (pipeline.h).
constexpr int64_t kEdgePadding = kEdgePaddingFrames;
static_assert(kEdgePadding > 0 &&
              kEdgePadding % model::kFramesPerTokenStride == 0);

// ---------------------------------------------------------------- latency
//
// Receptive fields, as the last item of the previous stage that an item
// needs (autoencoder.h, tokens.h, transformer.h):
// - encoder latent l reads frames <= 4l + 3;
// - raw token n reads latents <= 2n + 3;
// - transferred token n reads raw tokens <= n + f;
// - merged latent m reads transferred tokens <= floor(m / 2);
// - decoded frame t reads merged latents <= floor((floor(t / 2) + 1) / 2) + 1
//   (conv k3 after each upsampling: t -> h1 floor(t/2) + 1 -> latent).
// These are frames of the edge-padded stream. The start padding shifts
// output and input alike by kEdgePadding, a multiple of the token stride, so
// the lag of every content frame is the unpadded one; the padding frames
// themselves are copies of the first content frame, which arrives first.
constexpr int64_t FrameForLatent(int64_t latent) { return 4 * latent + 3; }
constexpr int64_t LatentForToken(int64_t token) { return 2 * token + 3; }
constexpr int64_t TokenForTransfer(int64_t token, int f) { return token + f; }
constexpr int64_t TransferForMerged(int64_t latent) { return latent / 2; }
constexpr int64_t MergedForFrame(int64_t frame) {
  return (frame / 2 + 1) / 2 + 1;
}
// Last model input frame that model output frame t depends on.
constexpr int64_t ModelInputFor(int64_t t, int f) {
  return FrameForLatent(LatentForToken(
      TokenForTransfer(TransferForMerged(MergedForFrame(t)), f)));
}
// ModelInputFor(t + 8) == ModelInputFor(t) + 8: the lag repeats every token
// stride of frames.
constexpr int64_t ModelLag(int64_t t, int f) {
  const int64_t r = t % model::kFramesPerTokenStride;
  return ModelInputFor(r, f) - r;
}
static_assert(ModelInputFor(10, 3) == ModelInputFor(2, 3) + 8);

int ClampLookahead(int f) { return std::clamp(f, 0, model::kMaxLookahead); }

// Whether k * step is exact in double for every k below 2^31: step is an odd
// integer below 2^21 times a power of two. Then the index arithmetic of
// Resample equals exact rational arithmetic.
bool ExactProducts(double step) {
  int exponent = 0;
  const double mantissa = std::frexp(step, &exponent);
  auto m = static_cast<int64_t>(std::ldexp(mantissa, 53));
  if (m == 0) return true;
  while (m % 2 == 0) m /= 2;
  return m < (int64_t{1} << 21);
}

// x = num / den with den <= max_den, to a relative 1e-14 (continued
// fractions); false when no such fraction exists.
bool SmallRational(double x, int64_t max_den, int64_t* num, int64_t* den) {
  int64_t h0 = 0, h1 = 1, k0 = 1, k1 = 0;
  double r = x;
  for (int iter = 0; iter < 64; ++iter) {
    const double a = std::floor(r);
    if (!(a < 1e15)) return false;
    // Past the first term, a term above max_den makes the denominator exceed
    // it (and could overflow the products below).
    if (k1 > 0 && a > static_cast<double>(max_den)) return false;
    const auto ai = static_cast<int64_t>(a);
    const int64_t h2 = ai * h1 + h0;
    const int64_t k2 = ai * k1 + k0;
    if (k2 > max_den) return false;
    h0 = h1;
    h1 = h2;
    k0 = k1;
    k1 = k2;
    if (std::abs(x - static_cast<double>(h1) / static_cast<double>(k1)) <=
        1e-14 * x) {
      *num = h1;
      *den = k1;
      return true;
    }
    const double frac = r - a;
    if (!(frac > 0)) return false;
    r = 1.0 / frac;
  }
  return false;
}

int64_t FloorDiv(int64_t a, int64_t b) {
  const int64_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

// Latency in input frames at `fps` for lookahead f: the supremum over output
// frames n of (input frame needed by n) - n, where n samples model time
// x = n a (a = 60 / fps model frames per input frame), needs model output
// frame c = ceil(x), which needs model input frame c + lag(c), which needs
// input frame ceil(b (c + lag(c))) with b = 1 / a. Need - n = ceil(b (c - x +
// lag(c))): the worst phase maximises c - x for the c of largest lag.
//
// For a = P / Q (to 1e-14, Q <= 2^20) the phases x mod 8 that occur are the
// multiples of gcd(P, 8) / Q, so the supremum is a maximum over 8 cases,
// computed in integers. Where a resampling step is not exact in double
// (29.97 fps, 24 fps on the way in), a sample that lands exactly on an input
// frame may round just past it and need the next one; the bound counts the
// later frame there, so it can exceed the need by one frame at such rates.
// Rates that are no such fraction take the dense limit.
int InputLatencyFrames(int f, double fps) {
  const int model_latency = ModelLatencyFrames(f);
  if (IsModelRate(fps)) return model_latency;
  int64_t p = 0, q = 0;
  if (!SmallRational(model::kModelFps / fps, int64_t{1} << 20, &p, &q)) {
    const double y = fps / model::kModelFps * (model_latency + 1);
    return static_cast<int>(std::floor(y + 1e-9)) + 1;
  }
  const bool out_exact = ExactProducts(model::kModelFps / fps);
  const bool in_exact = ExactProducts(fps / model::kModelFps);
  const int64_t g = std::gcd(p, int64_t{model::kFramesPerTokenStride});
  // ceil(y_num / p), or floor + 1 at an exact hit the double product may
  // overshoot.
  auto need = [&](int64_t y_num) {
    const int64_t fl = FloorDiv(y_num, p);
    if (fl * p == y_num) return in_exact ? fl : fl + 1;
    return fl + 1;
  };
  int64_t best = 0;
  const int64_t period = model::kFramesPerTokenStride;
  for (int64_t c0 = 1; c0 <= period; ++c0) {
    // Smallest phase v = k g / Q in (c0 - 1, c0].
    const int64_t k = FloorDiv((c0 - 1) * q, g) + 1;
    if (k * g > c0 * q) continue;
    const int64_t lag = ModelLag(c0, f);
    if (k * g < c0 * q) {
      best = std::max(best, need(q * (c0 + lag) - k * g));
      continue;
    }
    best = std::max(best, need(q * lag));
    if (!out_exact) best = std::max(best, need(q * (1 + ModelLag(c0 + 1, f))));
  }
  return static_cast<int>(best);
}

// Frames Resample produces, for streams of any length (ResampledFrameCount's
// formula, evaluated identically where it applies).
int64_t FrameCount(int64_t frames, double from_fps, double to_fps) {
  if (frames <= std::numeric_limits<int>::max()) {
    return motion::ResampledFrameCount(static_cast<int>(frames), from_fps,
                                       to_fps);
  }
  return static_cast<int64_t>(std::floor(
             static_cast<double>(frames - 1) * (to_fps / from_fps) + 1e-3)) +
         1;
}

// ------------------------------------------------------------------ stages

// A stage of the cascade: `count` items made so far; `final` items in all
// (kUnknown until Finish).
struct Stage {
  int64_t count = 0;
  int64_t final = kUnknown;
  // Item i of this stage is still to come (it exists and is not made yet).
  bool Pending(int64_t i) const { return i >= count && i < final; }
  // Item i lies in the zero padding (before the start or past the end).
  bool Padding(int64_t i) const { return i < 0 || i >= final; }
};

float* RingCol(Mat& ring, int64_t i) {
  return ring.col(static_cast<Eigen::Index>(i % ring.cols())).data();
}
const float* RingCol(const Mat& ring, int64_t i) {
  return ring.col(static_cast<Eigen::Index>(i % ring.cols())).data();
}

// Column i of `conv` over the stage `in` held in `ring`: ready when no tap is
// pending.
bool ConvReady(const Conv1d& conv, const Stage& in, int64_t i) {
  for (int k = 0; k < conv.kernel(); ++k) {
    if (in.Pending(i * conv.stride() + k - conv.padding())) return false;
  }
  return true;
}

// out = bias + sum_k W_k in[i * stride + k - padding] over the taps inside the
// input (torch Conv1d with zero padding), then GeLU if asked.
void ConvColumn(const Conv1d& conv, const Mat& ring, const Stage& in, int64_t i,
                bool gelu, float* out) {
  const int in_ch = conv.in_channels();
  Eigen::Map<Vec> o(out, conv.out_channels());
  o = conv.bias();
  for (int k = 0; k < conv.kernel(); ++k) {
    const int64_t idx = i * conv.stride() + k - conv.padding();
    if (in.Padding(idx)) continue;
    o.noalias() +=
        conv.weight().middleCols(static_cast<Eigen::Index>(k) * in_ch, in_ch) *
        Eigen::Map<const Vec>(RingCol(ring, idx), in_ch);
  }
  if (gelu) {
    Eigen::Map<Mat> col(out, conv.out_channels(), 1);
    model::GeluInPlace(col);
  }
}

// The next column of `out` (ring `out_ring`): `conv` with GeLU over `in`
// (ring `in_ring`), once its taps exist.
bool ConvStage(const Conv1d& conv, const Stage& in, const Mat& in_ring,
               Stage& out, Mat& out_ring) {
  const int64_t i = out.count;
  if (i >= out.final || !ConvReady(conv, in, i)) return false;
  ConvColumn(conv, in_ring, in, i, true, RingCol(out_ring, i));
  ++out.count;
  return true;
}

// Column s of Upsample2x over the stage `in` held in `ring`.
bool UpsampleReady(const Stage& in, int64_t s) {
  const int64_t j = s / 2;
  if (j >= in.count) return false;
  return s % 2 == 0 || !in.Pending(j + 1);
}

// Runs model::Upsample2x on the one or two input columns that output column s
// reads (the window's edges clamp exactly where the whole sequence's do), so
// that the arithmetic is the layer's own. win_in: rows x 2, win_out: rows x 4.
void UpsampleColumn(const Mat& ring, const Stage& in, int64_t s, Mat& win_in,
                    Mat& win_out, float* out) {
  const int64_t j = s / 2;
  const Eigen::Index rows = ring.rows();
  Eigen::Index take = 0;
  Eigen::Index cols = 1;
  if (s % 2 == 0) {
    if (j == 0) {
      win_in.col(0) = Eigen::Map<const Vec>(RingCol(ring, 0), rows);
    } else {
      win_in.col(0) = Eigen::Map<const Vec>(RingCol(ring, j - 1), rows);
      win_in.col(1) = Eigen::Map<const Vec>(RingCol(ring, j), rows);
      cols = 2;
      take = 2;
    }
  } else {
    win_in.col(0) = Eigen::Map<const Vec>(RingCol(ring, j), rows);
    take = 1;
    if (!in.Padding(j + 1)) {
      win_in.col(1) = Eigen::Map<const Vec>(RingCol(ring, j + 1), rows);
      cols = 2;
    }
  }
  model::Upsample2x(win_in.leftCols(cols), win_out.leftCols(2 * cols));
  Eigen::Map<Vec>(out, rows) = win_out.col(take);
}

}  // namespace

int ModelLatencyFrames(int lookahead_tokens) {
  const int f = ClampLookahead(lookahead_tokens);
  int64_t worst = 0;
  for (int64_t t = 0; t < model::kFramesPerTokenStride; ++t) {
    worst = std::max(worst, ModelLag(t, f));
  }
  return static_cast<int>(worst);
}

// --------------------------------------------------------------- the state

struct StreamSession::State {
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
        encoder(skeleton, binding, model->reference()),
        decoder(skeleton, binding, model->reference()),
        anchor(skeleton, binding, model->reference().upper[0]) {}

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

  TokenTransfer transfer;
  motion::RepresentationEncoder encoder;
  motion::RepresentationDecoder decoder;
  ContentAnchor anchor;

  // --- Stream position.
  bool finished = false;
  absl::Status error;
  Stage in;  // input frames
  // From `frames` to `up2` the stages index the edge-padded stream (item 0
  // is the first padding frame); `decoded` and `out` the content.
  Stage frames;  // model frames (content at 60 fps, encoder layer 0)
  Stage enc1;    // encoder layer 1
  Stage latents;
  Stage tokens;       // raw content tokens
  Stage transferred;  // transferred tokens
  Stage merged;       // merged latents
  Stage up1;          // first upsampling (shared by both decoders)
  Stage dec1;         // decoder conv 0, both decoders
  Stage up2;          // second upsampling, both decoders
  Stage decoded;      // model output frames
  Stage out;          // output frames at the input rate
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
  std::vector<Quaterniond> content_rotations;
  std::vector<double> content_yaw;
  int64_t content_capacity = 0;
  Vec frame_upper = Vec::Zero(motion::kUpperChannels);
  // Encoder activations, latents, tokens (mirrored: token i at columns
  // i % kTokenRing and i % kTokenRing + kTokenRing, so that any band is one
  // contiguous block), transferred tokens, merged latents.
  Mat enc0_ring;
  Mat enc1_ring;
  Mat latent_ring;
  Mat token_ring;
  Mat transferred_ring;
  Mat merged_ring;
  Mat merge_in;
  Mat merge_out;
  // Decoders.
  Mat up1_ring;
  Mat upper1_ring, lower1_ring;
  Mat upper2_ring, lower2_ring;
  Mat up_in_latent, up_out_latent;
  Mat up_in_upper, up_out_upper;
  Mat up_in_lower, up_out_lower;
  Vec upper_h2, lower_h2;
  Vec upper_out = Vec::Zero(model::kUpperChannels);
  Vec lower_out = Vec::Zero(model::kLowerChannels);
  // Stylized model frames (ring) before resampling back.
  std::vector<Quaterniond> decoded_rotations;
  int64_t decoded_capacity = kStageRing;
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
    return content_rotations.data() + (i % content_capacity) * joints;
  }
  Quaterniond* DecodedRotations(int64_t i) {
    return decoded_rotations.data() + (i % decoded_capacity) * joints;
  }
  Quaterniond* ReadyRotations(int64_t i) {
    return ready_rotations.data() + (i % ready_capacity) * joints;
  }

  void Drain();
  bool ModelFrame();
  bool Encoder1();
  bool Latent();
  bool Token();
  bool Transfer();
  bool Merge();
  bool Upsample1();
  bool Decoder1();
  bool Upsample2();
  bool Decode();
  bool Emit();
  void Anchor(int64_t n);
  void Fail(absl::Status status) {
    if (error.ok()) error = std::move(status);
  }
};

void StreamSession::State::Allocate() {
  const model::Model& m = *model;
  joints = skeleton.num_joints();
  hips = binding.hips;

  resample = !IsModelRate(options.input_fps);
  step_in = options.input_fps / model::kModelFps;
  step_out = model::kModelFps / options.input_fps;
  latency = InputLatencyFrames(options.lookahead_tokens, options.input_fps);
  max_pending = latency + kPendingSlack;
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
  content_capacity = ModelLatencyFrames(options.lookahead_tokens) + 4;
  content_rotations.assign(static_cast<size_t>(content_capacity) * nj,
                           Quaterniond::Identity());
  content_yaw.assign(static_cast<size_t>(content_capacity), 0.0);

  enc0_ring = Mat::Zero(model::kEncoderChannels[0], kStageRing);
  enc1_ring = Mat::Zero(model::kEncoderChannels[1], kStageRing);
  latent_ring = Mat::Zero(model::kLatentDim, kStageRing);
  token_ring = Mat::Zero(model::kTokenDim, 2 * kTokenRing);
  transferred_ring = Mat::Zero(model::kTokenDim, kStageRing);
  merged_ring = Mat::Zero(model::kLatentDim, kStageRing);
  merge_in = Mat::Zero(model::kTokenDim, 2);
  merge_out = Mat::Zero(model::kLatentDim, 5);

  const int upper0 = m.upper_decoder().layer(0).out_channels();
  const int upper1 = m.upper_decoder().layer(1).out_channels();
  const int lower0 = m.lower_decoder().layer(0).out_channels();
  const int lower1 = m.lower_decoder().layer(1).out_channels();
  up1_ring = Mat::Zero(model::kLatentDim, kStageRing);
  upper1_ring = Mat::Zero(upper0, kStageRing);
  lower1_ring = Mat::Zero(lower0, kStageRing);
  upper2_ring = Mat::Zero(upper0, kStageRing);
  lower2_ring = Mat::Zero(lower0, kStageRing);
  up_in_latent = Mat::Zero(model::kLatentDim, 2);
  up_out_latent = Mat::Zero(model::kLatentDim, 4);
  up_in_upper = Mat::Zero(upper0, 2);
  up_out_upper = Mat::Zero(upper0, 4);
  up_in_lower = Mat::Zero(lower0, 2);
  up_out_lower = Mat::Zero(lower0, 4);
  upper_h2 = Vec::Zero(upper1);
  lower_h2 = Vec::Zero(lower1);

  decoded_rotations.assign(static_cast<size_t>(decoded_capacity) * nj,
                           Quaterniond::Identity());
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
  for (Stage* s : {&in, &frames, &enc1, &latents, &tokens, &transferred,
                   &merged, &up1, &dec1, &up2, &decoded, &out}) {
    *s = Stage();
  }
  last_content_token = kUnknown;
  resampled_final = kUnknown;
  popped = 0;
  encoder.Reset();
}

std::vector<int64_t> StreamSession::State::Capacities() const {
  std::vector<int64_t> c = {
      static_cast<int64_t>(in_rotations.capacity()),
      static_cast<int64_t>(in_hips.capacity()),
      static_cast<int64_t>(in_norms.capacity()),
      static_cast<int64_t>(content_rotations.capacity()),
      static_cast<int64_t>(content_yaw.capacity()),
      static_cast<int64_t>(decoded_rotations.capacity()),
      static_cast<int64_t>(resampled.capacity()),
      static_cast<int64_t>(pose_translations.capacity()),
      static_cast<int64_t>(content_translations.capacity()),
      static_cast<int64_t>(ready_rotations.capacity()),
      static_cast<int64_t>(ready_hips.capacity()),
  };
  for (const Mat* m :
       {&enc0_ring, &enc1_ring, &latent_ring, &token_ring, &transferred_ring,
        &merged_ring, &merge_in, &merge_out, &up1_ring, &upper1_ring,
        &lower1_ring, &upper2_ring, &lower2_ring, &up_in_latent, &up_out_latent,
        &up_in_upper, &up_out_upper, &up_in_lower, &up_out_lower}) {
    c.push_back(m->size());
  }
  for (const Vec* v :
       {&frame_upper, &upper_h2, &lower_h2, &upper_out, &lower_out}) {
    c.push_back(v->size());
  }
  return c;
}

// Makes every item whose inputs exist, most downstream first, so that each
// new column is consumed before the stage above makes the next one (which is
// what lets every ring hold only a few columns).
void StreamSession::State::Drain() {
  while (error.ok()) {
    if (Emit() || Decode() || Upsample2() || Decoder1() || Upsample1() ||
        Merge() || Transfer() || Token() || Latent() || Encoder1() ||
        ModelFrame()) {
      continue;
    }
    break;
  }
}

// Model frame k of the edge-padded stream (kEdgePaddingFrames copies of the
// first content frame, the content, as many copies of the last): the
// content resampled to 60 fps (Resample's arithmetic), its representation
// and encoder layer 0. Encoder layer 0 is pointwise, so a copied frame is a
// copied column. The first content frame is encoded for k = 0, as soon as
// it arrives: the start padding costs no latency. The end padding follows
// once Finish has fixed the content's length.
bool StreamSession::State::ModelFrame() {
  const int64_t k = frames.count;
  if (k >= frames.final) return false;
  const int64_t content_frames =
      frames.final == kUnknown ? kUnknown : frames.final - 2 * kEdgePadding;
  if (k > 0 && (k <= kEdgePadding || k - kEdgePadding >= content_frames)) {
    Eigen::Map<Vec>(RingCol(enc0_ring, k), enc0_ring.rows()) =
        Eigen::Map<const Vec>(RingCol(enc0_ring, k - 1), enc0_ring.rows());
    ++frames.count;
    return true;
  }
  // Content frame r, in the content's own indices (as the content ring).
  const int64_t r = k == 0 ? 0 : k - kEdgePadding;
  motion::ResampleTap tap{r, 0.0};
  if (resample) {
    tap = motion::ResampleTapAt(r, step_in,
                                in.final == kUnknown ? kUnknown : in.final - 1);
  }
  const int64_t need = tap.first + (tap.alpha > 0.0 ? 1 : 0);
  if (need >= in.count) return false;
  Quaterniond* content = ContentRotations(r);
  const Quaterniond* a = InRotations(tap.first);
  if (tap.alpha == 0.0) {
    std::copy_n(a, joints, content);
  } else {
    const Quaterniond* b = InRotations(tap.first + 1);
    for (int j = 0; j < joints; ++j) {
      content[j] = motion::ResampleSlerp(a[j], b[j], tap.alpha);
    }
  }
  content_yaw[static_cast<size_t>(r % content_capacity)] =
      encoder.EncodeUpperFrame(
          absl::MakeConstSpan(content, static_cast<size_t>(joints)),
          absl::MakeSpan(frame_upper.data(), motion::kUpperChannels));
  const Conv1d& conv = model->encoder().layer(0);
  Eigen::Map<Vec> h0(RingCol(enc0_ring, k), conv.out_channels());
  h0 = conv.bias();
  h0.noalias() += conv.weight() * frame_upper;
  Eigen::Map<Mat> h0m(h0.data(), conv.out_channels(), 1);
  model::GeluInPlace(h0m);
  ++frames.count;
  return true;
}

bool StreamSession::State::Encoder1() {
  return ConvStage(model->encoder().layer(1), frames, enc0_ring, enc1,
                   enc1_ring);
}

bool StreamSession::State::Latent() {
  return ConvStage(model->encoder().layer(2), enc1, enc1_ring, latents,
                   latent_ring);
}

// Raw token n: latents 2n .. 2n+3, the last latent repeated past the end
// (model::Tokenize).
bool StreamSession::State::Token() {
  const int64_t n = tokens.count;
  if (n >= tokens.final) return false;
  const int64_t last = std::min<int64_t>(
      n * model::kTokenStride + model::kTokenLatents - 1, latents.final - 1);
  if (last >= latents.count) return false;
  const Eigen::Index slot = static_cast<Eigen::Index>(n % kTokenRing);
  auto token = token_ring.col(slot);
  for (int j = 0; j < model::kTokenLatents; ++j) {
    const int64_t idx =
        std::min<int64_t>(n * model::kTokenStride + j, latents.final - 1);
    token.segment(j * model::kLatentDim, model::kLatentDim) =
        Eigen::Map<const Vec>(RingCol(latent_ring, idx), model::kLatentDim);
  }
  token_ring.col(slot + kTokenRing) = token_ring.col(slot);
  ++tokens.count;
  return true;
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
      EdgeTokenSource(m, last_content_token) - kFirstContentToken;
  const model::TokenBand band =
      model::AttentionBand(source, options.lookahead_tokens);
  const int64_t lo = std::max<int64_t>(band.first, 0);
  const int64_t hi =
      last_content_token == kUnknown
          ? band.last
          : std::min(band.last, last_content_token - kFirstContentToken);
  if (hi + kFirstContentToken >= tokens.count) return false;
  const Eigen::Index start =
      static_cast<Eigen::Index>((lo + kFirstContentToken) % kTokenRing);
  const Eigen::Index len = static_cast<Eigen::Index>(hi - lo + 1);
  auto window = token_ring.middleCols(start, len);
  // Positions are absolute (StreamOptions::start_frame); tokens before the
  // first one pushed do not exist, so the band is clamped there.
  const int64_t p = first_token_position;
  absl::Status s = transfer.Transfer(
      window, lo + p, source + p,
      transferred_ring.col(static_cast<Eigen::Index>(m % kStageRing)), p);
  if (!s.ok()) {
    Fail(absl::InternalError(absl::StrCat("stream session: transfer of token ",
                                          m, ": ", s.message())));
    return false;
  }
  ++transferred.count;
  return true;
}

// Merged latent k from the transferred tokens covering it, by model::Merge on
// a window of those tokens (the same cross-fade, term for term).
bool StreamSession::State::Merge() {
  const int64_t k = merged.count;
  if (k >= merged.final) return false;
  const int64_t first =
      k >= model::kTokenLatents - 1
          ? (k - (model::kTokenLatents - 2)) / model::kTokenStride
          : 0;
  const int64_t last =
      std::min<int64_t>(transferred.final - 1, k / model::kTokenStride);
  if (last >= transferred.count) return false;
  const Eigen::Index w = static_cast<Eigen::Index>(last - first + 1);
  for (Eigen::Index i = 0; i < w; ++i) {
    merge_in.col(i) = transferred_ring.col(
        static_cast<Eigen::Index>((first + i) % kStageRing));
  }
  const Eigen::Index local =
      static_cast<Eigen::Index>(k - first * model::kTokenStride);
  const Eigen::Index length = local < model::kTokenStride * w
                                  ? model::kTokenStride * w
                                  : model::kTokenStride * w + 1;
  model::Merge(merge_in.leftCols(w), merge_out.leftCols(length));
  Eigen::Map<Vec>(RingCol(merged_ring, k), model::kLatentDim) =
      merge_out.col(local);
  ++merged.count;
  return true;
}

bool StreamSession::State::Upsample1() {
  const int64_t s = up1.count;
  if (s >= up1.final || !UpsampleReady(merged, s)) return false;
  UpsampleColumn(merged_ring, merged, s, up_in_latent, up_out_latent,
                 RingCol(up1_ring, s));
  ++up1.count;
  return true;
}

bool StreamSession::State::Decoder1() {
  const int64_t i = dec1.count;
  const Conv1d& upper = model->upper_decoder().layer(0);
  const Conv1d& lower = model->lower_decoder().layer(0);
  if (i >= dec1.final || !ConvReady(upper, up1, i)) return false;
  ConvColumn(upper, up1_ring, up1, i, true, RingCol(upper1_ring, i));
  ConvColumn(lower, up1_ring, up1, i, true, RingCol(lower1_ring, i));
  ++dec1.count;
  return true;
}

bool StreamSession::State::Upsample2() {
  const int64_t s = up2.count;
  if (s >= up2.final || !UpsampleReady(dec1, s)) return false;
  UpsampleColumn(upper1_ring, dec1, s, up_in_upper, up_out_upper,
                 RingCol(upper2_ring, s));
  UpsampleColumn(lower1_ring, dec1, s, up_in_lower, up_out_lower,
                 RingCol(lower2_ring, s));
  ++up2.count;
  return true;
}

// Model output frame t (content indices; frame t + kEdgePadding of the padded
// stream, whose padding is never decoded): both decoders' last two layers,
// then the stylized body decoded onto the content frame with its yaw (as
// motion::DecodeClip).
bool StreamSession::State::Decode() {
  const int64_t t = decoded.count;
  const int64_t padded = t + kEdgePadding;
  const model::Decoder& upper = model->upper_decoder();
  const model::Decoder& lower = model->lower_decoder();
  if (t >= decoded.final || !ConvReady(upper.layer(1), up2, padded)) {
    return false;
  }
  if (t < frames.count - kEdgePadding - content_capacity) {
    Fail(absl::InternalError(absl::StrCat("stream session: content frame ", t,
                                          " left the ring before decoding")));
    return false;
  }
  ConvColumn(upper.layer(1), upper2_ring, up2, padded, true, upper_h2.data());
  ConvColumn(lower.layer(1), lower2_ring, up2, padded, true, lower_h2.data());
  const Conv1d& upper_out_conv = upper.layer(2);
  const Conv1d& lower_out_conv = lower.layer(2);
  upper_out = upper_out_conv.bias();
  upper_out.noalias() += upper_out_conv.weight() * upper_h2;
  lower_out = lower_out_conv.bias();
  lower_out.noalias() += lower_out_conv.weight() * lower_h2;

  Quaterniond* pose = DecodedRotations(t);
  std::copy_n(ContentRotations(t), joints, pose);
  decoder.DecodeFrame(
      absl::MakeConstSpan(upper_out.data(), motion::kUpperChannels),
      absl::MakeConstSpan(lower_out.data(), motion::kLowerChannels),
      content_yaw[static_cast<size_t>(t % content_capacity)],
      absl::MakeSpan(pose, static_cast<size_t>(joints)));
  ++decoded.count;
  return true;
}

// Output frame n: the stylized frames resampled to the input rate
// (Resample's arithmetic), anchored to input frame n.
bool StreamSession::State::Emit() {
  const int64_t n = out.count;
  if (n >= out.final || n >= in.count) return false;
  if (!resample) {
    if (n >= decoded.count) return false;
    std::copy_n(DecodedRotations(n), joints, resampled.data());
  } else if (n < resampled_final) {
    const motion::ResampleTap tap = motion::ResampleTapAt(
        n, step_out, decoded.final == kUnknown ? kUnknown : decoded.final - 1);
    const int64_t need = tap.first + (tap.alpha > 0.0 ? 1 : 0);
    if (need >= decoded.count) return false;
    const Quaterniond* a = DecodedRotations(tap.first);
    if (tap.alpha == 0.0) {
      std::copy_n(a, joints, resampled.data());
    } else {
      const Quaterniond* b = DecodedRotations(tap.first + 1);
      for (int j = 0; j < joints; ++j) {
        resampled[static_cast<size_t>(j)] =
            motion::ResampleSlerp(a[j], b[j], tap.alpha);
      }
    }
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
  std::copy(resampled.begin(), resampled.end(), pose.begin());
  content_translations[static_cast<size_t>(hips)] =
      in_hips[static_cast<size_t>(n % in_capacity)];
  const auto translations = absl::MakeConstSpan(content_translations);
  anchor.CopyContent(input, translations, pose,
                     absl::MakeSpan(pose_translations));
  anchor.Anchor(input, translations, pose, absl::MakeSpan(pose_translations));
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
  if (!std::isfinite(options.input_fps) || options.input_fps < kMinFps ||
      options.input_fps > kMaxFps) {
    return absl::InvalidArgumentError(
        absl::StrFormat("stream session: input fps %g is outside [%g, %g]",
                        options.input_fps, kMinFps, kMaxFps));
  }
  if (options.start_frame < 0 || options.start_frame > kMaxStartFrame) {
    return absl::InvalidArgumentError(
        absl::StrCat("stream session: start frame ", options.start_frame,
                     " is outside 0..", kMaxStartFrame));
  }
  if (absl::Status s = skeleton.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("stream session: skeleton: ", s.message()));
  }
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(skeleton);
  if (!binding.ok()) {
    return absl::Status(
        binding.status().code(),
        absl::StrCat("stream session: skeleton: ", binding.status().message()));
  }
  if (absl::Status s = ContentAnchor::CheckSkeleton(skeleton, *binding);
      !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("stream session: skeleton: ", s.message()));
  }
  absl::StatusOr<TokenTransfer> transfer = TokenTransfer::Create(
      model, style, options.method, options.lookahead_tokens, options.strength);
  if (!transfer.ok()) return transfer.status();
  auto state =
      std::make_unique<State>(std::move(model), std::move(style), skeleton,
                              *binding, options, *std::move(transfer));
  state->Allocate();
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
  if (local_rotations.size() != static_cast<size_t>(st.joints)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "stream session: input frame %d has %d rotations, the skeleton has "
        "%d joints",
        index, local_rotations.size(), st.joints));
  }
  for (int j = 0; j < st.joints; ++j) {
    const Quaterniond& q = local_rotations[static_cast<size_t>(j)];
    if (!q.coeffs().allFinite()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "stream session: input frame %d: joint '%s': quaternion is not "
          "finite",
          index, st.skeleton.joint(j).name));
    }
    const double norm = q.norm();
    st.in_norms[static_cast<size_t>(j)] = norm;
    if (!(std::abs(norm - 1.0) < kUnitTolerance)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "stream session: input frame %d: joint '%s': quaternion norm %g is "
          "not unit (|norm - 1| must be below %g)",
          index, st.skeleton.joint(j).name, norm, kUnitTolerance));
    }
  }
  if (!hips_translation.allFinite()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "stream session: input frame %d: Hips translation is not finite",
        index));
  }
  if (index - st.popped >= st.max_pending) {
    return absl::ResourceExhaustedError(absl::StrFormat(
        "stream session: %d input frames are waiting for their output to be "
        "popped (at most %d); Pop before pushing more",
        index - st.popped, st.max_pending));
  }
  // q / |q|, as Quaterniond::normalized() computes it, with the norm above.
  Quaterniond* slot = st.InRotations(index);
  for (int j = 0; j < st.joints; ++j) {
    slot[j].coeffs() = local_rotations[static_cast<size_t>(j)].coeffs() /
                       st.in_norms[static_cast<size_t>(j)];
  }
  st.in_hips[static_cast<size_t>(index % st.in_capacity)] = hips_translation;
  ++st.in.count;
  st.Drain();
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
      st.resample ? FrameCount(inputs, st.options.input_fps, model::kModelFps)
                  : inputs;
  if (frames < model::kMinFrames) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "stream session: the stream has %d input frame(s) at %g fps, %d at "
        "the model's %d fps; the model needs at least %d, so nothing is "
        "output",
        inputs, st.options.input_fps, frames, model::kModelFps,
        model::kMinFrames));
  }
  // The model's stages run over the edge-padded stream; the decoded and
  // output frames are the content's.
  const int64_t padded = frames + 2 * kEdgePadding;
  const int64_t enc1 = (padded + 1) / 2;
  const int64_t latents = (enc1 + 1) / 2;
  const int64_t tokens = model::TokenCount(latents);
  st.in.final = inputs;
  st.frames.final = padded;
  st.enc1.final = enc1;
  st.latents.final = latents;
  st.tokens.final = tokens;
  st.transferred.final = tokens;
  st.merged.final = latents;
  st.up1.final = 2 * latents;
  st.dec1.final = 2 * latents;
  st.up2.final = 4 * latents;
  st.decoded.final = frames;
  st.last_content_token = LastContentToken(frames);
  st.resampled_final =
      st.resample ? FrameCount(frames, model::kModelFps, st.options.input_fps)
                  : frames;
  st.out.final = inputs;
  st.Drain();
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
  ++st.popped;
  return true;
}

int64_t StreamSession::frames_in() const { return state_->in.count; }
int64_t StreamSession::frames_out() const { return state_->popped; }

void StreamSession::Reset() { state_->Reset(); }

std::vector<int64_t> StreamSession::BufferCapacities() const {
  return state_->Capacities();
}

}  // namespace gestyle::stylize
