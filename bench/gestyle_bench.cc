// Speed of the gestyle runtime: end to end (offline pipeline), per stage and
// per layer. A benchmark reports, it does not assert; correctness lives in
// the tests.
//
// Workload: an 1800-frame content clip at the model rate (30 s at 60 fps)
// and an 1800-frame style clip, both made from bundled clips by playing
// them forwards and backwards (so that poses stay continuous), with the
// style bank built beforehand, as a server holds it.
//
// Style libraries (BM_PipelineLibrary, BM_StreamSessionLibrary): K clips of
// 240 frames (4 s, 30 tokens) each, cut from the bundled clips in turn (a
// different phase each time round, so no two are the same clip), encoded
// into one bank of about 30 K tokens. Every content token attends every
// style token, so the transfer's cost grows with the bank; they report the
// bank's tokens and bytes next to the speed.
//
// Counters: frames/s and x_realtime (60 fps seconds of motion per second),
// us_per_pose (CPU time per model frame, microseconds; us_per_frame for the
// stream session) and FLOP (the analytic floating-point operation count
// below, per second). With --benchmark_repetitions the end-to-end and
// representation benchmarks also report the minimum over repetitions, the
// figure least disturbed by other work on a shared machine.
#include <benchmark/benchmark.h>
#include <cpuid.h>
#include <malloc.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "gestyle/memory.h"
#include "gestyle/model/autoencoder.h"
#include "gestyle/model/config.h"
#include "gestyle/model/kernels.h"
#include "gestyle/model/layers.h"
#include "gestyle/model/model.h"
#include "gestyle/model/tokens.h"
#include "gestyle/model/transformer.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/stylize/foot_lock.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/stylize/style.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle {
namespace {

using model::kTokenDim;
using model::Mat;

constexpr int kFrames = 1800;  // 30 s at 60 fps

// ---- Analytic FLOP count (multiply-add = 2 FLOP; biases, activations,
// layer norms, softmax exponentials and merges are not counted: they are
// O(channels) per column against O(channels^2) for the products).

constexpr double ConvFlops(int in, int out, int kernel, int64_t out_frames) {
  return 2.0 * in * out * kernel * static_cast<double>(out_frames);
}

double EncoderFlops(int64_t t) {
  const int64_t half = (t + 1) / 2;
  const int64_t l = model::LatentLength(t);
  return ConvFlops(model::kInputChannels, 64, 1, t) +
         ConvFlops(64, 32, 3, half) + ConvFlops(32, model::kLatentDim, 3, l);
}

// Decoder with hidden widths h0, h1: conv k3 at 2L, conv k3 at 4L, conv k1
// on the T frames kept.
double DecoderFlops(int h0, int h1, int out, int64_t t) {
  const int64_t l = model::LatentLength(t);
  return ConvFlops(model::kLatentDim, h0, 3, 2 * l) +
         ConvFlops(h0, h1, 3, 4 * l) + ConvFlops(h1, out, 1, t);
}

// Attended content tokens of token n (band clamped to the clip).
int64_t BandSize(int64_t n, int64_t tokens, int f) {
  const int64_t lo = std::max<int64_t>(0, n - model::kOmega);
  const int64_t hi = std::min<int64_t>(tokens - 1, n + f);
  return hi - lo + 1;
}

// Per content token: TE's q, k, v, out, mlp0, mlp2 (6 64x64 products),
// band attention (scores and context, 2 x 64 per attended token), TD's q,
// out, mlp0, mlp2 (4 products; the style's keys and values are in the bank),
// cross-attention over the M style tokens (2 x 64 per style token) and the
// swap (similarity and blend, 2 x 64 per style token).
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

// ---- Workload.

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

// `frames` frames of `m` played forwards, backwards, forwards, ...,
// starting `phase` frames in.
motion::Motion PingPong(const motion::Motion& m, int frames, int phase = 0) {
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

// The random-weight model with the style code's neutral speeds (those of
// the content clip), so that every stylizing benchmark runs the shipped
// path: soft and hard swaps apply the code per frame.
model::Model BenchModel(model::Geometry geometry = model::Geometry::kCentered) {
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

struct Workload {
  model::Model model = BenchModel();
  motion::Motion content =
      PingPong(LoadAt60("content/dataset-1_bye_normal_001.bvh"), kFrames);
  motion::Motion style_clip =
      PingPong(LoadAt60("styles/dataset-1_bye_happy_001.bvh"), kFrames);
  std::shared_ptr<const stylize::Style> style;
  Mat upper;    // content representation, 39 x T
  Mat latents;  // 16 x L
  Mat tokens;   // 64 x N
  motion::ModelClip clip;

  Workload() {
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
};

const Workload& W() {
  static const Workload* w = new Workload();
  return *w;
}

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

// A style library of `clips` clips (see the top of the file), built once
// per size and kept, as a server's bank cache does.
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

// CPU-time accumulator for us_per_pose: the library's own rate counters can
// only invert into seconds per frame (printed with a "/s" unit), and thread
// CPU time, like the library's CPU column, does not count the time the
// shared machine gives to other processes.
class Timer {
 public:
  void Start() { t0_ = Now(); }
  void Stop() { total_ += Now() - t0_; }
  double micros() const { return total_; }

 private:
  static double Now() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return 1e6 * static_cast<double>(ts.tv_sec) + 1e-3 * ts.tv_nsec;
  }
  double t0_ = 0;
  double total_ = 0;
};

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

// FLOP/s, kFLOP per pose and the fraction of the FMA peak for `flops` per
// iteration of `frames` poses, `micros` in all the iterations.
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

// Minimum over repetitions (an aggregate next to mean, median, stddev).
double Min(const std::vector<double>& v) {
  return v.empty() ? 0.0 : *std::min_element(v.begin(), v.end());
}

// ---- End to end.

void BM_Pipeline(benchmark::State& state) {
  const Workload& w = W();
  const auto method = static_cast<stylize::Method>(state.range(0));
  const int f = static_cast<int>(state.range(1));
  const stylize::StylizeOptions options{.method = method,
                                        .lookahead_tokens = f};
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    absl::StatusOr<motion::Motion> out =
        stylize::StylizeOffline(w.model, *w.style, w.content, options);
    benchmark::DoNotOptimize(out);
    timer.Stop();
    if (!out.ok()) {
      state.SkipWithError(std::string(out.status().message()).c_str());
      break;
    }
  }
  const bool transformer =
      method == stylize::Method::kSoft || method == stylize::Method::kHard;
  SetCounters(
      state, timer, kFrames,
      transformer ? PipelineFlops(kFrames, w.style->num_tokens(), f) : 0.0);
  state.SetLabel(std::string(stylize::MethodName(method)));
}
BENCHMARK(BM_Pipeline)
    ->ArgNames({"method", "f"})
    ->Args({static_cast<int>(stylize::Method::kSoft), model::kOmega})
    ->Args({static_cast<int>(stylize::Method::kSoft), 0})
    ->Args({static_cast<int>(stylize::Method::kHard), model::kOmega})
    ->Args({static_cast<int>(stylize::Method::kAvatarNet), model::kOmega})
    ->Args({static_cast<int>(stylize::Method::kAdaIN), model::kOmega})
    ->ComputeStatistics("min", Min)
    ->Unit(benchmark::kMillisecond);

// The paper's soft swap, offline, against a style library of range(0) clips.
void BM_PipelineLibrary(benchmark::State& state) {
  const Workload& w = W();
  const std::shared_ptr<const stylize::Style> style =
      Library(static_cast<int>(state.range(0)));
  const stylize::StylizeOptions options{.method = stylize::Method::kSoft,
                                        .lookahead_tokens = model::kOmega};
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    absl::StatusOr<motion::Motion> out =
        stylize::StylizeOffline(w.model, *style, w.content, options);
    benchmark::DoNotOptimize(out);
    timer.Stop();
    if (!out.ok()) {
      state.SkipWithError(std::string(out.status().message()).c_str());
      break;
    }
  }
  SetCounters(state, timer, kFrames,
              PipelineFlops(kFrames, style->num_tokens(), model::kOmega));
  SetBankCounters(state, *style);
  state.SetLabel("soft");
}
BENCHMARK(BM_PipelineLibrary)
    ->ArgName("clips")
    ->Arg(1)
    ->Arg(8)
    ->Arg(32)
    ->ComputeStatistics("min", Min)
    ->Unit(benchmark::kMillisecond);

// The workload's model as the shared_ptr a session takes (not owning).
std::shared_ptr<const model::Model> SharedModel() {
  return std::shared_ptr<const model::Model>(std::shared_ptr<const void>(),
                                             &W().model);
}

// A soft-swap stream at the model rate with lookahead `f`.
stylize::StreamOptions SoftStreamAt60(int f) {
  stylize::StreamOptions options;
  options.method = stylize::Method::kSoft;
  options.lookahead_tokens = f;
  options.input_fps = model::kModelFps;
  return options;
}

// A server stream's options (server/stylize_reactor.cc): lookahead 0, and
// the unpopped-frame bound of a caller that pops after every push.
stylize::StreamOptions ServerStreamAt60() {
  stylize::StreamOptions options = SoftStreamAt60(0);
  options.max_unpopped_frames = stylize::kPopEachPushUnpoppedFrames;
  return options;
}

// One message of a server stream: `frames` frames of the workload's content
// (from frame *next on, looping) pushed into `session`, each followed by
// popping every ready output frame, as the reactor does. False, with the
// benchmark skipped, when a push fails.
bool PushMessage(benchmark::State& state, stylize::StreamSession& session,
                 int frames, int64_t* next) {
  const Workload& w = W();
  static const int hips = *w.content.skeleton.Find("Hips");
  stylize::OutputFrame out;
  for (int k = 0; k < frames; ++k) {
    const int frame = static_cast<int>((*next)++ % kFrames);
    absl::Status s = session.Push(motion::FrameRotations(w.content, frame),
                                  w.content.translation(frame, hips));
    if (!s.ok()) {
      state.SkipWithError(std::string(s.message()).c_str());
      return false;
    }
    while (session.Pop(&out)) benchmark::DoNotOptimize(out.rotations.data());
  }
  return true;
}

// A stream in steady state at 60 fps: per iteration one input frame pushed
// and every ready output frame popped (one, past the latency), as a server
// reactor does per message. The session is created and filled beyond its
// latency first; the content loops, so the stream never ends.
void RunStreamSession(
    benchmark::State& state, std::shared_ptr<const stylize::Style> style, int f,
    std::shared_ptr<const model::Model> model = SharedModel()) {
  const Workload& w = W();
  const int64_t style_tokens = style->num_tokens();
  const stylize::StreamOptions options = SoftStreamAt60(f);
  absl::StatusOr<stylize::StreamSession> session =
      stylize::StreamSession::Create(model, std::move(style),
                                     w.content.skeleton, options);
  if (!session.ok()) {
    state.SkipWithError(std::string(session.status().message()).c_str());
    return;
  }
  int64_t next = 0;
  if (!PushMessage(state, *session, 2 * session->latency_frames(), &next)) {
    return;
  }
  Timer timer;
  timer.Start();
  for (auto _ : state) {
    if (!PushMessage(state, *session, 1, &next)) break;
  }
  timer.Stop();
  using benchmark::Counter;
  state.counters["frames/s"] = Counter(1.0, Counter::kIsIterationInvariantRate);
  state.counters["x_realtime"] =
      Counter(1.0 / model::kModelFps, Counter::kIsIterationInvariantRate);
  state.counters["us_per_frame"] =
      Counter(timer.micros() / static_cast<double>(state.iterations()));
  state.counters["latency_frames"] = session->latency_frames();
  // The work of a pose is the offline pipeline's (the same layers over the
  // same columns, plus the start and end padding, which a long stream
  // amortises).
  SetFlopCounters(state, PipelineFlops(kFrames, style_tokens, f) / kFrames, 1,
                  timer.micros());
  state.SetLabel(std::string("soft ") +
                 model::KernelIsaName(model::ActiveKernelIsa()));
}
void BM_StreamSession(benchmark::State& state) {
  RunStreamSession(state, W().style, static_cast<int>(state.range(0)));
}
BENCHMARK(BM_StreamSession)
    ->ArgName("f")
    ->Arg(model::kOmega)
    ->Arg(0)
    ->ComputeStatistics("min", Min)
    ->Unit(benchmark::kMicrosecond);

// The real-time model's geometry (causal: 4 model frames of latency at
// f = 0), the same parameters and work per frame.
struct RealtimeWorkload {
  std::shared_ptr<const model::Model> model =
      std::make_shared<const model::Model>(
          BenchModel(model::Geometry::kCausal));
  std::shared_ptr<const stylize::Style> style;
  RealtimeWorkload() {
    absl::StatusOr<std::shared_ptr<const stylize::Style>> s =
        stylize::BuildStyle(*model, W().style_clip);
    if (!s.ok()) std::exit(1);
    style = *std::move(s);
  }
};
const RealtimeWorkload& Realtime() {
  static const RealtimeWorkload* w = new RealtimeWorkload();
  return *w;
}
void BM_StreamSessionRealtime(benchmark::State& state) {
  RunStreamSession(state, Realtime().style, static_cast<int>(state.range(0)),
                   Realtime().model);
}
BENCHMARK(BM_StreamSessionRealtime)
    ->ArgName("f")
    ->Arg(0)
    ->ComputeStatistics("min", Min)
    ->Unit(benchmark::kMicrosecond);

// Many streams served in turn, as a server's workers do: range(0) sessions
// with a server stream's options, each visited for one message of range(1)
// frames (pushed, then its output popped) in round-robin order. Against
// BM_StreamSession/f:0 this is the cost of a session's state not being in cache
// when its next message comes.
void BM_StreamSessionMany(benchmark::State& state) {
  const Workload& w = W();
  const std::shared_ptr<const model::Model> model = SharedModel();
  const stylize::StreamOptions options = ServerStreamAt60();
  const int streams = static_cast<int>(state.range(0));
  std::vector<stylize::StreamSession> sessions;
  sessions.reserve(streams);
  for (int i = 0; i < streams; ++i) {
    absl::StatusOr<stylize::StreamSession> session =
        stylize::StreamSession::Create(model, W().style, w.content.skeleton,
                                       options);
    if (!session.ok()) {
      state.SkipWithError(std::string(session.status().message()).c_str());
      return;
    }
    sessions.push_back(*std::move(session));
  }
  const int chunk = static_cast<int>(state.range(1));
  std::vector<int64_t> next(streams, 0);
  int i = 0;
  for (auto _ : state) {
    if (!PushMessage(state, sessions[i], chunk, &next[i])) return;
    i = (i + 1) % streams;
  }
  state.counters["us_per_frame"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * chunk,
      benchmark::Counter::kIsRate | benchmark::Counter::kInvert,
      benchmark::Counter::kIs1000);
}
BENCHMARK(BM_StreamSessionMany)
    ->ArgNames({"streams", "chunk"})
    ->ArgsProduct({{1, 100, 1000}, {1, 8}})
    ->Unit(benchmark::kMicrosecond);

// One stream whose state, and the model's weights and style bank, are
// pushed out of the core's own caches (L1, L2) between its messages, as a
// server's transport work for other streams does: range(0) KB of other
// memory (a 64 MB buffer walked in turn) are read and written before each
// message of 8 frames. Only the session's own work is timed (wall time, the
// manual time; us_per_frame is its mean). What it touches stays in L3, so
// against kb:0 this is the cost of reloading it from there, and against
// BM_StreamSessionMany/streams:1000 (1000 sessions' state does not fit in
// L3) the part of that benchmark's cost that is the state coming from
// memory instead.
void BM_StreamSessionEvicted(benchmark::State& state) {
  const Workload& w = W();
  absl::StatusOr<stylize::StreamSession> session =
      stylize::StreamSession::Create(SharedModel(), W().style,
                                     w.content.skeleton, ServerStreamAt60());
  if (!session.ok()) {
    state.SkipWithError(std::string(session.status().message()).c_str());
    return;
  }
  constexpr int kChunk = model::kFramesPerTokenStride;
  constexpr size_t kLine = 64 / sizeof(float);
  const size_t evicted = static_cast<size_t>(state.range(0)) * 1024 / 4;
  std::vector<float> other((size_t{64} << 20) / sizeof(float), 1.f);
  size_t at = 0;
  int64_t next = 0;
  double session_seconds = 0;
  for (auto _ : state) {
    for (size_t i = 0; i < evicted; i += kLine) {
      other[at] += 1.f;
      at = (at + kLine) % other.size();
    }
    const auto start = std::chrono::steady_clock::now();
    if (!PushMessage(state, *session, kChunk, &next)) return;
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
    session_seconds += seconds;
    state.SetIterationTime(seconds);
  }
  benchmark::DoNotOptimize(other.data());
  state.counters["us_per_frame"] =
      session_seconds * 1e6 /
      (static_cast<double>(state.iterations()) * kChunk);
}
BENCHMARK(BM_StreamSessionEvicted)
    ->ArgName("kb")
    ->Arg(0)
    ->Arg(256)
    ->Arg(1024)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

// Opening a stream: what the server's Configure task pays per new stream
// (the session's state and buffers), with a server stream's options. Sessions
// are kept alive in batches, as a server's are, so the allocator cannot hand
// the same memory back each time.
void BM_StreamSessionCreate(benchmark::State& state) {
  const Workload& w = W();
  const std::shared_ptr<const model::Model> model = SharedModel();
  const stylize::StreamOptions options = ServerStreamAt60();
  const size_t kBatch = static_cast<size_t>(state.range(0));
  std::vector<stylize::StreamSession> alive;
  alive.reserve(kBatch);
  const size_t heap_before = mallinfo2().uordblks;
  double bytes_per_session = 0;
  for (auto _ : state) {
    absl::StatusOr<stylize::StreamSession> session =
        stylize::StreamSession::Create(model, W().style, w.content.skeleton,
                                       options);
    if (!session.ok()) {
      state.SkipWithError(std::string(session.status().message()).c_str());
      break;
    }
    alive.push_back(*std::move(session));
    if (alive.size() == kBatch) {
      state.PauseTiming();
      bytes_per_session =
          static_cast<double>(mallinfo2().uordblks - heap_before) / kBatch;
      alive.clear();
      state.ResumeTiming();
    }
  }
  state.counters["bytes_per_session"] = bytes_per_session;
}
BENCHMARK(BM_StreamSessionCreate)
    ->ArgName("batch")
    ->Arg(256)
    ->Arg(2000)
    ->Iterations(2000)
    ->Unit(benchmark::kMicrosecond);

// The same stream against a style library of range(0) clips.
void BM_StreamSessionLibrary(benchmark::State& state) {
  const std::shared_ptr<const stylize::Style> style =
      Library(static_cast<int>(state.range(0)));
  RunStreamSession(state, style, static_cast<int>(state.range(1)));
  SetBankCounters(state, *style);
}
BENCHMARK(BM_StreamSessionLibrary)
    ->ArgNames({"clips", "f"})
    ->Args({8, model::kOmega})
    ->Args({8, 0})
    ->ComputeStatistics("min", Min)
    ->Unit(benchmark::kMicrosecond);

void BM_BuildStyle(benchmark::State& state) {
  const Workload& w = W();
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    auto style = stylize::BuildStyle(w.model, w.style_clip);
    benchmark::DoNotOptimize(style);
    timer.Stop();
  }
  SetCounters(state, timer, kFrames, 0.0);
}
BENCHMARK(BM_BuildStyle)->Unit(benchmark::kMillisecond);

