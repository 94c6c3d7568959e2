// The evaluation protocol of DESIGN.md on a directory of clips: which clips
// are contents, styles and references, how pairs are formed, and the tables
// of the paper (Tables 1-3 and the reference errors) measured over them.
//
// Clips are recognised by their file names, `[prefix_]content_style_id.bvh`
// as motion::ParseClipName reads them (e.g. dataset-1_bye_happy_001.bvh:
// content "bye", style "happy", id "001"), or listed in a CSV manifest
// (path,content,style). The gesture contents are read from the data (see
// GestureContents) or given. Content clips are the `normal` clips of the
// gesture contents; style clips are their other clips; the reference of a
// pair is the clip of the content clip's content in the style clip's style,
// when there is one.
// Style given as one clip (StyleLibrary::kSingle, the paper's protocol):
// - intra: every content clip x every style clip of the same content;
// - inter: every content clip x every style clip of another content.
// Style given as a library (kLeaveOneContentOut, DESIGN.md "Beyond the
// paper": the judge is ground truth): every content clip x every target
// style with a reference; the style is every clip of that style whose
// content is another gesture content, and each result is judged against
// the real performance of its content in the target style, and by the style
// judge (style_judge.h: is it recognised as the target style?).
#ifndef GESTYLE_EVAL_PROTOCOL_H_
#define GESTYLE_EVAL_PROTOCOL_H_

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/eval/dataset.h"
#include "gestyle/eval/metrics.h"
#include "gestyle/eval/quality.h"
#include "gestyle/eval/style_judge.h"
#include "gestyle/model/layers.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/dataset_names.h"
#include "gestyle/motion/motion.h"
#include "gestyle/stylize/style.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle::eval {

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
// The protocol's pairs over the groups of `contents`, content groups in
// order, then style groups in order. `styles` restricts the style clips to
// those styles (empty: all).
std::vector<EvalPair> BuildPairs(absl::Span<const ClipGroup> groups,
                                 Protocol protocol,
                                 absl::Span<const std::string> contents,
                                 absl::Span<const std::string> styles = {});

enum class StyleLibrary { kSingle, kLeaveOneContentOut };
// "single", "leave-one-content-out".
absl::StatusOr<StyleLibrary> ParseStyleLibrary(std::string_view name);
std::string_view StyleLibraryName(StyleLibrary library);

// One leave-one-content-out pair: indices into the groups.
struct LibraryPair {
  int content = -1;
  std::string target_style;
  // Every group in the target style whose content is another of the
  // protocol's contents; never the content's own.
  std::vector<int> library;
  // Every group of the content in the target style (the real performance:
  // each take, or one joined group).
  std::vector<int> references;
};
// Content groups (kNeutralStyle groups of `contents`) in order, then target
// styles sorted; a (content, style) pair is formed when the style has a
// reference and a non-empty library. `styles` restricts the target styles
// (empty: every style but kNeutralStyle).
std::vector<LibraryPair> BuildLibraryPairs(
    absl::Span<const ClipGroup> groups, absl::Span<const std::string> contents,
    absl::Span<const std::string> styles = {});
// Why BuildPairs or BuildLibraryPairs formed no pairs from `groups` for
// these `contents` and `styles`: what the data offered, for the error.
std::string NoPairsReason(absl::Span<const ClipGroup> groups,
                          absl::Span<const std::string> contents,
                          absl::Span<const std::string> styles);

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

// ------------------------------------------------- copying diagnostics
//
// What a soft or hard swap attends, from its swap weights (issue 12): the
// swap was seen returning the style clip's gesture, and the suspicion is
// that identity training teaches content token n to take style token n
// (positions, not style), the more so the smaller the bank.
struct SwapDiagnostics {
  int bank_tokens = 0;     // M
  int content_tokens = 0;  // N
  // Mean over content tokens n of the total weight on bank tokens whose
  // position within their own clip (column minus the clip's first column)
  // is within +-1 of n; `chance` is the same for uniform weights 1/M, the
  // level a swap blind to position would reach.
  double same_position_mass = 0;
  double same_position_chance = 0;
  // Mean over content tokens of exp(entropy) of their weights (0 log 0 =
  // 0): 1 for a one-hot swap, M for uniform weights.
  double effective_bank_size = 0;
  // The clip with the largest total weight over all content tokens, and
  // its share of that total (1 for a single clip); `chance` is the share of
  // the largest clip under uniform weights (its tokens / M).
  int top_clip = 0;
  double top_clip_share = 0;
  double top_clip_chance = 0;
};

