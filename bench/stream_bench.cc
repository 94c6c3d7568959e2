// End-to-end speed of the gestyle runtime: the offline pipeline, the stream
// session (one stream, many streams served in turn, evicted caches, set-up,
// style libraries) and building a style. The workload and counters are
// workload.h's; a benchmark reports, it does not assert.
#include <benchmark/benchmark.h>
#include <malloc.h>

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "bench/workload.h"
#include "gestyle/model/config.h"
#include "gestyle/model/kernels.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/stylize/style.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle::bench {
namespace {

// ---- End to end.

// The thread CPU time of the workload's content stylized offline with
// `style`, once per iteration (the benchmark skipped with the error if it
// fails).
Timer TimeStylizeOffline(benchmark::State& state, const stylize::Style& style,
                         const stylize::StylizeOptions& options) {
  const Workload& w = W();
  Timer timer;
  for (auto _ : state) {
    timer.Start();
    absl::StatusOr<motion::Motion> out =
        stylize::StylizeOffline(w.model, style, w.content, options);
    benchmark::DoNotOptimize(out);
    timer.Stop();
    if (!out.ok()) {
      state.SkipWithError(std::string(out.status().message()).c_str());
      break;
    }
  }
  return timer;
}

void BM_Pipeline(benchmark::State& state) {
  const Workload& w = W();
  const auto method = static_cast<stylize::Method>(state.range(0));
  const int f = static_cast<int>(state.range(1));
  const stylize::StylizeOptions options{.method = method,
                                        .lookahead_tokens = f};
  const Timer timer = TimeStylizeOffline(state, *w.style, options);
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
  const std::shared_ptr<const stylize::Style> style =
      Library(static_cast<int>(state.range(0)));
  const stylize::StylizeOptions options{.method = stylize::Method::kSoft,
                                        .lookahead_tokens = model::kOmega};
  const Timer timer = TimeStylizeOffline(state, *style, options);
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
// popping every ready output frame, as the reactor does; in `work` (a
// server worker's) when given, else in the session's own workspace. False,
// with the benchmark skipped, when a push fails.
bool PushMessage(benchmark::State& state, stylize::StreamSession& session,
                 int frames, int64_t* next,
                 stylize::StreamWorkspace* work = nullptr) {
  const Workload& w = W();
  static const int hips = *w.content.skeleton.Find("Hips");
  stylize::OutputFrame out;
  for (int k = 0; k < frames; ++k) {
    const int frame = static_cast<int>((*next)++ % kFrames);
    const auto rotations = motion::FrameRotations(w.content, frame);
    const Eigen::Vector3d& hips_translation =
        w.content.translation(frame, hips);
    absl::Status s = work != nullptr
                         ? session.Push(rotations, hips_translation, *work)
                         : session.Push(rotations, hips_translation);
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
// frames (pushed, then its output popped) in round-robin order, all in one
// StreamWorkspace, as one server worker's streams are. Against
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
  stylize::StreamWorkspace work;
  int i = 0;
  for (auto _ : state) {
    if (!PushMessage(state, sessions[i], chunk, &next[i], &work)) return;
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
  const Timer timer = TimeIterations(state, [&] {
    auto style = stylize::BuildStyle(w.model, w.style_clip);
    benchmark::DoNotOptimize(style);
  });
  SetCounters(state, timer, kFrames, 0.0);
}
BENCHMARK(BM_BuildStyle)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace gestyle::bench
