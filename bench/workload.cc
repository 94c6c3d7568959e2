#include "bench/workload.h"

#include <cpuid.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <utility>

#include "gestyle/model/autoencoder.h"
#include "gestyle/model/kernels.h"
#include "gestyle/model/style_code.h"
#include "gestyle/model/tokens.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/resample.h"

namespace gestyle::bench {
namespace {

using model::kTokenDim;

constexpr int kLibraryClipFrames = 240;
constexpr const char* kBundledClips[] = {
    "styles/dataset-1_bye_happy_001.bvh",
    "styles/dataset-1_bye_old_001.bvh",
    "styles/dataset-1_guide_tired_001.bvh",
    "content/dataset-1_bye_normal_001.bvh",
    "content/dataset-1_guide_normal_001.bvh",
};
constexpr int kNumBundledClips =
    static_cast<int>(sizeof(kBundledClips) / sizeof(kBundledClips[0]));

// Peak fp32 FLOP/s of one core for the active product kernel: two FMA
// units, 2 FLOP per lane per cycle, at the nominal clock. The lanes per
// unit are the kernel's (16 for AVX-512, 8 for AVX2), except on AMD cores
// before Zen 5 (family 0x1A), which run 512-bit operations on 256-bit
// units. Two units is an assumption about the CPU (true of Zen and of Xeon
// Gold and up); turbo clocks can put the fraction above what the nominal
// clock allows.
double PeakFlops() {
  double lanes =
      model::ActiveKernelIsa() == model::KernelIsa::kAvx512 ? 16.0 : 8.0;
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  if (__get_cpuid(0, &eax, &ebx, &ecx, &edx) && ebx == 0x68747541 /* Auth */ &&
      __get_cpuid(1, &eax, &ebx, &ecx, &edx)) {
    const unsigned family = ((eax >> 8) & 0xF) + ((eax >> 20) & 0xFF);
    if (family < 0x1A) lanes = std::min(lanes, 8.0);
  }
  return benchmark::CPUInfo::Get().cycles_per_second * 2.0 * lanes * 2.0;
}

}  // namespace

double EncoderFlops(int64_t t) {
  const int64_t half = (t + 1) / 2;
  const int64_t l = model::LatentLength(t);
  return ConvFlops(model::kInputChannels, 64, 1, t) +
         ConvFlops(64, 32, 3, half) + ConvFlops(32, model::kLatentDim, 3, l);
}

double DecoderFlops(int h0, int h1, int out, int64_t t) {
  const int64_t l = model::LatentLength(t);
  return ConvFlops(model::kLatentDim, h0, 3, 2 * l) +
         ConvFlops(h0, h1, 3, 4 * l) + ConvFlops(h1, out, 1, t);
}

int64_t BandSize(int64_t n, int64_t tokens, int f) {
  const int64_t lo = std::max<int64_t>(0, n - model::kOmega);
  const int64_t hi = std::min<int64_t>(tokens - 1, n + f);
  return hi - lo + 1;
}

double TransformerFlops(int64_t tokens, int64_t style_tokens, int f) {
  const double d2 = 2.0 * kTokenDim * kTokenDim;
  double attended = 0;
  for (int64_t n = 0; n < tokens; ++n) attended += BandSize(n, tokens, f);
  return tokens * (6 * d2 + 4 * d2) + attended * 2 * (2.0 * kTokenDim) +
         static_cast<double>(tokens) * style_tokens * 4 * (2.0 * kTokenDim);
}

double PipelineFlops(int64_t t, int64_t style_tokens, int f) {
  const int64_t tokens = model::TokenCount(model::LatentLength(t));
  return EncoderFlops(t) + TransformerFlops(tokens, style_tokens, f) +
         DecoderFlops(model::kUpperDecoderChannels[0],
                      model::kUpperDecoderChannels[1], model::kUpperChannels,
                      t) +
         DecoderFlops(model::kLowerDecoderChannels[0],
                      model::kLowerDecoderChannels[1], model::kLowerChannels,
                      t);
}

motion::Motion LoadAt60(const std::string& name) {
  const std::string path =
      std::string(GESTYLE_BUNDLED_DIR) + "/bandai-namco-1/" + name;
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(path);
  if (!m.ok()) {
    std::fprintf(stderr, "gestyle_bench: %s\n",
                 std::string(m.status().message()).c_str());
    std::exit(1);
  }
  absl::StatusOr<motion::Motion> r = motion::Resample(*m, model::kModelFps);
  if (!r.ok()) std::exit(1);
  return *std::move(r);
}

motion::Motion PingPong(const motion::Motion& m, int frames, int phase) {
  motion::Motion out;
  out.skeleton = m.skeleton;
  out.fps = model::kModelFps;
  out.Resize(frames);
  const int period = 2 * (m.num_frames - 1);
  for (int f = 0; f < frames; ++f) {
    const int p = (f + phase) % period;
    const int src = p < m.num_frames ? p : period - p;
    for (int j = 0; j < m.num_joints(); ++j) {
      out.rotation(f, j) = m.rotation(src, j);
      out.translation(f, j) = m.translation(src, j);
    }
  }
  return out;
}

model::Model BenchModel(model::Geometry geometry) {
  model::Model random = model::Model::RandomInit(1, geometry);
  absl::StatusOr<motion::ModelClip> neutral = motion::EncodeClip(
      LoadAt60("content/dataset-1_bye_normal_001.bvh"), random.reference());
  if (!neutral.ok()) std::exit(1);
  const std::vector<const Eigen::MatrixXf*> clips = {&neutral->upper};
  absl::StatusOr<model::UpperStatistics> stats =
      model::PoolUpperStatistics(clips, model::kModelFps);
  if (!stats.ok()) std::exit(1);
  absl::StatusOr<model::Model> with_code =
      random.WithNeutralSpeed(stats->speed, "gestyle_bench");
  if (!with_code.ok()) std::exit(1);
  return *std::move(with_code);
}

Workload::Workload() {
  absl::StatusOr<std::shared_ptr<const stylize::Style>> s =
      stylize::BuildStyle(model, style_clip);
  if (!s.ok()) std::exit(1);
  style = *std::move(s);
  absl::StatusOr<motion::ModelClip> c =
      motion::EncodeClip(content, model.reference());
  if (!c.ok()) std::exit(1);
  clip = *std::move(c);
  upper = clip.upper;
  latents = model.encoder().Forward(upper);
  tokens = model::Tokenize(latents);
}

std::shared_ptr<const stylize::Style> Library(int clips) {
  static auto* cache =
      new std::vector<std::pair<int, std::shared_ptr<const stylize::Style>>>();
  for (const auto& [n, style] : *cache) {
    if (n == clips) return style;
  }
  static const auto* sources = [] {
    auto* v = new std::vector<motion::Motion>();
    for (const char* name : kBundledClips) v->push_back(LoadAt60(name));
    return v;
  }();
  std::vector<motion::Motion> library;
  for (int k = 0; k < clips; ++k) {
    const motion::Motion& m = (*sources)[k % kNumBundledClips];
    // Round r starts r * 17 frames into the ping-pong.
    motion::Motion clip =
        PingPong(m, kLibraryClipFrames, 17 * (k / kNumBundledClips));
    library.push_back(std::move(clip));
  }
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      stylize::BuildStyle(W().model, library);
  if (!style.ok()) {
    std::fprintf(stderr, "gestyle_bench: library of %d clips: %s\n", clips,
                 std::string(style.status().message()).c_str());
    std::exit(1);
  }
  cache->emplace_back(clips, *style);
  return *style;
}

void SetBankCounters(benchmark::State& state, const stylize::Style& style) {
  state.counters["clips"] = style.num_clips();
  state.counters["bank_tokens"] = style.num_tokens();
  state.counters["bank_bytes"] = static_cast<double>(style.bytes());
}

void SetFlopCounters(benchmark::State& state, double flops, int64_t frames,
                     double micros) {
  using benchmark::Counter;
  if (flops <= 0) return;
  state.counters["FLOP"] = Counter(flops, Counter::kIsIterationInvariantRate);
  state.counters["kFLOP_per_pose"] =
      Counter(flops / static_cast<double>(frames) / 1e3);
  const double per_second =
      flops * static_cast<double>(state.iterations()) / (micros * 1e-6);
  state.counters["FMA_peak_fraction"] = Counter(per_second / PeakFlops());
}

void SetCounters(benchmark::State& state, const Timer& timer, int64_t frames,
                 double flops) {
  using benchmark::Counter;
  const double iterations = static_cast<double>(state.iterations());
  state.counters["frames/s"] =
      Counter(static_cast<double>(frames), Counter::kIsIterationInvariantRate);
  state.counters["x_realtime"] =
      Counter(static_cast<double>(frames) / model::kModelFps,
              Counter::kIsIterationInvariantRate);
  state.counters["us_per_pose"] =
      Counter(timer.micros() / (iterations * static_cast<double>(frames)));
  SetFlopCounters(state, flops, frames, timer.micros());
}

double Min(const std::vector<double>& v) {
  return v.empty() ? 0.0 : *std::min_element(v.begin(), v.end());
}

}  // namespace gestyle::bench