// ---- Stages.

// The foot lock (stylize/foot_lock.h) alone, per output frame: the
// pipeline's anchored poses of the content with the lock off, each frame
// copied and then held (the copy, two joints' worth of work, is in the
// figure).
void BM_FootLock(benchmark::State& state) {
  const Workload& w = W();
  stylize::StylizeOptions options;
  options.foot_lock = false;
  absl::StatusOr<motion::Motion> anchored =
      stylize::StylizeOffline(w.model, *w.style, w.content, options);
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(w.content.skeleton);
  if (!anchored.ok() || !binding.ok()) {
    state.SkipWithError("could not stylize the content");
    return;
  }
  const size_t n = static_cast<size_t>(anchored->num_joints());
  std::vector<Eigen::Quaterniond> rotations(n);
  std::vector<Eigen::Vector3d> translations(n);
  Timer timer;
  for (auto _ : state) {
    stylize::FootLock lock(anchored->skeleton, *binding, anchored->fps);
    timer.Start();
    for (int f = 0; f < anchored->num_frames; ++f) {
      const auto q = motion::FrameRotations(*anchored, f);
      const auto t = motion::FrameTranslations(*anchored, f);
      std::copy(q.begin(), q.end(), rotations.begin());
      std::copy(t.begin(), t.end(), translations.begin());
      lock.Apply(absl::MakeSpan(rotations), absl::MakeSpan(translations));
      benchmark::DoNotOptimize(rotations.data());
    }
    timer.Stop();
  }
  SetCounters(state, timer, anchored->num_frames, 0.0);
}
BENCHMARK(BM_FootLock)
    ->ComputeStatistics("min", Min)
    ->Unit(benchmark::kMicrosecond);

