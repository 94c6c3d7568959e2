// `gestyle inspect` and `gestyle convert`.
#include <array>
#include <cstdio>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "commands.h"
#include "common.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rig.h"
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

// Rig joints folded into model joint k (between its rig joint and the
// deepest folded one), in hierarchy order.
std::vector<int> FoldedJoints(const motion::RigBinding& binding, int k) {
  std::vector<int> out;
  for (size_t j = 0; j < binding.model_joint_of.size(); ++j) {
    if (binding.model_joint_of[j] == k &&
        static_cast<int>(j) != binding.joint[k]) {
      out.push_back(static_cast<int>(j));
    }
  }
  return out;
}

std::vector<int> PassedThroughJoints(const motion::RigBinding& binding) {
  std::vector<int> out;
  for (size_t j = 0; j < binding.model_joint_of.size(); ++j) {
    if (binding.model_joint_of[j] < 0) out.push_back(static_cast<int>(j));
  }
  return out;
}

std::string UnitsLabel(motion::Units units) {
  return std::string(motion::UnitsName(units));
}

nlohmann::json RigJson(const motion::Skeleton& skeleton,
                       const absl::StatusOr<motion::RigInfo>& rig,
                       const motion::RigOptions& options) {
  if (!rig.ok()) {
    return {{"matches", false}, {"reason", rig.status().message()}};
  }
  const motion::RigBinding& b = rig->binding;
  const std::array<std::string_view, motion::kModelJoints> names =
      motion::ModelJointNames();
  nlohmann::json mapping = nlohmann::json::array();
  for (int k = 0; k < motion::kModelJoints; ++k) {
    nlohmann::json folded = nlohmann::json::array();
    for (int j : FoldedJoints(b, k)) folded.push_back(skeleton.joint(j).name);
    mapping.push_back(
        {{"model_joint", std::string(names[k])},
         {"rig_joint", b.joint[k] < 0
                           ? nlohmann::json(nullptr)
                           : nlohmann::json(skeleton.joint(b.joint[k]).name)},
         {"folded", folded}});
  }
  nlohmann::json passed = nlohmann::json::array();
  for (int j : PassedThroughJoints(b)) passed.push_back(skeleton.joint(j).name);
  return {
      {"matches", true},
      {"profile", b.profile},
      {"profile_source", RigProfileGiven(options) ? "given" : "detected"},
      {"is_model_rig", rig->is_model_rig},
      {"model_rest_pose", rig->model_rest_pose},
      {"units", UnitsLabel(rig->units)},
      {"units_source",
       std::string(RigSource(options.units != motion::Units::kAuto,
                             rig->units_detected))},
      {"up", std::string(motion::UpAxisName(rig->up))},
      {"up_source", std::string(RigSource(options.up != motion::UpAxis::kAuto,
                                          rig->up_detected))},
      {"rest_height", rig->rest_height},
      {"mapping", mapping},
      {"passed_through", passed},
      {"passed_through_count", passed.size()},
  };
}

void PrintRig(const motion::Skeleton& skeleton, const motion::RigInfo& rig,
              const motion::RigOptions& options) {
  const motion::RigBinding& b = rig.binding;
  std::printf("  rig       %s\n", RigSummary(rig, options).c_str());
  if (rig.is_model_rig) {
    std::printf("            the model's own rig: stylized as it is\n");
  } else if (rig.model_rest_pose) {
    std::printf(
        "            rest pose laid out as the model skeleton's: its joint "
        "frames are taken as the model's\n");
  } else {
    std::printf(
        "            rest pose %.4g %s tall; retargeted onto the model's "
        "skeleton and back\n",
        rig.rest_height, UnitsLabel(rig.units).c_str());
  }
  const std::vector<int> passed = PassedThroughJoints(b);
  int folded = 0;
  for (int k = 0; k < motion::kModelJoints; ++k) {
    folded += static_cast<int>(FoldedJoints(b, k).size());
  }
  std::printf(
      "  mapping   model joint -> rig joint (%d folded, %zu passed through)\n",
      folded, passed.size());
  const std::array<std::string_view, motion::kModelJoints> names =
      motion::ModelJointNames();
  for (int k = 0; k < motion::kModelJoints; ++k) {
    std::string folded_names;
    for (int j : FoldedJoints(b, k)) {
      absl::StrAppend(&folded_names, folded_names.empty() ? "" : ", ",
                      skeleton.joint(j).name);
    }
    std::printf("    %-14s -> %s%s\n", std::string(names[k]).c_str(),
                b.joint[k] < 0 ? "(absent: held at the reference pose)"
                               : skeleton.joint(b.joint[k]).name.c_str(),
                folded_names.empty()
                    ? ""
                    : absl::StrCat("  (folded: ", folded_names, ")").c_str());
  }
  std::string passed_names;
  for (int j : passed) {
    absl::StrAppend(&passed_names, passed_names.empty() ? "" : " ",
                    skeleton.joint(j).name);
  }
  std::printf("  passed    %zu joints keep their own motion%s%s\n",
              passed.size(), passed.empty() ? "" : ": ", passed_names.c_str());
}

}  // namespace

