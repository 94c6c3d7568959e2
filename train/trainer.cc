#include "train/trainer.h"

#include <signal.h>
#include <torch/torch.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "gestyle/eval/dtw.h"
#include "gestyle/eval/metrics.h"
#include "gestyle/model/config.h"
#include "gestyle/model/model.h"
#include "gestyle/model/safetensors.h"
#include "gestyle/model/style_code.h"
#include "gestyle/motion/representation.h"
#include "gestyle/progress/progress.h"
#include "train/data.h"
#include "train/export.h"
#include "train/losses.h"
#include "train/mirror.h"
#include "train/modules.h"

namespace gestyle::train {
namespace {

std::atomic<bool> g_interrupt{false};
static_assert(std::atomic<bool>::is_always_lock_free);

extern "C" void OnInterruptSignal(int) { g_interrupt.store(true); }

// First and final losses are means over a quarter of the run, at most this
// many steps.
constexpr size_t kSummarySteps = 100;
constexpr double kPi = 3.14159265358979323846;

// The representation of one clip as [channels, T] tensors.
struct ClipTensors {
  torch::Tensor upper;  // [39, T]
  torch::Tensor lower;  // [24, T]
};

torch::Tensor FromEigen(const Eigen::MatrixXf& m) {
  // Column-major channels x T is row-major T x channels.
  return torch::from_blob(const_cast<float*>(m.data()), {m.cols(), m.rows()},
                          torch::kFloat32)
      .t()
      .contiguous();
}

absl::StatusOr<ClipTensors> EncodeTensors(const motion::Motion& motion,
                                          const motion::ReferencePose& ref,
                                          const std::string& path) {
  absl::StatusOr<motion::ModelClip> clip = motion::EncodeClip(motion, ref);
  if (!clip.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": ", clip.status().message()));
  }
  return ClipTensors{FromEigen(clip->upper), FromEigen(clip->lower)};
}

// Same joint names and parents in the same order (the clips' root offsets
// and End Sites differ; the pose statistics only need the joint indices).
bool SameJoints(const motion::Skeleton& a, const motion::Skeleton& b) {
  if (a.num_joints() != b.num_joints()) return false;
  for (int j = 0; j < a.num_joints(); ++j) {
    if (a.joint(j).name != b.joint(j).name || a.parent(j) != b.parent(j)) {
      return false;
    }
  }
  return true;
}

absl::StatusOr<std::vector<std::string>> DataFiles(const CommonOptions& c) {
  if (!c.data_files.empty()) return c.data_files;
  std::vector<std::string> out;
  for (absl::string_view dir : absl::StrSplit(c.data_dir, ',')) {
    absl::StatusOr<std::vector<std::string>> files =
        ListBvhFiles(std::string(dir));
    if (!files.ok()) return files.status();
    out.insert(out.end(), files->begin(), files->end());
  }
  return out;
}

std::string FormatDuration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const int64_t s = static_cast<int64_t>(std::llround(seconds));
  if (s >= 3600) return absl::StrFormat("%dh%02dm", s / 3600, (s / 60) % 60);
  if (s >= 60) return absl::StrFormat("%dm%02ds", s / 60, s % 60);
  return absl::StrFormat("%ds", s);
}

std::vector<double> MeanRows(const std::vector<std::vector<double>>& rows,
                             size_t begin, size_t end, size_t width) {
  std::vector<double> mean(width, 0.0);
  if (end <= begin) return mean;
  for (size_t r = begin; r < end; ++r) {
    for (size_t k = 0; k < width; ++k) mean[k] += rows[r][k];
  }
  for (double& m : mean) m /= static_cast<double>(end - begin);
  return mean;
}

std::map<std::string, double> Named(const std::vector<std::string>& names,
                                    const std::vector<double>& values) {
  std::map<std::string, double> out;
  for (size_t k = 0; k < names.size(); ++k) out[names[k]] = values[k];
  return out;
}

std::string LossText(const std::vector<std::string>& names,
                     const std::vector<double>& values) {
  std::vector<std::string> parts;
  for (size_t k = 0; k < names.size(); ++k) {
    parts.push_back(absl::StrFormat("%s %.5g", names[k], values[k]));
  }
  return absl::StrJoin(parts, " ");
}

// The state a checkpoint carries besides the network and optimiser.
struct LoopState {
  int64_t step = 0;
  uint64_t rng = 0;
  double elapsed = 0.0;
  std::vector<std::vector<double>> history;  // per-step losses
};

struct LoopSpec {
  std::string stage;
  std::vector<std::string> loss_names;
  int64_t total_steps = 0;
  double steps_per_epoch = 1.0;
  // Everything that must match for a checkpoint to continue this run.
  std::string fingerprint;
};

std::string CheckpointPath(const CommonOptions& c) {
  return c.checkpoint_path.empty() ? c.out + ".ckpt" : c.checkpoint_path;
}

// Refuses before any work is done when an output cannot be written where
// asked (a training run should not fail at its end).
absl::Status CheckOutputDirectories(const CommonOptions& c) {
  for (const std::string& path : {c.out, CheckpointPath(c), c.log_path}) {
    if (path.empty()) continue;
    const std::filesystem::path dir = std::filesystem::path(path).parent_path();
    std::error_code ec;
    if (!dir.empty() && !std::filesystem::is_directory(dir, ec)) {
      return absl::InvalidArgumentError(
          absl::StrCat("the directory of '", path, "' does not exist"));
    }
  }
  return absl::OkStatus();
}

absl::Status SaveCheckpoint(const std::string& path, const LoopSpec& spec,
                            const LoopState& state, GestyleNet& net,
                            torch::optim::Adam& optimizer) {
  try {
    torch::serialize::OutputArchive archive;
    archive.write("stage", c10::IValue(spec.stage));
    archive.write("fingerprint", c10::IValue(spec.fingerprint));
    archive.write("step", c10::IValue(state.step));
    archive.write("rng", c10::IValue(static_cast<int64_t>(state.rng)));
    archive.write("elapsed", c10::IValue(state.elapsed));
    const int64_t width = static_cast<int64_t>(spec.loss_names.size());
    torch::Tensor history = torch::zeros(
        {static_cast<int64_t>(state.history.size()), width}, torch::kFloat64);
    auto h = history.accessor<double, 2>();
    for (size_t r = 0; r < state.history.size(); ++r) {
      for (int64_t k = 0; k < width; ++k) h[r][k] = state.history[r][k];
    }
    archive.write("history", history);
    torch::serialize::OutputArchive net_archive;
    net->save(net_archive);
    archive.write("net", net_archive);
    torch::serialize::OutputArchive optimizer_archive;
    optimizer.save(optimizer_archive);
    archive.write("optimizer", optimizer_archive);
    const std::string tmp = path + ".tmp";
    archive.save_to(tmp);
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) {
      return absl::InternalError(absl::StrCat("cannot move checkpoint to '",
                                              path, "': ", ec.message()));
    }
  } catch (const std::exception& e) {
    return absl::InternalError(
        absl::StrCat("cannot write checkpoint '", path, "': ", e.what()));
  }
  return absl::OkStatus();
}