void BM_EncodeClip(benchmark::State& state) {
  const Workload& w = W();
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    auto clip = motion::EncodeClip(w.content, w.model.reference());
    benchmark::DoNotOptimize(clip);
    timer.Stop();
  }
  SetCounters(state, timer, kFrames, 0.0);
}
BENCHMARK(BM_EncodeClip)
    ->ComputeStatistics("min", Min)
    ->Unit(benchmark::kMicrosecond);

void BM_DecodeClip(benchmark::State& state) {
  const Workload& w = W();
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    auto out = motion::DecodeClip(w.clip, w.content, w.model.reference());
    benchmark::DoNotOptimize(out);
    timer.Stop();
  }
  SetCounters(state, timer, kFrames, 0.0);
}
BENCHMARK(BM_DecodeClip)
    ->ComputeStatistics("min", Min)
    ->Unit(benchmark::kMicrosecond);

void BM_Encoder(benchmark::State& state) {
  const Workload& w = W();
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    Mat latents = w.model.encoder().Forward(w.upper);
    benchmark::DoNotOptimize(latents.data());
    timer.Stop();
  }
  SetCounters(state, timer, kFrames, EncoderFlops(kFrames));
}
BENCHMARK(BM_Encoder)->Unit(benchmark::kMicrosecond);

