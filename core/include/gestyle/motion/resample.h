// Resampling a motion to another frame rate: slerp per joint rotation,
// linear interpolation of translations. Output frame k samples time k/fps;
// the output covers [0, duration of the input's last frame].
#ifndef GESTYLE_MOTION_RESAMPLE_H_
#define GESTYLE_MOTION_RESAMPLE_H_

#include <cstdint>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/functional/function_ref.h"
#include "absl/status/statusor.h"
#include "gestyle/motion/motion.h"

namespace gestyle::motion {

// Number of frames Resample produces: floor((n - 1) * to / from + eps) + 1,
// 0 for n <= 0 or an invalid rate. eps = 1e-3 output frames: BVH frame
// times are printed to ~6 digits (1 / 0.0333333 = 30.00003 fps), and a last
// frame that misses the input's end by less than that still counts (it
// holds the input's last frame), so 30 -> 60 -> 30 keeps every frame.
int ResampledFrameCount(int frames, double from_fps, double to_fps);
// The same for streams of any length.
int64_t ResampledFrameCount(int64_t frames, double from_fps, double to_fps);

// The per-sample arithmetic of Resample, exposed so that a streaming
// resampler reproduces it exactly. Output frame k of a resampling with
// `step` = from_fps / to_fps input frames per output frame reads input frame
// `first` and, when alpha > 0, first + 1 with weight alpha; samples at or
// past `last` (the input's last frame) hold it (alpha = 0).
struct ResampleTap {
  int64_t first = 0;
  double alpha = 0.0;
};
ResampleTap ResampleTapAt(int64_t k, double step, int64_t last);
// Rotation and translation interpolation between the two taps (alpha > 0):
// shortest-path slerp through the log map, and (1 - alpha) a + alpha b.
Eigen::Quaterniond ResampleSlerp(const Eigen::Quaterniond& a,
                                 const Eigen::Quaterniond& b, double alpha);
Eigen::Vector3d ResampleLerp(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                             double alpha);

// Latency of a streaming process behind a resampling both ways: input at
// `fps` resampled to `model_fps` (Resample's arithmetic), a process whose
// output frame t needs its input frame t + lag(t), with lag periodic
// (lag(t + period) == lag(t), lag called for t in [0, period)), and its
// output resampled back to `fps`. Returns the supremum over output frames n
// of (the last input frame n needs) - n, in input frames: n samples model
// time x = n a (a = model_fps / fps), needs model output frame c = ceil(x),
// which needs model input frame c + lag(c), which needs input frame
// ceil(b (c + lag(c))) with b = 1 / a, so need - n = ceil(b (c - x +
// lag(c))): the worst phase maximises c - x for the c of largest lag.
// Precondition: fps != model_fps (the latency is then max lag).
int ResampledLatency(absl::FunctionRef<int64_t(int64_t)> lag, int64_t period,
                     double model_fps, double fps);

// InvalidArgument on a non-positive or non-finite fps (target or the
// motion's), an empty motion, frame arrays not sized num_frames x
// num_joints, or an output above 2^26 samples (frames x joints).
absl::StatusOr<Motion> Resample(const Motion& motion, double fps);

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_RESAMPLE_H_
