// What the training runs of trainer.h train on, apart from the loop that
// runs them (loop.h) and the losses' formulas (losses.h): the clips as
// tensors, and the transformer recipes' sample makers (the content tasks,
// the style libraries drawn from them) and the targets their losses
// compare with (DTW-aligned tokens and frames, the style recipe's code,
// tracks and statistics), each made once and kept.
//
// Every draw from the Rng happens in the order the recipes have always
// drawn in, so that a seed reproduces the runs trained before this file.
#ifndef GESTYLE_TRAIN_RECIPES_H_
#define GESTYLE_TRAIN_RECIPES_H_

#include <torch/torch.h>

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "gestyle/motion/motion.h"
#include "gestyle/motion/representation.h"
#include "train/data.h"
#include "train/losses.h"
#include "train/modules.h"

namespace gestyle::train {

// The representation of one clip as [channels, T] tensors.
struct ClipTensors {
  torch::Tensor upper;  // [39, T]
  torch::Tensor lower;  // [24, T]
};

// A channels x T Eigen matrix as a [channels, T] tensor (a copy).
torch::Tensor FromEigen(const Eigen::MatrixXf& m);

// `motion` in the model representation against `ref`; InvalidArgument
// starting with "<path>: " when it cannot be encoded.
absl::StatusOr<ClipTensors> EncodeTensors(const motion::Motion& motion,
                                          const motion::ReferencePose& ref,
                                          const std::string& path);

// For each token of `content`, the token of `target` that DTW aligns with
// it: both clips' root-local hand positions at the tokens' centre frames,
// exact DTW, and for each content token the mean of the target tokens on
// its part of the path (rounded).
absl::StatusOr<std::vector<int64_t>> AlignTokens(const motion::Motion& content,
                                                 int64_t content_tokens,
                                                 const motion::Motion& target,
                                                 int64_t target_tokens);

// For each frame of `content`, the frame of `target` that DTW aligns with it
// on both clips' root-local hand positions (as the evaluation's reference
// error): the mean of the target frames on its part of the path, rounded.
absl::StatusOr<std::vector<int64_t>> AlignFrames(const motion::Motion& content,
                                                 const motion::Motion& target);

// The content and style recipes' tasks: a `normal` clip and the styles in
// which the data holds both a real performance of its content (the target)
// and clips of other contents (the library, so that it holds none of the
// content's gesture).
struct ContentTask {
  int clip;                         // a normal clip
  std::vector<std::string> styles;  // styles with a real performance of it
};
struct ContentTasks {
  // Clips by (ContentKey, style) and, for each style but `normal`, its clips.
  std::map<std::pair<std::string, std::string>, std::vector<int>> by_pair;
  std::map<std::string, std::vector<int>> by_style;
  std::vector<ContentTask> tasks;  // in clip order
};
ContentTasks FindContentTasks(const DataSet& data);

// One sample of the content and style recipes.
struct ContentSample {
  int content = 0;  // the task's normal clip
  int target = 0;   // a real performance of its content in the style
  // A random subset of the style's clips of other contents, each a random
  // crop of its tokens, so that libraries vary in size and make-up.
  std::vector<torch::Tensor> library;
  // The frames each crop's tokens cover (only with `clip_frames`).
  std::vector<Eigen::MatrixXf> library_frames;
};

// Draws a task, one of its styles, a target and a library of at most
// `library_clips` crops of at most `max_crop` frames' tokens, in that order,
// from `rng`. `clip_tokens`: every clip's tokens [1, N, 64]; `clip_frames`
// (the style recipe's, else null): every clip's upper-body frames.
ContentSample DrawContentSample(const ContentTasks& tasks, const DataSet& data,
                                const std::vector<torch::Tensor>& clip_tokens,
                                const std::vector<Eigen::MatrixXf>* clip_frames,
                                int library_clips, int64_t max_crop, Rng& rng);

// The DTW token alignment of each (content, target) pair the content recipe
// meets (AlignTokens on `clip_tokens`' lengths), made once.
class TokenAlignments {
 public:
  // Both are kept by reference and must outlive this.
  TokenAlignments(const DataSet& data,
                  const std::vector<torch::Tensor>& clip_tokens)
      : data_(data), clip_tokens_(clip_tokens) {}

  // The target token aligned with each content token; AlignTokens' errors
  // with both clips' paths in front.
  absl::StatusOr<const std::vector<int64_t>*> Get(int content, int target);

 private:
  const DataSet& data_;
  const std::vector<torch::Tensor>& clip_tokens_;
  std::map<std::pair<int, int>, std::vector<int64_t>> alignments_;
};

// The style recipe's targets (losses.h StyleRecipeTarget): the content's
// slow track as the runtime's UpperBlend makes it, the real take's frames
// aligned to the content's by DTW, and the take's statistics, each made
// once per clip or pair; the library's style code is pooled per sample.
class StyleRecipe {
 public:
  // Every clip's upper-body frames, and the neutral speeds of the `normal`
  // clips (written into the model). `uppers`: every clip's upper body as
  // EncodeTensors makes it; kept by reference, as `data`.
  static absl::StatusOr<StyleRecipe> Create(
      const DataSet& data, const motion::ReferencePose& reference,
      const std::vector<torch::Tensor>& uppers);

  const std::vector<Eigen::MatrixXf>& clip_frames() const { return frames_; }
  const Eigen::VectorXf& neutral_speed() const { return neutral_speed_; }

  // ComputeStyleRecipeLosses of content clip `content` (its tokens
  // `content_tokens`) toward the real take `target`, with the library's
  // tokens and frames of `sample`, from absolute token `first_index`.
  // AlignFrames' errors with both clips' paths in front.
  absl::StatusOr<TransformerLosses> Losses(GestyleNet& net,
                                           const torch::Tensor& content_tokens,
                                           const ContentSample& sample,
                                           int64_t first_index, int lookahead,
                                           double frame_weight,
                                           double stats_weight);

 private:
  StyleRecipe(const DataSet& data, const std::vector<torch::Tensor>& uppers)
      : data_(&data), uppers_(&uppers) {}

  const DataSet* data_;
  const std::vector<torch::Tensor>* uppers_;
  std::vector<Eigen::MatrixXf> frames_;
  Eigen::VectorXf neutral_speed_;
  std::map<std::pair<int, int>, torch::Tensor> aligned_frames_;
  std::map<int, std::array<torch::Tensor, 3>> take_stats_;
};

}  // namespace gestyle::train

#endif  // GESTYLE_TRAIN_RECIPES_H_
