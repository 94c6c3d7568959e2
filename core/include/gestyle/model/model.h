// The gestyle model: auto-encoder, style transformer, per-joint reference
// pose and metadata, loaded from (and saved to) one safetensors file
// (DESIGN.md "Model file").
//
// Tensor names are the trainer's PyTorch module paths, float32:
//   ae.encoder.{0,1,2}.{weight,bias}   Conv1d [out, in, k], [out]
//   ae.upper.{0,1,2}.{weight,bias}     (0 after the first upsample, 1 after
//   ae.lower.{0,1,2}.{weight,bias}      the second, 2 the final k1 conv)
//   te.cls [64]
//   te.norm.{weight,bias} [64]         (one LayerNorm per block)
//   te.attn.{q,k,v,out}.{weight,bias}  Linear [64, 64], [64]
//   te.mlp.{0,2}.{weight,bias}
//   td.norm.*, td.attn.{q,k,v,out}.*, td.mlp.{0,2}.*
//   reference.upper [13, 4], reference.lower [8, 4]   quaternions (w, x, y, z)
//   style_code.neutral_speed [13]      optional: the style code's neutral
//                                      speeds (style_code.h), >= 0
// Metadata (__metadata__, all strings): format = "gestyle-model",
// version = "1", skeleton = "bandai-namco-1", joints_upper / joints_lower
// (comma-separated joint names in channel order), fps = "60", omega = "20",
// dz = "16", w = "4", h = "2", dg = "64", provenance (free text, e.g. the
// training run), holdout_styles (comma-separated styles held out of
// training; may be empty), geometry = "centered" or "causal" (optional,
// absent: centered; config.h Geometry: the real-time model is causal).
//
// The loader refuses, with InvalidArgument naming the tensor or key: a
// missing or unexpected tensor, a shape other than the expected one (both
// shapes in the message), a non-finite value, a reference quaternion that is
// not unit length, and any format / version / skeleton / joint list /
// hyper-parameter other than the ones above.
//
// A Model is immutable after construction and move-only; share it by
// const reference or shared_ptr<const Model>.
#ifndef GESTYLE_MODEL_MODEL_H_
#define GESTYLE_MODEL_MODEL_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gestyle/model/autoencoder.h"
#include "gestyle/model/config.h"
#include "gestyle/model/layers.h"
#include "gestyle/model/safetensors.h"
#include "gestyle/model/style_code.h"
#include "gestyle/model/transformer.h"
#include "gestyle/motion/representation.h"

namespace gestyle::model {

inline constexpr char kModelFormat[] = "gestyle-model";
inline constexpr char kModelVersion[] = "1";
inline constexpr char kSkeletonName[] = "bandai-namco-1";

struct ModelMetadata {
  std::string version = kModelVersion;
  std::string skeleton = kSkeletonName;
  std::vector<std::string> joints_upper;  // kUpperJoints names, Hips first
  std::vector<std::string> joints_lower;  // kLowerJoints names
  int fps = kModelFps;
  int omega = kOmega;
  std::string provenance;
  std::string holdout_styles;  // comma-separated, may be empty
  Geometry geometry = Geometry::kCentered;
};

// "centered", "causal" (the metadata value).
const char* GeometryName(Geometry geometry);

class Model {
 public:
  // Reads, validates and loads a model file; id() = ModelId of its tensors
  // and metadata (safetensors.h: not of its provenance text).
  // NotFound when the file does not exist.
  static absl::StatusOr<Model> Load(const std::string& path);
  // Validates and loads a parsed model file; `id` becomes id().
  static absl::StatusOr<Model> FromTensorFile(const TensorFile& file,
                                              std::string id);
  // A model with deterministic pseudo-random weights (identical for a seed on
  // every platform and run; different seeds differ): PyTorch-style uniform
  // +-1/sqrt(fan_in) for weights and biases, LayerNorm 1 / 0, CLS uniform
  // +-1, identity reference pose. id() = ModelId of its file.
  static Model RandomInit(uint64_t seed,
                          Geometry geometry = Geometry::kCentered);

  TensorFile ToTensorFile() const;
  // This model with `speed` (kUpperJoints) as its style code's neutral
  // speeds (replacing any) and `provenance`; its id is the hash of the new
  // file. The loader's errors for a bad `speed`.
  absl::StatusOr<Model> WithNeutralSpeed(const Eigen::VectorXf& speed,
                                         std::string provenance) const;
  absl::Status Save(const std::string& path) const;

  Model(Model&&) = default;
  Model& operator=(Model&&) = default;
  Model(const Model&) = delete;
  Model& operator=(const Model&) = delete;

  const std::string& id() const { return id_; }
  const ModelMetadata& metadata() const { return metadata_; }
  Geometry geometry() const { return metadata_.geometry; }
  const Encoder& encoder() const { return *encoder_; }
  const Decoder& upper_decoder() const { return *upper_; }
  const Decoder& lower_decoder() const { return *lower_; }
  const StyleTransformer& transformer() const { return *transformer_; }
  const motion::ReferencePose& reference() const { return *reference_; }
  // The style code's neutral speeds; absent: no style code (models trained
  // before it, the paper's recipe).
  const std::optional<Eigen::VectorXf>& neutral_speed() const {
    return neutral_;
  }

  int64_t AutoencoderParameterCount() const;
  int64_t ParameterCount() const;  // kModelParams

 private:
  Model() = default;
  friend struct ModelBuilder;

  std::string id_;
  ModelMetadata metadata_;
  // Behind pointers so that moving a Model never moves the layers (views and
  // workspaces made from them stay valid).
  std::unique_ptr<Encoder> encoder_;
  std::unique_ptr<Decoder> upper_;
  std::unique_ptr<Decoder> lower_;
  std::unique_ptr<StyleTransformer> transformer_;
  std::unique_ptr<motion::ReferencePose> reference_;
  std::optional<Eigen::VectorXf> neutral_;
};

}  // namespace gestyle::model

#endif  // GESTYLE_MODEL_MODEL_H_
