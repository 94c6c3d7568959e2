// Resampling a motion to another frame rate: slerp per joint rotation,
// linear interpolation of translations. Output frame k samples time k/fps;
// the output covers [0, duration of the input's last frame].
#ifndef GESTYLE_MOTION_RESAMPLE_H_
#define GESTYLE_MOTION_RESAMPLE_H_

#include "absl/status/statusor.h"
#include "gestyle/motion/motion.h"

namespace gestyle::motion {

// Number of frames Resample produces: floor((n - 1) * to / from + eps) + 1.
int ResampledFrameCount(int frames, double from_fps, double to_fps);

// InvalidArgument on a non-positive or non-finite fps, or an empty motion.
absl::StatusOr<Motion> Resample(const Motion& motion, double fps);

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_RESAMPLE_H_
