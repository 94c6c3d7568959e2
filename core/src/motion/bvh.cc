#include "gestyle/motion/bvh.h"

#include <sys/stat.h>

#include <algorithm>
#include <array>
#include <cassert>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/string_view.h"
#include "gestyle/motion/rotation.h"

namespace gestyle::motion {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDegToRad = kPi / 180.0;
constexpr double kRadToDeg = 180.0 / kPi;
constexpr double kMinFrameTime = 1e-6;
constexpr double kMaxFrameTime = 1e6;
// Slack (radians) for the principal range's bounds: a value this close to a
// bound counts as on it, so rounding never decides between equal triples.
constexpr double kRangeTolerance = 1e-9;

// Whitespace within a line ('\n' separates lines and is handled apart).
bool IsBlank(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

// A token for an error message: escaped and cut short.
std::string Quote(absl::string_view s) {
  constexpr size_t kMaxShown = 40;
  std::string out =
      absl::StrCat("'", absl::CHexEscape(s.substr(0, kMaxShown)), "'");
  if (s.size() > kMaxShown) out += "...";
  return out;
}

enum class NumberStatus { kOk, kNotANumber, kNotFinite, kOutOfRange };

// What is wrong with `token`, for NumberStatus other than kOk.
std::string NumberProblem(NumberStatus status, absl::string_view token) {
  switch (status) {
    case NumberStatus::kNotFinite:
      return absl::StrCat(Quote(token), " is not a finite number");
    case NumberStatus::kOutOfRange:
      return absl::StrCat(Quote(token), " is out of the range of a double");
    case NumberStatus::kOk:
    case NumberStatus::kNotANumber:
      break;
  }
  return absl::StrCat("expected a number, found ", Quote(token));
}

// Parses all of [begin, end) as a decimal double; a leading '+' is allowed.
NumberStatus ParseDouble(const char* begin, const char* end, double* out) {
  if (begin != end && *begin == '+') {
    ++begin;
    if (begin != end && *begin == '-') return NumberStatus::kNotANumber;
  }
  const std::from_chars_result r = std::from_chars(begin, end, *out);
  if (r.ec == std::errc::result_out_of_range) return NumberStatus::kOutOfRange;
  if (r.ec != std::errc() || r.ptr != end) return NumberStatus::kNotANumber;
  if (!std::isfinite(*out)) return NumberStatus::kNotFinite;
  return NumberStatus::kOk;
}

struct Token {
  absl::string_view text;  // empty at end of input
  std::int64_t line = 0;
};

// Whitespace-separated tokens; '{' and '}' are tokens on their own.
class Lexer {
 public:
  explicit Lexer(absl::string_view text) : text_(text) {
    if (absl::StartsWith(text_, "\xEF\xBB\xBF")) pos_ = 3;
  }

  Token Next() {
    SkipWhitespace();
    // End of input is reported on the last line that held anything.
    if (pos_ == text_.size()) return {absl::string_view(), last_line_};
    last_line_ = line_;
    const size_t start = pos_;
    if (text_[pos_] == '{' || text_[pos_] == '}') {
      ++pos_;
    } else {
      while (pos_ < text_.size() && !IsBlank(text_[pos_]) &&
             text_[pos_] != '\n' && text_[pos_] != '{' && text_[pos_] != '}') {
        ++pos_;
      }
    }
    return {text_.substr(start, pos_ - start), line_};
  }

  // Moves past the end of the current line; fails (returns the offending
  // token) when anything but whitespace is left on it.
  std::optional<Token> FinishLine() {
    while (pos_ < text_.size() && IsBlank(text_[pos_])) ++pos_;
    if (pos_ == text_.size()) return std::nullopt;
    if (text_[pos_] != '\n') return Next();
    ++pos_;
    ++line_;
    return std::nullopt;
  }

  std::int64_t line() const { return line_; }
  std::int64_t last_line() const { return last_line_; }
  size_t pos() const { return pos_; }
  absl::string_view text() const { return text_; }

 private:
  void SkipWhitespace() {
    while (pos_ < text_.size()) {
      const char c = text_[pos_];
      if (c == '\n') {
        ++line_;
      } else if (!IsBlank(c)) {
        return;
      }
      ++pos_;
    }
  }

  absl::string_view text_;
  size_t pos_ = 0;
  std::int64_t line_ = 1;
  std::int64_t last_line_ = 1;
};

// "Xrotation" -> {X, rotation}; nullopt for anything else.
struct ChannelName {
  Axis axis;
  bool position;
};
std::optional<ChannelName> ParseChannelName(absl::string_view s) {
  if (s.size() != 9) return std::nullopt;
  Axis axis;
  switch (absl::ascii_tolower(static_cast<unsigned char>(s[0]))) {
    case 'x':
      axis = Axis::kX;
      break;
    case 'y':
      axis = Axis::kY;
      break;
    case 'z':
      axis = Axis::kZ;
      break;
    default:
      return std::nullopt;
  }
  const absl::string_view kind = s.substr(1);
  if (absl::EqualsIgnoreCase(kind, "position")) return ChannelName{axis, true};
  if (absl::EqualsIgnoreCase(kind, "rotation")) return ChannelName{axis, false};
  return std::nullopt;
}

char AxisLetter(Axis a) { return "XYZ"[static_cast<int>(a)]; }

// Where a joint's values sit in a frame line.
struct ChannelLayout {
  int rotation_base;
  int position_base;  // -1 without position channels
  std::array<Axis, 3> rotation_order;
  std::array<Axis, 3> position_order;
};

class Parser {
 public:
  Parser(absl::string_view text, absl::string_view source,
         const BvhLimits& limits)
      : lexer_(text), source_(source), limits_(limits) {}

  absl::StatusOr<Motion> Parse() {
    std::vector<Joint> joints;
    if (absl::Status s = ParseHierarchy(&joints); !s.ok()) return s;
    Motion motion;
    motion.skeleton = Skeleton(std::move(joints));
    if (absl::Status s = motion.skeleton.Validate(); !s.ok()) {
      return Error(lexer_.line(), s.message());
    }
    if (absl::Status s = ParseMotion(&motion); !s.ok()) return s;
    return motion;
  }

 private:
  // A joint (or End Site) whose '}' has not been read yet.
  struct Open {
    int joint;
    bool end_site;
    std::int64_t line;
    bool has_offset = false;
    bool has_channels = false;
    bool has_children = false;
  };

  absl::Status Error(std::int64_t line, absl::string_view problem) const {
    return absl::InvalidArgumentError(
        absl::StrCat(source_, ":", line, ": ", problem));
  }

  std::string Describe(const std::vector<Joint>& joints,
                       const Open& open) const {
    return absl::StrCat(open.end_site ? "End Site of joint " : "joint ",
                        Quote(joints[open.joint].name), " (opened at line ",
                        open.line, ")");
  }

  absl::Status ParseHierarchy(std::vector<Joint>* joints) {
    const Token head = lexer_.Next();
    if (head.text.empty()) {
      return Error(head.line, "empty input, expected HIERARCHY");
    }
    if (!absl::EqualsIgnoreCase(head.text, "HIERARCHY")) {
      return Error(head.line, absl::StrCat("expected HIERARCHY, found ",
                                           Quote(head.text)));
    }
    const Token root = lexer_.Next();
    if (root.text.empty()) {
      return Error(root.line, "file ends before the ROOT joint");
    }
    if (!absl::EqualsIgnoreCase(root.text, "ROOT")) {
      return Error(root.line,
                   absl::StrCat("expected ROOT, found ", Quote(root.text)));
    }
    absl::flat_hash_map<std::string, std::int64_t> line_of_name;
    std::vector<Open> open;
    if (absl::Status s = OpenJoint(root, -1, joints, &line_of_name, &open);
        !s.ok()) {
      return s;
    }
    while (!open.empty()) {
      const Token t = lexer_.Next();
      Open& top = open.back();
      if (t.text.empty()) {
        return Error(t.line,
                     absl::StrCat("file ends inside ", Describe(*joints, top),
                                  ": missing '}'"));
      }
      if (absl::EqualsIgnoreCase(t.text, "OFFSET")) {
        if (top.has_offset) {
          return Error(t.line, absl::StrCat("second OFFSET in ",
                                            Describe(*joints, top)));
        }
        if (top.has_children) {
          return Error(t.line, absl::StrCat("OFFSET after the children of ",
                                            Describe(*joints, top)));
        }
        absl::StatusOr<Eigen::Vector3d> v = ParseVector3("OFFSET");
        if (!v.ok()) return v.status();
        Joint& j = (*joints)[top.joint];
        if (top.end_site) {
          j.end_site = *v;
        } else {
          j.offset = *v;
        }
        top.has_offset = true;
      } else if (top.end_site) {
        if (t.text == "}") {
          if (!top.has_offset) {
            return Error(
                t.line, absl::StrCat(Describe(*joints, top), " has no OFFSET"));
          }
          open.pop_back();
        } else {
          return Error(t.line, absl::StrCat("unexpected ", Quote(t.text),
                                            " in ", Describe(*joints, top),
                                            ": an End Site holds only OFFSET"));
        }
      } else if (absl::EqualsIgnoreCase(t.text, "CHANNELS")) {
        if (top.has_channels) {
          return Error(t.line, absl::StrCat("second CHANNELS in ",
                                            Describe(*joints, top)));
        }
        if (top.has_children) {
          return Error(t.line, absl::StrCat("CHANNELS after the children of ",
                                            Describe(*joints, top)));
        }
        if (absl::Status s = ParseChannels(&(*joints)[top.joint].channels);
            !s.ok()) {
          return s;
        }
        top.has_channels = true;
      } else if (absl::EqualsIgnoreCase(t.text, "JOINT") ||
                 absl::EqualsIgnoreCase(t.text, "End")) {
        const bool end_site = absl::EqualsIgnoreCase(t.text, "End");
        if (!top.has_offset || !top.has_channels) {
          return Error(
              t.line, absl::StrCat(Describe(*joints, top),
                                   " needs OFFSET and CHANNELS before ",
                                   end_site ? "its End Site" : "child joints"));
        }
        top.has_children = true;
        const int parent = top.joint;
        if (end_site) {
          if (absl::Status s = OpenEndSite(t, parent, joints, &open); !s.ok()) {
            return s;
          }
        } else if (absl::Status s =
                       OpenJoint(t, parent, joints, &line_of_name, &open);
                   !s.ok()) {
          return s;
        }
      } else if (t.text == "}") {
        if (!top.has_offset) {
          return Error(t.line,
                       absl::StrCat(Describe(*joints, top), " has no OFFSET"));
        }
        if (!top.has_channels) {
          return Error(
              t.line, absl::StrCat(Describe(*joints, top), " has no CHANNELS"));
        }
        open.pop_back();
      } else if (absl::EqualsIgnoreCase(t.text, "MOTION")) {
        return Error(t.line,
                     absl::StrCat("MOTION inside ", Describe(*joints, top),
                                  ": missing '}'"));
      } else if (absl::EqualsIgnoreCase(t.text, "ROOT")) {
        return Error(t.line,
                     absl::StrCat("ROOT inside ", Describe(*joints, top)));
      } else {
        return Error(t.line, absl::StrCat("unknown keyword ", Quote(t.text),
                                          " in ", Describe(*joints, top)));
      }
    }
    return absl::OkStatus();
  }

  // Reads "<name> {" after ROOT or JOINT (`keyword`) and opens the joint.
  absl::Status OpenJoint(
      const Token& keyword, int parent, std::vector<Joint>* joints,
      absl::flat_hash_map<std::string, std::int64_t>* line_of_name,
      std::vector<Open>* open) {
    const Token name = lexer_.Next();
    if (name.text.empty() || name.text == "{" || name.text == "}") {
      return Error(name.line,
                   absl::StrCat("expected a joint name after ", keyword.text));
    }
    if (static_cast<int>(joints->size()) >= limits_.max_joints) {
      return Error(keyword.line,
                   absl::StrFormat("more than %d joints", limits_.max_joints));
    }
    const auto [it, inserted] =
        line_of_name->emplace(std::string(name.text), keyword.line);
    if (!inserted) {
      return Error(name.line,
                   absl::StrCat("duplicate joint name ", Quote(name.text),
                                " (first defined at line ", it->second, ")"));
    }
    if (absl::Status s =
            ExpectOpenBrace(absl::StrCat("joint ", Quote(name.text)));
        !s.ok()) {
      return s;
    }
    Joint j;
    j.name = std::string(name.text);
    j.parent = parent;
    joints->push_back(std::move(j));
    open->push_back(
        Open{static_cast<int>(joints->size()) - 1, false, keyword.line});
    return absl::OkStatus();
  }

  absl::Status OpenEndSite(const Token& keyword, int owner,
                           std::vector<Joint>* joints,
                           std::vector<Open>* open) {
    const Token site = lexer_.Next();
    if (!absl::EqualsIgnoreCase(site.text, "Site")) {
      return Error(
          site.line,
          absl::StrCat("expected 'Site' after 'End', found ",
                       site.text.empty() ? "end of file" : Quote(site.text)));
    }
    if ((*joints)[owner].end_site.has_value()) {
      return Error(keyword.line, absl::StrCat("second End Site in joint ",
                                              Quote((*joints)[owner].name)));
    }
    if (absl::Status s = ExpectOpenBrace("End Site"); !s.ok()) return s;
    open->push_back(Open{owner, true, keyword.line});
    return absl::OkStatus();
  }

  absl::Status ExpectOpenBrace(absl::string_view after) {
    const Token t = lexer_.Next();
    if (t.text != "{") {
      return Error(
          t.line, absl::StrCat("expected '{' after ", after, ", found ",
                               t.text.empty() ? "end of file" : Quote(t.text)));
    }
    return absl::OkStatus();
  }

  absl::StatusOr<double> ParseNumber(absl::string_view what) {
    const Token t = lexer_.Next();
    if (t.text.empty()) {
      return Error(t.line, absl::StrCat("file ends inside ", what));
    }
    double v = 0;
    const NumberStatus status =
        ParseDouble(t.text.data(), t.text.data() + t.text.size(), &v);
    if (status != NumberStatus::kOk) {
      return Error(t.line,
                   absl::StrCat(what, ": ", NumberProblem(status, t.text)));
    }
    return v;
  }

  absl::StatusOr<Eigen::Vector3d> ParseVector3(absl::string_view what) {
    Eigen::Vector3d v;
    for (int k = 0; k < 3; ++k) {
      absl::StatusOr<double> x = ParseNumber(what);
      if (!x.ok()) return x.status();
      v[k] = *x;
    }
    return v;
  }

  absl::Status ParseChannels(JointChannels* out) {
    const Token count = lexer_.Next();
    if (count.text != "3" && count.text != "6") {
      return Error(
          count.line,
          absl::StrCat("CHANNELS count must be 3 or 6, found ",
                       count.text.empty() ? "end of file" : Quote(count.text)));
    }
    const int n = count.text == "3" ? 3 : 6;
    std::array<ChannelName, 6> names;
    for (int k = 0; k < n; ++k) {
      const Token t = lexer_.Next();
      if (t.text.empty()) return Error(t.line, "file ends inside CHANNELS");
      const std::optional<ChannelName> c = ParseChannelName(t.text);
      if (!c) {
        return Error(t.line, absl::StrCat("unknown channel ", Quote(t.text),
                                          " (expected Xposition ... "
                                          "Zrotation)"));
      }
      for (int i = 0; i < k; ++i) {
        if (names[i].axis == c->axis && names[i].position == c->position) {
          return Error(t.line,
                       absl::StrCat("channel ", Quote(t.text), " repeated"));
        }
      }
      names[k] = *c;
    }
    JointChannels ch;
    if (n == 3) {
      for (int k = 0; k < 3; ++k) {
        if (names[k].position) {
          return Error(count.line,
                       "a 3-channel joint must carry the three rotation "
                       "channels");
        }
        ch.rotation_order[k] = names[k].axis;
      }
      ch.has_position = false;
    } else {
      const bool first = names[0].position;
      for (int k = 0; k < 6; ++k) {
        if (names[k].position != (first == (k < 3))) {
          return Error(count.line,
                       "position and rotation channels must each be "
                       "consecutive (e.g. Xposition Yposition Zposition "
                       "Zrotation Xrotation Yrotation)");
        }
      }
      const int pos = first ? 0 : 3;
      const int rot = first ? 3 : 0;
      for (int k = 0; k < 3; ++k) {
        ch.position_order[k] = names[pos + k].axis;
        ch.rotation_order[k] = names[rot + k].axis;
      }
      ch.has_position = true;
      ch.position_first = first;
    }
    *out = ch;
    return absl::OkStatus();
  }

  // Reads "<word> <word>... :" (':' attached to the last word or not) and
  // returns the token after the ':' (which may share the token: "Frames:12").
  absl::StatusOr<Token> ParseLabel(
      std::initializer_list<absl::string_view> words, absl::string_view label) {
    int k = 0;
    for (absl::string_view w : words) {
      const bool last = ++k == static_cast<int>(words.size());
      const Token t = lexer_.Next();
      const auto fail = [&] {
        return Error(t.line, absl::StrCat("expected '", label, "', found ",
                                          t.text.empty() ? "end of file"
                                                         : Quote(t.text)));
      };
      if (!last) {
        if (!absl::EqualsIgnoreCase(t.text, w)) return fail();
        continue;
      }
      if (!absl::StartsWithIgnoreCase(t.text, w)) return fail();
      absl::string_view rest = t.text.substr(w.size());
      if (rest.empty()) {
        const Token colon = lexer_.Next();
        if (!absl::StartsWith(colon.text, ":")) return fail();
        rest = colon.text;
      }
      if (rest[0] != ':') return fail();
      rest.remove_prefix(1);
      if (!rest.empty()) return Token{rest, t.line};
      const Token value = lexer_.Next();
      if (value.text.empty()) {
        return Error(value.line, absl::StrCat("file ends after '", label, "'"));
      }
      return value;
    }
    return Error(lexer_.line(), "empty label");
  }

  absl::Status ParseMotion(Motion* motion) {
    const Token t = lexer_.Next();
    if (t.text.empty()) return Error(t.line, "missing MOTION section");
    if (t.text == "}") {
      return Error(t.line, "unbalanced '}' after the hierarchy");
    }
    if (absl::EqualsIgnoreCase(t.text, "ROOT")) {
      return Error(t.line,
                   "second ROOT: only one skeleton per file is supported");
    }
    if (!absl::EqualsIgnoreCase(t.text, "MOTION")) {
      return Error(t.line, absl::StrCat("expected MOTION after the hierarchy, "
                                        "found ",
                                        Quote(t.text)));
    }

    absl::StatusOr<Token> frames_token = ParseLabel({"Frames"}, "Frames:");
    if (!frames_token.ok()) return frames_token.status();
    const absl::string_view ft = frames_token->text;
    long long frames = -1;
    const std::from_chars_result fr =
        std::from_chars(ft.data(), ft.data() + ft.size(), frames);
    if (fr.ec == std::errc::result_out_of_range ||
        (fr.ec == std::errc() && fr.ptr == ft.data() + ft.size() &&
         frames > limits_.max_frames)) {
      return Error(frames_token->line,
                   absl::StrCat("frame count ", Quote(ft),
                                " exceeds the limit of ", limits_.max_frames));
    }
    if (fr.ec != std::errc() || fr.ptr != ft.data() + ft.size() || frames < 0) {
      return Error(frames_token->line,
                   absl::StrCat("frame count must be a non-negative integer, "
                                "found ",
                                Quote(ft)));
    }

    absl::StatusOr<Token> time_token =
        ParseLabel({"Frame", "Time"}, "Frame Time:");
    if (!time_token.ok()) return time_token.status();
    double frame_time = 0;
    const absl::string_view tt = time_token->text;
    if (const NumberStatus status =
            ParseDouble(tt.data(), tt.data() + tt.size(), &frame_time);
        status != NumberStatus::kOk) {
      return Error(time_token->line,
                   absl::StrCat("Frame Time: ", NumberProblem(status, tt)));
    }
    if (frame_time <= 0) {
      return Error(
          time_token->line,
          absl::StrCat("Frame Time must be positive, found ", Quote(tt)));
    }
    if (frame_time < kMinFrameTime || frame_time > kMaxFrameTime) {
      return Error(time_token->line,
                   absl::StrFormat("Frame Time %s s is outside [%g, %g]",
                                   Quote(tt), kMinFrameTime, kMaxFrameTime));
    }
    if (std::optional<Token> extra = lexer_.FinishLine()) {
      return Error(extra->line, absl::StrCat("unexpected ", Quote(extra->text),
                                             " after Frame Time"));
    }
    // Exporters print the frame time rounded (0.0333333 for 30 fps); take
    // the integer rate it stands for, or resampling drifts over long clips.
    motion->fps = SnapFps(1.0 / frame_time);

    // The claimed count must be backed by the text before it sizes storage:
    // each frame needs its own line and, per channel, a digit and a
    // separator.
    const absl::string_view rest = lexer_.text().substr(lexer_.pos());
    const long long lines = std::count(rest.begin(), rest.end(), '\n') +
                            (!rest.empty() && rest.back() != '\n' ? 1 : 0);
    if (frames > lines) {
      return Error(frames_token->line,
                   absl::StrFormat("Frames: %d but only %d lines follow",
                                   frames, lines));
    }
    const Skeleton& skeleton = motion->skeleton;
    const int channels = skeleton.num_channels();
    const long long min_bytes = frames * 2LL * channels - 1;
    if (frames > 0 && min_bytes > static_cast<long long>(rest.size())) {
      return Error(frames_token->line,
                   absl::StrFormat("Frames: %d at %d channels needs at least "
                                   "%d bytes but only %d follow",
                                   frames, channels, min_bytes, rest.size()));
    }

    std::vector<ChannelLayout> layout;
    layout.reserve(skeleton.num_joints());
    for (int j = 0; j < skeleton.num_joints(); ++j) {
      const JointChannels& ch = skeleton.joint(j).channels;
      const int base = skeleton.channel_offset(j);
      ChannelLayout l;
      l.rotation_order = ch.rotation_order;
      l.position_order = ch.position_order;
      if (ch.has_position) {
        l.position_base = ch.position_first ? base : base + 3;
        l.rotation_base = ch.position_first ? base + 3 : base;
      } else {
        l.position_base = -1;
        l.rotation_base = base;
      }
      layout.push_back(l);
    }

    motion->Resize(static_cast<int>(frames));
    std::vector<double> values(channels);
    const char* p = rest.data();
    const char* const end = rest.data() + rest.size();
    std::int64_t line = lexer_.line();
    std::int64_t last_line = lexer_.last_line();
    for (int f = 0; f < frames; ++f) {
      // Blank lines between frames are skipped.
      for (;;) {
        while (p != end && IsBlank(*p)) ++p;
        if (p == end) {
          return Error(
              last_line,
              absl::StrFormat("file ends after %d of %d frames", f, frames));
        }
        if (*p != '\n') break;
        ++p;
        ++line;
      }
      int count = 0;
      for (;;) {
        while (p != end && IsBlank(*p)) ++p;
        if (p == end || *p == '\n') break;
        const char* token = p;
        while (p != end && !IsBlank(*p) && *p != '\n') ++p;
        if (count < channels) {
          const NumberStatus status = ParseDouble(token, p, &values[count]);
          if (status != NumberStatus::kOk) {
            return Error(
                line,
                absl::StrFormat("frame %d, channel %d: %s", f, count,
                                NumberProblem(status, absl::string_view(
                                                          token, p - token))));
          }
        }
        ++count;
      }
      last_line = line;
      if (count != channels) {
        return Error(line,
                     absl::StrFormat("frame %d has %d values, expected %d", f,
                                     count, channels));
      }
      for (int j = 0; j < skeleton.num_joints(); ++j) {
        const ChannelLayout& l = layout[j];
        if (l.position_base >= 0) {
          Eigen::Vector3d& t = motion->translation(f, j);
          for (int k = 0; k < 3; ++k) {
            t[static_cast<int>(l.position_order[k])] =
                values[l.position_base + k];
          }
        }
        const Eigen::Vector3d angles(values[l.rotation_base],
                                     values[l.rotation_base + 1],
                                     values[l.rotation_base + 2]);
        motion->rotation(f, j) =
            EulerToQuaternion(angles * kDegToRad, l.rotation_order);
      }
      if (p != end) {
        ++p;
        ++line;
      }
    }
    for (; p != end; ++p) {
      if (*p == '\n') {
        ++line;
      } else if (!IsBlank(*p)) {
        return Error(
            line, absl::StrFormat("unexpected data after the last of %d frames",
                                  frames));
      }
    }
    return absl::OkStatus();
  }

  Lexer lexer_;
  absl::string_view source_;
  const BvhLimits& limits_;
};

// --- Writing ---------------------------------------------------------------

// At least 9 significant digits and, for large magnitudes, 6 decimals, so a
// written value reads back within 1e-6 absolute and 1e-9 relative.
void AppendNumber(double v, std::string* out) {
  int precision = 9;
  const double a = std::abs(v);
  if (std::isfinite(a) && a >= 1e3) {
    precision =
        std::min(17, static_cast<int>(std::floor(std::log10(a))) + 1 + 6);
  }
  char buf[64];
  const std::to_chars_result r = std::to_chars(
      buf, buf + sizeof(buf), v, std::chars_format::general, precision);
  out->append(buf, r.ptr);
}

void AppendIndent(int depth, std::string* out) { out->append(depth, '\t'); }

void AppendVector(const Eigen::Vector3d& v, std::string* out) {
  for (int k = 0; k < 3; ++k) {
    if (k > 0) out->push_back(' ');
    AppendNumber(v[k], out);
  }
}

void AppendChannels(const JointChannels& ch, std::string* out) {
  out->append(ch.has_position ? "CHANNELS 6" : "CHANNELS 3");
  const auto axes = [&](const std::array<Axis, 3>& order, const char* kind) {
    for (Axis a : order) {
      out->push_back(' ');
      out->push_back(AxisLetter(a));
      out->append(kind);
    }
  };
  if (ch.has_position && ch.position_first) axes(ch.position_order, "position");
  axes(ch.rotation_order, "rotation");
  if (ch.has_position && !ch.position_first)
    axes(ch.position_order, "position");
}

// Wraps to [-pi, pi].
double WrapPi(double a) { return std::remainder(a, 2 * kPi); }

// `a` wrapped into [-pi, pi]; at the bounds, the representative nearer
// `hint`.
double WrapNearest(double a, double hint) {
  a = WrapPi(a);
  const double alt = a > 0 ? a - 2 * kPi : a + 2 * kPi;
  if (std::abs(alt) <= kPi + kRangeTolerance &&
      std::abs(alt - hint) < std::abs(a - hint)) {
    return alt;
  }
  return a;
}

// The equivalent triple with the middle angle in [-pi/2, pi/2] and the outer
// ones in [-pi, pi]. For distinct axes a, b, c,
// R_a(e0) R_b(e1) R_c(e2) = R_a(e0 + pi) R_b(pi - e1) R_c(e2 + pi).
Eigen::Vector3d ToPrincipalRange(Eigen::Vector3d e,
                                 const Eigen::Vector3d& hint) {
  e[1] = WrapPi(e[1]);
  if (std::abs(e[1]) > kPi / 2 + kRangeTolerance) {
    e[0] += kPi;
    e[1] = std::copysign(kPi, e[1]) - e[1];
    e[2] += kPi;
  }
  e[0] = WrapNearest(e[0], hint[0]);
  e[2] = WrapNearest(e[2], hint[2]);
  return e;
}

// Whether the lexer reads `name` back as one token.
bool IsToken(absl::string_view name) {
  if (name.empty()) return false;
  for (char c : name) {
    if (IsBlank(c) || c == '\n' || c == '{' || c == '}') return false;
  }
  return true;
}

}  // namespace

double SnapFps(double fps) {
  const double nearest = std::round(fps);
  if (nearest >= 1 && std::abs(fps - nearest) <= kFpsSnapTolerance * nearest) {
    return nearest;
  }
  return fps;
}

absl::StatusOr<Motion> ParseBvh(std::string_view text, std::string_view source,
                                const BvhLimits& limits) {
  return Parser(absl::string_view(text.data(), text.size()),
                absl::string_view(source.data(), source.size()), limits)
      .Parse();
}

absl::StatusOr<Motion> ReadBvhFile(const std::string& path,
                                   const BvhLimits& limits) {
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(
      std::fopen(path.c_str(), "rb"), &std::fclose);
  if (file == nullptr) {
    return absl::ErrnoToStatus(errno, absl::StrCat(path, ": cannot open"));
  }
  struct stat st;
  if (fstat(fileno(file.get()), &st) == 0) {
    if (S_ISDIR(st.st_mode)) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": is a directory, not a BVH file"));
    }
    if (S_ISREG(st.st_mode) && st.st_size > limits.max_file_bytes) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: file is %d bytes, over the %d-byte limit for BVH files", path,
          static_cast<std::int64_t>(st.st_size), limits.max_file_bytes));
    }
  }
  // Read in chunks (the size of a pipe is unknown), never past the limit.
  std::string text;
  constexpr size_t kChunk = size_t{1} << 20;
  for (;;) {
    const size_t old = text.size();
    text.resize(old + kChunk);
    const size_t got = std::fread(text.data() + old, 1, kChunk, file.get());
    text.resize(old + got);
    if (static_cast<std::int64_t>(text.size()) > limits.max_file_bytes) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s: file exceeds the %d-byte limit for BVH files",
                          path, limits.max_file_bytes));
    }
    if (got < kChunk) break;
  }
  if (std::ferror(file.get())) {
    return absl::ErrnoToStatus(errno, absl::StrCat(path, ": read failed"));
  }
  return ParseBvh(text, path, limits);
}