void BM_Tokenize(benchmark::State& state) {
  const Workload& w = W();
  Mat tokens(kTokenDim, w.tokens.cols());
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    model::Tokenize(w.latents, tokens);
    benchmark::DoNotOptimize(tokens.data());
    timer.Stop();
  }
  SetCounters(state, timer, kFrames, 0.0);
}
BENCHMARK(BM_Tokenize)->Unit(benchmark::kMicrosecond);

void BM_Transformer(benchmark::State& state) {
  const Workload& w = W();
  const int f = static_cast<int>(state.range(0));
  const stylize::Method method =
      state.range(1) == 0 ? stylize::Method::kSoft : stylize::Method::kHard;
  Mat out(kTokenDim, w.tokens.cols());
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    absl::Status s = stylize::SwapClipTokens(
        w.model.transformer(), *w.style->bank, method, w.tokens, f, out);
    benchmark::DoNotOptimize(out.data());
    timer.Stop();
    if (!s.ok()) state.SkipWithError(std::string(s.message()).c_str());
  }
  SetCounters(state, timer, kFrames,
              TransformerFlops(w.tokens.cols(), w.style->num_tokens(), f));
}
BENCHMARK(BM_Transformer)
    ->ArgNames({"f", "hard"})
    ->Args({model::kOmega, 0})
    ->Args({0, 0})
    ->Args({model::kOmega, 1})
    ->Unit(benchmark::kMicrosecond);

