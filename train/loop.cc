#include "train/loop.h"

#include <signal.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <string_view>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "gestyle/atomic_file.h"
#include "gestyle/progress/progress.h"

namespace gestyle::train {
namespace {

std::atomic<bool> g_interrupt{false};
static_assert(std::atomic<bool>::is_always_lock_free);

extern "C" void OnInterruptSignal(int) { g_interrupt.store(true); }

// First and final losses are means over a quarter of the run, at most this
// many steps.
constexpr size_t kSummarySteps = 100;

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
    // Streamed into the file: a checkpoint (the net and the optimizer's
    // moments) need not be held in memory a second time.
    const absl::Status written =
        WriteFileAtomically(path, [&archive](AtomicFileSink& sink) {
          absl::Status sink_status;
          try {
            archive.save_to([&](const void* data, size_t n) -> size_t {
              sink_status = sink.Write(
                  std::string_view(static_cast<const char*>(data), n));
              return sink_status.ok() ? n : 0;  // 0: torch throws
            });
          } catch (const std::exception& e) {
            if (sink_status.ok()) sink_status = absl::InternalError(e.what());
          }
          return sink_status;
        });
    if (!written.ok()) {
      return absl::Status(
          written.code(),
          absl::StrCat("cannot write checkpoint ", written.message()));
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

}  // namespace

std::string CheckpointPath(const CommonOptions& c) {
  return c.checkpoint_path.empty() ? c.out + ".ckpt" : c.checkpoint_path;
}

int64_t TotalSteps(const CommonOptions& c, double steps_per_epoch) {
  return c.steps > 0    ? c.steps
         : c.epochs > 0 ? std::max<int64_t>(1, static_cast<int64_t>(std::ceil(
                                                   c.epochs * steps_per_epoch)))
                        : kDefaultSteps;
}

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

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point from, Clock::time_point to) {
  return std::chrono::duration<double>(to - from).count();
}

// --resume: the state, network, optimiser and sampler of `checkpoint`.
absl::Status Resume(const CommonOptions& c, const LoopSpec& spec,
                    const std::string& checkpoint, GestyleNet& net,
                    torch::optim::Adam& optimizer, Rng& rng, LoopState* state) {
  if (absl::Status s = LoadCheckpoint(checkpoint, spec, state, net, optimizer);
      !s.ok()) {
    return s;
  }
  rng.set_state(state->rng);
  if (!c.quiet) {
    std::cout << "[" << spec.stage << "] resumed from " << checkpoint
              << " at step " << state->step
              << (state->step >= spec.total_steps
                      ? absl::StrCat(", at or past --steps ", spec.total_steps,
                                     ": nothing to train")
                      : std::string())
              << std::endl;
  }
  return absl::OkStatus();
}

// What a run reports as it goes: every step on stderr (a terminal, or
// --progress), beside the lines on stdout and the records of the JSON-lines
// log every --log-every steps (and at the first, the last and an
// interrupted step), each with the mean losses since the report before.
// Rates and the ETA count from this run's start, `t0`.
class LoopReports {
 public:
  LoopReports(const CommonOptions& c, const LoopSpec& spec,
              const LoopState& state, std::ofstream log, Clock::time_point t0)
      : c_(c),
        spec_(spec),
        log_(std::move(log)),
        bar_({.label = absl::StrCat("train ", spec.stage),
              .total = static_cast<double>(spec.total_steps),
              .start = static_cast<double>(state.step),
              .unit = "steps",
              .show = c.quiet      ? progress::Show::kNever
                      : c.progress ? progress::Show::kAlways
                                   : progress::Show::kAuto}),
        t0_(t0),
        last_report_(t0),
        start_step_(state.step),
        last_report_step_(state.step) {}