absl::Status CheckWritable(const Motion& motion) {
  const Skeleton& s = motion.skeleton;
  if (absl::Status st = s.Validate(); !st.ok()) return st;
  const int joints = s.num_joints();
  for (int j = 0; j < joints; ++j) {
    const Joint& joint = s.joint(j);
    if (!IsToken(joint.name)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "joint ", j, " name ", Quote(joint.name),
          " is not a BVH token (empty, or holds whitespace or braces)"));
    }
    if (!joint.offset.allFinite() ||
        (joint.end_site && !joint.end_site->allFinite())) {
      return absl::InvalidArgumentError(
          absl::StrCat("joint ", j, " ", Quote(joint.name),
                       ": offset or End Site is not finite"));
    }
  }
  if (motion.num_frames < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("num_frames is negative: ", motion.num_frames));
  }
  const size_t n = static_cast<size_t>(motion.num_frames) * joints;
  if (motion.rotations.size() != n || motion.translations.size() != n) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "frame arrays hold %d rotations and %d translations, expected %d "
        "(%d frames x %d joints)",
        motion.rotations.size(), motion.translations.size(), n,
        motion.num_frames, joints));
  }
  // 1 / (1 / t) may miss t by an ulp; the written 9 digits round it back
  // into the range the parser accepts.
  constexpr double kSlack = 1e-12;
  if (!std::isfinite(motion.fps) || motion.fps <= 0 ||
      1.0 / motion.fps < kMinFrameTime * (1 - kSlack) ||
      1.0 / motion.fps > kMaxFrameTime * (1 + kSlack)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("fps %g: the frame time 1/fps must lie in [%g, %g] s",
                        motion.fps, kMinFrameTime, kMaxFrameTime));
  }
  for (int f = 0; f < motion.num_frames; ++f) {
    for (int j = 0; j < joints; ++j) {
      const Eigen::Quaterniond& q = motion.rotation(f, j);
      if (!q.coeffs().allFinite() || q.coeffs().squaredNorm() < 1e-12) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "frame %d, joint %d: rotation is not finite or is zero", f, j));
      }
      if (!motion.translation(f, j).allFinite()) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "frame %d, joint %d: translation is not finite", f, j));
      }
    }
  }
  return absl::OkStatus();
}

