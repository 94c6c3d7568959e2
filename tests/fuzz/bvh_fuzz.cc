// libFuzzer target for the BVH reader and writer: any input either is
// refused with a status or parses into a motion that the writer turns back
// into text the reader accepts, with the same joint and frame counts.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "gestyle/motion/bvh.h"

namespace {

[[noreturn]] void Fail(const char* what, const absl::Status& status) {
  std::fprintf(stderr, "bvh_fuzz: %s: %s\n", what, status.ToString().c_str());
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data,
                                      std::size_t size) {
  using gestyle::motion::Motion;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const absl::StatusOr<Motion> motion =
      gestyle::motion::ParseBvh(text, "<fuzz>");
  if (!motion.ok()) return 0;

  if (absl::Status s = gestyle::motion::CheckWritable(*motion); !s.ok()) {
    Fail("parsed motion is not writable", s);
  }
  for (const auto range : {gestyle::motion::BvhEulerRange::kPrincipal,
                           gestyle::motion::BvhEulerRange::kContinuous}) {
    const std::string written =
        gestyle::motion::WriteBvh(*motion, {.euler_range = range});
    const absl::StatusOr<Motion> again =
        gestyle::motion::ParseBvh(written, "<fuzz-rewritten>");
    if (!again.ok()) Fail("rewritten text does not parse", again.status());
    if (again->num_joints() != motion->num_joints() ||
        again->num_frames != motion->num_frames) {
      std::fprintf(stderr,
                   "bvh_fuzz: rewritten motion has %d joints, %d frames; "
                   "parsed %d joints, %d frames\n",
                   again->num_joints(), again->num_frames, motion->num_joints(),
                   motion->num_frames);
      std::abort();
    }
  }
  return 0;
}