int RunInspect(int argc, char** argv) {
  const options::Command usage(
      "gestyle inspect",
      "gestyle inspect FILE.bvh [--json] [--rig auto|NAME|FILE.json] "
      "[--units auto|cm|m] [--up auto|y|z]",
      WithRigOptions(
          {{.name = "json", .help = "print a JSON object instead of text"}},
          "the clip's"),
      "FILE.bvh");
  const absl::StatusOr<options::Values> args = usage.ParseArgv(argc, argv);
  if (std::optional<int> done = usage.ExitEarly(args)) return *done;
  if (args->positional().size() != 1) {
    return UsageError(absl::InvalidArgumentError("expected one BVH file"),
                      usage);
  }
  bool usage_error = false;
  const absl::StatusOr<motion::RigOptions> rig_options =
      RigOptionsFromArgs(*args, &usage_error);
  if (!rig_options.ok()) {
    return usage_error ? UsageError(rig_options.status(), usage)
                       : Fail(rig_options.status());
  }
  const std::string& path = args->positional()[0];
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(path);
  if (!m.ok()) return Fail(m.status());

  absl::StatusOr<motion::ProfileBinding> binding =
      motion::ProfileBinding::Bind(m->skeleton);
  const std::string profile = std::string(motion::BandaiProfile().name);
  const absl::StatusOr<motion::RigInfo> rig =
      motion::DescribeRig(m->skeleton, *rig_options);
  // Whether a rig is detected is what inspect reports; one asked for that
  // does not fit is a failure too, once the report is out.
  auto finish = [&]() -> int {
    if (rig.ok() || !HasRigOptions(*args)) return 0;
    return Fail(absl::Status(rig.status().code(),
                             absl::StrCat(path, ": ", rig.status().message())));
  };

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
    j["rig"] = RigJson(m->skeleton, rig, *rig_options);
    std::cout << j.dump(2) << "\n";
    return finish();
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
  if (!rig.ok()) {
    std::printf("  rig       none: %s\n",
                std::string(rig.status().message()).c_str());
    std::fflush(stdout);
    return finish();
  }
  PrintRig(m->skeleton, *rig, *rig_options);
  return 0;
}

int RunConvert(int argc, char** argv) {
  // Resampling works on any skeleton; the rig is checked and shown so that
  // a clip can be vetted before it is streamed.
  const options::Command usage(
      "gestyle convert",
      "gestyle convert IN.bvh -o OUT.bvh [--fps N] [--rig auto|NAME|FILE.json] "
      "[--units auto|cm|m] [--up auto|y|z]",
      WithRigOptions({{.name = "out",
                       .value_name = "OUT.bvh",
                       .help = "output BVH path",
                       .short_name = 'o'},
                      {.name = "fps",
                       .value_name = "N",
                       .help = "resample to this frame rate",
                       .default_value = "the input's"}},
                     "the clip's"),
      "IN.bvh");
  const absl::StatusOr<options::Values> args = usage.ParseArgv(argc, argv);
  if (std::optional<int> done = usage.ExitEarly(args)) return *done;
  std::optional<std::string> out = OutputPath(*args);
  if (args->positional().size() != 1 || !out) {
    return UsageError(
        absl::InvalidArgumentError("expected one input file and -o OUT.bvh"),
        usage);
  }
  bool usage_error = false;
  const absl::StatusOr<motion::RigOptions> rig_options =
      RigOptionsFromArgs(*args, &usage_error);
  if (!rig_options.ok()) {
    return usage_error ? UsageError(rig_options.status(), usage)
                       : Fail(rig_options.status());
  }
  const std::string& in = args->positional()[0];
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(in);
  if (!m.ok()) return Fail(m.status());
  const absl::StatusOr<motion::RigInfo> rig =
      motion::DescribeRig(m->skeleton, *rig_options);
  if (!rig.ok() && HasRigOptions(*args)) {
    return Fail(absl::Status(rig.status().code(),
                             absl::StrCat(in, ": ", rig.status().message())));
  }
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
  if (rig.ok()) {
    std::printf("  rig       %s\n", RigSummary(*rig, *rig_options).c_str());
  } else {
    std::printf(
        "  rig       none of the built-in profiles fits (gestyle inspect "
        "says why; --rig FILE.json maps a rig of your own)\n");
  }
  return 0;
}

}  // namespace gestyle::cli
