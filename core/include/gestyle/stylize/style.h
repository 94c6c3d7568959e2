// A registered style: everything derivable from a style clip once, for every
// method (DESIGN.md "Style bank"). Immutable and shared between streams.
#ifndef GESTYLE_STYLIZE_STYLE_H_
#define GESTYLE_STYLIZE_STYLE_H_

#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/model/config.h"
#include "gestyle/model/model.h"
#include "gestyle/model/style_code.h"
#include "gestyle/model/transformer.h"
#include "gestyle/motion/motion.h"

namespace gestyle::stylize {

enum class Method { kSoft, kHard, kAvatarNet, kAdaIN };

// "soft", "hard", "avatarnet", "adain".
absl::StatusOr<Method> ParseMethod(std::string_view name);
std::string_view MethodName(Method method);

// Statistics epsilon for the normalising baselines (inside the sqrt).
inline constexpr float kStatEpsilon = 1e-5f;

// Longest style clip BuildStyle accepts, in frames at the model rate (ten
// minutes). Every transferred token attends every style token, so the bank
// size is the per-token cost; this bounds it and the bank's memory.
// For a style library the limit holds for the sum of its clips.
inline constexpr int kMaxStyleFrames = 10 * 60 * model::kModelFps;

// Most clips in one style library.
inline constexpr int kMaxStyleClips = 256;

// Whether a clip at `fps` is at the model rate as it stands and is not
// resampled: within 1e-5 relative of model::kModelFps, because BVH frame
// times carry ~6 digits (1 / 0.0166667 = 59.99988 fps).
bool IsModelRate(double fps);

struct Style {
  std::string model_id;  // the model the bank was built with
  // Of the clip at its own rate; for a library, the sum over its clips, and
  // fps is theirs when they share it, else 0 (see duration_seconds).
  int frames = 0;
  double fps = 0;
  double duration_seconds = 0;  // sum over the clips
  // Tokens of each clip in bank order (one entry for a single clip): the
  // bank's columns are the clips' tokens one after another.
  std::vector<int> clip_tokens;
  // Tokens gs, TE(gs), the TD's keys/values of TE(gs), CLS output.
  std::shared_ptr<const model::StyleBank> bank;
  // Per latent channel, over the style clip's latent frames (AdaIN,
  // Avatar-net): mean and sqrt(population variance + kStatEpsilon).
  Eigen::VectorXf latent_mean;
  Eigen::VectorXf latent_std;
  // Style tokens whitened per latent frame with the stats above, each
  // normalised to unit length (Avatar-net's cosine match, eq. 18).
  Eigen::MatrixXf whitened_unit_tokens;
  // The style code pooled over every clip (model/style_code.h), when the
  // model carries neutral statistics.
  std::optional<model::StyleCode> code;

  int num_tokens() const;
  int num_clips() const { return static_cast<int>(clip_tokens.size()); }
  size_t bytes() const;  // memory held, for the bank cache
};

// Resamples `clip` to the model rate, encodes it (representation, encoder,
// tokens) and builds the bank. InvalidArgument, with a message starting
// "style clip: ", for: a skeleton without the model's joints (naming the
// joint), an empty clip, a clip shorter than model::kMinFrames or longer than
// kMaxStyleFrames at the model rate, an invalid fps, frame arrays that do not
// match num_frames, and non-finite rotations (naming the frame).
absl::StatusOr<std::shared_ptr<const Style>> BuildStyle(
    const model::Model& model, const motion::Motion& clip);

// A style library (DESIGN.md "Style bank"): every clip is checked and
// encoded as above on its own (its own token positions from 0, its own
// band) and the bank is the union of their tokens, so the swap attends over
// all of them; the baselines' statistics are taken over all their latent
// frames. The clips are put in a canonical order (by a hash of their model
// representation) first, so the bank does not depend on the order they are
// given in. A library of one clip is BuildStyle(model, clip), bit for bit.
// Errors as above, prefixed "style clip K: " (K = index in `clips`) when
// there is more than one clip; InvalidArgument for no clips, more than
// kMaxStyleClips, or more than kMaxStyleFrames in all.
absl::StatusOr<std::shared_ptr<const Style>> BuildStyle(
    const model::Model& model, absl::Span<const motion::Motion> clips);

}  // namespace gestyle::stylize

#endif  // GESTYLE_STYLIZE_STYLE_H_