// The per-token path the stream session runs (TokenTransfer), every token of
// the clip in order.
void BM_TokenTransfer(benchmark::State& state) {
  const Workload& w = W();
  const auto method = static_cast<stylize::Method>(state.range(0));
  auto model = std::shared_ptr<const model::Model>(
      std::shared_ptr<const void>(), &w.model);
  absl::StatusOr<stylize::TokenTransfer> t =
      stylize::TokenTransfer::Create(model, w.style, method, model::kOmega);
  if (!t.ok()) {
    state.SkipWithError(std::string(t.status().message()).c_str());
    return;
  }
  model::Vec out(kTokenDim);
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    for (Eigen::Index n = 0; n < w.tokens.cols(); ++n) {
      absl::Status s = t->Transfer(w.tokens, 0, n, out);
      benchmark::DoNotOptimize(s);
      benchmark::DoNotOptimize(out.data());
    }
    timer.Stop();
  }
  const bool transformer =
      method == stylize::Method::kSoft || method == stylize::Method::kHard;
  SetCounters(state, timer, kFrames,
              transformer
                  ? TransformerFlops(w.tokens.cols(), w.style->num_tokens(),
                                     model::kOmega)
                  : 0.0);
  state.SetLabel(std::string(stylize::MethodName(method)));
}
BENCHMARK(BM_TokenTransfer)
    ->ArgName("method")
    ->Arg(static_cast<int>(stylize::Method::kSoft))
    ->Arg(static_cast<int>(stylize::Method::kAvatarNet))
    ->Arg(static_cast<int>(stylize::Method::kAdaIN))
    ->Unit(benchmark::kMicrosecond);

