// Conversions between BVH clips and the wire's pose blocks, on the client
// side: what a stream sends (skeleton header, flat pose arrays) and how its
// output is checked and put back into a clip.
#ifndef GESTYLE_CLIENT_WIRE_H_
#define GESTYLE_CLIENT_WIRE_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "gestyle/motion/motion.h"
#include "gestyle/v1/gestyle.pb.h"

namespace gestyle::client {

// Reads a whole file. NotFound when it cannot be opened, InvalidArgument
// when it is larger than `max_bytes` (checked before reading); messages
// name the path.
absl::StatusOr<std::string> ReadFileText(const std::string& path,
                                         int64_t max_bytes);

// The skeleton part of BVH text, as StreamConfig.skeleton_bvh takes it:
// the text up to and including the MOTION line, then "Frames: 0" and the
// text's own Frame Time line. InvalidArgument naming `source` when there is
// no MOTION line or no Frame Time line after it.
absl::StatusOr<std::string> SkeletonHeader(absl::string_view bvh_text,
                                           absl::string_view source);

// How a stream lays a clip out: which joint's translation is the Hips' and
// the order of each rotation's floats.
struct WireLayout {
  int hips = -1;  // -1: the joint named "Hips"
  v1::QuaternionOrder quaternion_order = v1::QUATERNION_ORDER_WXYZ;
};

// A clip's poses in wire layout (gestyle/wire/poses.h), in the clip's joint
// order.
struct WireClip {
  int num_joints = 0;
  int num_frames = 0;
  double fps = 0;
  std::vector<float> rotations;  // 4 floats per joint per frame, in order
  std::vector<float> hips_translations;  // x, y, z per frame
};

// InvalidArgument when the clip has no frames, or no joint named "Hips"
// where the layout names none, or the layout's is not a joint.
absl::StatusOr<WireClip> ToWire(const motion::Motion& clip,
                                const WireLayout& layout = {});

// Appends `count` frames to `block` (frame_count included; first_frame is
// the caller's): stream frame n is clip frame n mod num_frames, so a stream
// can loop a clip for as long as it runs.
void AppendFrames(const WireClip& clip, int64_t first, int count,
                  v1::PoseBlock* block);

// Collects one stream's output: blocks must follow each other from frame 0
// without gap or overlap and hold `num_joints` rotations and one Hips
// translation per frame. Never holds more than `max_frames` frames.
class OutputCollector {
 public:
  OutputCollector(int num_joints, int64_t max_frames);

  // Internal error describing the violation (and nothing appended) when the
  // block does not continue the output or is mis-sized.
  absl::Status Add(const v1::PoseBlock& block);
  int64_t frames() const { return frames_; }

  // The stylized clip on the content's skeleton: output rotations for every
  // joint (`wire_to_joint` from wire::MapJoints of StreamReady.joint_names
  // onto the content's skeleton), the Hips translation (the layout's) from
  // the output, every other joint's translation from the content. Internal
  // error when the output does not cover exactly the content's frames or
  // holds a rotation that is not a finite non-zero quaternion.
  absl::StatusOr<motion::Motion> Assemble(const motion::Motion& content,
                                          absl::Span<const int> wire_to_joint,
                                          const WireLayout& layout = {}) const;

 private:
  int num_joints_;
  int64_t max_frames_;
  int64_t frames_ = 0;
  std::vector<float> rotations_;
  std::vector<float> hips_translations_;
};

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_WIRE_H_