absl::Status LoadCheckpoint(const std::string& path, const LoopSpec& spec,
                            LoopState* state, GestyleNet& net,
                            torch::optim::Adam& optimizer) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return absl::NotFoundError(
        absl::StrCat("--resume: no checkpoint at '", path, "'"));
  }
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path);
    c10::IValue v;
    archive.read("stage", v);
    if (v.toStringRef() != spec.stage) {
      return absl::FailedPreconditionError(
          absl::StrCat("checkpoint '", path, "' is from the ", v.toStringRef(),
                       " stage, not ", spec.stage));
    }
    archive.read("fingerprint", v);
    if (v.toStringRef() != spec.fingerprint) {
      return absl::FailedPreconditionError(absl::StrCat(
          "checkpoint '", path, "' is from another run:\n  checkpoint: ",
          v.toStringRef(), "\n  this run:   ", spec.fingerprint));
    }
    archive.read("step", v);
    state->step = v.toInt();
    archive.read("rng", v);
    state->rng = static_cast<uint64_t>(v.toInt());
    archive.read("elapsed", v);
    state->elapsed = v.toDouble();
    torch::Tensor history;
    archive.read("history", history);
    const int64_t width = static_cast<int64_t>(spec.loss_names.size());
    if (history.dim() != 2 || history.size(1) != width ||
        history.size(0) != state->step) {
      return absl::FailedPreconditionError(absl::StrCat(
          "checkpoint '", path, "' has a loss history of the wrong shape"));
    }
    history = history.to(torch::kFloat64).contiguous();
    auto h = history.accessor<double, 2>();
    state->history.assign(history.size(0), std::vector<double>(width));
    for (int64_t r = 0; r < history.size(0); ++r) {
      for (int64_t k = 0; k < width; ++k) state->history[r][k] = h[r][k];
    }
    torch::serialize::InputArchive net_archive;
    archive.read("net", net_archive);
    net->load(net_archive);
    torch::serialize::InputArchive optimizer_archive;
    archive.read("optimizer", optimizer_archive);
    optimizer.load(optimizer_archive);
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("cannot read checkpoint '", path, "': ", e.what()));
  }
  return absl::OkStatus();
}

// Runs `step` until spec.total_steps with progress, log and checkpoints.
// `state` holds the result (and, with --resume, starts from the checkpoint).
absl::Status RunLoop(const CommonOptions& c, const LoopSpec& spec,
                     GestyleNet& net, torch::optim::Adam& optimizer, Rng& rng,
                     const std::function<std::vector<double>()>& step,
                     LoopState* state) {
  const std::string checkpoint = CheckpointPath(c);
  if (c.resume) {
    if (absl::Status s =
            LoadCheckpoint(checkpoint, spec, state, net, optimizer);
        !s.ok()) {
      return s;
    }
    rng.set_state(state->rng);
    if (!c.quiet) {
      std::cout << "[" << spec.stage << "] resumed from " << checkpoint
                << " at step " << state->step
                << (state->step >= spec.total_steps
                        ? absl::StrCat(", at or past --steps ",
                                       spec.total_steps, ": nothing to train")
                        : std::string())
                << std::endl;
    }
  }
  std::ofstream log;
  if (!c.log_path.empty()) {
    log.open(c.log_path, c.resume ? std::ios::app : std::ios::trunc);
    if (!log) {
      return absl::InvalidArgumentError(
          absl::StrCat("cannot open log '", c.log_path, "'"));
    }
  }
  auto save = [&]() {
    state->rng = rng.state();
    return SaveCheckpoint(checkpoint, spec, *state, net, optimizer);
  };

  const size_t width = spec.loss_names.size();
  const int64_t start_step = state->step;
  const double start_elapsed = state->elapsed;
  // Every step on stderr (a terminal, or --progress), beside the stdout
  // lines every --log-every steps; the ETA counts from this run's start.
  progress::ProgressBar bar({.label = absl::StrCat("train ", spec.stage),
                             .total = static_cast<double>(spec.total_steps),
                             .start = static_cast<double>(start_step),
                             .unit = "steps",
                             .show = c.quiet      ? progress::Show::kNever
                                     : c.progress ? progress::Show::kAlways
                                                  : progress::Show::kAuto});
  const auto t0 = std::chrono::steady_clock::now();
  auto last_report = t0;
  int64_t last_report_step = start_step;
  while (state->step < spec.total_steps) {
    std::vector<double> losses = step();
    for (double x : losses) {
      if (!std::isfinite(x)) {
        return absl::InternalError(absl::StrCat(
            spec.stage, ": the loss is not finite at step ", state->step + 1,
            "; the last checkpoint is '", checkpoint, "'"));
      }
    }
    state->history.push_back(std::move(losses));
    ++state->step;
    const auto now = std::chrono::steady_clock::now();
    state->elapsed =
        start_elapsed + std::chrono::duration<double>(now - t0).count();

    const bool interrupted = g_interrupt.load();
    if (state->step % c.log_every == 0 || state->step == spec.total_steps ||
        state->step == start_step + 1 || interrupted) {
      const std::vector<double> mean =
          MeanRows(state->history, static_cast<size_t>(last_report_step),
                   state->history.size(), width);
      const double interval =
          std::chrono::duration<double>(now - last_report).count();
      const double rate =
          interval > 0 ? (state->step - last_report_step) / interval : 0.0;
      const double overall =
          (state->step - start_step) /
          std::max(1e-9, std::chrono::duration<double>(now - t0).count());
      const double epoch = state->step / spec.steps_per_epoch;
      if (!c.quiet) {
        bar.Clear();
        std::cout << absl::StrFormat(
                         "[%s] step %d/%d epoch %.1f | %s | %.1f steps/s | "
                         "ETA %s",
                         spec.stage, state->step, spec.total_steps, epoch,
                         LossText(spec.loss_names, mean), rate,
                         FormatDuration((spec.total_steps - state->step) /
                                        overall))
                  << std::endl;
      }
      if (log.is_open()) {
        std::string line =
            absl::StrFormat("{\"stage\":\"%s\",\"step\":%d,\"epoch\":%.4f",
                            spec.stage, state->step, epoch);
        for (size_t k = 0; k < width; ++k) {
          absl::StrAppendFormat(&line, ",\"%s\":%.8g", spec.loss_names[k],
                                mean[k]);
        }
        absl::StrAppendFormat(&line,
                              ",\"steps\":%d,\"steps_per_s\":%.3f,"
                              "\"elapsed_s\":%.3f}",
                              state->step - last_report_step, rate,
                              state->elapsed);
        log << line << "\n" << std::flush;
      }
      last_report = now;
      last_report_step = state->step;
    }
    if (bar.enabled()) {
      const double run_seconds =
          std::chrono::duration<double>(now - t0).count();
      bar.Update(static_cast<double>(state->step),
                 absl::StrFormat(
                     "epoch %.1f | this step: %s | %.1f steps/s",
                     state->step / spec.steps_per_epoch,
                     LossText(spec.loss_names, state->history.back()),
                     run_seconds > 0 ? (state->step - start_step) / run_seconds
                                     : 0.0));
    }
    if (interrupted) {
      bar.Clear();
      if (absl::Status s = save(); !s.ok()) return s;
      if (!c.quiet) {
        std::cout << "[" << spec.stage << "] interrupted at step "
                  << state->step << "; checkpoint written to " << checkpoint
                  << " (continue with --resume)" << std::endl;
      }
      return absl::CancelledError(
          absl::StrCat(spec.stage, " interrupted at step ", state->step,
                       "; checkpoint '", checkpoint, "'"));
    }
    if (state->step % c.checkpoint_every == 0 &&
        state->step < spec.total_steps) {
      if (absl::Status s = save(); !s.ok()) return s;
    }
  }
  bar.Finish(static_cast<double>(state->step));
  return save();
}