void BM_Merge(benchmark::State& state) {
  const Workload& w = W();
  Mat latents(model::kLatentDim, w.latents.cols());
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    model::Merge(w.tokens, latents);
    benchmark::DoNotOptimize(latents.data());
    timer.Stop();
  }
  SetCounters(state, timer, kFrames, 0.0);
}
BENCHMARK(BM_Merge)->Unit(benchmark::kMicrosecond);

void DecoderBench(benchmark::State& state, const model::Decoder& decoder,
                  int h0, int h1) {
  const Workload& w = W();
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    Mat out = decoder.Decode(w.latents, kFrames);
    benchmark::DoNotOptimize(out.data());
    timer.Stop();
  }
  SetCounters(state, timer, kFrames,
              DecoderFlops(h0, h1, decoder.out_channels(), kFrames));
}

void BM_UpperDecoder(benchmark::State& state) {
  DecoderBench(state, W().model.upper_decoder(),
               model::kUpperDecoderChannels[0],
               model::kUpperDecoderChannels[1]);
}
BENCHMARK(BM_UpperDecoder)->Unit(benchmark::kMicrosecond);

void BM_LowerDecoder(benchmark::State& state) {
  DecoderBench(state, W().model.lower_decoder(),
               model::kLowerDecoderChannels[0],
               model::kLowerDecoderChannels[1]);
}
BENCHMARK(BM_LowerDecoder)->Unit(benchmark::kMicrosecond);

