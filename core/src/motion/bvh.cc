// Reading BVH (ParseBvh, ReadBvhFile) and finding BVH files (ListBvhFilesIn);
// writing is in bvh_writer.cc.
#include "gestyle/motion/bvh.h"

#include <sys/stat.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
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
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/string_view.h"
#include "bvh_text.h"
#include "gestyle/motion/rotation.h"

namespace gestyle::motion {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDegToRad = kPi / 180.0;

using bvh_text::IsBlank;
using bvh_text::kMaxFrameTime;
using bvh_text::kMinFrameTime;
using bvh_text::Quote;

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

// Where a joint's values sit in a frame line.
struct ChannelLayout {
  int rotation_base;
  int position_base;  // -1 without position channels
  std::array<Axis, 3> rotation_order;
  std::array<Axis, 3> position_order;
};

// Where each joint's values sit in a frame line of `skeleton`.
std::vector<ChannelLayout> LayoutOf(const Skeleton& skeleton) {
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
  return layout;
}

// Frame `f` of `motion` from the values of its line (degrees for angles).
void SetFrame(const std::vector<ChannelLayout>& layout,
              const std::vector<double>& values, int f, Motion* motion) {
  for (int j = 0; j < static_cast<int>(layout.size()); ++j) {
    const ChannelLayout& l = layout[j];
    if (l.position_base >= 0) {
      Eigen::Vector3d& t = motion->translation(f, j);
      for (int k = 0; k < 3; ++k) {
        t[static_cast<int>(l.position_order[k])] = values[l.position_base + k];
      }
    }
    const Eigen::Vector3d angles(values[l.rotation_base],
                                 values[l.rotation_base + 1],
                                 values[l.rotation_base + 2]);
    motion->rotation(f, j) =
        EulerToQuaternion(angles * kDegToRad, l.rotation_order);
  }
}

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

  // Reads "HIERARCHY ROOT" and returns the ROOT token.
  absl::StatusOr<Token> ParseRootKeyword() {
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
    return root;
  }