TrainSummary Summarise(const LoopSpec& spec, const LoopState& state) {
  TrainSummary s;
  s.steps = state.step;
  s.wall_seconds = state.elapsed;
  const size_t n = state.history.size();
  const size_t k =
      std::clamp<size_t>(n / 4, std::min<size_t>(n, 1), kSummarySteps);
  const size_t width = spec.loss_names.size();
  s.first_losses = Named(spec.loss_names, MeanRows(state.history, 0, k, width));
  s.final_losses =
      Named(spec.loss_names, MeanRows(state.history, n - k, n, width));
  return s;
}

std::string JoinStyles(const std::vector<std::string>& styles) {
  return absl::StrJoin(styles, ",");
}

void PrintDataSummary(const CommonOptions& c, const std::string& stage,
                      const DataSet& data) {
  if (c.quiet) return;
  int64_t frames = 0;
  for (const Clip& clip : data.clips) frames += clip.motion.num_frames;
  std::map<std::string, int> reasons;
  for (const SkippedFile& s : data.skipped) ++reasons[s.reason];
  std::vector<std::string> parts;
  for (const auto& [reason, count] : reasons) {
    parts.push_back(absl::StrCat(count, " ", reason));
  }
  std::cout << absl::StrFormat(
                   "[%s] %d clips (%d frames at %d fps), data hash %s; "
                   "skipped: %s",
                   stage, data.clips.size(), frames, model::kModelFps,
                   data.hash,
                   parts.empty() ? "none" : absl::StrJoin(parts, ", "))
            << std::endl;
}

// ---------------------------------------------------------- Auto-encoder

