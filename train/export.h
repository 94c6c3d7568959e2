// Conversion between the libtorch modules and gestyle model files
// (gestyle/model/model.h). The trainer writes only files the runtime
// accepts: every export is validated by model::Model::FromTensorFile before
// it is written, and read back with model::Model::Load after.
#ifndef GESTYLE_TRAIN_EXPORT_H_
#define GESTYLE_TRAIN_EXPORT_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gestyle/model/model.h"
#include "gestyle/model/safetensors.h"
#include "gestyle/motion/representation.h"
#include "train/modules.h"

namespace gestyle::train {

struct ExportInfo {
  std::string provenance;
  std::string holdout_styles;  // comma-separated
};

// Every parameter of `net` under its module path, the reference pose and
// the metadata model.h requires.
model::TensorFile ToTensorFile(GestyleNet& net,
                               const motion::ReferencePose& reference,
                               const ExportInfo& info);

// ToTensorFile, validated by Model::FromTensorFile (the runtime's own
// checks), written atomically, and loaded back with Model::Load.
absl::StatusOr<model::Model> ExportModel(GestyleNet& net,
                                         const motion::ReferencePose& reference,
                                         const ExportInfo& info,
                                         const std::string& path);

// Copies the tensors of `file` whose names start with `prefix` ("" for all)
// into the parameters of `net` of the same names. InvalidArgument naming
// the tensor when one is missing or of another shape.
absl::Status LoadParameters(const model::TensorFile& file,
                            const std::string& prefix, GestyleNet& net);

}  // namespace gestyle::train

#endif  // GESTYLE_TRAIN_EXPORT_H_
