// The pairs each protocol forms over the clip groups (protocol.h), and why
// it formed none: which clips meet which, apart from how a pair is scored.
#include <algorithm>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "gestyle/enum_names.h"
#include "gestyle/eval/protocol.h"

namespace gestyle::eval {
namespace {

bool Contains(absl::Span<const std::string> list, std::string_view name) {
  return std::find(list.begin(), list.end(), name) != list.end();
}

}  // namespace

constexpr EnumName<Protocol> kProtocolNames[] = {{Protocol::kIntra, "intra"},
                                                 {Protocol::kInter, "inter"}};
constexpr EnumName<StyleLibrary> kStyleLibraryNames[] = {
    {StyleLibrary::kSingle, "single"},
    {StyleLibrary::kLeaveOneContentOut, "leave-one-content-out"}};

absl::StatusOr<Protocol> ParseProtocol(std::string_view name) {
  if (std::optional<Protocol> v = ValueOf(kProtocolNames, name)) return *v;
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown protocol '", std::string(name), "' (intra, inter)"));
}

std::string_view ProtocolName(Protocol protocol) {
  return NameOf(kProtocolNames, protocol, "inter");
}

std::vector<EvalPair> BuildPairs(absl::Span<const ClipGroup> groups,
                                 Protocol protocol,
                                 absl::Span<const std::string> gestures,
                                 absl::Span<const std::string> styles) {
  std::vector<int> contents, style_groups;
  for (int g = 0; g < static_cast<int>(groups.size()); ++g) {
    const ClipGroup& group = groups[g];
    if (!Contains(gestures, group.content)) continue;
    if (group.style == kNeutralStyle) {
      contents.push_back(g);
    } else if (styles.empty() || Contains(styles, group.style)) {
      style_groups.push_back(g);
    }
  }
  std::vector<EvalPair> pairs;
  for (int c : contents) {
    for (int s : style_groups) {
      const bool same = groups[s].content == groups[c].content;
      if (same != (protocol == Protocol::kIntra)) continue;
      EvalPair pair{c, s, -1};
      for (int r = 0; r < static_cast<int>(groups.size()); ++r) {
        if (groups[r].content == groups[c].content &&
            groups[r].style == groups[s].style) {
          pair.reference = r;
          break;
        }
      }
      pairs.push_back(pair);
    }
  }
  return pairs;
}

absl::StatusOr<StyleLibrary> ParseStyleLibrary(std::string_view name) {
  if (std::optional<StyleLibrary> v = ValueOf(kStyleLibraryNames, name)) {
    return *v;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown style library '", std::string(name),
                   "' (single, leave-one-content-out)"));
}

std::string_view StyleLibraryName(StyleLibrary library) {
  return NameOf(kStyleLibraryNames, library, "leave-one-content-out");
}

std::vector<LibraryPair> BuildLibraryPairs(
    absl::Span<const ClipGroup> groups, absl::Span<const std::string> contents,
    absl::Span<const std::string> styles) {
  std::set<std::string> targets;
  for (const ClipGroup& g : groups) {
    if (g.style == kNeutralStyle || !Contains(contents, g.content)) continue;
    if (styles.empty() || Contains(styles, g.style)) targets.insert(g.style);
  }
  std::vector<LibraryPair> pairs;
  for (int c = 0; c < static_cast<int>(groups.size()); ++c) {
    const ClipGroup& content = groups[c];
    if (content.style != kNeutralStyle || !Contains(contents, content.content))
      continue;
    for (const std::string& style : targets) {
      LibraryPair pair{c, style, {}, {}};
      for (int g = 0; g < static_cast<int>(groups.size()); ++g) {
        if (groups[g].style != style || !Contains(contents, groups[g].content))
          continue;
        (groups[g].content == content.content ? pair.references : pair.library)
            .push_back(g);
      }
      if (!pair.references.empty() && !pair.library.empty()) {
        pairs.push_back(std::move(pair));
      }
    }
  }
  return pairs;
}

// NoPairsReason (protocol.h): what the data offered.
std::string NoPairsReason(absl::Span<const ClipGroup> groups,
                          absl::Span<const std::string> contents,
                          absl::Span<const std::string> styles) {
  if (contents.empty()) {
    std::set<std::string> all;
    for (const ClipGroup& g : groups) all.insert(g.content);
    return absl::StrCat(
        "no gesture content: none of the ", groups.size(),
        " clip groups' contents (", absl::StrJoin(all, ", "), ") has a '",
        std::string(kNeutralStyle),
        "' clip and a clip in another style (locomotion contents are left "
        "out unless named with --contents)");
  }
  int neutral = 0, styled = 0;
  std::set<std::string> offered;
  for (const ClipGroup& g : groups) {
    if (!Contains(contents, g.content)) continue;
    if (g.style == kNeutralStyle) {
      ++neutral;
    } else {
      offered.insert(g.style);
      if (styles.empty() || Contains(styles, g.style)) ++styled;
    }
  }
  return absl::StrCat(
      "contents [", absl::StrJoin(contents, ", "), "] have ", neutral, " '",
      std::string(kNeutralStyle), "' clip groups and ", styled,
      " clip groups in ",
      styles.empty()
          ? std::string("any other style")
          : absl::StrCat("the styles [", absl::StrJoin(styles, ", "), "]"),
      " (styles offered: ", absl::StrJoin(offered, ", "), ")");
}

}  // namespace gestyle::eval