absl::StatusOr<TrainSummary> RunAutoencoder(const AutoencoderOptions& o) {
  const CommonOptions& c = o.common;
  if (absl::Status s = CheckOutputDirectories(c); !s.ok()) return s;
  torch::set_num_threads(c.threads);
  const std::vector<std::string> holdout =
      c.holdout_styles.value_or(std::vector<std::string>{});
  absl::StatusOr<std::vector<std::string>> files = DataFiles(c);
  if (!files.ok()) return files.status();
  absl::StatusOr<DataSet> data =
      LoadDataSet(*files, {holdout, false, c.holdout_contents});
  if (!data.ok()) return data.status();
  PrintDataSummary(c, "autoencoder", *data);

  const motion::Skeleton& skeleton = data->clips[0].motion.skeleton;
  std::vector<const motion::Motion*> motions;
  for (const Clip& clip : data->clips) {
    if (!SameJoints(clip.motion.skeleton, skeleton)) {
      return absl::InvalidArgumentError(absl::StrCat(
          clip.path, ": skeleton differs from that of ", data->clips[0].path));
    }
    motions.push_back(&clip.motion);
  }
  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(skeleton);
  if (!binding.ok()) return binding.status();
  const motion::ReferencePose reference =
      motion::MeanReferencePose(motions, *binding);

  std::vector<ClipTensors> clips, mirrored;
  std::vector<int64_t> frames;
  for (const Clip& clip : data->clips) {
    absl::StatusOr<ClipTensors> t =
        EncodeTensors(clip.motion, reference, clip.path);
    if (!t.ok()) return t.status();
    clips.push_back(*std::move(t));
    frames.push_back(clip.motion.num_frames);
  }
  if (o.mirror) {
    absl::StatusOr<Mirror> mirror =
        Mirror::Build(skeleton, MeanLocalRotations(motions));
    if (!mirror.ok()) return mirror.status();
    for (const Clip& clip : data->clips) {
      absl::StatusOr<ClipTensors> t =
          EncodeTensors(mirror->Apply(clip.motion), reference, clip.path);
      if (!t.ok()) return t.status();
      mirrored.push_back(*std::move(t));
    }
  }
  const WindowSampler sampler(frames, o.window);
  const int batch = c.batch > 0 ? c.batch : kDefaultAutoencoderBatch;

  LoopSpec spec;
  spec.stage = "autoencoder";
  spec.loss_names = {"loss", "upper", "lower"};
  spec.steps_per_epoch =
      std::max(1e-9, static_cast<double>(sampler.total_frames()) /
                         (static_cast<double>(batch) * o.window));
  spec.total_steps =
      c.steps > 0 ? c.steps
      : c.epochs > 0
          ? std::max<int64_t>(1, static_cast<int64_t>(std::ceil(
                                     c.epochs * spec.steps_per_epoch)))
          : kDefaultSteps;
  spec.fingerprint = absl::StrFormat(
      "autoencoder data=%s batch=%d window=%d mirror=%d lr=%.9g seed=%d "
      "holdout=%s",
      data->hash, batch, o.window, o.mirror ? 1 : 0, c.lr, c.seed,
      JoinStyles(holdout));
  // Only when not the paper's, so that checkpoints from before still resume.
  if (o.geometry != model::Geometry::kCentered) {
    absl::StrAppend(&spec.fingerprint,
                    " geometry=", model::GeometryName(o.geometry));
  }

  torch::manual_seed(c.seed);
  GestyleNet net(o.geometry);
  torch::optim::Adam optimizer(net->ae->parameters(),
                               torch::optim::AdamOptions(c.lr));
  Rng rng(c.seed);

  auto step = [&]() -> std::vector<double> {
    std::vector<Window> windows(batch);
    std::vector<bool> flip(batch, false);
    for (int b = 0; b < batch; ++b) {
      windows[b] = sampler.Sample(rng);
      if (o.mirror) flip[b] = rng.Uniform() < 0.5;
    }
    std::map<int64_t, std::vector<int>> by_length;
    for (int b = 0; b < batch; ++b) by_length[windows[b].length].push_back(b);

    optimizer.zero_grad();
    torch::Tensor upper_sum = torch::zeros({});
    torch::Tensor lower_sum = torch::zeros({});
    int64_t upper_count = 0, lower_count = 0;
    for (const auto& [length, members] : by_length) {
      std::vector<torch::Tensor> upper, lower;
      for (int b : members) {
        const Window& w = windows[b];
        const ClipTensors& t = flip[b] ? mirrored[w.clip] : clips[w.clip];
        upper.push_back(t.upper.narrow(1, w.start, length));
        lower.push_back(t.lower.narrow(1, w.start, length));
      }
      const AngleSums sums =
          AutoencoderAngles(net->ae, torch::stack(upper), torch::stack(lower));
      upper_sum = upper_sum + sums.upper_sum;
      lower_sum = lower_sum + sums.lower_sum;
      upper_count += sums.upper_count;
      lower_count += sums.lower_count;
    }
    const torch::Tensor loss = (upper_sum + lower_sum) /
                               static_cast<double>(upper_count + lower_count);
    loss.backward();
    optimizer.step();
    return {loss.item<double>(), upper_sum.item<double>() / upper_count,
            lower_sum.item<double>() / lower_count};
  };

  LoopState state;
  if (absl::Status s = RunLoop(c, spec, net, optimizer, rng, step, &state);
      !s.ok()) {
    return s;
  }
  TrainSummary summary = Summarise(spec, state);
  const double loss = summary.final_losses["loss"];
  summary.provenance = absl::StrFormat(
      "gestyle-train autoencoder: `%s`; data %s (%d clips%s); %d steps of "
      "%d x %d frames; final loss %.5g (upper %.5g, lower %.5g; rms angle "
      "%.2f deg); %.0f s",
      c.command_line, data->hash, data->clips.size(),
      o.mirror ? ", mirrored" : "", summary.steps, batch, o.window, loss,
      summary.final_losses["upper"], summary.final_losses["lower"],
      std::sqrt(loss) * 180.0 / kPi, summary.wall_seconds);
  absl::StatusOr<model::Model> written = ExportModel(
      net, reference, {summary.provenance, JoinStyles(holdout)}, c.out);
  if (!written.ok()) return written.status();
  if (!c.quiet) {
    std::cout << "[autoencoder] wrote " << c.out << " (model " << written->id()
              << "); final losses: "
              << LossText(spec.loss_names, {loss, summary.final_losses["upper"],
                                            summary.final_losses["lower"]})
              << std::endl;
  }
  return summary;
}

// ------------------------------------------------------------ Transformer

std::vector<std::string> Intersection(const std::vector<std::string>& a,
                                      const std::vector<std::string>& b) {
  std::vector<std::string> out;
  std::set_intersection(a.begin(), a.end(), b.begin(), b.end(),
                        std::back_inserter(out));
  return out;
}

// For each of `rows` rows of a DTW's first sequence, the mean index of the
// second sequence's rows on its part of the path, rounded.
std::vector<int64_t> MeanAlignedIndices(const eval::DtwResult& dtw,
                                        int64_t rows) {
  std::vector<double> sum(static_cast<size_t>(rows), 0.0);
  std::vector<int> count(static_cast<size_t>(rows), 0);
  for (const auto& [i, j] : dtw.path) {
    sum[static_cast<size_t>(i)] += j;
    ++count[static_cast<size_t>(i)];
  }
  std::vector<int64_t> out(static_cast<size_t>(rows));
  for (size_t n = 0; n < out.size(); ++n) {
    out[n] = static_cast<int64_t>(std::lround(sum[n] / std::max(1, count[n])));
  }
  return out;
}

// For each token of `content`, the token of `target` that DTW aligns with
// it: both clips' root-local hand positions at the tokens' centre frames,
// exact DTW, and for each content token the mean of the target tokens on
// its part of the path (rounded).
absl::StatusOr<std::vector<int64_t>> AlignTokens(const motion::Motion& content,
                                                 int64_t content_tokens,
                                                 const motion::Motion& target,
                                                 int64_t target_tokens) {
  auto centres = [](const motion::Motion& clip,
                    int64_t tokens) -> absl::StatusOr<Eigen::MatrixXd> {
    absl::StatusOr<eval::Signals> s =
        eval::ExtractSignals(clip, eval::Definition::kReference);
    if (!s.ok()) return s.status();
    Eigen::MatrixXd out(tokens, s->hands.cols());
    for (int64_t n = 0; n < tokens; ++n) {
      const int64_t frame = std::min<int64_t>(
          n * model::kFramesPerTokenStride + model::kFramesPerToken / 2,
          s->hands.rows() - 1);
      out.row(n) = s->hands.row(frame);
    }
    return out;
  };
  absl::StatusOr<Eigen::MatrixXd> x = centres(content, content_tokens);
  if (!x.ok()) return x.status();
  absl::StatusOr<Eigen::MatrixXd> y = centres(target, target_tokens);
  if (!y.ok()) return y.status();
  absl::StatusOr<eval::DtwResult> dtw = eval::Dtw(*x, *y);
  if (!dtw.ok()) return dtw.status();
  return MeanAlignedIndices(*dtw, content_tokens);
}

