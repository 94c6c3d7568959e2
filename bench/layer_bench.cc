// Speed of the gestyle runtime per stage (foot lock, representation,
// encoder, tokens, transformer, transfer, merge, decoders) and per layer, on
// the shapes the 1800-frame clip gives them. The workload and counters are
// workload.h's; a benchmark reports, it does not assert.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "bench/workload.h"
#include "gestyle/model/autoencoder.h"
#include "gestyle/model/config.h"
#include "gestyle/model/layers.h"
#include "gestyle/model/model.h"
#include "gestyle/model/tokens.h"
#include "gestyle/model/transformer.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/representation.h"
#include "gestyle/stylize/foot_lock.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle::bench {
namespace {

using model::kTokenDim;
using model::Mat;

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
  const Timer timer = TimeIterations(state, [&] {
    auto clip = motion::EncodeClip(w.content, w.model.reference());
    benchmark::DoNotOptimize(clip);
  });
  SetCounters(state, timer, kFrames, 0.0);
}
BENCHMARK(BM_EncodeClip)
    ->ComputeStatistics("min", Min)
    ->Unit(benchmark::kMicrosecond);

void BM_DecodeClip(benchmark::State& state) {
  const Workload& w = W();
  const Timer timer = TimeIterations(state, [&] {
    auto out = motion::DecodeClip(w.clip, w.content, w.model.reference());
    benchmark::DoNotOptimize(out);
  });
  SetCounters(state, timer, kFrames, 0.0);
}
BENCHMARK(BM_DecodeClip)
    ->ComputeStatistics("min", Min)
    ->Unit(benchmark::kMicrosecond);

void BM_Encoder(benchmark::State& state) {
  const Workload& w = W();
  const Timer timer = TimeIterations(state, [&] {
    Mat latents = w.model.encoder().Forward(w.upper);
    benchmark::DoNotOptimize(latents.data());
  });
  SetCounters(state, timer, kFrames, EncoderFlops(kFrames));
}
BENCHMARK(BM_Encoder)->Unit(benchmark::kMicrosecond);

void BM_Tokenize(benchmark::State& state) {
  const Workload& w = W();
  Mat tokens(kTokenDim, w.tokens.cols());
  const Timer timer = TimeIterations(state, [&] {
    model::Tokenize(w.latents, tokens);
    benchmark::DoNotOptimize(tokens.data());
  });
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
  stylize::TransferWorkspace work(w.style->bank->size());
  const Timer timer = TimeIterations(state, [&] {
    for (Eigen::Index n = 0; n < w.tokens.cols(); ++n) {
      absl::Status s = t->Transfer(w.tokens, 0, n, work, out);
      benchmark::DoNotOptimize(s);
      benchmark::DoNotOptimize(out.data());
    }
  });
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
  const Timer timer = TimeIterations(state, [&] {
    model::Merge(w.tokens, latents);
    benchmark::DoNotOptimize(latents.data());
  });
  SetCounters(state, timer, kFrames, 0.0);
}
BENCHMARK(BM_Merge)->Unit(benchmark::kMicrosecond);

void DecoderBench(benchmark::State& state, const model::Decoder& decoder,
                  int h0, int h1) {
  const Workload& w = W();
  const Timer timer = TimeIterations(state, [&] {
    Mat out = decoder.Decode(w.latents, kFrames);
    benchmark::DoNotOptimize(out.data());
  });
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
  const Timer timer = TimeIterations(state, [&] {
    conv.Forward(in, out);
    benchmark::DoNotOptimize(out.data());
  });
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
  const Timer timer = TimeIterations(state, [&] {
    model::Upsample2x(in, out);
    benchmark::DoNotOptimize(out.data());
  });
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
  const Timer timer = TimeIterations(state, [&] {
    lin.Forward(w.tokens, out);
    benchmark::DoNotOptimize(out.data());
  });
  SetCounters(state, timer, kFrames,
              2.0 * kTokenDim * kTokenDim * w.tokens.cols());
}
BENCHMARK(BM_Linear64)->Unit(benchmark::kMicrosecond);

void BM_LayerNorm(benchmark::State& state) {
  const Workload& w = W();
  const model::LayerNorm& ln = w.model.transformer().encoder().block().norm;
  Mat out(kTokenDim, w.tokens.cols());
  const Timer timer = TimeIterations(state, [&] {
    ln.Forward(w.tokens, out);
    benchmark::DoNotOptimize(out.data());
  });
  SetCounters(state, timer, kFrames, 0.0);
}
BENCHMARK(BM_LayerNorm)->Unit(benchmark::kMicrosecond);

void BM_StyleEncoder(benchmark::State& state) {
  const Workload& w = W();
  const int f = static_cast<int>(state.range(0));
  Mat out(kTokenDim, w.tokens.cols());
  const Timer timer = TimeIterations(state, [&] {
    w.model.transformer().encoder().Forward(w.tokens, 0, f, out, nullptr);
    benchmark::DoNotOptimize(out.data());
  });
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
  const Timer timer = TimeIterations(state, [&] {
    w.model.transformer().decoder().Forward(encoded, bank, out);
    benchmark::DoNotOptimize(out.data());
  });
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
  const Timer timer = TimeIterations(state, [&] {
    swap(decoded, bank, out, nullptr);
    benchmark::DoNotOptimize(out.data());
  });
  SetCounters(state, timer, kFrames,
              w.tokens.cols() * bank.size() * (hard ? 2.0 : 4.0) * kTokenDim);
}
BENCHMARK(BM_SwapTokens)
    ->ArgName("hard")
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace gestyle::bench