  // After step state.step, done at `now`.
  void AfterStep(const LoopState& state, Clock::time_point now,
                 bool interrupted) {
    if (state.step % c_.log_every == 0 || state.step == spec_.total_steps ||
        state.step == start_step_ + 1 || interrupted) {
      Report(state, now);
    }
    if (bar_.enabled()) {
      const double run_seconds = Seconds(t0_, now);
      bar_.Update(static_cast<double>(state.step),
                  absl::StrFormat(
                      "epoch %.1f | this step: %s | %.1f steps/s",
                      state.step / spec_.steps_per_epoch,
                      LossText(spec_.loss_names, state.history.back()),
                      run_seconds > 0 ? (state.step - start_step_) / run_seconds
                                      : 0.0));
    }
  }

  void Clear() { bar_.Clear(); }
  void Finish(const LoopState& state) {
    bar_.Finish(static_cast<double>(state.step));
  }

 private:
  // The line and the log record of the steps since the last report.
  void Report(const LoopState& state, Clock::time_point now) {
    const size_t width = spec_.loss_names.size();
    const std::vector<double> mean =
        MeanRows(state.history, static_cast<size_t>(last_report_step_),
                 state.history.size(), width);
    const double interval = Seconds(last_report_, now);
    const double rate =
        interval > 0 ? (state.step - last_report_step_) / interval : 0.0;
    const double overall =
        (state.step - start_step_) / std::max(1e-9, Seconds(t0_, now));
    const double epoch = state.step / spec_.steps_per_epoch;
    if (!c_.quiet) {
      bar_.Clear();
      std::cout << absl::StrFormat(
                       "[%s] step %d/%d epoch %.1f | %s | %.1f steps/s | "
                       "ETA %s",
                       spec_.stage, state.step, spec_.total_steps, epoch,
                       LossText(spec_.loss_names, mean), rate,
                       FormatDuration((spec_.total_steps - state.step) /
                                      overall))
                << std::endl;
    }
    if (log_.is_open()) {
      std::string line =
          absl::StrFormat("{\"stage\":\"%s\",\"step\":%d,\"epoch\":%.4f",
                          spec_.stage, state.step, epoch);
      for (size_t k = 0; k < width; ++k) {
        absl::StrAppendFormat(&line, ",\"%s\":%.8g", spec_.loss_names[k],
                              mean[k]);
      }
      absl::StrAppendFormat(&line,
                            ",\"steps\":%d,\"steps_per_s\":%.3f,"
                            "\"elapsed_s\":%.3f}",
                            state.step - last_report_step_, rate,
                            state.elapsed);
      log_ << line << "\n" << std::flush;
    }
    last_report_ = now;
    last_report_step_ = state.step;
  }

  const CommonOptions& c_;
  const LoopSpec& spec_;
  std::ofstream log_;
  progress::ProgressBar bar_;
  const Clock::time_point t0_;
  Clock::time_point last_report_;
  const int64_t start_step_;
  int64_t last_report_step_;
};

}  // namespace

absl::Status RunLoop(const CommonOptions& c, const LoopSpec& spec,
                     GestyleNet& net, torch::optim::Adam& optimizer, Rng& rng,
                     const std::function<std::vector<double>()>& step,
                     LoopState* state) {
  const std::string checkpoint = CheckpointPath(c);
  if (c.resume) {
    if (absl::Status s =
            Resume(c, spec, checkpoint, net, optimizer, rng, state);
        !s.ok()) {
      return s;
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

  const double start_elapsed = state->elapsed;
  const auto t0 = Clock::now();
  LoopReports reports(c, spec, *state, std::move(log), t0);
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
    const auto now = Clock::now();
    state->elapsed = start_elapsed + Seconds(t0, now);

    const bool interrupted = g_interrupt.load();
    reports.AfterStep(*state, now, interrupted);
    if (interrupted) {
      reports.Clear();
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
  reports.Finish(*state);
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

std::string LossText(const std::vector<std::string>& names,
                     const std::vector<double>& values) {
  std::vector<std::string> parts;
  for (size_t k = 0; k < names.size(); ++k) {
    parts.push_back(absl::StrFormat("%s %.5g", names[k], values[k]));
  }
  return absl::StrJoin(parts, " ");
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
