#include "style_library.h"

#include <algorithm>
#include <filesystem>
#include <system_error>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "gestyle/motion/bvh.h"
#include "rpc.h"
#include "wire.h"

namespace gestyle::client {
namespace {

namespace fs = std::filesystem;

// Stems name the library; past a few, a count reads better than a list.
std::string JoinStems(const std::vector<std::string>& paths) {
  constexpr size_t kShown = 3;
  std::vector<std::string> stems;
  for (size_t i = 0; i < paths.size() && i < kShown; ++i) {
    stems.push_back(fs::path(paths[i]).stem().string());
  }
  std::string name = absl::StrJoin(stems, "+");
  if (paths.size() > kShown) {
    absl::StrAppend(&name, "+", paths.size() - kShown, " more");
  }
  return name;
}

}  // namespace

uint64_t StyleLibrary::total_bytes() const {
  uint64_t total = 0;
  for (const std::string& clip : clips) total += clip.size();
  return total;
}

std::vector<options::Option> StyleFlagSpecs() {
  return {
      {.name = "style",
       .value_name = "FILE|ID",
       .help = "a style clip (BVH) or a registered style id; repeat to build "
               "a style library",
       .repeatable = true},
      {.name = "style-bvh",
       .value_name = "FILE",
       .help = "a style clip (BVH)",
       .repeatable = true},
      {.name = "style-dir",
       .value_name = "DIR",
       .help = "add every .bvh in DIR to the style library (sorted by name)",
       .repeatable = true},
      {.name = "compose",
       .value_name = "ID",
       .help = "a registered style whose clips join the library",
       .repeatable = true},
      {.name = "name",
       .value_name = "N",
       .help = "label of a registered library",
       .default_value = "its files"},
      {.name = "strength",
       .value_name = "S",
       .help = "style strength 0..1: 0 keeps the content's motion, 1 the full "
               "swap",
       .default_value = "the server's, ModelInfo.default_strength"},
  };
}

bool IsStyleFilePath(absl::string_view value) {
  if (absl::EndsWithIgnoreCase(value, ".bvh") ||
      value.find('/') != absl::string_view::npos) {
    return true;
  }
  std::error_code ec;
  return fs::is_regular_file(fs::path(std::string(value)), ec);
}

absl::StatusOr<std::vector<std::string>> ListStyleDir(const std::string& dir) {
  absl::StatusOr<std::vector<std::string>> found = motion::ListBvhFilesIn(dir);
  if (!found.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("option --style-dir: ", found.status().message()));
  }
  return found;
}

absl::StatusOr<StyleSelection> StyleSelectionFromFlags(
    const options::Values& flags, const std::vector<std::string>& extra_files,
    bool required) {
  std::vector<std::string> files = extra_files;
  std::vector<std::string> ids;
  for (const std::string& v : flags.GetAll("style")) {
    (IsStyleFilePath(v) ? files : ids).push_back(v);
  }
  for (const std::string& v : flags.GetAll("style-bvh")) files.push_back(v);
  const std::vector<std::string> dirs = flags.GetAll("style-dir");
  for (const std::string& dir : dirs) {
    absl::StatusOr<std::vector<std::string>> listed = ListStyleDir(dir);
    if (!listed.ok()) return listed.status();
    files.insert(files.end(), listed->begin(), listed->end());
  }
  StyleSelection out;
  std::vector<std::string> compose = flags.GetAll("compose");
  if (files.empty() && compose.empty() && ids.size() == 1) {
    if (flags.Has("name")) {
      return absl::InvalidArgumentError(
          "option --name: names a library to register, but --style " + ids[0] +
          " is a registered style");
    }
    out.style_id = ids[0];
    return out;
  }
  compose.insert(compose.begin(), ids.begin(), ids.end());
  if (files.empty() && compose.empty()) {
    if (!required) return out;
    return absl::InvalidArgumentError(
        "give a style: --style FILE|ID, --style-bvh FILE, --style-dir DIR or "
        "--compose ID");
  }
  if (files.size() > static_cast<size_t>(kMaxLibraryClips)) {
    return absl::InvalidArgumentError(
        absl::StrCat(files.size(), " style clips, more than the limit of ",
                     kMaxLibraryClips, " in one library"));
  }
  StyleLibrary& library = out.library;
  library.compose_style_ids = std::move(compose);
  for (const std::string& path : files) {
    absl::StatusOr<std::string> text = ReadFileText(path, kMaxStyleFileBytes);
    if (!text.ok()) return text.status();
    if (text->empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": the file is empty"));
    }
    library.clips.push_back(*std::move(text));
    library.clip_paths.push_back(path);
  }
  library.name_is_default = !flags.Has("name");
  if (const std::optional<std::string> name = flags.Get("name")) {
    library.name = *name;
  } else if (dirs.size() == 1 && extra_files.empty() &&
             flags.GetAll("style").empty() &&
             flags.GetAll("style-bvh").empty() &&
             library.compose_style_ids.empty()) {
    // "styles/happy/" names the library "happy".
    fs::path dir = fs::path(dirs[0]).lexically_normal();
    if (dir.filename().empty()) dir = dir.parent_path();
    library.name = dir.filename().string();
  } else if (!files.empty()) {
    library.name = JoinStems(files);
  } else {
    library.name = "composed";
  }
  return out;
}

absl::StatusOr<std::optional<float>> StrengthFromFlags(
    const options::Values& flags) {
  if (!flags.Has("strength")) return std::optional<float>();
  absl::StatusOr<double> s = flags.GetDouble("strength", 0, 0, 1);
  if (!s.ok()) return s.status();
  return std::optional<float>(static_cast<float>(*s));
}

}  // namespace gestyle::client