// weights: M x N, column n the swap weights of content token n, positions
// 0..N-1 (StyleTransformer::Transfer with first_index 0). clip_tokens: the
// bank's clips in column order (stylize::Style::clip_tokens). Each column
// is normalised to sum 1 first (a swap's do, to float rounding).
// InvalidArgument when M or N is 0, there are no clips, a clip is empty,
// the clips do not sum to M, a weight is negative or not finite, or a
// column sums to 0.
absl::StatusOr<SwapDiagnostics> DiagnoseSwap(const model::ConstMatRef& weights,
                                             absl::Span<const int> clip_tokens);

// The swap weights of `content` against `style` at full lookahead
// (strength plays no part in them), diagnosed; the content is resampled to
// the model rate and tokenised as StylizeOffline does. Method kSoft or
// kHard: InvalidArgument for the baselines; CheckTransferArguments' errors,
// and those of encoding the content and of the transformer.
absl::StatusOr<SwapDiagnostics> DiagnoseCopying(const model::Model& model,
                                                const stylize::Style& style,
                                                const motion::Motion& content,
                                                stylize::Method method);

// Whether the method has swap weights to diagnose (soft and hard swaps).
bool HasSwapWeights(stylize::Method method);

struct MethodCopying {
  stylize::Method method = stylize::Method::kSoft;
  SwapDiagnostics diagnostics;
};

// Means over pairs of each figure: one table per method of `methods`, in
// that order, leaving out methods without rows.
struct CopyingTable {
  stylize::Method method = stylize::Method::kSoft;
  int pairs = 0;
  double bank_tokens = 0;
  double same_position_mass = 0;
  double same_position_chance = 0;
  double effective_bank_size = 0;
  double top_clip_share = 0;
  double top_clip_chance = 0;
};
std::vector<CopyingTable> AggregateCopying(
    absl::Span<const MethodCopying> rows,
    absl::Span<const stylize::Method> methods);

struct MethodPairScore {
  stylize::Method method = stylize::Method::kSoft;
  Scores scores;
  std::optional<Summary> reference;  // result vs the reference clip's hands
  std::optional<SwapDiagnostics> copying;  // soft and hard swaps
  MotionQuality quality;                   // the result's
  QualityAgainstContent against_content;   // the pair's content clip's
};

// Motion quality over several results (quality.h): each figure the mean over
// the results that define it; penetration_max_cm the deepest of them.
struct QualityTotals {
  std::optional<double> rotation_step_p99_deg;
  std::optional<double> rotation_step_ratio;
  std::optional<double> foot_skate_cm_per_s;
  std::optional<double> contact_share_left;
  std::optional<double> contact_share_right;
  std::optional<double> penetration_cm;
  std::optional<double> penetration_max_cm;
};

struct PairReport {
  EvalPair pair;
  std::string content;  // group names
  std::string style;
  std::string reference;  // empty without a reference
  std::string target_style;
  int style_tokens = 0;                  // the style clip's bank size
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
  QualityTotals quality;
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
  std::vector<CopyingTable> copying;  // soft and hard swaps
};

// ------------------------------------------- leave-one-content-out report

// One scored motion on a library pair: a row of the ground-truth table.
enum class RowKind {
  kContent,         // the content clip itself, unchanged
  kReconstruction,  // the auto-encoder reconstruction (strength 0)
  kMethod,          // a method at a strength
};
struct RowId {
  RowKind kind = RowKind::kMethod;
  stylize::Method method = stylize::Method::kSoft;  // kMethod only
  float strength = 0;                               // kMethod only
  bool operator==(const RowId&) const = default;
};
// "content (unchanged)", "auto-encoder reconstruction", "soft s=0.5".
std::string RowName(const RowId& row);

struct GroundTruthScore {
  RowId row;
  // One per reference take, in LibraryPair::references order: the hands'
  // DTW error against the real performance (ReferenceErrors), and the style
  // error with the real performance in the style role.
  std::vector<Summary> reference;
  std::vector<Summary> style;
  // Leak: the content error against the content clip, and the smallest
  // mean content error against any one library clip (which one, by name).
  Summary content;
  std::optional<double> nearest_library;
  std::string nearest_library_clip;
  MotionQuality quality;
  QualityAgainstContent against_content;  // the pair's content clip's
  // The style judge's verdicts (style_judge.h), by the classifiers fitted
  // without the pair's content; absent when they could not be fitted
  // (JudgedContent::error says why).
  std::optional<StyleJudgement> judgement;
};

