#include "train/trainer.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <iostream>
#include <map>
#include <memory>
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

// What the auto-encoder run trains on: every clip, and with --mirror its
// mirror image, in the representation against the clips' mean reference
// pose. InvalidArgument naming the clip whose skeleton differs from the
// first's or that cannot be encoded.
struct AutoencoderData {
  motion::ReferencePose reference;
  std::vector<ClipTensors> clips, mirrored;
  std::vector<int64_t> frames;
};
absl::StatusOr<AutoencoderData> EncodeAutoencoderData(const DataSet& data,
                                                      bool mirror_clips) {
  const motion::Skeleton& skeleton = data.clips[0].motion.skeleton;
  std::vector<const motion::Motion*> motions;
  for (const Clip& clip : data.clips) {
    if (!SameJoints(clip.motion.skeleton, skeleton)) {
      return absl::InvalidArgumentError(absl::StrCat(
          clip.path, ": skeleton differs from that of ", data.clips[0].path));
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
  for (const Clip& clip : data.clips) {
    absl::StatusOr<ClipTensors> t =
        EncodeTensors(clip.motion, reference, clip.path);
    if (!t.ok()) return t.status();
    clips.push_back(*std::move(t));
    frames.push_back(clip.motion.num_frames);
  }
  if (mirror_clips) {
    absl::StatusOr<Mirror> mirror =
        Mirror::Build(skeleton, MeanLocalRotations(motions));
    if (!mirror.ok()) return mirror.status();
    for (const Clip& clip : data.clips) {
      absl::StatusOr<ClipTensors> t =
          EncodeTensors(mirror->Apply(clip.motion), reference, clip.path);
      if (!t.ok()) return t.status();
      mirrored.push_back(*std::move(t));
    }
  }
  return AutoencoderData{reference, std::move(clips), std::move(mirrored),
                         std::move(frames)};
}

// The auto-encoder run's stage, losses, length and what a checkpoint must
// match to continue it.
LoopSpec AutoencoderSpec(const AutoencoderOptions& o,
                         const std::string& data_hash, int64_t total_frames,
                         int batch, const std::vector<std::string>& holdout) {
  const CommonOptions& c = o.common;
  LoopSpec spec;
  spec.stage = "autoencoder";
  spec.loss_names = {"loss", "upper", "lower"};
  spec.steps_per_epoch =
      std::max(1e-9, static_cast<double>(total_frames) /
                         (static_cast<double>(batch) * o.window));
  spec.total_steps = TotalSteps(c, spec.steps_per_epoch);
  spec.fingerprint = absl::StrFormat(
      "autoencoder data=%s batch=%d window=%d mirror=%d lr=%.9g seed=%d "
      "holdout=%s",
      data_hash, batch, o.window, o.mirror ? 1 : 0, c.lr, c.seed,
      JoinStyles(holdout));
  // Only when not the paper's, so that checkpoints from before still resume.
  if (o.geometry != model::Geometry::kCentered) {
    absl::StrAppend(&spec.fingerprint,
                    " geometry=", model::GeometryName(o.geometry));
  }
  return spec;
}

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

  absl::StatusOr<AutoencoderData> clips =
      EncodeAutoencoderData(*data, o.mirror);
  if (!clips.ok()) return clips.status();
  const motion::ReferencePose& reference = clips->reference;
  const WindowSampler sampler(clips->frames, o.window);
  const int batch = c.batch > 0 ? c.batch : kDefaultAutoencoderBatch;

  const LoopSpec spec =
      AutoencoderSpec(o, data->hash, sampler.total_frames(), batch, holdout);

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
        const ClipTensors& t =
            flip[b] ? clips->mirrored[w.clip] : clips->clips[w.clip];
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

// The styles held out of the model: held out here and unseen by the
// auto-encoder (its own holdout list, and the styles its data did not hold:
// --ae-unseen-styles). Warns when the two runs' lists differ.
std::vector<std::string> ModelHoldout(
    const TransformerOptions& o, const std::vector<std::string>& ae_holdout,
    const std::vector<std::string>& holdout) {
  std::vector<std::string> ae_unseen = ae_holdout;
  ae_unseen.insert(ae_unseen.end(), o.ae_unseen_styles.begin(),
                   o.ae_unseen_styles.end());
  std::sort(ae_unseen.begin(), ae_unseen.end());
  ae_unseen.erase(std::unique(ae_unseen.begin(), ae_unseen.end()),
                  ae_unseen.end());
  std::vector<std::string> model_holdout = Intersection(holdout, ae_unseen);
  if (model_holdout != holdout && !o.common.quiet) {
    std::cout << "[transformer] warning: the auto-encoder was trained on "
                 "styles held out here; the model records holdout_styles="
              << JoinStyles(model_holdout) << std::endl;
  }
  return model_holdout;
}

// What the transformer run trains on: every clip's upper body against the
// auto-encoder's reference pose, which clips are contents (the `normal`
// ones; for the content and style recipes those with a task) and which
// styles, and the content recipes' tasks.
struct TransformerData {
  DataSet data;
  std::vector<torch::Tensor> uppers;
  std::vector<int64_t> frames;
  std::vector<int> content_ids, style_ids;
  ContentTasks tasks;  // the content and style recipes'
};

// FailedPrecondition when the data holds no content or no style clip.
absl::StatusOr<TransformerData> LoadTransformerData(
    const CommonOptions& c, const std::vector<std::string>& holdout,
    bool content_recipe, const motion::ReferencePose& reference) {
  absl::StatusOr<std::vector<std::string>> files = DataFiles(c);
  if (!files.ok()) return files.status();
  // The content recipe also reads the locomotion clips: they carry the same
  // styles in the upper body, so they widen the style libraries and the
  // parallel data (DESIGN.md "Beyond the paper").
  absl::StatusOr<DataSet> data =
      LoadDataSet(*files, {holdout, !content_recipe, c.holdout_contents});
  if (!data.ok()) return data.status();
  PrintDataSummary(c, "transformer", *data);

  TransformerData out;
  for (size_t i = 0; i < data->clips.size(); ++i) {
    const Clip& clip = data->clips[i];
    absl::StatusOr<ClipTensors> t =
        EncodeTensors(clip.motion, reference, clip.path);
    if (!t.ok()) return t.status();
    out.uppers.push_back(t->upper);
    out.frames.push_back(clip.motion.num_frames);
    (clip.name.style == motion::kNeutralStyle ? out.content_ids : out.style_ids)
        .push_back(static_cast<int>(i));
  }
  // Content recipe: the normal clips that have, in some style, both a real
  // performance of their content and clips of other contents.
  if (content_recipe) {
    out.tasks = FindContentTasks(*data);
    out.content_ids.clear();
    for (const ContentTask& task : out.tasks.tasks) {
      out.content_ids.push_back(task.clip);
    }
  }
  if (out.content_ids.empty() || out.style_ids.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "transformer: need gesture clips of style 'normal' (content) and of "
        "other styles; found ",
        out.content_ids.size(), " and ", out.style_ids.size()));
  }
  if (!c.quiet) {
    std::cout << "[transformer] " << out.content_ids.size() << " content and "
              << out.style_ids.size() << " style clips" << std::endl;
  }
  out.data = *std::move(data);
  return out;
}