std::string WriteBvh(const Motion& motion) { return WriteBvh(motion, {}); }

std::string WriteBvh(const Motion& motion, const BvhWriteOptions& options) {
  assert(CheckWritable(motion).ok() && "WriteBvh precondition");
  const Skeleton& skeleton = motion.skeleton;
  const int joints = skeleton.num_joints();
  // Frames the arrays really hold, so that a motion violating the
  // precondition is never read out of bounds.
  size_t frames = static_cast<size_t>(std::max(motion.num_frames, 0));
  if (joints > 0) {
    frames = std::min({frames, motion.rotations.size() / joints,
                       motion.translations.size() / joints});
  }

  std::string out;
  out.reserve(4096 + frames * skeleton.num_channels() * 11);
  out.append("HIERARCHY\n");
  std::vector<int> open;
  const auto close = [&] {
    const int j = open.back();
    const int depth = static_cast<int>(open.size());
    if (const std::optional<Eigen::Vector3d>& site =
            skeleton.joint(j).end_site) {
      AppendIndent(depth, &out);
      out.append("End Site\n");
      AppendIndent(depth, &out);
      out.append("{\n");
      AppendIndent(depth + 1, &out);
      out.append("OFFSET ");
      AppendVector(*site, &out);
      out.push_back('\n');
      AppendIndent(depth, &out);
      out.append("}\n");
    }
    AppendIndent(depth - 1, &out);
    out.append("}\n");
    open.pop_back();
  };
  for (int j = 0; j < joints; ++j) {
    const Joint& joint = skeleton.joint(j);
    while (!open.empty() && open.back() != joint.parent) close();
    const int depth = static_cast<int>(open.size());
    AppendIndent(depth, &out);
    out.append(j == 0 ? "ROOT " : "JOINT ");
    out.append(joint.name);
    out.push_back('\n');
    AppendIndent(depth, &out);
    out.append("{\n");
    AppendIndent(depth + 1, &out);
    out.append("OFFSET ");
    AppendVector(joint.offset, &out);
    out.push_back('\n');
    AppendIndent(depth + 1, &out);
    AppendChannels(joint.channels, &out);
    out.push_back('\n');
    open.push_back(j);
  }
  while (!open.empty()) close();

  out.append("MOTION\nFrames: ");
  absl::StrAppend(&out, frames);
  out.append("\nFrame Time: ");
  AppendNumber(1.0 / motion.fps, &out);
  out.push_back('\n');

  // Per joint, the angles written for the previous frame (radians).
  std::vector<Eigen::Vector3d> previous(joints, Eigen::Vector3d::Zero());
  for (size_t f = 0; f < frames; ++f) {
    bool first = true;
    const auto append = [&](double v) {
      if (!first) out.push_back(' ');
      first = false;
      AppendNumber(v, &out);
    };
    for (int j = 0; j < joints; ++j) {
      const JointChannels& ch = skeleton.joint(j).channels;
      const size_t index = f * joints + j;
      const Eigen::Vector3d& t = motion.translations[index];
      Eigen::Vector3d e = QuaternionToEuler(
          motion.rotations[index].normalized(), ch.rotation_order, previous[j]);
      if (options.euler_range == BvhEulerRange::kPrincipal) {
        e = ToPrincipalRange(e, previous[j]);
      }
      previous[j] = e;
      const auto append_position = [&] {
        for (Axis a : ch.position_order) append(t[static_cast<int>(a)]);
      };
      if (ch.has_position && ch.position_first) append_position();
      for (int k = 0; k < 3; ++k) append(e[k] * kRadToDeg);
      if (ch.has_position && !ch.position_first) append_position();
    }
    out.push_back('\n');
  }
  return out;
}

