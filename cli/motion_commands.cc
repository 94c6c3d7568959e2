// `gestyle inspect`, `gestyle convert` and `gestyle rig inspect`.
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
#include "gestyle/motion/rig_automap.h"
#include "gestyle/options/options.h"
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

// One BVH file and its rig options, as both inspect commands take them.
struct InspectInput {
  options::Values args;
  std::string path;
  motion::RigOptions rig;
  motion::Motion motion;
};

// Parses the arguments `program` ("gestyle inspect", "gestyle rig inspect")
// takes, a BVH file's rig options named for `whose` ("the clip's"), and
// fills `in`, or gives the exit code to return (help, a usage error, a file
// that does not read).
std::optional<int> ParseInspectInput(absl::string_view program,
                                     absl::string_view whose, int argc,
                                     char** argv, InspectInput* in) {
  const options::Command usage(
      std::string(program),
      absl::StrCat(std::string(program),
                   " FILE.bvh [--json] [--rig auto|NAME|FILE.json] "
                   "[--units auto|cm|m] [--up auto|y|z]"),
      WithRigOptions(
          {{.name = "json", .help = "print a JSON object instead of text"}},
          std::string(whose)),
      "FILE.bvh");
  absl::StatusOr<options::Values> args = usage.ParseArgv(argc, argv);
  if (std::optional<int> done = usage.ExitEarly(args)) return done;
  if (args->positional().size() != 1) {
    return UsageError(absl::InvalidArgumentError("expected one BVH file"),
                      usage);
  }
  bool usage_error = false;
  absl::StatusOr<motion::RigOptions> rig =
      RigOptionsFromArgs(*args, &usage_error);
  if (!rig.ok()) {
    return usage_error ? UsageError(rig.status(), usage) : Fail(rig.status());
  }
  in->path = args->positional()[0];
  absl::StatusOr<motion::Motion> m = motion::ReadBvhFile(in->path);
  if (!m.ok()) return Fail(m.status());
  in->args = *std::move(args);
  in->rig = *std::move(rig);
  in->motion = *std::move(m);
  return std::nullopt;
}

}  // namespace

int RunInspect(int argc, char** argv) {
  InspectInput in;
  if (std::optional<int> done =
          ParseInspectInput("gestyle inspect", "the clip's", argc, argv, &in)) {
    return *done;
  }
  const options::Values* args = &in.args;
  const motion::RigOptions* rig_options = &in.rig;
  const std::string& path = in.path;
  motion::Motion* m = &in.motion;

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
        "  rig       not mapped onto the model (gestyle rig inspect says "
        "why; --rig FILE.json maps a rig of your own)\n");
  }
  return 0;
}

