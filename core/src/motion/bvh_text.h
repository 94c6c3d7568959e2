// What the BVH reader (bvh.cc) and writer (bvh_writer.cc) must agree on: the
// range of Frame Time the reader accepts and the writer checks a motion
// against, what counts as a blank between tokens, and how a token is shown in
// an error message. Internal to core/src/motion.
#ifndef GESTYLE_MOTION_BVH_TEXT_H_
#define GESTYLE_MOTION_BVH_TEXT_H_

#include <cstddef>
#include <string>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace gestyle::motion::bvh_text {

inline constexpr double kMinFrameTime = 1e-6;
inline constexpr double kMaxFrameTime = 1e6;

// Whitespace within a line ('\n' separates lines and is handled apart).
inline bool IsBlank(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

// A token for an error message: escaped and cut short.
inline std::string Quote(absl::string_view s) {
  constexpr size_t kMaxShown = 40;
  std::string out =
      absl::StrCat("'", absl::CHexEscape(s.substr(0, kMaxShown)), "'");
  if (s.size() > kMaxShown) out += "...";
  return out;
}

}  // namespace gestyle::motion::bvh_text

#endif  // GESTYLE_MOTION_BVH_TEXT_H_
