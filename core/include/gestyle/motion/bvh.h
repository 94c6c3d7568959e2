// BVH (Biovision hierarchy) reading and writing.
//
// Accepts any rotation channel order, 3- or 6-channel joints, End Sites,
// tabs and CRLF line ends, scientific notation. Every failure is an
// InvalidArgument whose message starts "<source>:<line>: " and says what was
// wrong; sizes are bounded before anything is allocated.
#ifndef GESTYLE_MOTION_BVH_H_
#define GESTYLE_MOTION_BVH_H_

#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "gestyle/motion/motion.h"

namespace gestyle::motion {

struct BvhLimits {
  int max_joints = 1024;
  int max_frames = 10'000'000;
  // The frame count must be backed by the text: a file claiming more frames
  // than it has lines is refused before any frame storage is reserved.
};

// Parses BVH text. `source` names the input in error messages (a path, or
// "<request>" for text received over the wire).
absl::StatusOr<Motion> ParseBvh(std::string_view text, std::string_view source,
                                const BvhLimits& limits = {});

// Reads and parses a file; errors name the path.
absl::StatusOr<Motion> ReadBvhFile(const std::string& path,
                                   const BvhLimits& limits = {});

// Writes BVH text with the skeleton's own channel layout. Euler angles are
// extracted in each joint's order, choosing per frame the solution nearest
// the previous frame's angles so that curves stay continuous.
std::string WriteBvh(const Motion& motion);

absl::Status WriteBvhFile(const Motion& motion, const std::string& path);

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_BVH_H_