// For each frame of `content`, the frame of `target` that DTW aligns with it
// on both clips' root-local hand positions (as the evaluation's reference
// error): the mean of the target frames on its part of the path, rounded.
absl::StatusOr<std::vector<int64_t>> AlignFrames(const motion::Motion& content,
                                                 const motion::Motion& target) {
  absl::StatusOr<eval::Signals> x =
      eval::ExtractSignals(content, eval::Definition::kReference);
  if (!x.ok()) return x.status();
  absl::StatusOr<eval::Signals> y =
      eval::ExtractSignals(target, eval::Definition::kReference);
  if (!y.ok()) return y.status();
  absl::StatusOr<eval::DtwResult> dtw = eval::Dtw(x->hands, y->hands);
  if (!dtw.ok()) return dtw.status();
  return MeanAlignedIndices(*dtw, x->hands.rows());
}

// Cosine decay from `lr` to 5% of it after a 2% linear warm-up.
double CosineRate(double lr, int64_t step, int64_t total) {
  const double t = static_cast<double>(step) / std::max<int64_t>(1, total);
  constexpr double kWarmup = 0.02, kFloor = 0.05;
  if (t < kWarmup) return lr * (0.1 + 0.9 * t / kWarmup);
  const double u = (t - kWarmup) / (1.0 - kWarmup);
  return lr * (kFloor + (1.0 - kFloor) * 0.5 * (1.0 + std::cos(kPi * u)));
}

