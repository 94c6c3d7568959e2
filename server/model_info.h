// Model description for GetModelInfo and the default stream skeleton.
#ifndef GESTYLE_SERVER_MODEL_INFO_H_
#define GESTYLE_SERVER_MODEL_INFO_H_

#include "absl/status/statusor.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/skeleton.h"
#include "gestyle/v1/gestyle.pb.h"

namespace gestyle::server {

// The skeleton streams use when they send none: the one the model's
// skeleton profile names. FailedPrecondition for an unknown profile.
absl::StatusOr<motion::Skeleton> ModelSkeleton(const model::Model& model);

void FillModelInfo(const model::Model& model, const motion::Skeleton& skeleton,
                   v1::ModelInfo* out);

}  // namespace gestyle::server

#endif  // GESTYLE_SERVER_MODEL_INFO_H_
