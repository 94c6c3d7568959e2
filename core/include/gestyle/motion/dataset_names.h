// The file names of Bandai Namco Research Motion Dataset 1 (DESIGN.md "Data
// and skeleton"), dataset-1_<content>_<style>_<id>.bvh (e.g.
// dataset-1_walk-back_not-confident_002.bvh), and its contents (its
// cfg/content_label.txt) by kind. The one place that knows them: the
// evaluation and the trainer both read clips through it.
//
// Other data sets laid out the same way use another prefix, or none
// (x_wave-both-hands_happy_001.bvh); ParseClipName reads those too and
// reports the prefix, so a caller that wants dataset-1's files only checks
// it against kDatasetPrefix.
#ifndef GESTYLE_MOTION_DATASET_NAMES_H_
#define GESTYLE_MOTION_DATASET_NAMES_H_

#include <array>
#include <optional>
#include <string>
#include <string_view>

namespace gestyle::motion {

inline constexpr std::string_view kDatasetPrefix = "dataset-1";

// The style every content has, the one the others are variations of.
inline constexpr std::string_view kNeutralStyle = "normal";

// Performed standing in place, by the arms and upper body: the contents the
// paper transfers. `call` (calling out to someone: arms raised, head and
// body turned, standing where it is) is one, though the data has it in the
// neutral style only, as `respond`; bow, bye, byebye and guide have all 15
// styles.
inline constexpr std::array<std::string_view, 6> kGestureContents = {
    "bow", "bye", "byebye", "call", "guide", "respond"};
// They carry the styles too, in the upper body as well as the legs.
inline constexpr std::array<std::string_view, 6> kLocomotionContents = {
    "walk", "walk-back", "walk-left", "walk-right", "run", "dash"};
// Fighting and dancing: whole-body actions, neutral style only.
inline constexpr std::array<std::string_view, 5> kActionContents = {
    "punch", "kick", "slash", "dance-long", "dance-short"};

bool IsGestureContent(std::string_view content);
bool IsLocomotionContent(std::string_view content);
// One of the dataset's contents above (of any kind).
bool IsDatasetContent(std::string_view content);

struct ClipName {
  // Everything before the content, without the '_' that ends it:
  // kDatasetPrefix for the dataset's own files; empty when the name starts
  // with the content. May itself hold '_'.
  std::string prefix;
  std::string content;  // "walk-back"
  std::string style;    // "not-confident"
  std::string id;       // "002"
};

// The name of the file `path` points to (the part after its last '/'), or
// nullopt unless it is [prefix_]content_style_id.bvh with: the extension in
// any case; content and style non-empty, of ASCII letters, digits and '-';
// id non-empty decimal digits; a prefix, when there is one, without empty
// '_'-separated parts.
std::optional<ClipName> ParseClipName(std::string_view path);

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_DATASET_NAMES_H_
