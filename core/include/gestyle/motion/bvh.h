// BVH (Biovision hierarchy) reading and writing.
//
// Accepts any rotation channel order, 3- or 6-channel joints (3 = rotation
// only; such a joint's translation is its OFFSET), End Sites, tabs and CRLF
// line ends, a UTF-8 byte order mark, scientific notation. Keywords and
// channel names match case-insensitively. Frames are line based: one line
// per frame, holding exactly the skeleton's channel count; blank lines are
// skipped. Every failure is an InvalidArgument whose message starts
// "<source>:<line>: " and says what was wrong; sizes are bounded before
// anything is allocated.
#ifndef GESTYLE_MOTION_BVH_H_
#define GESTYLE_MOTION_BVH_H_

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gestyle/motion/motion.h"

namespace gestyle::motion {

struct BvhLimits {
  int max_joints = 1024;
  int max_frames = 10'000'000;
  // The frame count must be backed by the text: a file claiming more frames
  // than it has lines, or than its remaining bytes could hold at the
  // skeleton's channel count, is refused before any frame storage is
  // reserved.

  // ReadBvhFile refuses larger files without parsing them.
  std::int64_t max_file_bytes = std::int64_t{256} << 20;
};

// How far (relative) a rate may lie from a whole number of frames per
// second and still be taken as that number.
inline constexpr double kFpsSnapTolerance = 1e-5;
// The whole rate `fps` stands for when it lies within kFpsSnapTolerance
// (relative) of one, else `fps` unchanged (29.97 stays 29.97). ParseBvh takes
// 1 / Frame Time with this rule (1 / 0.0333333 = 30.0000003 is 30), and so
// do the server for StreamConfig.input_fps and the Python client
// (client/python/gestyle/bvh.py, snap_fps): the rate a client computes from
// a clip's rounded Frame Time means the same stream everywhere.
double SnapFps(double fps);

// Parses BVH text. `source` names the input in error messages (a path, or
// "<request>" for text received over the wire). Frame Time must lie in
// [1e-6, 1e6] seconds; fps = 1 / Frame Time.
absl::StatusOr<Motion> ParseBvh(std::string_view text, std::string_view source,
                                const BvhLimits& limits = {});

// Reads and parses a file; errors name the path (NotFound when it does not
// exist, InvalidArgument when larger than limits.max_file_bytes).
absl::StatusOr<Motion> ReadBvhFile(const std::string& path,
                                   const BvhLimits& limits = {});

// The regular *.bvh files (either case: exporters write both) directly in
// `dir`, sorted by path: the clips of a style folder. InvalidArgument
// "cannot list DIR: ..." when it cannot be read and "DIR holds no .bvh
// file" when it has none.
absl::StatusOr<std::vector<std::string>> ListBvhFilesIn(const std::string& dir);

// Which of the Euler triples that give a joint's rotation the writer emits.
enum class BvhEulerRange {
  // Middle angle in [-90, 90] degrees, the outer two in [-180, 180]: the
  // range that per-frame exporters write (Bandai Namco's data among them),
  // so reading such a file and writing it back reproduces its channels.
  // Curves wrap by 360 degrees at +-180 and jump where a joint passes gimbal
  // lock. Where several triples qualify (an outer angle at +-180, the middle
  // one at +-90) the one nearest the previous frame's angles is written;
  // frame 0 takes the one nearest zero.
  kPrincipal,
  // Per frame the triple nearest the previous frame's angles (frame 0:
  // nearest zero), unbounded: continuous curves for editing and plotting
  // Euler channels, at the price of angles beyond +-180 and of differing
  // from the channels of a per-frame exporter's file.
  kContinuous,
};

struct BvhWriteOptions {
  BvhEulerRange euler_range = BvhEulerRange::kPrincipal;
};

// Writes BVH text with the skeleton's own channel layout (a 3-channel
// joint's translations are not written: its OFFSET stands for them).
// Numbers carry at least 9 significant digits and 6 decimals, so every
// channel survives a read within 1e-6 of its value.
// Precondition (checked by WriteBvhFile, asserted here): CheckWritable(motion)
// is OK. In release builds an inconsistent motion still never reads out of
// bounds, but its output is not meaningful.
std::string WriteBvh(const Motion& motion);
std::string WriteBvh(const Motion& motion, const BvhWriteOptions& options);

absl::Status WriteBvhFile(const Motion& motion, const std::string& path);
absl::Status WriteBvhFile(const Motion& motion, const std::string& path,
                          const BvhWriteOptions& options);

// Whether WriteBvh can write `motion` so that ParseBvh reads it back: a
// valid skeleton (Skeleton::Validate) whose joint names are BVH tokens (no
// whitespace, braces or control characters), frame arrays sized
// num_frames * num_joints, finite values, non-zero rotations, and
// 1/fps within the Frame Time range above.
absl::Status CheckWritable(const Motion& motion);

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_BVH_H_