absl::StatusOr<TrainSummary> RunTransformer(const TransformerOptions& o) {
  const CommonOptions& c = o.common;
  if (absl::Status s = CheckOutputDirectories(c); !s.ok()) return s;
  torch::set_num_threads(c.threads);
  absl::StatusOr<model::Model> ae_model = model::Model::Load(o.ae_path);
  if (!ae_model.ok()) return ae_model.status();
  absl::StatusOr<model::TensorFile> ae_file =
      model::ReadSafetensorsFile(o.ae_path);
  if (!ae_file.ok()) return ae_file.status();
  const motion::ReferencePose reference = ae_model->reference();
  const std::vector<std::string> ae_holdout =
      ParseStyleList(ae_model->metadata().holdout_styles);
  const std::vector<std::string> holdout =
      c.holdout_styles.value_or(ae_holdout);
  // Held out of the model = seen by neither network.
  // Styles the auto-encoder never saw: its own holdout list and those its
  // data did not hold (--ae-unseen-styles).
  std::vector<std::string> ae_unseen = ae_holdout;
  ae_unseen.insert(ae_unseen.end(), o.ae_unseen_styles.begin(),
                   o.ae_unseen_styles.end());
  std::sort(ae_unseen.begin(), ae_unseen.end());
  ae_unseen.erase(std::unique(ae_unseen.begin(), ae_unseen.end()),
                  ae_unseen.end());
  const std::vector<std::string> model_holdout =
      Intersection(holdout, ae_unseen);
  if (model_holdout != holdout && !c.quiet) {
    std::cout << "[transformer] warning: the auto-encoder was trained on "
                 "styles held out here; the model records holdout_styles="
              << JoinStyles(model_holdout) << std::endl;
  }

  absl::StatusOr<std::vector<std::string>> files = DataFiles(c);
  if (!files.ok()) return files.status();
  const bool style_recipe = o.recipe == TransformerOptions::Recipe::kStyle;
  // The style recipe samples as the content recipe does.
  const bool content_recipe =
      o.recipe == TransformerOptions::Recipe::kContent || style_recipe;
  const char* const recipe_name = style_recipe     ? "style"
                                  : content_recipe ? "content"
                                                   : "paper";
  // The content recipe also reads the locomotion clips: they carry the same
  // styles in the upper body, so they widen the style libraries and the
  // parallel data (DESIGN.md "Beyond the paper").
  absl::StatusOr<DataSet> data =
      LoadDataSet(*files, {holdout, !content_recipe, c.holdout_contents});
  if (!data.ok()) return data.status();
  PrintDataSummary(c, "transformer", *data);

  std::vector<torch::Tensor> uppers;
  std::vector<int64_t> frames;
  std::vector<int> content_ids, style_ids;
  for (size_t i = 0; i < data->clips.size(); ++i) {
    const Clip& clip = data->clips[i];
    absl::StatusOr<ClipTensors> t =
        EncodeTensors(clip.motion, reference, clip.path);
    if (!t.ok()) return t.status();
    uppers.push_back(t->upper);
    frames.push_back(clip.motion.num_frames);
    (clip.name.style == motion::kNeutralStyle ? content_ids : style_ids)
        .push_back(static_cast<int>(i));
  }
  // Content recipe: clips by (content, style), the contents that have both a
  // normal clip and styled ones, and for each style its clips.
  std::map<std::pair<std::string, std::string>, std::vector<int>> by_pair;
  std::map<std::string, std::vector<int>> by_style;
  for (size_t i = 0; i < data->clips.size(); ++i) {
    const motion::ClipName& n = data->clips[i].name;
    by_pair[{ContentKey(n), n.style}].push_back(static_cast<int>(i));
    if (n.style != motion::kNeutralStyle) {
      by_style[n.style].push_back(static_cast<int>(i));
    }
  }
  struct ContentTask {
    int clip;                         // a normal clip
    std::vector<std::string> styles;  // styles with a real performance of it
  };
  std::vector<ContentTask> tasks;
  if (content_recipe) {
    content_ids.clear();
    for (size_t i = 0; i < data->clips.size(); ++i) {
      const motion::ClipName& n = data->clips[i].name;
      if (n.style != motion::kNeutralStyle) continue;
      ContentTask task{static_cast<int>(i), {}};
      const std::string key = ContentKey(n);
      for (const auto& [style, clips] : by_style) {
        const bool has_target = by_pair.contains({key, style});
        const bool has_library = std::any_of(
            clips.begin(), clips.end(),
            [&](int c) { return ContentKey(data->clips[c].name) != key; });
        if (has_target && has_library) task.styles.push_back(style);
      }
      if (!task.styles.empty()) {
        tasks.push_back(std::move(task));
        content_ids.push_back(static_cast<int>(i));
      }
    }
  }
  if (content_ids.empty() || style_ids.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "transformer: need gesture clips of style 'normal' (content) and of "
        "other styles; found ",
        content_ids.size(), " and ", style_ids.size()));
  }
  if (!c.quiet) {
    std::cout << "[transformer] " << content_ids.size() << " content and "
              << style_ids.size() << " style clips" << std::endl;
  }
  const int batch = c.batch > 0 ? c.batch : kDefaultTransformerBatch;
  const LossSwitches switches{o.identity, o.cyclic, o.structure, o.appearance};

  LoopSpec spec;
  spec.stage = "transformer";
  spec.loss_names = {"loss"};
  // The style recipe's terms replace eq. 12's (its switches do not apply).
  if (o.identity && !style_recipe) spec.loss_names.push_back("identity");
  if (o.cyclic && !style_recipe) spec.loss_names.push_back("cyclic");
  if (o.structure && !style_recipe) spec.loss_names.push_back("structure");
  if (o.appearance && !style_recipe) spec.loss_names.push_back("appearance");
  if (content_recipe && !style_recipe) spec.loss_names.push_back("supervised");
  if (style_recipe) {
    spec.loss_names.push_back("frame");
    spec.loss_names.push_back("stats");
  }
  spec.steps_per_epoch =
      static_cast<double>(content_ids.size()) / static_cast<double>(batch);
  spec.total_steps =
      c.steps > 0 ? c.steps
      : c.epochs > 0
          ? std::max<int64_t>(1, static_cast<int64_t>(std::ceil(
                                     c.epochs * spec.steps_per_epoch)))
          : kDefaultSteps;
  spec.fingerprint = absl::StrFormat(
      "transformer data=%s ae=%s batch=%d lr=%.9g seed=%d lookahead=%d "
      "losses=%d%d%d%d crop=%d-%d offset=%d p0=%.9g holdout=%s",
      data->hash, ae_model->id(), batch, c.lr, c.seed, o.lookahead,
      o.identity ? 1 : 0, o.cyclic ? 1 : 0, o.structure ? 1 : 0,
      o.appearance ? 1 : 0, o.min_crop, o.max_crop, o.max_offset,
      o.zero_offset_probability, JoinStyles(holdout));
  if (content_recipe || o.cosine_lr) {
    absl::StrAppendFormat(
        &spec.fingerprint, " recipe=%s supervised=%.9g library=%d cosine=%d",
        content_recipe ? "content" : "paper", o.supervised_weight,
        o.library_clips, o.cosine_lr ? 1 : 0);
  }
  if (style_recipe || !c.holdout_contents.empty()) {
    absl::StrAppendFormat(&spec.fingerprint,
                          " style=%d frame=%.9g stats=%.9g contents=%s",
                          style_recipe ? 1 : 0, o.frame_weight, o.stats_weight,
                          JoinStyles(c.holdout_contents));
  }

  torch::manual_seed(c.seed);
  GestyleNet net(ae_model->geometry());
  if (absl::Status s = LoadParameters(*ae_file, "ae.", net); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(o.ae_path, ": ", s.message()));
  }
  for (torch::Tensor& p : net->ae->parameters()) p.set_requires_grad(false);
  std::vector<torch::Tensor> params = net->te->parameters();
  for (const torch::Tensor& p : net->td->parameters()) params.push_back(p);
  torch::optim::Adam optimizer(params, torch::optim::AdamOptions(c.lr));
  Rng rng(c.seed);

  // The frozen auto-encoder's tokens of every clip, once (content recipe).
  std::vector<torch::Tensor> clip_tokens;
  std::map<std::pair<int, int>, std::vector<int64_t>> alignments;
  if (content_recipe) {
    torch::NoGradGuard no_grad;
    for (const torch::Tensor& u : uppers) {
      clip_tokens.push_back(net->EncodeTokens(u.unsqueeze(0)));
    }
  }
  auto aligned =
      [&](int content,
          int target) -> absl::StatusOr<const std::vector<int64_t>*> {
    auto it = alignments.find({content, target});
    if (it == alignments.end()) {
      absl::StatusOr<std::vector<int64_t>> a =
          AlignTokens(data->clips[content].motion, clip_tokens[content].size(1),
                      data->clips[target].motion, clip_tokens[target].size(1));
      if (!a.ok()) {
        return absl::Status(
            a.status().code(),
            absl::StrCat(data->clips[content].path, " vs ",
                         data->clips[target].path, ": ", a.status().message()));
      }
      it = alignments.emplace(std::pair{content, target}, *std::move(a)).first;
    }
    return &it->second;
  };
  auto pick = [&rng](const auto& v) -> const auto& {
    return v[static_cast<size_t>(
        rng.UniformInt(0, static_cast<int64_t>(v.size()) - 1))];
  };

  // The style recipe: every clip's representation (Eigen, for the code),
  // the neutral speeds of the `normal` clips (written into the model), and
  // per clip / pair what the losses compare with, each made once.
  std::vector<Eigen::MatrixXf> eigen_uppers;
  Eigen::VectorXf neutral_speed;
  if (style_recipe) {
    std::vector<const Eigen::MatrixXf*> normal;
    for (const Clip& clip : data->clips) {
      absl::StatusOr<motion::ModelClip> e =
          motion::EncodeClip(clip.motion, reference);
      if (!e.ok()) return e.status();
      eigen_uppers.push_back(std::move(e->upper));
    }
    for (size_t i = 0; i < data->clips.size(); ++i) {
      if (data->clips[i].name.style == motion::kNeutralStyle) {
        normal.push_back(&eigen_uppers[i]);
      }
    }
    absl::StatusOr<model::UpperStatistics> stats =
        model::PoolUpperStatistics(normal, model::kModelFps);
    if (!stats.ok()) return stats.status();
    neutral_speed = stats->speed;
  }
  std::map<int, Eigen::MatrixXf> tracks;
  std::map<std::pair<int, int>, torch::Tensor> aligned_frames;
  std::map<int, std::array<torch::Tensor, 3>> take_stats;
  auto StyleLosses =
      [&](int content, int target, const std::vector<torch::Tensor>& library,
          const std::vector<Eigen::MatrixXf>& library_frames,
          int64_t first_index) -> absl::StatusOr<TransformerLosses> {
    const Eigen::MatrixXf& c = eigen_uppers[content];
    const int64_t frames = c.cols();
    // The content's slow track, as the runtime's UpperBlend makes it.
    auto track = tracks.find(content);
    if (track == tracks.end()) {
      Eigen::MatrixXf m(motion::kUpperChannels, frames);
      for (int64_t t = 0; t < frames; ++t) {
        if (t > 0) m.col(t) = m.col(t - 1);
        model::StyleCode::Track(
            absl::MakeConstSpan(c.col(t).data(), motion::kUpperChannels),
            t == 0, absl::MakeSpan(m.col(t).data(), motion::kUpperChannels));
      }
      track = tracks.emplace(content, std::move(m)).first;
    }
    // Frame t of the real take that DTW aligns with content frame t.
    auto aligned = aligned_frames.find({content, target});
    if (aligned == aligned_frames.end()) {
      absl::StatusOr<std::vector<int64_t>> map =
          AlignFrames(data->clips[content].motion, data->clips[target].motion);
      if (!map.ok()) {
        return absl::Status(map.status().code(),
                            absl::StrCat(data->clips[content].path, " vs ",
                                         data->clips[target].path, ": ",
                                         map.status().message()));
      }
      const Eigen::MatrixXf& y_upper = eigen_uppers[target];
      Eigen::MatrixXf a(motion::kUpperChannels, frames);
      for (int64_t t = 0; t < frames; ++t) {
        a.col(t) = y_upper.col(std::clamp<int64_t>(
            (*map)[static_cast<size_t>(t)], 0, y_upper.cols() - 1));
      }
      aligned = aligned_frames.emplace(std::pair{content, target}, FromEigen(a))
                    .first;
    }
    auto stats = take_stats.find(target);
    if (stats == take_stats.end()) {
      const torch::Tensor y = uppers[target];
      const torch::Tensor mean = y.mean(1);
      const torch::Tensor spread =
          torch::sqrt((y - mean.unsqueeze(1)).square().mean(1) + 1e-12);
      stats = take_stats
                  .emplace(target,
                           std::array<torch::Tensor, 3>{
                               mean, spread,
                               JointSpeeds(y.unsqueeze(0), model::kModelFps)})
                  .first;
    }
    // The library's code, and the output's part that does not depend on
    // the swap: Apply with a zero decoded frame gives c + posture + motion
    // - kSwapWeight c.
    std::vector<const Eigen::MatrixXf*> lib;
    for (const Eigen::MatrixXf& f : library_frames) lib.push_back(&f);
    absl::StatusOr<model::UpperStatistics> lib_stats =
        model::PoolUpperStatistics(lib, model::kModelFps);
    if (!lib_stats.ok()) return lib_stats.status();
    const model::StyleCode code(neutral_speed, *lib_stats);
    Eigen::MatrixXf base =
        Eigen::MatrixXf::Zero(motion::kUpperChannels, frames);
    for (int64_t t = 0; t < frames; ++t) {
      code.Apply(absl::MakeConstSpan(c.col(t).data(), motion::kUpperChannels),
                 absl::MakeConstSpan(track->second.col(t).data(),
                                     motion::kUpperChannels),
                 1.0f,
                 absl::MakeSpan(base.col(t).data(), motion::kUpperChannels));
    }
    StyleRecipeTarget goal;
    goal.base = FromEigen(base).unsqueeze(0);
    goal.aligned = aligned->second.unsqueeze(0);
    goal.mean = stats->second[0];
    goal.std = stats->second[1];
    goal.speed = stats->second[2];
    return ComputeStyleRecipeLosses(
        net, clip_tokens[content], model::LatentLength(frames), frames,
        net->EncodeLibrary(library), goal, first_index, o.lookahead,
        o.frame_weight, o.stats_weight);
  };

  LoopState state;
  absl::Status step_error;

  auto step = [&]() -> std::vector<double> {
    if (o.cosine_lr) {
      const double lr = CosineRate(c.lr, state.step, spec.total_steps);
      for (auto& group : optimizer.param_groups()) {
        static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
      }
    }
    optimizer.zero_grad();
    std::vector<double> sums(spec.loss_names.size(), 0.0);
    // Content positions start at 0 (offline clips) or hours into a stream.
    auto draw_offset = [&]() -> int64_t {
      return rng.Uniform() < o.zero_offset_probability
                 ? 0
                 : rng.UniformInt(0, o.max_offset);
    };
    for (int b = 0; b < batch; ++b) {
      TransformerLosses l;
      if (content_recipe) {
        const ContentTask& task = pick(tasks);
        const std::string& style = pick(task.styles);
        const std::string content = ContentKey(data->clips[task.clip].name);
        const int target = pick(by_pair.at({content, style}));
        std::vector<int> candidates;
        for (int clip : by_style.at(style)) {
          if (ContentKey(data->clips[clip].name) != content) {
            candidates.push_back(clip);
          }
        }
        // A random subset of the style's other-content clips, each a random
        // crop, so that libraries vary in size and make-up.
        const int64_t k = rng.UniformInt(
            1, std::min<int64_t>(o.library_clips, candidates.size()));
        for (int64_t i = 0; i < k; ++i) {
          const int64_t j =
              rng.UniformInt(i, static_cast<int64_t>(candidates.size()) - 1);
          std::swap(candidates[i], candidates[j]);
        }
        std::vector<torch::Tensor> library;
        std::vector<Eigen::MatrixXf> library_frames;  // the style recipe's
        const int64_t max_tokens =
            std::max<int64_t>(1, o.max_crop / model::kFramesPerTokenStride);
        for (int64_t i = 0; i < k; ++i) {
          const torch::Tensor& t = clip_tokens[candidates[i]];
          const int64_t len = std::min<int64_t>(t.size(1), max_tokens);
          const int64_t start = rng.UniformInt(0, t.size(1) - len);
          library.push_back(t.narrow(1, start, len));
          if (style_recipe) {
            // The frames the crop's tokens cover.
            const Eigen::MatrixXf& f = eigen_uppers[candidates[i]];
            const int64_t first = start * model::kFramesPerTokenStride;
            const int64_t end = std::min<int64_t>(
                f.cols(), (start + len - 1) * model::kFramesPerTokenStride +
                              model::kFramesPerToken);
            library_frames.push_back(f.middleCols(first, end - first));
          }
        }
        if (style_recipe) {
          absl::StatusOr<TransformerLosses> sl = StyleLosses(
              task.clip, target, library, library_frames, draw_offset());
          if (!sl.ok()) {
            step_error = sl.status();
            return std::vector<double>(spec.loss_names.size(), NAN);
          }
          l = *std::move(sl);
          (l.total / static_cast<double>(batch)).backward();
          size_t n = 0;
          sums[n++] += l.total.item<double>();
          sums[n++] += l.frame.item<double>();
          sums[n++] += l.stats.item<double>();
          continue;
        }
        absl::StatusOr<const std::vector<int64_t>*> map =
            aligned(task.clip, target);
        if (!map.ok()) {
          step_error = map.status();
          return std::vector<double>(spec.loss_names.size(), NAN);
        }
        const torch::Tensor index = torch::tensor(**map, torch::kInt64);
        const torch::Tensor target_tokens =
            clip_tokens[target].index_select(1, index);
        const StyleSide lib = net->EncodeLibrary(library);
        l = ComputeContentRecipeLosses(
            net, clip_tokens[task.clip], lib, target_tokens, draw_offset(),
            o.lookahead, switches, o.supervised_weight);
      } else {
        const Window cw =
            SampleCrop(frames, content_ids, o.min_crop, o.max_crop, rng);
        const Window sw =
            SampleCrop(frames, style_ids, o.min_crop, o.max_crop, rng);
        torch::Tensor gc, gs;
        {
          torch::NoGradGuard no_grad;
          gc = net->EncodeTokens(
              uppers[cw.clip].narrow(1, cw.start, cw.length).unsqueeze(0));
          gs = net->EncodeTokens(
              uppers[sw.clip].narrow(1, sw.start, sw.length).unsqueeze(0));
        }
        // Drawn after the crops, as the paper recipe always did, so that a
        // seed still reproduces the shipped paper-recipe runs.
        l = ComputeTransformerLosses(net, gc, gs, draw_offset(), o.lookahead,
                                     switches);
      }
      (l.total / static_cast<double>(batch)).backward();
      size_t k = 0;
      sums[k++] += l.total.item<double>();
      for (const torch::Tensor* t : {&l.identity, &l.cyclic, &l.structure,
                                     &l.appearance, &l.supervised}) {
        if (t->defined()) sums[k++] += t->item<double>();
      }
    }
    optimizer.step();
    for (double& s : sums) s /= batch;
    return sums;
  };

  if (absl::Status s = RunLoop(c, spec, net, optimizer, rng, step, &state);
      !s.ok()) {
    return step_error.ok() ? s : step_error;
  }
  TrainSummary summary = Summarise(spec, state);
  std::vector<std::string> finals;
  for (const std::string& name : spec.loss_names) {
    finals.push_back(
        absl::StrFormat("%s %.5g", name, summary.final_losses[name]));
  }
  summary.provenance = absl::StrFormat(
      "gestyle-train transformer: `%s`; data %s (%d content + %d style "
      "clips); recipe %s; %d steps of %d pairs, lookahead %d; final %s; "
      "%.0f s | "
      "auto-encoder %s: %s",
      c.command_line, data->hash, content_ids.size(), style_ids.size(),
      recipe_name, summary.steps, batch, o.lookahead,
      absl::StrJoin(finals, ", "), summary.wall_seconds, ae_model->id(),
      ae_model->metadata().provenance);
  absl::StatusOr<model::Model> written = ExportModel(
      net, reference, {summary.provenance, JoinStyles(model_holdout)}, c.out);
  if (!written.ok()) return written.status();
  if (style_recipe) {
    // The style code the losses were computed with goes with the model.
    written = written->WithNeutralSpeed(neutral_speed, summary.provenance);
    if (!written.ok()) return written.status();
    if (absl::Status s = written->Save(c.out); !s.ok()) return s;
  }
  if (!c.quiet) {
    std::cout << "[transformer] wrote " << c.out << " (model " << written->id()
              << "); final losses: " << absl::StrJoin(finals, " ") << std::endl;
  }
  return summary;
}

