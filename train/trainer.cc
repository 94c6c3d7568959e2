#include "train/trainer.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <iostream>
#include <map>
#include <optional>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "gestyle/model/config.h"
#include "gestyle/model/model.h"
#include "gestyle/model/safetensors.h"
#include "gestyle/model/style_code.h"
#include "gestyle/motion/representation.h"
#include "train/data.h"
#include "train/export.h"
#include "train/loop.h"
#include "train/losses.h"
#include "train/mirror.h"
#include "train/modules.h"
#include "train/recipes.h"

namespace gestyle::train {
namespace {

constexpr double kPi = 3.14159265358979323846;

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
  // Content recipe: the normal clips that have, in some style, both a real
  // performance of their content and clips of other contents.
  ContentTasks tasks;
  if (content_recipe) {
    tasks = FindContentTasks(*data);
    content_ids.clear();
    for (const ContentTask& task : tasks.tasks)
      content_ids.push_back(task.clip);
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
  if (content_recipe) {
    torch::NoGradGuard no_grad;
    for (const torch::Tensor& u : uppers) {
      clip_tokens.push_back(net->EncodeTokens(u.unsqueeze(0)));
    }
  }
  TokenAlignments alignments(*data, clip_tokens);

  // The style recipe: every clip's representation (Eigen, for the code),
  // the neutral speeds of the `normal` clips (written into the model), and
  // per clip / pair what the losses compare with, each made once.
  std::optional<StyleRecipe> style;
  if (style_recipe) {
    absl::StatusOr<StyleRecipe> made =
        StyleRecipe::Create(*data, reference, uppers);
    if (!made.ok()) return made.status();
    style.emplace(*std::move(made));
  }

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
        const ContentSample sample = DrawContentSample(
            tasks, *data, clip_tokens, style ? &style->clip_frames() : nullptr,
            o.library_clips, o.max_crop, rng);
        if (style_recipe) {
          absl::StatusOr<TransformerLosses> sl = style->Losses(
              net, clip_tokens[sample.content], sample, draw_offset(),
              o.lookahead, o.frame_weight, o.stats_weight);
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
            alignments.Get(sample.content, sample.target);
        if (!map.ok()) {
          step_error = map.status();
          return std::vector<double>(spec.loss_names.size(), NAN);
        }
        const torch::Tensor index = torch::tensor(**map, torch::kInt64);
        const torch::Tensor target_tokens =
            clip_tokens[sample.target].index_select(1, index);
        const StyleSide lib = net->EncodeLibrary(sample.library);
        l = ComputeContentRecipeLosses(
            net, clip_tokens[sample.content], lib, target_tokens, draw_offset(),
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
    written =
        written->WithNeutralSpeed(style->neutral_speed(), summary.provenance);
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

}  // namespace gestyle::train