// ---- Layers, on the shapes the 1800-frame clip gives them.

// Conv1d layer `layer` of the encoder (part 0), upper (1) or lower (2)
// decoder, on an input of the length it sees in the pipeline.
void BM_Conv1d(benchmark::State& state) {
  const Workload& w = W();
  const int part = static_cast<int>(state.range(0));
  const int layer = static_cast<int>(state.range(1));
  const model::Conv1d& conv = part == 0 ? w.model.encoder().layer(layer)
                              : part == 1
                                  ? w.model.upper_decoder().layer(layer)
                                  : w.model.lower_decoder().layer(layer);
  const int64_t l = model::LatentLength(kFrames);
  const int64_t enc_in[3] = {kFrames, kFrames, (kFrames + 1) / 2};
  const int64_t dec_in[3] = {2 * l, 4 * l, kFrames};
  const int64_t in_len = part == 0 ? enc_in[layer] : dec_in[layer];
  Mat in = Mat::Random(conv.in_channels(), in_len);
  Mat out(conv.out_channels(), conv.OutputLength(in_len));
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    conv.Forward(in, out);
    benchmark::DoNotOptimize(out.data());
    timer.Stop();
  }
  SetCounters(state, timer, kFrames,
              ConvFlops(conv.in_channels(), conv.out_channels(), conv.kernel(),
                        out.cols()));
  state.SetLabel(std::to_string(conv.in_channels()) + "->" +
                 std::to_string(conv.out_channels()) + " k" +
                 std::to_string(conv.kernel()) + " x" +
                 std::to_string(out.cols()));
}
BENCHMARK(BM_Conv1d)
    ->ArgNames({"part", "layer"})
    ->ArgsProduct({{0, 1, 2}, {0, 1, 2}})
    ->Unit(benchmark::kMicrosecond);

void BM_Upsample2x(benchmark::State& state) {
  const int channels = static_cast<int>(state.range(0));
  const int64_t l = state.range(1);
  Mat in = Mat::Random(channels, l);
  Mat out(channels, 2 * l);
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    model::Upsample2x(in, out);
    benchmark::DoNotOptimize(out.data());
    timer.Stop();
  }
  SetCounters(state, timer, kFrames, 0.0);
}
BENCHMARK(BM_Upsample2x)
    ->ArgNames({"channels", "length"})
    ->Args({model::kLatentDim, model::LatentLength(kFrames)})
    ->Args({model::kUpperDecoderChannels[0], 2 * model::LatentLength(kFrames)})
    ->Unit(benchmark::kMicrosecond);