absl::Status WriteBvhFile(const Motion& motion, const std::string& path) {
  return WriteBvhFile(motion, path, {});
}

absl::Status WriteBvhFile(const Motion& motion, const std::string& path,
                          const BvhWriteOptions& options) {
  if (absl::Status s = CheckWritable(motion); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot write motion: ", s.message()));
  }
  const std::string text = WriteBvh(motion, options);
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(
      std::fopen(path.c_str(), "wb"), &std::fclose);
  if (file == nullptr) {
    return absl::ErrnoToStatus(errno, absl::StrCat(path, ": cannot create"));
  }
  if (std::fwrite(text.data(), 1, text.size(), file.get()) != text.size()) {
    return absl::ErrnoToStatus(errno, absl::StrCat(path, ": write failed"));
  }
  std::FILE* raw = file.release();
  if (std::fclose(raw) != 0) {
    return absl::ErrnoToStatus(errno, absl::StrCat(path, ": write failed"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<std::string>> ListBvhFilesIn(
    const std::string& dir) {
  std::error_code ec;
  std::filesystem::directory_iterator it(dir, ec);
  if (ec) {
    return absl::InvalidArgumentError(
        absl::StrCat("cannot list ", dir, ": ", ec.message()));
  }
  std::vector<std::string> found;
  for (const std::filesystem::directory_entry& e : it) {
    if (absl::AsciiStrToLower(e.path().extension().string()) == ".bvh" &&
        e.is_regular_file(ec)) {
      found.push_back(e.path().string());
    }
  }
  if (found.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(dir, " holds no .bvh file"));
  }
  std::sort(found.begin(), found.end());
  return found;
}

}  // namespace gestyle::motion
