// The clips of an evaluation data set: a directory scanned for
// `[prefix_]content_style_id.bvh` files (motion::ParseClipName), or a CSV
// manifest (path,content,style); their grouping by content and style; and
// the data set's gesture contents. The protocol (protocol.h) pairs them.
#ifndef GESTYLE_EVAL_DATASET_H_
#define GESTYLE_EVAL_DATASET_H_

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/motion/dataset_names.h"

namespace gestyle::eval {

// The style of every content clip (motion/dataset_names.h).
using motion::kNeutralStyle;

struct ClipEntry {
  std::string path;
  std::string content;
  std::string style;
  // From the file name; for a manifest row whose file is not named that
  // way, "line N". Only used to name the clip.
  std::string id;
};

struct DataSet {
  std::vector<ClipEntry> clips;           // sorted by path
  std::vector<std::string> unrecognised;  // .bvh files ParseClipName refuses
};
// Every .bvh file under `dir`, recursively. NotFound when `dir` is not a
// directory; InvalidArgument past kMaxClips files.
absl::StatusOr<DataSet> ScanDataDir(const std::string& dir);

inline constexpr int kMaxClips = 100'000;
inline constexpr int64_t kMaxManifestBytes = int64_t{16} << 20;

// CSV with the columns path,content,style; an optional first line that is
// exactly that header; blank lines and lines starting with '#' are skipped;
// fields may be double-quoted ("" for a quote) and are trimmed of spaces.
// Relative paths are taken relative to `base_dir`. InvalidArgument
// "<source>:<line>: ..." for a row without exactly three fields, an empty
// field, an unterminated quote, or more than kMaxClips rows.
absl::StatusOr<std::vector<ClipEntry>> ParseManifest(
    std::string_view text, std::string_view source,
    const std::string& base_dir);
// Reads the file (NotFound when missing, InvalidArgument above
// kMaxManifestBytes), then ParseManifest with `path` as the source.
absl::StatusOr<std::vector<ClipEntry>> ReadManifest(
    const std::string& path, const std::string& base_dir);

// Clips of one content and style. Without joining, each clip is its own
// group; with joining, all clips sharing content and style, in input order.
struct ClipGroup {
  std::string content;
  std::string style;
  std::vector<ClipEntry> clips;
  // "content_style_id" for one clip, "content_style" (joined) otherwise.
  std::string Name() const;
};
std::vector<ClipGroup> GroupClips(absl::Span<const ClipEntry> clips, bool join);

// The gesture contents of a data set, sorted: every content with a
// kNeutralStyle clip and a clip in at least one other style that is a
// gesture. Dataset-1's contents are gestures when motion::IsGestureContent
// says so (its locomotion, fighting and dances are not); the contents of
// other data sets, which no list knows, all are.
std::vector<std::string> GestureContents(absl::Span<const ClipEntry> clips);

}  // namespace gestyle::eval

#endif  // GESTYLE_EVAL_DATASET_H_