struct LibraryPairReport {
  LibraryPair pair;
  std::string content;  // group names
  std::string target_style;
  std::vector<std::string> library;
  std::vector<std::string> references;
  std::vector<MotionQuality> reference_quality;  // per reference
  // The style judge on each reference take (the ceiling), as
  // GroundTruthScore::judgement.
  std::vector<std::optional<StyleJudgement>> reference_judgements;
  int library_tokens = 0;  // the library's bank size
  // Per soft / hard method in EvalOptions order; strength plays no part in
  // the weights, so once per method.
  std::vector<MethodCopying> copying;
  // kContent, kReconstruction, then the methods x strengths in
  // EvalOptions order (method-major).
  std::vector<GroundTruthScore> rows;
};

// Whether the result came nearer a library clip than its content, or
// absent when either error is undefined.
std::optional<bool> NearerLibrary(const GroundTruthScore& score);

struct RowTable {
  RowId row;
  int pairs = 0;
  Aggregate reference;                    // over (pair, reference take)
  Aggregate style;                        // over (pair, reference take)
  Aggregate content;                      // over pairs
  std::optional<double> nearest_library;  // mean over pairs defining it
  int leak_pairs = 0;      // pairs defining both content and library errors
  int nearer_library = 0;  // of those, pairs nearer a library clip
  QualityTotals quality;   // over pairs
};
// One table per row id that occurs, in first-occurrence order.
std::vector<RowTable> AggregateRows(absl::Span<const LibraryPairReport> pairs);

// Quality of the real performances (every reference of every pair, each
// counted once per pair), for the quality table.
struct QualityTable {
  int clips = 0;
  // Without a content to compare with: no pops ratio, no penetration.
  QualityTotals quality;
};
QualityTable AggregateReferenceQuality(
    absl::Span<const LibraryPairReport> pairs);

// ------------------------------------------------------------ style judge

// Of `judged` motions, `recognised` were recognised as their target style.
struct Recognition {
  int recognised = 0;
  int judged = 0;
  std::optional<double> Fraction() const {
    return judged > 0
               ? std::optional<double>(static_cast<double>(recognised) / judged)
               : std::nullopt;
  }
};

// One feature set's verdicts over one row.
struct RecognitionTable {
  Recognition overall;
  Recognition seen;      // target styles the model was trained on
  Recognition held_out;  // target styles among the model's holdout_styles
  std::map<std::string, Recognition> by_style;  // by target style
  // Target style -> predicted style -> motions.
  std::map<std::string, std::map<std::string, int>> confusion;
  // The style predicted most often over the row's judged motions and how
  // often (ties: the first by name); empty when none was judged.
  std::string top_prediction;
  int top_prediction_count = 0;
};

struct JudgeRowTable {
  std::string name;          // kRealTakesRow or RowName(*row)
  std::optional<RowId> row;  // absent for the real takes
  // Motions of the row; of those, `judged` had a verdict whose classes hold
  // the target style.
  int motions = 0;
  int judged = 0;
  RecognitionTable full;
  RecognitionTable dynamics;
};
inline constexpr std::string_view kRealTakesRow =
    "real performance (held-out takes)";

// Judge rows over the pairs: first the real takes (each reference take of
// the pairs counted once, however many content clips share it), then every
// row id in AggregateRows' order (one motion per pair). A motion is judged
// when it has a judgement whose classes hold its target style. Targets in
// `held_out_styles` count as held out, the others as seen.
std::vector<JudgeRowTable> AggregateJudgements(
    absl::Span<const LibraryPairReport> pairs,
    absl::Span<const std::string> held_out_styles);

// The style judge's samples of a data set: every group not in
// kNeutralStyle (each take, or each joined group), at the model rate as
// RunEvaluation loads them. Errors name the clip or group: one that does
// not load, or ComputeStyleFeatures' errors.
absl::StatusOr<std::vector<JudgeSample>> LoadJudgeSamples(
    absl::Span<const ClipGroup> groups);

