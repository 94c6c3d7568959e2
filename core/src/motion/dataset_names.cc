#include "gestyle/motion/dataset_names.h"

#include <algorithm>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"

namespace gestyle::motion {
namespace {

template <size_t N>
bool Contains(const std::array<std::string_view, N>& list,
              std::string_view name) {
  return std::find(list.begin(), list.end(), name) != list.end();
}

bool ValidWord(absl::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) {
    return absl::ascii_isalnum(static_cast<unsigned char>(c)) || c == '-';
  });
}

bool AllDigits(absl::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) {
    return absl::ascii_isdigit(static_cast<unsigned char>(c));
  });
}

}  // namespace

bool IsGestureContent(std::string_view content) {
  return Contains(kGestureContents, content);
}

bool IsLocomotionContent(std::string_view content) {
  return Contains(kLocomotionContents, content);
}

bool IsDatasetContent(std::string_view content) {
  return IsGestureContent(content) || IsLocomotionContent(content) ||
         Contains(kActionContents, content);
}

std::optional<ClipName> ParseClipName(std::string_view path) {
  // Debian's Abseil keeps absl::string_view distinct from std::string_view.
  absl::string_view name(path.data(), path.size());
  if (const size_t slash = name.find_last_of('/');
      slash != absl::string_view::npos) {
    name.remove_prefix(slash + 1);
  }
  constexpr absl::string_view kExtension = ".bvh";
  if (name.size() < kExtension.size() ||
      !absl::EqualsIgnoreCase(name.substr(name.size() - kExtension.size()),
                              kExtension)) {
    return std::nullopt;
  }
  name.remove_suffix(kExtension.size());
  const std::vector<absl::string_view> parts = absl::StrSplit(name, '_');
  if (parts.size() < 3) return std::nullopt;
  const size_t n = parts.size();
  const absl::string_view content = parts[n - 3];
  const absl::string_view style = parts[n - 2];
  const absl::string_view id = parts[n - 1];
  if (!ValidWord(content) || !ValidWord(style) || !AllDigits(id)) {
    return std::nullopt;
  }
  const auto prefix_end = parts.end() - 3;
  if (std::any_of(parts.begin(), prefix_end,
                  [](absl::string_view p) { return p.empty(); })) {
    return std::nullopt;
  }
  return ClipName{absl::StrJoin(parts.begin(), prefix_end, "_"),
                  std::string(content), std::string(style), std::string(id)};
}

}  // namespace gestyle::motion
