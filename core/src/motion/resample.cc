#include "gestyle/motion/resample.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>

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

// Whether k * step is exact in double for every k below 2^31: step is an odd
// integer below 2^21 times a power of two. Then the index arithmetic of
// Resample equals exact rational arithmetic.
bool ExactProducts(double step) {
  int exponent = 0;
  const double mantissa = std::frexp(step, &exponent);
  auto m = static_cast<int64_t>(std::ldexp(mantissa, 53));
  if (m == 0) return true;
  while (m % 2 == 0) m /= 2;
  return m < (int64_t{1} << 21);
}

// x = num / den with den <= max_den, to a relative 1e-14 (continued
// fractions); false when no such fraction exists.
bool SmallRational(double x, int64_t max_den, int64_t* num, int64_t* den) {
  int64_t h0 = 0, h1 = 1, k0 = 1, k1 = 0;
  double r = x;
  for (int iter = 0; iter < 64; ++iter) {
    const double a = std::floor(r);
    if (!(a < 1e15)) return false;
    // Past the first term, a term above max_den makes the denominator exceed
    // it (and could overflow the products below).
    if (k1 > 0 && a > static_cast<double>(max_den)) return false;
    const auto ai = static_cast<int64_t>(a);
    const int64_t h2 = ai * h1 + h0;
    const int64_t k2 = ai * k1 + k0;
    if (k2 > max_den) return false;
    h0 = h1;
    h1 = h2;
    k0 = k1;
    k1 = k2;
    if (std::abs(x - static_cast<double>(h1) / static_cast<double>(k1)) <=
        1e-14 * x) {
      *num = h1;
      *den = k1;
      return true;
    }
    const double frac = r - a;
    if (!(frac > 0)) return false;
    r = 1.0 / frac;
  }
  return false;
}

int64_t FloorDiv(int64_t a, int64_t b) {
  const int64_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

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
  const int64_t count = ResampledFrameCount(int64_t{frames}, from_fps, to_fps);
  return static_cast<int>(
      std::min<int64_t>(count, std::numeric_limits<int>::max()));
}

int64_t ResampledFrameCount(int64_t frames, double from_fps, double to_fps) {
  if (frames <= 0 || !ValidFps(from_fps) || !ValidFps(to_fps)) return 0;
  const double count =
      std::floor(static_cast<double>(frames - 1) * (to_fps / from_fps) +
                 kCountEps) +
      1.0;
  if (count > static_cast<double>(std::numeric_limits<int64_t>::max() / 2)) {
    return std::numeric_limits<int64_t>::max() / 2;
  }
  return static_cast<int64_t>(count);
}

// For a = P / Q (to 1e-14, Q <= 2^20) the phases x mod period that occur are
// the multiples of gcd(P, period) / Q, so the supremum is a maximum over
// `period` cases, computed in integers. Where a resampling step is not exact
// in double (29.97 fps, 24 fps on the way in), a sample that lands exactly on
// an input frame may round just past it and need the next one; the bound
// counts the later frame there, so it can exceed the need by one frame at
// such rates. Rates that are no such fraction take the dense limit.
int ResampledLatency(absl::FunctionRef<int64_t(int64_t)> lag, int64_t period,
                     double model_fps, double fps) {
  int64_t max_lag = 0;
  for (int64_t t = 0; t < period; ++t) max_lag = std::max(max_lag, lag(t));
  int64_t p = 0, q = 0;
  if (!SmallRational(model_fps / fps, int64_t{1} << 20, &p, &q)) {
    const double y = fps / model_fps * static_cast<double>(max_lag + 1);
    return static_cast<int>(std::floor(y + 1e-9)) + 1;
  }
  const bool out_exact = ExactProducts(model_fps / fps);
  const bool in_exact = ExactProducts(fps / model_fps);
  const int64_t g = std::gcd(p, period);
  // ceil(y_num / p), or floor + 1 at an exact hit the double product may
  // overshoot.
  auto need = [&](int64_t y_num) {
    const int64_t fl = FloorDiv(y_num, p);
    if (fl * p == y_num) return in_exact ? fl : fl + 1;
    return fl + 1;
  };
  int64_t best = 0;
  for (int64_t c0 = 1; c0 <= period; ++c0) {
    // Smallest phase v = k g / Q in (c0 - 1, c0].
    const int64_t k = FloorDiv((c0 - 1) * q, g) + 1;
    if (k * g > c0 * q) continue;
    const int64_t l = lag(c0 % period);
    if (k * g < c0 * q) {
      best = std::max(best, need(q * (c0 + l) - k * g));
      continue;
    }
    best = std::max(best, need(q * l));
    if (!out_exact)
      best = std::max(best, need(q * (1 + lag((c0 + 1) % period))));
  }
  return static_cast<int>(best);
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
