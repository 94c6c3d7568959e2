// `gestyle inspect` and `gestyle convert`.
#include <cstdio>
#include <iostream>
#include <optional>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "commands.h"
#include "common.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "nlohmann/json.hpp"

namespace gestyle::cli {
namespace {

const char* AxisName(motion::Axis a) {
  switch (a) {
    case motion::Axis::kX:
      return "X";
    case motion::Axis::kY:
      return "Y";
    case motion::Axis::kZ:
      return "Z";
  }
  return "?";
}

std::string ChannelList(const motion::JointChannels& c) {
  std::string pos, rot;
  for (motion::Axis a : c.position_order) {
    absl::StrAppend(&pos, pos.empty() ? "" : " ", AxisName(a), "position");
  }
  for (motion::Axis a : c.rotation_order) {
    absl::StrAppend(&rot, rot.empty() ? "" : " ", AxisName(a), "rotation");
  }
  if (!c.has_position) return rot;
  return c.position_first ? absl::StrCat(pos, " ", rot)
                          : absl::StrCat(rot, " ", pos);
}

}  // namespace

int RunInspect(int argc, char** argv) {
  const options::Command usage(
      "gestyle inspect", "gestyle inspect FILE.bvh [--json]",
      {{.name = "json", .help = "print a JSON object instead of text"}},
      "FILE.bvh");
  const absl::StatusOr<options::Values> args = usage.ParseArgv(argc, argv);
  if (std::optional<int> done = usage.ExitEarly(args)) return *done;
  if (args->positional().size() != 1) {
    return UsageError(absl::InvalidArgumentError("expected one BVH file"),
                      usage);
  }
  const std::string& path = args->positional()[0];
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(path);
  if (!m.ok()) return Fail(m.status());

  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(m->skeleton);
  const std::string profile = std::string(motion::BandaiProfile().name);

  if (args->Has("json")) {
    nlohmann::json j;
    j["file"] = path;
    j["frames"] = m->num_frames;
    j["fps"] = m->fps;
    j["duration_seconds"] = m->duration_seconds();
    j["channels"] = m->skeleton.num_channels();
    nlohmann::json joints = nlohmann::json::array();
    for (const motion::Joint& joint : m->skeleton.joints()) {
      joints.push_back({{"name", joint.name},
                        {"parent", joint.parent},
                        {"channels", ChannelList(joint.channels)},
                        {"end_site", joint.end_site.has_value()}});
    }
    j["joints"] = joints;
    j["model_profile"] = {{"name", profile}, {"matches", binding.ok()}};
    if (!binding.ok())
      j["model_profile"]["reason"] = binding.status().message();
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("%s\n", path.c_str());
  std::printf("  frames    %d at %.6g fps (%.3f s)\n", m->num_frames, m->fps,
              m->duration_seconds());
  std::printf("  joints    %d, %d channels per frame\n", m->num_joints(),
              m->skeleton.num_channels());
  for (int i = 0; i < m->num_joints(); ++i) {
    const motion::Joint& joint = m->skeleton.joint(i);
    int depth = 0;
    for (int p = joint.parent; p >= 0; p = m->skeleton.parent(p)) ++depth;
    std::printf("    %*s%-*s %s%s\n", 2 * depth, "", 24 - 2 * depth,
                joint.name.c_str(), ChannelList(joint.channels).c_str(),
                joint.end_site ? "  [End Site]" : "");
  }
  if (binding.ok()) {
    std::printf("  profile   matches %s (13 upper + 8 lower joints)\n",
                profile.c_str());
  } else {
    std::printf("  profile   does not match %s: %s\n", profile.c_str(),
                std::string(binding.status().message()).c_str());
  }
  return 0;
}

int RunConvert(int argc, char** argv) {
  const options::Command usage("gestyle convert",
                               "gestyle convert IN.bvh -o OUT.bvh [--fps N]",
                               {{.name = "out",
                                 .value_name = "OUT.bvh",
                                 .help = "output BVH path",
                                 .short_name = 'o'},
                                {.name = "fps",
                                 .value_name = "N",
                                 .help = "resample to this frame rate",
                                 .default_value = "the input's"}},
                               "IN.bvh");
  const absl::StatusOr<options::Values> args = usage.ParseArgv(argc, argv);
  if (std::optional<int> done = usage.ExitEarly(args)) return *done;
  std::optional<std::string> out = OutputPath(*args);
  if (args->positional().size() != 1 || !out) {
    return UsageError(
        absl::InvalidArgumentError("expected one input file and -o OUT.bvh"),
        usage);
  }
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(args->positional()[0]);
  if (!m.ok()) return Fail(m.status());
  if (args->Has("fps")) {
    absl::StatusOr<double> fps = args->GetDouble("fps", m->fps);
    if (!fps.ok()) return UsageError(fps.status(), usage);
    absl::StatusOr<motion::Motion> resampled = motion::Resample(*m, *fps);
    if (!resampled.ok()) return Fail(resampled.status());
    *m = *std::move(resampled);
  }
  if (absl::Status s = motion::WriteBvhFile(*m, *out); !s.ok()) return Fail(s);
  std::printf("wrote %s: %d frames at %.6g fps\n", out->c_str(), m->num_frames,
              m->fps);
  return 0;
}

}  // namespace gestyle::cli