absl::StatusOr<TrainSummary> RunStyleCode(const StyleCodeOptions& o) {
  const CommonOptions& c = o.common;
  if (absl::Status s = CheckOutputDirectories(c); !s.ok()) return s;
  const absl::Time start = absl::Now();
  absl::StatusOr<model::Model> base = model::Model::Load(o.model_path);
  if (!base.ok()) return base.status();
  absl::StatusOr<std::vector<std::string>> files = DataFiles(c);
  if (!files.ok()) return files.status();
  absl::StatusOr<DataSet> data = LoadDataSet(
      *files, {c.holdout_styles.value_or(std::vector<std::string>{}), false,
               c.holdout_contents});
  if (!data.ok()) return data.status();
  PrintDataSummary(c, "style-code", *data);
  std::vector<Eigen::MatrixXf> uppers;
  for (const Clip& clip : data->clips) {
    if (clip.name.style != motion::kNeutralStyle) continue;
    absl::StatusOr<motion::ModelClip> encoded =
        motion::EncodeClip(clip.motion, base->reference());
    if (!encoded.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(clip.path, ": ", encoded.status().message()));
    }
    uppers.push_back(std::move(encoded->upper));
  }
  if (uppers.empty()) {
    return absl::FailedPreconditionError(
        "style-code: the data holds no clip of style 'normal'");
  }
  std::vector<const Eigen::MatrixXf*> clips;
  for (const Eigen::MatrixXf& u : uppers) clips.push_back(&u);
  absl::StatusOr<model::UpperStatistics> neutral =
      model::PoolUpperStatistics(clips, model::kModelFps);
  if (!neutral.ok()) return neutral.status();
  TrainSummary summary;
  summary.wall_seconds = absl::ToDoubleSeconds(absl::Now() - start);
  summary.provenance = absl::StrFormat(
      "gestyle-train style-code: `%s`; data %s (%d normal clips, %d frames) "
      "| model %s: %s",
      c.command_line, data->hash, uppers.size(), neutral->frames, base->id(),
      base->metadata().provenance);
  absl::StatusOr<model::Model> out =
      base->WithNeutralSpeed(neutral->speed, summary.provenance);
  if (!out.ok()) return out.status();
  if (absl::Status s = out->Save(c.out); !s.ok()) return s;
  if (!c.quiet) {
    std::cout << "[style-code] wrote " << c.out << " (model " << out->id()
              << ") from " << uppers.size() << " normal clips" << std::endl;
  }
  return summary;
}

template <typename Options, typename Run>
absl::StatusOr<TrainSummary> Guarded(const Options& options, Run run) {
  try {
    return run(options);
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("training failed: ", e.what()));
  }
}

}  // namespace

absl::StatusOr<TrainSummary> TrainAutoencoder(
    const AutoencoderOptions& options) {
  return Guarded(options, RunAutoencoder);
}

absl::StatusOr<TrainSummary> AddStyleCode(const StyleCodeOptions& options) {
  return Guarded(options, RunStyleCode);
}

absl::StatusOr<TrainSummary> TrainTransformer(
    const TransformerOptions& options) {
  return Guarded(options, RunTransformer);
}

void InstallInterruptHandler() {
  struct sigaction action {};
  action.sa_handler = OnInterruptSignal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESETHAND;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

void RequestInterrupt() { g_interrupt.store(true); }
void ClearInterrupt() { g_interrupt.store(false); }

}  // namespace gestyle::train