// The transformer run's stage, losses (those of its recipe and switches),
// length and what a checkpoint must match to continue it.
LoopSpec TransformerSpec(const TransformerOptions& o, const TransformerData& d,
                         const model::Model& ae, int batch,
                         const std::vector<std::string>& holdout) {
  const CommonOptions& c = o.common;
  const bool style_recipe = o.recipe == TransformerOptions::Recipe::kStyle;
  const bool content_recipe =
      o.recipe == TransformerOptions::Recipe::kContent || style_recipe;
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
      static_cast<double>(d.content_ids.size()) / static_cast<double>(batch);
  spec.total_steps = TotalSteps(c, spec.steps_per_epoch);
  spec.fingerprint = absl::StrFormat(
      "transformer data=%s ae=%s batch=%d lr=%.9g seed=%d lookahead=%d "
      "losses=%d%d%d%d crop=%d-%d offset=%d p0=%.9g holdout=%s",
      d.data.hash, ae.id(), batch, c.lr, c.seed, o.lookahead,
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
  return spec;
}

// The samples of the transformer run's recipe, one at a time, with their
// losses: paper, random content and style crops; content, a task's
// library and its real performance's aligned tokens; style, the same
// samples scored by StyleRecipe. Every draw from `rng` in the order the
// recipes have always drawn in.
class RecipeSamples {
 public:
  // The frozen auto-encoder's tokens of every clip are made once here (the
  // content and style recipes), and the style recipe's targets.
  static absl::StatusOr<std::unique_ptr<RecipeSamples>> Create(
      const TransformerOptions& o, const TransformerData& d,
      const motion::ReferencePose& reference, GestyleNet& net, Rng& rng) {
    auto samples =
        std::unique_ptr<RecipeSamples>(new RecipeSamples(o, d, net, rng));
    if (o.recipe != TransformerOptions::Recipe::kPaper) {
      torch::NoGradGuard no_grad;
      for (const torch::Tensor& u : d.uppers) {
        samples->clip_tokens_.push_back(net->EncodeTokens(u.unsqueeze(0)));
      }
    }
    if (o.recipe == TransformerOptions::Recipe::kStyle) {
      absl::StatusOr<StyleRecipe> style =
          StyleRecipe::Create(d.data, reference, d.uppers);
      if (!style.ok()) return style.status();
      samples->style_.emplace(*std::move(style));
    }
    return samples;
  }

  // The style recipe's (written into the model); null for the others.
  const StyleRecipe* style() const { return style_ ? &*style_ : nullptr; }

  // The next sample's losses; the alignments' errors naming both clips.
  absl::StatusOr<TransformerLosses> Next() {
    if (o_.recipe == TransformerOptions::Recipe::kPaper) return NextPaper();
    const ContentSample sample =
        DrawContentSample(d_.tasks, d_.data, clip_tokens_,
                          style_ ? &style_->clip_frames() : nullptr,
                          o_.library_clips, o_.max_crop, rng_);
    if (style_) {
      return style_->Losses(net_, clip_tokens_[sample.content], sample,
                            DrawOffset(), o_.lookahead, o_.frame_weight,
                            o_.stats_weight);
    }
    absl::StatusOr<const std::vector<int64_t>*> map =
        alignments_.Get(sample.content, sample.target);
    if (!map.ok()) return map.status();
    const torch::Tensor index = torch::tensor(**map, torch::kInt64);
    const torch::Tensor target_tokens =
        clip_tokens_[sample.target].index_select(1, index);
    const StyleSide lib = net_->EncodeLibrary(sample.library);
    return ComputeContentRecipeLosses(net_, clip_tokens_[sample.content], lib,
                                      target_tokens, DrawOffset(), o_.lookahead,
                                      switches_, o_.supervised_weight);
  }

 private:
  RecipeSamples(const TransformerOptions& o, const TransformerData& d,
                GestyleNet& net, Rng& rng)
      : o_(o),
        d_(d),
        net_(net),
        rng_(rng),
        switches_{o.identity, o.cyclic, o.structure, o.appearance},
        alignments_(d.data, clip_tokens_) {}

  TransformerLosses NextPaper() {
    const Window cw =
        SampleCrop(d_.frames, d_.content_ids, o_.min_crop, o_.max_crop, rng_);
    const Window sw =
        SampleCrop(d_.frames, d_.style_ids, o_.min_crop, o_.max_crop, rng_);
    torch::Tensor gc, gs;
    {
      torch::NoGradGuard no_grad;
      gc = net_->EncodeTokens(
          d_.uppers[cw.clip].narrow(1, cw.start, cw.length).unsqueeze(0));
      gs = net_->EncodeTokens(
          d_.uppers[sw.clip].narrow(1, sw.start, sw.length).unsqueeze(0));
    }
    // Drawn after the crops, as the paper recipe always did, so that a
    // seed still reproduces the shipped paper-recipe runs.
    return ComputeTransformerLosses(net_, gc, gs, DrawOffset(), o_.lookahead,
                                    switches_);
  }

  // Content positions start at 0 (offline clips) or hours into a stream.
  int64_t DrawOffset() {
    return rng_.Uniform() < o_.zero_offset_probability
               ? 0
               : rng_.UniformInt(0, o_.max_offset);
  }

  const TransformerOptions& o_;
  const TransformerData& d_;
  GestyleNet& net_;
  Rng& rng_;
  const LossSwitches switches_;
  std::vector<torch::Tensor> clip_tokens_;
  TokenAlignments alignments_;  // on clip_tokens_
  std::optional<StyleRecipe> style_;
};

// The auto-encoder's weights into the transformer's network, frozen: only
// the transformer's encoder and decoder train. Its own step: a file that does
// not fit is refused, naming it, before any optimizer is made.
absl::Status LoadFrozenAutoencoder(const model::TensorFile& ae_file,
                                   const std::string& ae_path,
                                   GestyleNet& net) {
  if (absl::Status s = LoadParameters(ae_file, "ae.", net); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(ae_path, ": ", s.message()));
  }
  for (torch::Tensor& p : net->ae->parameters()) p.set_requires_grad(false);
  return absl::OkStatus();
}