// The classifiers that judged one content of the pairs.
struct JudgedContent {
  std::string content;
  int training_takes = 0;            // real takes of the other contents
  std::vector<std::string> classes;  // their styles
  double shrinkage_full = 0;
  double shrinkage_dynamics = 0;
  std::string error;  // why there are none; empty when fitted
};

struct JudgeReport {
  // Every style of the data's real takes but kNeutralStyle, sorted.
  std::vector<std::string> styles;
  // The model's holdout_styles (its metadata), as given.
  std::vector<std::string> held_out_styles;
  int takes = 0;  // real takes in those styles (clip groups)
  std::vector<JudgedContent> contents;  // the pairs' contents, sorted
  std::vector<JudgeRowTable> rows;      // AggregateJudgements
};

struct LibraryReport {
  std::vector<LibraryPairReport> pairs;
  std::vector<RowTable> rows;
  QualityTable real;
  std::vector<CopyingTable> copying;
  JudgeReport judge;
};

struct EvalOptions {
  StyleLibrary style_library = StyleLibrary::kSingle;
  // kSingle only; kLeaveOneContentOut is inter by construction and takes
  // {kInter}.
  std::vector<Protocol> protocols = {Protocol::kIntra, Protocol::kInter};
  std::vector<stylize::Method> methods = {
      stylize::Method::kSoft, stylize::Method::kHard,
      stylize::Method::kAvatarNet, stylize::Method::kAdaIN};
  // Every stylization's future limit f (0..omega): model::kMaxLookahead is
  // the offline result, 0 the streams' default (what a stream returns at
  // that lookahead, exactly).
  int lookahead_tokens = model::kMaxLookahead;
  // The estimated feet held on the floor (stylize/foot_lock.h), as the
  // service does; false scores the lower decoder's legs as they are.
  bool foot_lock = true;
  std::vector<std::string> styles;  // target styles; empty: all
  // Gesture contents; empty: GestureContents(clips).
  std::vector<std::string> contents;
  // Every method runs at each strength (0..1): kSingle takes exactly one,
  // kLeaveOneContentOut sweeps them.
  std::vector<float> strengths = {stylize::kDefaultStrength};
  bool join = false;
  int limit = 0;  // pairs per protocol, the first ones; 0: all
  MetricOptions metrics;
};

struct EvalReport {
  Definition definition = Definition::kReference;
  int trim = 0;
  int dtw_radius = kDefaultDtwRadius;
  bool join = false;
  StyleLibrary style_library = StyleLibrary::kSingle;
  std::vector<std::string> contents;  // the gesture contents evaluated
  std::vector<float> strengths;
  int lookahead_tokens = model::kMaxLookahead;
  bool foot_lock = true;
  std::string model_id;
  int clips = 0;
  int groups = 0;
  // kSingle: in EvalOptions::protocols order. kLeaveOneContentOut: empty.
  std::vector<ProtocolReport> protocols;
  std::optional<LibraryReport> library;  // kLeaveOneContentOut only
};

// Where an evaluation is: `done` of `total` pairs of `phase` ("intra",
// "inter" or "library") are scored, and `pair` names the one that starts
// (empty once the phase is done).
struct EvalProgress {
  std::string_view phase;
  int64_t done = 0;
  int64_t total = 0;
  std::string_view pair;
};
// Called as each pair starts, and once more when each phase is done.
using ProgressFn = std::function<void(const EvalProgress&)>;

// Loads each needed clip once (resampled to the model rate, joined when
// options.join), builds each style (clip or library) once, stylizes every
// pair's content with every method at every strength offline (full
// lookahead) and scores it. Under kLeaveOneContentOut the style judge
// (style_judge.h) learns from every clip group of `clips` not in
// kNeutralStyle (every content, not only the protocol's) and judges the
// references and every row; a clip group it cannot read fails the
// evaluation. Errors name the clip or pair: a clip that does
// not load or is too short for the model; InvalidArgument for empty methods
// or protocols, a negative limit, a bad trim, no strength or one outside
// [0, 1], more than one strength or no protocol under kSingle, protocols
// other than {kInter} under kLeaveOneContentOut, and a protocol with no
// pairs (saying which contents and styles the data offered).
absl::StatusOr<EvalReport> RunEvaluation(const model::Model& model,
                                         absl::Span<const ClipEntry> clips,
                                         const EvalOptions& options,
                                         const ProgressFn& progress = {});

}  // namespace gestyle::eval

#endif  // GESTYLE_EVAL_PROTOCOL_H_
