// Writing BVH: the checks a motion must pass (CheckWritable), the text
// (WriteBvh) and the file (WriteBvhFile). Reading is in bvh.cc.
#include <algorithm>
#include <array>
#include <cassert>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/string_view.h"
#include "bvh_text.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/rotation.h"

namespace gestyle::motion {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kRadToDeg = 180.0 / kPi;
// Slack (radians) for the principal range's bounds: a value this close to a
// bound counts as on it, so rounding never decides between equal triples.
constexpr double kRangeTolerance = 1e-9;

using bvh_text::IsBlank;
using bvh_text::kMaxFrameTime;
using bvh_text::kMinFrameTime;
using bvh_text::Quote;

char AxisLetter(Axis a) { return "XYZ"[static_cast<int>(a)]; }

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

}  // namespace gestyle::motion