// One optimizer step over `batch` pairs: the mean losses, in
// spec.loss_names' order. Its own unit: RunLoop calls it, and a sample's
// error is kept here (the loop sees NaN) for RunTransformer to return.
struct TransformerStep {
  const TransformerOptions& o;
  const LoopSpec& spec;
  const LoopState& state;
  int batch;
  torch::optim::Adam& optimizer;
  RecipeSamples& samples;
  absl::Status error;

  std::vector<double> operator()() {
    const CommonOptions& c = o.common;
    if (o.cosine_lr) {
      const double lr = CosineRate(c.lr, state.step, spec.total_steps);
      for (auto& group : optimizer.param_groups()) {
        static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
      }
    }
    optimizer.zero_grad();
    std::vector<double> sums(spec.loss_names.size(), 0.0);
    for (int b = 0; b < batch; ++b) {
      absl::StatusOr<TransformerLosses> l = samples.Next();
      if (!l.ok()) {
        error = l.status();
        return std::vector<double>(spec.loss_names.size(), NAN);
      }
      (l->total / static_cast<double>(batch)).backward();
      size_t k = 0;
      sums[k++] += l->total.item<double>();
      // The terms in spec.loss_names' order; a recipe's others are undefined.
      for (const torch::Tensor* t :
           {&l->identity, &l->cyclic, &l->structure, &l->appearance,
            &l->supervised, &l->frame, &l->stats}) {
        if (t->defined()) sums[k++] += t->item<double>();
      }
    }
    optimizer.step();
    for (double& s : sums) s /= batch;
    return sums;
  }
};

