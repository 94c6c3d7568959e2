// The evaluation protocol of DESIGN.md on a directory of clips: which clips
// are contents, styles and references, how pairs are formed, and the tables
// of the paper (Tables 1-3 and the reference errors) measured over them.
//
// Clips are recognised by their file names, `[prefix_]content_style_id.bvh`
// (e.g. dataset-1_bye_happy_001.bvh: content "bye", style "happy", id
// "001"; names may contain '-' but not '_'), or listed in a CSV manifest
// (path,content,style). Content clips are the `normal` clips of the gesture
// contents; style clips are the other clips of the gesture contents; the
// reference of a pair is the clip of the content clip's content in the style
// clip's style, when there is one.
// - intra: every content clip x every style clip of the same content;
// - inter: every content clip x every style clip of another content.
#ifndef GESTYLE_EVAL_PROTOCOL_H_
#define GESTYLE_EVAL_PROTOCOL_H_

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/eval/metrics.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/motion.h"
#include "gestyle/stylize/style.h"

namespace gestyle::eval {

inline constexpr std::string_view kNeutralStyle = "normal";
inline constexpr std::array<std::string_view, 5> kGestureContents = {
    "bow", "bye", "guide", "byebye", "respond"};
bool IsGestureContent(std::string_view content);

struct ClipEntry {
  std::string path;
  std::string content;
  std::string style;
  // From the file name; for a manifest row whose file is not named that
  // way, "line N". Only used to name the clip.
  std::string id;
};

// The entry `path` names by its file name, or nullopt when the name is not
// `[prefix_]content_style_id.bvh` with a non-empty content and style and an
// id of digits.
std::optional<ClipEntry> ParseClipName(std::string_view path);

struct DataSet {
  std::vector<ClipEntry> clips;           // sorted by path
  std::vector<std::string> unrecognised;  // .bvh files not named as above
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

enum class Protocol { kIntra, kInter };
// "intra", "inter".
absl::StatusOr<Protocol> ParseProtocol(std::string_view name);
std::string_view ProtocolName(Protocol protocol);

// Indices into the groups; reference is -1 when the data has no clip of the
// content in the target style (the first such group otherwise).
struct EvalPair {
  int content = -1;
  int style = -1;
  int reference = -1;
};
// The protocol's pairs, content groups in order, then style groups in
// order. `styles` restricts the style clips to those styles (empty: all).
std::vector<EvalPair> BuildPairs(absl::Span<const ClipGroup> groups,
                                 Protocol protocol,
                                 absl::Span<const std::string> styles = {});

// Frames of the slerp between two joined clips, at the clips' rate.
inline constexpr int kJoinTransitionFrames = 12;
// Concatenates clips of one skeleton and frame rate. Each clip after the
// first is turned about world up and shifted horizontally (its root joint)
// so that its first frame's Hips yaw and ground position equal the previous
// clip's last frame's; `transition_frames` frames slerp (local rotations)
// and lerp (local translations) from that last pose to the re-aligned first
// pose. InvalidArgument for no clips, differing skeletons or rates, an
// empty clip, frame arrays that do not match, a transition outside
// 0..10000, or more than 2^26 samples out; NotFound without a Hips joint.
absl::StatusOr<motion::Motion> JoinClips(
    absl::Span<const motion::Motion> clips,
    int transition_frames = kJoinTransitionFrames);

// Averages over pairs of per-pair summaries (the paper's "averages of these
// metrics for all evaluation samples"). Each figure is absent when no pair
// defines it.
struct Aggregate {
  std::optional<double> mean;
  std::optional<double> worst;
  std::optional<double> w25;
  int pairs = 0;       // pairs with at least one error (mean, worst)
  int pairs_w25 = 0;   // pairs with at least four errors (w25)
  int64_t errors = 0;  // error components over all pairs
};
Aggregate AggregateSummaries(absl::Span<const Summary> summaries);

// The summaries of one Metrics, without the raw errors.
struct Scores {
  Summary content;
  Summary style;
  int result_windows = 0;
  int style_windows = 0;
};
Scores ToScores(const Metrics& metrics);

struct MethodPairScore {
  stylize::Method method = stylize::Method::kSoft;
  Scores scores;
  std::optional<Summary> reference;  // result vs the reference clip's hands
};

struct PairReport {
  EvalPair pair;
  std::string content;  // group names
  std::string style;
  std::string reference;  // empty without a reference
  std::string target_style;
  std::vector<MethodPairScore> methods;  // in EvalOptions::methods order
  // Table 1, with a reference: the reference scored as a result against the
  // content clip (as content and style) and against the style clip.
  std::optional<Scores> table1_content;
  std::optional<Scores> table1_style;
};

struct MethodTable {
  stylize::Method method = stylize::Method::kSoft;
  Aggregate content;
  Aggregate style;
  Aggregate reference;  // over the pairs that have a reference
  int pairs = 0;
  int64_t result_windows = 0;
  int64_t style_windows = 0;
};
// One table row per method, over `pairs` (methods as in each PairReport).
std::vector<MethodTable> AggregateMethods(
    absl::Span<const PairReport> pairs,
    absl::Span<const stylize::Method> methods);

struct Table1Row {
  Aggregate content;
  Aggregate style;
};
struct Table1 {
  int pairs = 0;  // pairs with a reference
  Table1Row content;
  Table1Row style;
};
Table1 AggregateTable1(absl::Span<const PairReport> pairs);

struct ProtocolReport {
  Protocol protocol = Protocol::kIntra;
  std::vector<PairReport> pairs;
  std::vector<MethodTable> methods;
  Table1 table1;
};

struct EvalOptions {
  std::vector<Protocol> protocols = {Protocol::kIntra, Protocol::kInter};
  std::vector<stylize::Method> methods = {
      stylize::Method::kSoft, stylize::Method::kHard,
      stylize::Method::kAvatarNet, stylize::Method::kAdaIN};
  std::vector<std::string> styles;  // target styles; empty: all
  bool join = false;
  int limit = 0;  // pairs per protocol, the first ones; 0: all
  MetricOptions metrics;
};

struct EvalReport {
  Definition definition = Definition::kReference;
  int trim = 0;
  int dtw_radius = kDefaultDtwRadius;
  bool join = false;
  std::string model_id;
  int clips = 0;
  int groups = 0;
  std::vector<ProtocolReport> protocols;  // in EvalOptions::protocols order
};

// Called with a one-line description of each pair as it starts.
using ProgressFn = std::function<void(std::string_view)>;

// Loads each needed clip once (resampled to the model rate, joined when
// options.join), builds each style once, stylizes every pair's content with
// every method offline (full lookahead) and scores it. Errors name the clip
// or pair: a clip that does not load or is too short for the model,
// InvalidArgument for empty methods or protocols, a negative limit or a bad
// trim.
absl::StatusOr<EvalReport> RunEvaluation(const model::Model& model,
                                         absl::Span<const ClipEntry> clips,
                                         const EvalOptions& options,
                                         const ProgressFn& progress = {});

}  // namespace gestyle::eval

#endif  // GESTYLE_EVAL_PROTOCOL_H_
