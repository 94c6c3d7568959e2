#include "train/recipes.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/types/span.h"
#include "gestyle/eval/dtw.h"
#include "gestyle/eval/metrics.h"
#include "gestyle/model/config.h"
#include "gestyle/model/style_code.h"

namespace gestyle::train {
namespace {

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

// `s` with both clips' paths in front of its message.
absl::Status BetweenClips(const DataSet& data, int content, int target,
                          const absl::Status& s) {
  return absl::Status(s.code(),
                      absl::StrCat(data.clips[content].path, " vs ",
                                   data.clips[target].path, ": ", s.message()));
}

}  // namespace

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

ContentTasks FindContentTasks(const DataSet& data) {
  ContentTasks out;
  for (size_t i = 0; i < data.clips.size(); ++i) {
    const motion::ClipName& n = data.clips[i].name;
    out.by_pair[{ContentKey(n), n.style}].push_back(static_cast<int>(i));
    if (n.style != motion::kNeutralStyle) {
      out.by_style[n.style].push_back(static_cast<int>(i));
    }
  }
  for (size_t i = 0; i < data.clips.size(); ++i) {
    const motion::ClipName& n = data.clips[i].name;
    if (n.style != motion::kNeutralStyle) continue;
    ContentTask task{static_cast<int>(i), {}};
    const std::string key = ContentKey(n);
    for (const auto& [style, clips] : out.by_style) {
      const bool has_target = out.by_pair.contains({key, style});
      const bool has_library = std::any_of(
          clips.begin(), clips.end(),
          [&](int c) { return ContentKey(data.clips[c].name) != key; });
      if (has_target && has_library) task.styles.push_back(style);
    }
    if (!task.styles.empty()) out.tasks.push_back(std::move(task));
  }
  return out;
}

ContentSample DrawContentSample(const ContentTasks& tasks, const DataSet& data,
                                const std::vector<torch::Tensor>& clip_tokens,
                                const std::vector<Eigen::MatrixXf>* clip_frames,
                                int library_clips, int64_t max_crop, Rng& rng) {
  auto pick = [&rng](const auto& v) -> const auto& {
    return v[static_cast<size_t>(
        rng.UniformInt(0, static_cast<int64_t>(v.size()) - 1))];
  };
  ContentSample sample;
  const ContentTask& task = pick(tasks.tasks);
  const std::string& style = pick(task.styles);
  const std::string content = ContentKey(data.clips[task.clip].name);
  sample.content = task.clip;
  sample.target = pick(tasks.by_pair.at({content, style}));
  std::vector<int> candidates;
  for (int clip : tasks.by_style.at(style)) {
    if (ContentKey(data.clips[clip].name) != content) {
      candidates.push_back(clip);
    }
  }
  const int64_t k =
      rng.UniformInt(1, std::min<int64_t>(library_clips, candidates.size()));
  for (int64_t i = 0; i < k; ++i) {
    const int64_t j =
        rng.UniformInt(i, static_cast<int64_t>(candidates.size()) - 1);
    std::swap(candidates[i], candidates[j]);
  }
  const int64_t max_tokens =
      std::max<int64_t>(1, max_crop / model::kFramesPerTokenStride);
  for (int64_t i = 0; i < k; ++i) {
    const torch::Tensor& t = clip_tokens[candidates[i]];
    const int64_t len = std::min<int64_t>(t.size(1), max_tokens);
    const int64_t start = rng.UniformInt(0, t.size(1) - len);
    sample.library.push_back(t.narrow(1, start, len));
    if (clip_frames != nullptr) {
      // The frames the crop's tokens cover.
      const Eigen::MatrixXf& f = (*clip_frames)[candidates[i]];
      const int64_t first = start * model::kFramesPerTokenStride;
      const int64_t end = std::min<int64_t>(
          f.cols(), (start + len - 1) * model::kFramesPerTokenStride +
                        model::kFramesPerToken);
      sample.library_frames.push_back(f.middleCols(first, end - first));
    }
  }
  return sample;
}

absl::StatusOr<const std::vector<int64_t>*> TokenAlignments::Get(int content,
                                                                 int target) {
  auto it = alignments_.find({content, target});
  if (it == alignments_.end()) {
    absl::StatusOr<std::vector<int64_t>> a =
        AlignTokens(data_.clips[content].motion, clip_tokens_[content].size(1),
                    data_.clips[target].motion, clip_tokens_[target].size(1));
    if (!a.ok()) return BetweenClips(data_, content, target, a.status());
    it = alignments_.emplace(std::pair{content, target}, *std::move(a)).first;
  }
  return &it->second;
}

absl::StatusOr<StyleRecipe> StyleRecipe::Create(
    const DataSet& data, const motion::ReferencePose& reference,
    const std::vector<torch::Tensor>& uppers) {
  StyleRecipe recipe(data, uppers);
  std::vector<const Eigen::MatrixXf*> normal;
  for (const Clip& clip : data.clips) {
    absl::StatusOr<motion::ModelClip> e =
        motion::EncodeClip(clip.motion, reference);
    if (!e.ok()) return e.status();
    recipe.frames_.push_back(std::move(e->upper));
  }
  for (size_t i = 0; i < data.clips.size(); ++i) {
    if (data.clips[i].name.style == motion::kNeutralStyle) {
      normal.push_back(&recipe.frames_[i]);
    }
  }
  absl::StatusOr<model::UpperStatistics> stats =
      model::PoolUpperStatistics(normal, model::kModelFps);
  if (!stats.ok()) return stats.status();
  recipe.neutral_speed_ = stats->speed;
  return recipe;
}

absl::StatusOr<TransformerLosses> StyleRecipe::Losses(
    GestyleNet& net, const torch::Tensor& content_tokens,
    const ContentSample& sample, int64_t first_index, int lookahead,
    double frame_weight, double stats_weight) {
  const int content = sample.content;
  const int target = sample.target;
  const Eigen::MatrixXf& c = frames_[content];
  const int64_t frames = c.cols();
  // Frame t of the real take that DTW aligns with content frame t.
  auto aligned = aligned_frames_.find({content, target});
  if (aligned == aligned_frames_.end()) {
    absl::StatusOr<std::vector<int64_t>> map =
        AlignFrames(data_->clips[content].motion, data_->clips[target].motion);
    if (!map.ok()) return BetweenClips(*data_, content, target, map.status());
    const Eigen::MatrixXf& y_upper = frames_[target];
    Eigen::MatrixXf a(motion::kUpperChannels, frames);
    for (int64_t t = 0; t < frames; ++t) {
      a.col(t) = y_upper.col(std::clamp<int64_t>((*map)[static_cast<size_t>(t)],
                                                 0, y_upper.cols() - 1));
    }
    aligned =
        aligned_frames_.emplace(std::pair{content, target}, FromEigen(a)).first;
  }
  auto stats = take_stats_.find(target);
  if (stats == take_stats_.end()) {
    const torch::Tensor y = (*uppers_)[target];
    const torch::Tensor mean = y.mean(1);
    const torch::Tensor spread =
        torch::sqrt((y - mean.unsqueeze(1)).square().mean(1) + 1e-12);
    stats = take_stats_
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
  for (const Eigen::MatrixXf& f : sample.library_frames) lib.push_back(&f);
  absl::StatusOr<model::UpperStatistics> lib_stats =
      model::PoolUpperStatistics(lib, model::kModelFps);
  if (!lib_stats.ok()) return lib_stats.status();
  const model::StyleCode code(neutral_speed_, *lib_stats);
  // Frame by frame from the content's first, as the runtime's UpperBlend
  // runs it.
  Eigen::MatrixXf base = Eigen::MatrixXf::Zero(motion::kUpperChannels, frames);
  model::StyleCode::State state;
  for (int64_t t = 0; t < frames; ++t) {
    code.Apply(absl::MakeConstSpan(c.col(t).data(), motion::kUpperChannels),
               1.0f, state,
               absl::MakeSpan(base.col(t).data(), motion::kUpperChannels));
  }
  StyleRecipeTarget goal;
  goal.base = FromEigen(base).unsqueeze(0);
  goal.aligned = aligned->second.unsqueeze(0);
  goal.mean = stats->second[0];
  goal.std = stats->second[1];
  goal.speed = stats->second[2];
  return ComputeStyleRecipeLosses(
      net, content_tokens, model::LatentLength(frames), frames,
      net->EncodeLibrary(sample.library), goal, first_index, lookahead,
      frame_weight, stats_weight);
}

}  // namespace gestyle::train