  absl::Status ParseHierarchy(std::vector<Joint>* joints) {
    absl::StatusOr<Token> root = ParseRootKeyword();
    if (!root.ok()) return root.status();
    absl::flat_hash_map<std::string, std::int64_t> line_of_name;
    std::vector<Open> open;
    if (absl::Status s = OpenJoint(*root, -1, joints, &line_of_name, &open);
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
      absl::Status s;
      if (absl::EqualsIgnoreCase(t.text, "OFFSET")) {
        s = ParseOffset(t, joints, &top);
      } else if (top.end_site) {
        if (t.text != "}") {
          return Error(t.line, absl::StrCat("unexpected ", Quote(t.text),
                                            " in ", Describe(*joints, top),
                                            ": an End Site holds only OFFSET"));
        }
        if (!top.has_offset) {
          return Error(t.line,
                       absl::StrCat(Describe(*joints, top), " has no OFFSET"));
        }
        open.pop_back();
      } else if (absl::EqualsIgnoreCase(t.text, "CHANNELS")) {
        s = ParseJointChannels(t, joints, &top);
      } else if (absl::EqualsIgnoreCase(t.text, "JOINT") ||
                 absl::EqualsIgnoreCase(t.text, "End")) {
        s = OpenChild(t, joints, &line_of_name, &open);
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
      if (!s.ok()) return s;
    }
    return absl::OkStatus();
  }

  // OFFSET (`t`) in the open joint or End Site `top`.
  absl::Status ParseOffset(const Token& t, std::vector<Joint>* joints,
                           Open* top) {
    if (top->has_offset) {
      return Error(t.line,
                   absl::StrCat("second OFFSET in ", Describe(*joints, *top)));
    }
    if (top->has_children) {
      return Error(t.line, absl::StrCat("OFFSET after the children of ",
                                        Describe(*joints, *top)));
    }
    absl::StatusOr<Eigen::Vector3d> v = ParseVector3("OFFSET");
    if (!v.ok()) return v.status();
    Joint& j = (*joints)[top->joint];
    if (top->end_site) {
      j.end_site = *v;
    } else {
      j.offset = *v;
    }
    top->has_offset = true;
    return absl::OkStatus();
  }

  // CHANNELS (`t`) in the open joint `top`.
  absl::Status ParseJointChannels(const Token& t, std::vector<Joint>* joints,
                                  Open* top) {
    if (top->has_channels) {
      return Error(
          t.line, absl::StrCat("second CHANNELS in ", Describe(*joints, *top)));
    }
    if (top->has_children) {
      return Error(t.line, absl::StrCat("CHANNELS after the children of ",
                                        Describe(*joints, *top)));
    }
    if (absl::Status s = ParseChannels(&(*joints)[top->joint].channels);
        !s.ok()) {
      return s;
    }
    top->has_channels = true;
    return absl::OkStatus();
  }

  // JOINT or End (`t`) in the open joint open->back(): opens the child
  // joint or End Site.
  absl::Status OpenChild(
      const Token& t, std::vector<Joint>* joints,
      absl::flat_hash_map<std::string, std::int64_t>* line_of_name,
      std::vector<Open>* open) {
    Open& top = open->back();
    const bool end_site = absl::EqualsIgnoreCase(t.text, "End");
    if (!top.has_offset || !top.has_channels) {
      return Error(t.line,
                   absl::StrCat(Describe(*joints, top),
                                " needs OFFSET and CHANNELS before ",
                                end_site ? "its End Site" : "child joints"));
    }
    top.has_children = true;
    // `top` dangles once the child is pushed.
    const int parent = top.joint;
    if (end_site) return OpenEndSite(t, parent, joints, open);
    return OpenJoint(t, parent, joints, line_of_name, open);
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

  // The count after "Frames:" and the line it is on.
  struct FrameCount {
    long long frames;
    std::int64_t line;
  };

  absl::StatusOr<FrameCount> ParseFrameCount() {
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
    return FrameCount{frames, frames_token->line};
  }

  // The value of "Frame Time:", the rest of its line blank.
  absl::StatusOr<double> ParseFrameTime() {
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
    return frame_time;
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
    absl::StatusOr<FrameCount> count = ParseFrameCount();
    if (!count.ok()) return count.status();
    absl::StatusOr<double> frame_time = ParseFrameTime();
    if (!frame_time.ok()) return frame_time.status();
    // Exporters print the frame time rounded (0.0333333 for 30 fps); take
    // the integer rate it stands for, or resampling drifts over long clips.
    motion->fps = SnapFps(1.0 / *frame_time);

    // The claimed count must be backed by the text before it sizes storage:
    // each frame needs its own line and, per channel, a digit and a
    // separator.
    const long long frames = count->frames;
    const absl::string_view rest = lexer_.text().substr(lexer_.pos());
    const long long lines = std::count(rest.begin(), rest.end(), '\n') +
                            (!rest.empty() && rest.back() != '\n' ? 1 : 0);
    if (frames > lines) {
      return Error(count->line,
                   absl::StrFormat("Frames: %d but only %d lines follow",
                                   frames, lines));
    }
    const int channels = motion->skeleton.num_channels();
    const long long min_bytes = frames * 2LL * channels - 1;
    if (frames > 0 && min_bytes > static_cast<long long>(rest.size())) {
      return Error(count->line,
                   absl::StrFormat("Frames: %d at %d channels needs at least "
                                   "%d bytes but only %d follow",
                                   frames, channels, min_bytes, rest.size()));
    }
    return ParseFrames(frames, rest, motion);
  }

  // The `frames` frame lines in `rest` (what follows the Frame Time line)
  // into `motion`, and nothing but blanks after them.
  absl::Status ParseFrames(long long frames, absl::string_view rest,
                           Motion* motion) {
    const std::vector<ChannelLayout> layout = LayoutOf(motion->skeleton);
    const int channels = motion->skeleton.num_channels();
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
      SetFrame(layout, values, f, motion);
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
