#include "model_info.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "gestyle/model/config.h"
#include "gestyle/motion/reference_skeleton.h"
#include "gestyle/motion/rig.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle::server {

absl::StatusOr<motion::Skeleton> ModelSkeleton(const model::Model& model) {
  if (model.metadata().skeleton != model::kSkeletonName) {
    return absl::FailedPreconditionError(
        absl::StrCat("model skeleton '", model.metadata().skeleton,
                     "' has no built-in reference skeleton"));
  }
  return motion::BandaiReferenceSkeleton();
}

void FillModelInfo(const model::Model& model, const motion::Skeleton& skeleton,
                   v1::ModelInfo* out) {
  const model::ModelMetadata& m = model.metadata();
  out->set_model_id(model.id());
  out->set_version(m.version);
  out->set_skeleton(m.skeleton);
  for (const motion::Joint& j : skeleton.joints()) out->add_joint_names(j.name);
  for (const std::string& j : m.joints_upper) out->add_upper_joints(j);
  for (const std::string& j : m.joints_lower) out->add_lower_joints(j);
  out->set_model_fps(m.fps);
  out->set_omega(m.omega);
  out->set_max_lookahead_tokens(model::kMaxLookahead);
  out->set_parameters(model.ParameterCount());
  out->set_provenance(m.provenance);
  for (absl::string_view s :
       absl::StrSplit(m.holdout_styles, ',', absl::SkipEmpty())) {
    out->add_holdout_styles(std::string(s));
  }
  for (int f = 0; f <= model::kMaxLookahead; ++f) {
    out->add_latency_frames_by_lookahead(
        stylize::ModelLatencyFrames(f, model.geometry()));
    out->add_latency_frames_at_30fps_by_lookahead(
        stylize::InputLatencyFrames(f, 30.0, model.geometry()));
  }
  out->set_geometry(model::GeometryName(model.geometry()));
  out->set_default_strength(stylize::kDefaultStrength);
  for (const motion::RigProfile& p : motion::BuiltinRigProfiles()) {
    out->add_rig_profiles(p.name);
  }
}

}  // namespace gestyle::server
