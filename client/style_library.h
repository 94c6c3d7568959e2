// What a command stylizes with, from its style options: one registered
// style, or a style library to register first (clips from files and
// directories, composed with registered styles), and the strength.
//
// The options, shared by `stylize`, `styles register` and `load`:
//   --style FILE|ID   repeatable; a BVH file (a path that exists, ends in
//                     .bvh or has a directory part) or a registered style's
//                     id or name (the server resolves names)
//   --style-bvh FILE  repeatable; always a BVH file
//   --style-dir DIR   repeatable; every *.bvh in DIR, sorted by name
//   --compose ID      repeatable; a registered style whose clips join
//   --name N          label of the registered library
//   --strength S      0..1, sent with the stream (unset: server default)
// One --style ID alone is used as it is; anything else is one library
// registered in one RegisterStyle call (its id does not depend on the
// order of the clips), with any --style IDs composed into it.
#ifndef GESTYLE_CLIENT_STYLE_LIBRARY_H_
#define GESTYLE_CLIENT_STYLE_LIBRARY_H_

#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "gestyle/options/options.h"

namespace gestyle::client {

// A style as RegisterStyle sends it: the BVH text of each clip (each begins
// a new clip on the wire) and the registered styles it is composed with.
struct StyleLibrary {
  std::string name;
  std::vector<std::string> clips;
  std::vector<std::string> clip_paths;  // where each clip was read from
  std::vector<std::string> compose_style_ids;
  // `name` is the default (no --name given): it neither renames a
  // registered style nor collides with another style's name
  // (RegisterStyleRequest.Header.name_is_default).
  bool name_is_default = false;

  bool empty() const { return clips.empty() && compose_style_ids.empty(); }
  uint64_t total_bytes() const;
};

// The command's choice: `style_id` set and `library` empty for one
// registered style used as it is; otherwise the library to register.
struct StyleSelection {
  std::string style_id;
  StyleLibrary library;
};

// The option table of the options above (--name and --strength included).
std::vector<options::Option> StyleFlagSpecs();

// Whether a --style value names a file rather than a style id.
bool IsStyleFilePath(absl::string_view value);

// The *.bvh files (any case of the extension) of `dir`, sorted.
// InvalidArgument naming --style-dir and the directory when it cannot be
// listed or holds none.
absl::StatusOr<std::vector<std::string>> ListStyleDir(const std::string& dir);

// Reads the options (plus `extra_files`, e.g. positional operands) into a
// selection. InvalidArgument when no style is given (`required`), for an
// unreadable or oversized file or directory (naming it), and for more than
// kMaxLibraryClips clips. The library's default name is the clip's stem for
// one file, the directory's name for one directory, else the stems joined
// with '+'.
inline constexpr int kMaxLibraryClips = 256;  // the server's limit
absl::StatusOr<StyleSelection> StyleSelectionFromFlags(
    const options::Values& flags,
    const std::vector<std::string>& extra_files = {}, bool required = true);

// --strength: unset, or a number in [0, 1]; InvalidArgument naming the
// option otherwise.
absl::StatusOr<std::optional<float>> StrengthFromFlags(
    const options::Values& flags);

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_STYLE_LIBRARY_H_