namespace {

// How `gestyle rig inspect` reads one rig: the mapping in effect and, for
// the automatic one, what placed each joint.
struct RigReport {
  absl::StatusOr<motion::RigInfo> info;
  // The automatic mapping's reading: when it is the mapping in effect, or
  // when detection found none (then with its problems and best guess).
  std::optional<motion::RigAutoMap> automatic;
};

std::string UnitsWhy(const motion::RigInfo& info,
                     const motion::RigOptions& options) {
  if (options.units != motion::Units::kAuto) return "given";
  if (info.is_model_rig) return "the model's rig";
  if (info.model_rest_pose) {
    return info.units_detected
               ? "detected: the model's rest pose, 100 times smaller"
               : "the model's rest pose at its size";
  }
  return absl::StrFormat("detected: the rest pose stands %.4g units tall",
                         info.rest_height);
}

std::string UpWhy(const motion::RigInfo& info,
                  const motion::RigOptions& options) {
  if (options.up != motion::UpAxis::kAuto) return "given";
  if (info.is_model_rig) return "the model's rig";
  if (info.model_rest_pose) {
    return info.up_detected ? "detected: the model's rest pose turned Z up"
                            : "the model's rest pose";
  }
  return absl::StrCat(
      "detected: the rest pose's head is above its hips along +",
      info.up == motion::UpAxis::kZ ? "Z" : "Y");
}

std::string ProfileWhy(const motion::RigInfo& info,
                       const motion::RigOptions& options) {
  if (RigProfileGiven(options)) return "given";
  if (info.binding.profile == motion::kAutoRigProfile) {
    return "detected: no built-in profile's names fit; found by the "
           "hierarchy's shape and its names";
  }
  return "detected: a built-in profile's names";
}

// `gestyle rig inspect`'s text for a rig that is not mapped: why, and the
// automatic mapping `a`'s best guess when there is one. 1, the command's
// exit.
int PrintNotMapped(
    const motion::Skeleton& s, const RigReport& report,
    const motion::RigAutoMap* a,
    const std::array<std::string_view, motion::kModelJoints>& names) {
  std::printf("  rig         not mapped\n");
  if (a == nullptr) {
    std::printf("    %s\n",
                std::string(report.info.status().message()).c_str());
    return 1;
  }
  std::printf(
      "              no built-in profile's names fit, and the automatic "
      "mapping is not sure enough\n");
  std::printf("              (confidence %.2f, at least %.2f needed)\n",
              a->confidence_overall, motion::kMinRigMapConfidence);
  std::printf("  problems\n");
  for (const std::string& p : a->problems) std::printf("    %s\n", p.c_str());
  std::printf("  best guess  model joint -> file joint\n");
  for (int k = 0; k < motion::kModelJoints; ++k) {
    std::printf("    %-14s -> %-24s %.2f  %s\n", std::string(names[k]).c_str(),
                a->joint[k] < 0 ? "?" : s.joint(a->joint[k]).name.c_str(),
                a->confidence[k], a->evidence[k].c_str());
  }
  std::printf(
      "  profile     save this, fix the joints named above and pass it as "
      "--rig FILE.json:\n%s\n",
      motion::RigProfileJson(s, a->joint, "my-rig", true).c_str());
  return 1;
}

// The model joint -> file joint table of a mapped rig; `a` the automatic
// mapping's confidence and evidence, or null for a profile's names.
void PrintMapping(
    const motion::Skeleton& s, const motion::RigBinding& b,
    const motion::RigAutoMap* a,
    const std::array<std::string_view, motion::kModelJoints>& names) {
  std::printf("  mapping     model joint -> file joint  confidence  why\n");
  for (int k = 0; k < motion::kModelJoints; ++k) {
    if (b.joint[k] < 0 && b.legless() && b.absent_names[k].empty() &&
        !b.absent_names[k - 1].empty()) {
      std::printf(
          "    %-14s -> (none)  the rig has no legs and its profile no toes: "
          "the added legs end at the feet\n",
          std::string(names[k]).c_str());
      continue;
    }
    if (b.joint[k] < 0 && b.legless()) {
      // An upper-body rig: the legs are the model's (rig.h).
      std::printf(
          "    %-14s -> (none)  the rig has no legs: with --lower-body "
          "estimated (the default) the model's leg is added to the result as "
          "%s, with --lower-body content the result has none\n",
          std::string(names[k]).c_str(),
          b.absent_names[k].empty() ? std::string(names[k]).c_str()
                                    : b.absent_names[k].c_str());
      continue;
    }
    if (b.joint[k] < 0) {
      std::printf(
          "    %-14s -> (none)  the rig has no toe: the model holds it at its "
          "reference pose (the foot aims at the foot's End Site), nothing is "
          "written back\n",
          std::string(names[k]).c_str());
      continue;
    }
    std::string folded;
    for (int j : FoldedJoints(b, k)) {
      absl::StrAppend(&folded, folded.empty() ? "" : ", ", s.joint(j).name);
    }
    std::printf(
        "    %-14s -> %-24s %.2f  %s%s\n", std::string(names[k]).c_str(),
        s.joint(b.joint[k]).name.c_str(), a != nullptr ? a->confidence[k] : 1.0,
        a != nullptr ? a->evidence[k].c_str() : "name",
        folded.empty() ? "" : absl::StrCat("  (folded: ", folded, ")").c_str());
  }
}

// Every joint that plays no model joint: folded into the one above it
// (its rotation kept, the chain's change on the first joint) or passed
// through (its own motion kept).
void PrintSkipped(const motion::Skeleton& s, const motion::RigBinding& b) {
  int folded_count = 0;
  std::vector<int> skipped;
  for (int j = 0; j < s.num_joints(); ++j) {
    const int k = b.model_joint_of[j];
    if (k >= 0 && b.joint[k] == j) continue;
    folded_count += k >= 0;
    skipped.push_back(j);
  }
  std::printf(
      "  skipped     %zu joints: %d folded into a model joint above them, %zu "
      "passed through with their own motion\n",
      skipped.size(), folded_count, skipped.size() - folded_count);
  for (int j : skipped) {
    std::printf("    %-28s %s\n", s.joint(j).name.c_str(),
                motion::UnmappedJointReason(s, b, j).c_str());
  }
}

int PrintRigInspectText(const std::string& path, const motion::Skeleton& s,
                        const RigReport& report,
                        const motion::RigOptions& options) {
  const std::array<std::string_view, motion::kModelJoints> names =
      motion::ModelJointNames();
  std::printf("%s\n", path.c_str());
  std::printf("  joints      %d\n", s.num_joints());
  const motion::RigAutoMap* a =
      report.automatic.has_value() ? &*report.automatic : nullptr;
  if (!report.info.ok()) {
    return PrintNotMapped(s, report, a, names);
  }
  const motion::RigInfo& info = *report.info;
  const motion::RigBinding& b = info.binding;
  std::printf("  rig         %s (%s)\n", b.profile.c_str(),
              ProfileWhy(info, options).c_str());
  std::printf("  confidence  %.2f%s\n", b.confidence,
              a == nullptr ? " (a profile's names)" : "");
  if (a != nullptr) std::printf("  sides       %s\n", a->sides.c_str());
  std::printf("  units       %s (%s)\n",
              std::string(motion::UnitsName(info.units)).c_str(),
              UnitsWhy(info, options).c_str());
  std::printf("  up          %s (%s)\n",
              std::string(motion::UpAxisName(info.up)).c_str(),
              UpWhy(info, options).c_str());
  if (info.is_model_rig) {
    std::printf("  model       the model's own rig: stylized as it is\n");
  } else if (info.model_rest_pose) {
    std::printf(
        "  model       rest pose laid out as the model skeleton's: its joint "
        "frames are taken as the model's\n");
  } else {
    std::printf(
        "  model       retargeted onto the model's skeleton and back\n");
  }
  PrintMapping(s, b, a, names);
  PrintSkipped(s, b);
  std::printf("  profile     the mapping as a --rig FILE.json to edit:\n%s\n",
              motion::RigProfileJson(s, b.joint, "my-rig", true).c_str());
  return 0;
}

nlohmann::json RigInspectJson(const std::string& path,
                              const motion::Skeleton& s,
                              const RigReport& report,
                              const motion::RigOptions& options) {
  const std::array<std::string_view, motion::kModelJoints> names =
      motion::ModelJointNames();
  const motion::RigAutoMap* a =
      report.automatic.has_value() ? &*report.automatic : nullptr;
  nlohmann::json j;
  j["file"] = path;
  j["joints"] = s.num_joints();
  nlohmann::json rig;
  rig["matches"] = report.info.ok();
  const std::array<int, motion::kModelJoints> joint =
      report.info.ok() ? report.info->binding.joint
      : a != nullptr   ? a->joint
                       : std::array<int, motion::kModelJoints>{};
  if (!report.info.ok()) {
    rig["reason"] = report.info.status().message();
    if (a == nullptr) {
      j["rig"] = rig;
      return j;
    }
    rig["problems"] = a->problems;
    rig["confidence"] = a->confidence_overall;
  } else {
    const motion::RigInfo& info = *report.info;
    rig["profile"] = info.binding.profile;
    rig["profile_source"] = RigProfileGiven(options) ? "given" : "detected";
    rig["automatic"] = info.binding.profile == motion::kAutoRigProfile;
    rig["confidence"] = info.binding.confidence;
    rig["is_model_rig"] = info.is_model_rig;
    rig["model_rest_pose"] = info.model_rest_pose;
    rig["units"] = std::string(motion::UnitsName(info.units));
    rig["units_source"] = std::string(
        RigSource(options.units != motion::Units::kAuto, info.units_detected));
    rig["units_why"] = UnitsWhy(info, options);
    rig["up"] = std::string(motion::UpAxisName(info.up));
    rig["up_source"] = std::string(
        RigSource(options.up != motion::UpAxis::kAuto, info.up_detected));
    rig["up_why"] = UpWhy(info, options);
    rig["rest_height"] = info.rest_height;
  }
  if (a != nullptr) rig["sides"] = a->sides;
  nlohmann::json mapping = nlohmann::json::array();
  for (int k = 0; k < motion::kModelJoints; ++k) {
    nlohmann::json m;
    m["model_joint"] = std::string(names[k]);
    m["rig_joint"] = joint[k] < 0 ? nlohmann::json(nullptr)
                                  : nlohmann::json(s.joint(joint[k]).name);
    m["confidence"] = a != nullptr ? a->confidence[k] : 1.0;
    m["evidence"] = a != nullptr ? a->evidence[k] : "name";
    if (report.info.ok()) {
      nlohmann::json folded = nlohmann::json::array();
      for (int f : FoldedJoints(report.info->binding, k)) {
        folded.push_back(s.joint(f).name);
      }
      m["folded"] = folded;
    }
    mapping.push_back(m);
  }
  rig["mapping"] = mapping;
  if (report.info.ok()) {
    const motion::RigBinding& b = report.info->binding;
    nlohmann::json skipped = nlohmann::json::array();
    for (int p = 0; p < s.num_joints(); ++p) {
      const int k = b.model_joint_of[p];
      if (k >= 0 && b.joint[k] == p) continue;
      skipped.push_back({{"joint", s.joint(p).name},
                         {"folded", k >= 0},
                         {"reason", motion::UnmappedJointReason(s, b, p)}});
    }
    rig["skipped"] = skipped;
  }
  rig["profile_json"] =
      nlohmann::json::parse(motion::RigProfileJson(s, joint, "my-rig", false));
  j["rig"] = rig;
  return j;
}

int RunRigInspect(int argc, char** argv) {
  InspectInput in;
  if (std::optional<int> done = ParseInspectInput(
          "gestyle rig inspect", "the file's", argc, argv, &in)) {
    return *done;
  }
  const options::Values* args = &in.args;
  const motion::RigOptions* rig_options = &in.rig;
  const std::string& path = in.path;
  motion::Motion* m = &in.motion;
  const motion::Skeleton& s = m->skeleton;
  RigReport report;
  report.info = motion::DescribeRig(s, *rig_options);
  const bool automatic =
      report.info.ok()
          ? report.info->binding.profile == motion::kAutoRigProfile
          : !RigProfileGiven(*rig_options) &&
                report.info.status().code() == absl::StatusCode::kNotFound;
  if (automatic) report.automatic = motion::AutoMapRig(s);
  if (args->Has("json")) {
    std::cout << RigInspectJson(path, s, report, *rig_options).dump(2) << "\n";
    if (report.info.ok()) return 0;
    return Fail(
        absl::Status(report.info.status().code(),
                     absl::StrCat(path, ": ", report.info.status().message())));
  }
  const int code = PrintRigInspectText(path, s, report, *rig_options);
  std::fflush(stdout);
  return code;
}

}  // namespace

int RunRig(int argc, char** argv) {
  static constexpr options::Subcommand kRigCommands[] = {
      {"inspect", RunRigInspect,
       "how a BVH file's rig maps onto the model: the mapping, what is "
       "skipped and why, units, up axis, confidence"},
  };
  return options::Dispatch("gestyle rig",
                           "Rig tools: how a file's rig maps onto the model.",
                           kRigCommands, argc, argv);
}

}  // namespace gestyle::cli
