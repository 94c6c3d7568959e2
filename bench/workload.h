// What every gestyle_bench benchmark shares: the workload, the style
// libraries, the analytic FLOP count and the counters.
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
#ifndef GESTYLE_BENCH_WORKLOAD_H_
#define GESTYLE_BENCH_WORKLOAD_H_

#include <benchmark/benchmark.h>
#include <time.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "gestyle/model/config.h"
#include "gestyle/model/layers.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/motion.h"
#include "gestyle/motion/representation.h"
#include "gestyle/stylize/style.h"

namespace gestyle::bench {

inline constexpr int kFrames = 1800;  // 30 s at 60 fps

// ---- Analytic FLOP count (multiply-add = 2 FLOP; biases, activations,
// layer norms, softmax exponentials and merges are not counted: they are
// O(channels) per column against O(channels^2) for the products).

constexpr double ConvFlops(int in, int out, int kernel, int64_t out_frames) {
  return 2.0 * in * out * kernel * static_cast<double>(out_frames);
}

double EncoderFlops(int64_t t);

// Decoder with hidden widths h0, h1: conv k3 at 2L, conv k3 at 4L, conv k1
// on the T frames kept.
double DecoderFlops(int h0, int h1, int out, int64_t t);

// Attended content tokens of token n (band clamped to the clip).
int64_t BandSize(int64_t n, int64_t tokens, int f);

// Per content token: TE's q, k, v, out, mlp0, mlp2 (6 64x64 products),
// band attention (scores and context, 2 x 64 per attended token), TD's q,
// out, mlp0, mlp2 (4 products; the style's keys and values are in the bank),
// cross-attention over the M style tokens (2 x 64 per style token) and the
// swap (similarity and blend, 2 x 64 per style token).
double TransformerFlops(int64_t tokens, int64_t style_tokens, int f);

double PipelineFlops(int64_t t, int64_t style_tokens, int f);

// ---- Workload.

// A bundled clip (a path under data/bandai-namco-1/) at the model rate;
// exits with the reason when it cannot be read.
motion::Motion LoadAt60(const std::string& name);

// `frames` frames of `m` played forwards, backwards, forwards, ...,
// starting `phase` frames in.
motion::Motion PingPong(const motion::Motion& m, int frames, int phase = 0);

// The random-weight model with the style code's neutral speeds (those of
// the content clip), so that every stylizing benchmark runs the shipped
// path: soft and hard swaps apply the code per frame.
model::Model BenchModel(model::Geometry geometry = model::Geometry::kCentered);

struct Workload {
  model::Model model = BenchModel();
  motion::Motion content =
      PingPong(LoadAt60("content/dataset-1_bye_normal_001.bvh"), kFrames);
  motion::Motion style_clip =
      PingPong(LoadAt60("styles/dataset-1_bye_happy_001.bvh"), kFrames);
  std::shared_ptr<const stylize::Style> style;
  model::Mat upper;    // content representation, 39 x T
  model::Mat latents;  // 16 x L
  model::Mat tokens;   // 64 x N
  motion::ModelClip clip;

  Workload();
};

// The one workload, made on first use. Inline: the stream benchmarks call
// it per message, as they did when it was in their file.
inline const Workload& W() {
  static const Workload* w = new Workload();
  return *w;
}

// A style library of `clips` clips (see the top of the file), built once
// per size and kept, as a server's bank cache does.
std::shared_ptr<const stylize::Style> Library(int clips);

// ---- Counters.

void SetBankCounters(benchmark::State& state, const stylize::Style& style);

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

// `work` run once per iteration of `state`, its thread CPU time summed:
// the loop every timed benchmark runs.
template <typename Work>
Timer TimeIterations(benchmark::State& state, Work&& work) {
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    work();
    timer.Stop();
  }
  return timer;
}

// FLOP/s, kFLOP per pose and the fraction of the FMA peak for `flops` per
// iteration of `frames` poses, `micros` in all the iterations.
void SetFlopCounters(benchmark::State& state, double flops, int64_t frames,
                     double micros);

// frames/s, x_realtime and us_per_pose for `frames` model frames per
// iteration, and the FLOP counters.
void SetCounters(benchmark::State& state, const Timer& timer, int64_t frames,
                 double flops);

// Minimum over repetitions (an aggregate next to mean, median, stddev).
double Min(const std::vector<double>& v);

}  // namespace gestyle::bench

#endif  // GESTYLE_BENCH_WORKLOAD_H_