void BM_Gelu(benchmark::State& state) {
  Mat x = Mat::Random(64, kFrames);
  const Mat x0 = x;
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    model::GeluInPlace(x);
    benchmark::DoNotOptimize(x.data());
    timer.Stop();
    state.PauseTiming();
    x = x0;
    state.ResumeTiming();
  }
  SetCounters(state, timer, kFrames, 0.0);
  state.SetLabel("64 x 1800");
}
BENCHMARK(BM_Gelu)->Unit(benchmark::kMicrosecond);

void BM_Linear64(benchmark::State& state) {
  const Workload& w = W();
  const model::Linear& lin = w.model.transformer().encoder().block().q;
  Mat out(kTokenDim, w.tokens.cols());
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    lin.Forward(w.tokens, out);
    benchmark::DoNotOptimize(out.data());
    timer.Stop();
  }
  SetCounters(state, timer, kFrames,
              2.0 * kTokenDim * kTokenDim * w.tokens.cols());
}
BENCHMARK(BM_Linear64)->Unit(benchmark::kMicrosecond);

void BM_LayerNorm(benchmark::State& state) {
  const Workload& w = W();
  const model::LayerNorm& ln = w.model.transformer().encoder().block().norm;
  Mat out(kTokenDim, w.tokens.cols());
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    ln.Forward(w.tokens, out);
    benchmark::DoNotOptimize(out.data());
    timer.Stop();
  }
  SetCounters(state, timer, kFrames, 0.0);
}
BENCHMARK(BM_LayerNorm)->Unit(benchmark::kMicrosecond);

void BM_StyleEncoder(benchmark::State& state) {
  const Workload& w = W();
  const int f = static_cast<int>(state.range(0));
  Mat out(kTokenDim, w.tokens.cols());
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    w.model.transformer().encoder().Forward(w.tokens, 0, f, out, nullptr);
    benchmark::DoNotOptimize(out.data());
    timer.Stop();
  }
  double attended = 0;
  for (int64_t n = 0; n < w.tokens.cols(); ++n) {
    attended += BandSize(n, w.tokens.cols(), f);
  }
  SetCounters(state, timer, kFrames,
              w.tokens.cols() * 6 * 2.0 * kTokenDim * kTokenDim +
                  attended * 4.0 * kTokenDim);
}
BENCHMARK(BM_StyleEncoder)
    ->ArgName("f")
    ->Arg(model::kOmega)
    ->Arg(0)
    ->Unit(benchmark::kMicrosecond);

void BM_StyleDecoder(benchmark::State& state) {
  const Workload& w = W();
  const model::StyleBank& bank = *w.style->bank;
  const Mat encoded =
      w.model.transformer().encoder().Forward(w.tokens, 0, model::kOmega);
  Mat out(kTokenDim, w.tokens.cols());
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    w.model.transformer().decoder().Forward(encoded, bank, out);
    benchmark::DoNotOptimize(out.data());
    timer.Stop();
  }
  SetCounters(state, timer, kFrames,
              w.tokens.cols() * (4 * 2.0 * kTokenDim * kTokenDim +
                                 bank.size() * 4.0 * kTokenDim));
}
BENCHMARK(BM_StyleDecoder)->Unit(benchmark::kMicrosecond);

void BM_SwapTokens(benchmark::State& state) {
  const Workload& w = W();
  const model::StyleBank& bank = *w.style->bank;
  const bool hard = state.range(0) != 0;
  const auto swap = hard ? &model::StyleTransformer::HardSwap
                         : &model::StyleTransformer::SoftSwap;
  const Mat encoded =
      w.model.transformer().encoder().Forward(w.tokens, 0, model::kOmega);
  Mat decoded(kTokenDim, w.tokens.cols()), out(kTokenDim, w.tokens.cols());
  w.model.transformer().decoder().Forward(encoded, bank, decoded);
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    swap(decoded, bank, out, nullptr);
    benchmark::DoNotOptimize(out.data());
    timer.Stop();
  }
  SetCounters(state, timer, kFrames,
              w.tokens.cols() * bank.size() * (hard ? 2.0 : 4.0) * kTokenDim);
}
BENCHMARK(BM_SwapTokens)
    ->ArgName("hard")
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace gestyle

// The figures measure the computation, not the kernel's page faults
// (memory.h); the server runs with the same allocator settings.
int main(int argc, char** argv) {
  gestyle::KeepFreedMemory();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
