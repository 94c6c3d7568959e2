// The rig in/out stage of a stream session (stream_session.cc): the pushed
// frames checked and normalised on the stream's own skeleton and, for a rig
// other than the model's, retargeted onto the model skeleton as they come in
// and back onto the rig as they are popped. Internal to core/src/stylize.
#ifndef GESTYLE_STYLIZE_RIG_STAGE_H_
#define GESTYLE_STYLIZE_RIG_STAGE_H_

#include <cstdint>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/status/status.h"
#include "absl/types/span.h"
#include "gestyle/motion/rig.h"
#include "gestyle/motion/skeleton.h"
#include "gestyle/stylize/stream_session.h"

namespace gestyle::stylize {

// Input frame `index` as pushed on `skeleton` (the stream's own): one
// rotation per joint, each within a tolerance of unit length (a little off
// is normalised: float rounding, half-precision or compressed transport,
// issue 29 item 14), and a finite Hips translation. `norms` (at least one
// per joint) gets the rotations' norms for NormalizeInputFrame.
absl::Status CheckInputFrame(const motion::Skeleton& skeleton, int64_t index,
                             absl::Span<const Eigen::Quaterniond> rotations,
                             const Eigen::Vector3d& hips_translation,
                             absl::Span<double> norms);

// q / |q| of each of `rotations` into `out` (as many), as
// Quaterniond::normalized() computes it, with CheckInputFrame's `norms`.
void NormalizeInputFrame(absl::Span<const Eigen::Quaterniond> rotations,
                         absl::Span<const double> norms,
                         Eigen::Quaterniond* out);

// A stream on another rig than the model's: its frames are retargeted onto
// the model skeleton (the proxy the session's State runs on) as they come
// in, and the output back onto the rig as it is popped, against the input
// frame it was made from (for the joints outside the model and the folded
// ones).
struct RigStage {
  explicit RigStage(motion::Retargeter r) : retargeter(std::move(r)) {}

  motion::Retargeter retargeter;
  int joints = 0;      // rig joints
  int hips = 0;        // the rig's Hips joint
  int out_joints = 0;  // output rig joints (the rig's, and any added legs)
  int out_hips = 0;    // the Hips joint in the output rig
  // Input frames not yet popped (ring): normalised rotations, Hips
  // translation.
  std::vector<Eigen::Quaterniond> content;
  std::vector<Eigen::Vector3d> content_hips;
  int64_t capacity = 0;
  // The rig's offsets as translations (the Hips' set per frame), the
  // proxy's (likewise), and the output pose.
  std::vector<Eigen::Vector3d> translations;
  std::vector<Eigen::Vector3d> model_translations;
  std::vector<Eigen::Quaterniond> out_rotations;
  std::vector<Eigen::Vector3d> out_translations;

  // Sizes every buffer, for at most `max_pending` input frames not popped.
  void Allocate(int64_t max_pending);
  Eigen::Quaterniond* Content(int64_t i) {
    return content.data() + (i % capacity) * joints;
  }
  std::vector<int64_t> Capacities() const;

  // Input frame `index` (checked by CheckInputFrame, with its `norms`),
  // normalised into the ring and retargeted onto the proxy:
  // `model_rotations` gets its rotations; returns its Hips translation.
  Eigen::Vector3d ToModel(int64_t index,
                          absl::Span<const Eigen::Quaterniond> rotations,
                          absl::Span<const double> norms,
                          const Eigen::Vector3d& hips_translation,
                          absl::Span<Eigen::Quaterniond> model_rotations);
  // Output frame `frame` (frame->index, on the proxy) back onto the output
  // rig, against its input frame; `frame` then points at this stage's
  // output pose.
  void FromModel(OutputFrame* frame);
};

}  // namespace gestyle::stylize

#endif  // GESTYLE_STYLIZE_RIG_STAGE_H_