// The model's provenance line. Its own step: the one sentence a model file
// carries about how it was trained.
std::string TransformerProvenance(const TransformerOptions& o,
                                  const TransformerData& d,
                                  const model::Model& ae_model,
                                  const TrainSummary& summary, int batch,
                                  const std::vector<std::string>& finals) {
  const CommonOptions& c = o.common;
  const char* const recipe_name =
      o.recipe == TransformerOptions::Recipe::kStyle     ? "style"
      : o.recipe == TransformerOptions::Recipe::kContent ? "content"
                                                         : "paper";
  return absl::StrFormat(
      "gestyle-train transformer: `%s`; data %s (%d content + %d style "
      "clips); recipe %s; %d steps of %d pairs, lookahead %d; final %s; "
      "%.0f s | "
      "auto-encoder %s: %s",
      c.command_line, d.data.hash, d.content_ids.size(), d.style_ids.size(),
      recipe_name, summary.steps, batch, o.lookahead,
      absl::StrJoin(finals, ", "), summary.wall_seconds, ae_model.id(),
      ae_model.metadata().provenance);
}

// The trained model written to `out`; with the style recipe, the style code
// its losses were computed with goes with it. Its own step: what is written,
// apart from the training.
absl::StatusOr<model::Model> WriteTransformer(
    GestyleNet& net, const motion::ReferencePose& reference,
    const std::vector<std::string>& model_holdout,
    const std::string& provenance, const RecipeSamples& samples,
    const std::string& out) {
  absl::StatusOr<model::Model> written =
      ExportModel(net, reference, {provenance, JoinStyles(model_holdout)}, out);
  if (!written.ok()) return written.status();
  if (const StyleRecipe* style = samples.style(); style != nullptr) {
    written = written->WithNeutralSpeed(style->neutral_speed(), provenance);
    if (!written.ok()) return written.status();
    if (absl::Status s = written->Save(out); !s.ok()) return s;
  }
  return written;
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
  const std::vector<std::string> model_holdout =
      ModelHoldout(o, ae_holdout, holdout);
  absl::StatusOr<TransformerData> d = LoadTransformerData(
      c, holdout, o.recipe != TransformerOptions::Recipe::kPaper, reference);
  if (!d.ok()) return d.status();
  const int batch = c.batch > 0 ? c.batch : kDefaultTransformerBatch;
  const LoopSpec spec = TransformerSpec(o, *d, *ae_model, batch, holdout);

  torch::manual_seed(c.seed);
  GestyleNet net(ae_model->geometry());
  if (absl::Status s = LoadFrozenAutoencoder(*ae_file, o.ae_path, net);
      !s.ok()) {
    return s;
  }
  std::vector<torch::Tensor> params = net->te->parameters();
  for (const torch::Tensor& p : net->td->parameters()) params.push_back(p);
  torch::optim::Adam optimizer(params, torch::optim::AdamOptions(c.lr));
  Rng rng(c.seed);
  absl::StatusOr<std::unique_ptr<RecipeSamples>> samples =
      RecipeSamples::Create(o, *d, reference, net, rng);
  if (!samples.ok()) return samples.status();

  LoopState state;
  TransformerStep step{o, spec, state, batch, optimizer, **samples, {}};
  if (absl::Status s = RunLoop(
          c, spec, net, optimizer, rng, [&] { return step(); }, &state);
      !s.ok()) {
    return step.error.ok() ? s : step.error;
  }
  TrainSummary summary = Summarise(spec, state);
  std::vector<std::string> finals;
  for (const std::string& name : spec.loss_names) {
    finals.push_back(
        absl::StrFormat("%s %.5g", name, summary.final_losses[name]));
  }
  summary.provenance =
      TransformerProvenance(o, *d, *ae_model, summary, batch, finals);
  absl::StatusOr<model::Model> written = WriteTransformer(
      net, reference, model_holdout, summary.provenance, **samples, c.out);
  if (!written.ok()) return written.status();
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
