// Training data: clip discovery by the dataset's file naming, loading at the
// model rate, the data hash recorded in a model's provenance, and the
// seeded sampling of windows and crops. No libtorch here.
#ifndef GESTYLE_TRAIN_DATA_H_
#define GESTYLE_TRAIN_DATA_H_

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "gestyle/motion/dataset_names.h"
#include "gestyle/motion/motion.h"

namespace gestyle::train {

// "angry, old,,musical" -> {"angry", "musical", "old"}: trimmed, empty items
// dropped, sorted, unique.
std::vector<std::string> ParseStyleList(std::string_view csv);

// Every *.bvh under `dir` (recursively), sorted by path. NotFound when `dir`
// is not a directory.
absl::StatusOr<std::vector<std::string>> ListBvhFiles(const std::string& dir);

struct Clip {
  std::string path;
  motion::ClipName name;  // prefix motion::kDatasetPrefix
  motion::Motion motion;  // resampled to kModelFps
};

// A file left out of a data set.
struct SkippedFile {
  std::string name;    // file name
  std::string reason;  // one of kSkip* below
};
inline constexpr char kSkipUnnamed[] =
    "not named dataset-1_{content}_{style}_{id}.bvh";
inline constexpr char kSkipHeldOut[] = "held-out style";
inline constexpr char kSkipHeldOutContent[] = "held-out content";
inline constexpr char kSkipNotGesture[] = "not a gesture";
inline constexpr char kSkipShort[] = "too short for the model";

struct DataSet {
  std::vector<Clip> clips;  // used clips, in file-name order
  std::vector<SkippedFile> skipped;
  // ContentHash over "name size content-hash" lines of the used clips.
  std::string hash;
};

struct DataFilter {
  std::vector<std::string> holdout_styles;  // sorted (ParseStyleList)
  bool gestures_only = false;               // motion::IsGestureContent
  // Sorted; "content" or "prefix:content" (ContentKey's form).
  std::vector<std::string> holdout_contents;
};

// Data sets the trainer reads: dataset 1 and dataset 2 (the same skeleton
// family and naming).
inline constexpr std::string_view kSecondDatasetPrefix = "dataset-2";

// A clip's content across data sets: its content for dataset 1's clips,
// "prefix:content" for another data set's (dataset 2 has a `walk` of its own
// actors), so that pairs are never formed across data sets.
std::string ContentKey(const motion::ClipName& name);

// Reads, filters and resamples `files`: a file whose name is not the
// dataset's (motion::ParseClipName with prefix motion::kDatasetPrefix) is
// skipped as kSkipUnnamed. The used set is ordered by file name
// so that the result does not depend on directory order. InvalidArgument
// naming the file when one cannot be parsed or lacks a profile joint;
// FailedPrecondition when nothing is left.
absl::StatusOr<DataSet> LoadDataSet(const std::vector<std::string>& files,
                                    const DataFilter& filter);

// splitmix64 (Steele, Lea, Flood 2014): one 64-bit word of state, output
// fixed by the algorithm on every platform (unlike std:: distributions), so
// a seed and a saved state reproduce a run.
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(seed) {}
  uint64_t Next();
  // Uniform in [0, 1).
  double Uniform();
  // Uniform integer in [lo, hi]; lo when hi <= lo.
  int64_t UniformInt(int64_t lo, int64_t hi);

  uint64_t state() const { return state_; }
  void set_state(uint64_t state) { state_ = state; }

 private:
  uint64_t state_;
};

// A window of a clip: frames [start, start + length).
struct Window {
  int clip = 0;
  int64_t start = 0;
  int64_t length = 0;
};

// Auto-encoder windows (paper §3.5: "randomly sampled in 256 frames with an
// even probability"): a clip with probability proportional to its frame
// count, then a uniform start; clips shorter than the window give their
// whole length.
class WindowSampler {
 public:
  // Precondition: every frame count >= 1, window >= 1, counts non-empty.
  WindowSampler(std::vector<int64_t> clip_frames, int64_t window);
  Window Sample(Rng& rng) const;
  int64_t total_frames() const { return total_; }

 private:
  std::vector<int64_t> frames_;
  std::vector<int64_t> cumulative_;  // cumulative_[i] = frames of clips < i+1
  int64_t window_;
  int64_t total_;
};

// Transformer crops: a clip uniformly from `clips` (indices into the frame
// counts), a length uniform in [min_length, max_length] frames (cut to the
// clip), a uniform start.
Window SampleCrop(const std::vector<int64_t>& clip_frames,
                  const std::vector<int>& clips, int64_t min_length,
                  int64_t max_length, Rng& rng);

}  // namespace gestyle::train

#endif  // GESTYLE_TRAIN_DATA_H_
