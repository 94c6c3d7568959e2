#include "gestyle/motion/resample.h"

#include <cmath>
#include <limits>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "gestyle/motion/rotation.h"

namespace gestyle::motion {
namespace {

// Slack for the frame count, in output frames (see ResampledFrameCount).
constexpr double kCountEps = 1e-3;

// Upper bound on the output size (frames x joints), so that a request for an
// absurd rate cannot allocate without bound (~56 bytes per sample).
constexpr double kMaxSamples = 64.0 * 1024 * 1024;

bool ValidFps(double fps) { return std::isfinite(fps) && fps > 0.0; }

}  // namespace

ResampleTap ResampleTapAt(int64_t k, double step, int64_t last) {
  const double u = static_cast<double>(k) * step;
  ResampleTap tap;
  tap.first = static_cast<int64_t>(std::floor(u));
  tap.alpha = u - static_cast<double>(tap.first);
  if (tap.first >= last) {
    tap.first = last;
    tap.alpha = 0.0;
  }
  return tap;
}

// Shortest-path slerp written through the log map, accurate for tiny and
// large angles alike (acos-based slerp loses digits near identity).
Eigen::Quaterniond ResampleSlerp(const Eigen::Quaterniond& a,
                                 const Eigen::Quaterniond& b, double alpha) {
  const Eigen::Quaterniond d =
      NearestHemisphere(a.conjugate() * b, Eigen::Quaterniond::Identity());
  return a * RotationVectorToQuaternion(alpha * QuaternionToRotationVector(d));
}

Eigen::Vector3d ResampleLerp(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                             double alpha) {
  return (1.0 - alpha) * a + alpha * b;
}

int ResampledFrameCount(int frames, double from_fps, double to_fps) {
  if (frames <= 0 || !ValidFps(from_fps) || !ValidFps(to_fps)) return 0;
  const double count =
      std::floor((frames - 1) * (to_fps / from_fps) + kCountEps) + 1.0;
  if (count > static_cast<double>(std::numeric_limits<int>::max())) {
    return std::numeric_limits<int>::max();
  }
  return static_cast<int>(count);
}

absl::StatusOr<Motion> Resample(const Motion& motion, double fps) {
  if (!ValidFps(fps)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("Resample: target fps %g is not a positive finite "
                        "number",
                        fps));
  }
  if (!ValidFps(motion.fps)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "Resample: motion fps %g is not a positive finite number", motion.fps));
  }
  if (motion.num_frames <= 0 || motion.num_joints() == 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("Resample: empty motion (%d frames, %d joints)",
                        motion.num_frames, motion.num_joints()));
  }
  const size_t n = static_cast<size_t>(motion.num_joints());
  const size_t samples = n * static_cast<size_t>(motion.num_frames);
  if (motion.rotations.size() != samples ||
      motion.translations.size() != samples) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "Resample: motion arrays hold %d rotations and %d translations, "
        "expected %d frames x %d joints",
        motion.rotations.size(), motion.translations.size(), motion.num_frames,
        n));
  }
  const int out_frames =
      ResampledFrameCount(motion.num_frames, motion.fps, fps);
  if (static_cast<double>(out_frames) * static_cast<double>(n) > kMaxSamples) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "Resample: %d frames at %g fps to %g fps would give %d frames of %d "
        "joints, over the limit of %.0f samples",
        motion.num_frames, motion.fps, fps, out_frames, n, kMaxSamples));
  }

  Motion out;
  out.skeleton = motion.skeleton;
  out.fps = fps;
  out.num_frames = out_frames;
  out.rotations.resize(static_cast<size_t>(out_frames) * n);
  out.translations.resize(static_cast<size_t>(out_frames) * n);
  const double step = motion.fps / fps;  // input frames per output frame
  const int last = motion.num_frames - 1;
  for (int k = 0; k < out_frames; ++k) {
    const ResampleTap tap = ResampleTapAt(k, step, last);
    const int i0 = static_cast<int>(tap.first);
    const double alpha = tap.alpha;
    for (size_t j = 0; j < n; ++j) {
      const int jj = static_cast<int>(j);
      if (alpha == 0.0) {
        out.rotation(k, jj) = motion.rotation(i0, jj);
        out.translation(k, jj) = motion.translation(i0, jj);
        continue;
      }
      out.rotation(k, jj) = ResampleSlerp(motion.rotation(i0, jj),
                                          motion.rotation(i0 + 1, jj), alpha);
      out.translation(k, jj) = ResampleLerp(
          motion.translation(i0, jj), motion.translation(i0 + 1, jj), alpha);
    }
  }
  return out;
}

}  // namespace gestyle::motion
