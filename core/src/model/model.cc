#include "gestyle/model/model.h"

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <optional>
#include <set>
#include <system_error>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/string_view.h"

namespace gestyle::model {
namespace {

std::string ShapeString(const std::vector<int64_t>& shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ", "), "]");
}

// Mutable pieces of a model while it is being built.
struct Parts {
  explicit Parts(Geometry g)
      : encoder(g), upper(Decoder::Upper(g)), lower(Decoder::Lower(g)) {}
  Encoder encoder;
  Decoder upper;
  Decoder lower;
  Vec cls = Vec::Zero(kTokenDim);
  BlockParams te;
  BlockParams td;
};

Conv1d& LayerOf(Encoder& e, int i) { return e.mutable_layer(i); }
const Conv1d& LayerOf(const Encoder& e, int i) { return e.layer(i); }
Conv1d& LayerOf(Decoder& d, int i) { return d.mutable_layer(i); }
const Conv1d& LayerOf(const Decoder& d, int i) { return d.layer(i); }

// The one list of parameter tensors, in file order, for loading, saving and
// random initialisation alike. V has Conv, Linear, Norm and Vector members
// taking (name, module).
template <typename BlockT, typename V>
void VisitBlock(const std::string& prefix, BlockT& b, V& v) {
  v.Norm(prefix + ".norm", b.norm);
  v.Linear(prefix + ".attn.q", b.q);
  v.Linear(prefix + ".attn.k", b.k);
  v.Linear(prefix + ".attn.v", b.v);
  v.Linear(prefix + ".attn.out", b.out);
  v.Linear(prefix + ".mlp.0", b.mlp0);
  v.Linear(prefix + ".mlp.2", b.mlp2);
}

template <typename EncoderT, typename DecoderT, typename VecT, typename BlockT,
          typename V>
void VisitModules(EncoderT& encoder, DecoderT& upper, DecoderT& lower,
                  VecT& cls, BlockT& te, BlockT& td, V& v) {
  for (int i = 0; i < 3; ++i) {
    v.Conv(absl::StrCat("ae.encoder.", i), LayerOf(encoder, i));
  }
  for (int i = 0; i < 3; ++i) {
    v.Conv(absl::StrCat("ae.upper.", i), LayerOf(upper, i));
  }
  for (int i = 0; i < 3; ++i) {
    v.Conv(absl::StrCat("ae.lower.", i), LayerOf(lower, i));
  }
  v.Vector("te.cls", cls);
  VisitBlock("te", te, v);
  VisitBlock("td", td, v);
}

constexpr char kReferenceUpper[] = "reference.upper";
constexpr char kReferenceLower[] = "reference.lower";
// Optional: the style code's neutral speeds (style_code.h).
constexpr char kNeutralSpeed[] = "style_code.neutral_speed";

std::vector<std::string> ProfileUpper() {
  const auto& p = motion::BandaiProfile();
  return std::vector<std::string>(p.upper.begin(), p.upper.end());
}
std::vector<std::string> ProfileLower() {
  const auto& p = motion::BandaiProfile();
  return std::vector<std::string>(p.lower.begin(), p.lower.end());
}

// Reads tensors into modules, checking names and shapes.
class Loader {
 public:
  Loader(const TensorFile& file, absl::string_view source)
      : file_(file), source_(source) {}

  void Conv(const std::string& name, Conv1d& conv) {
    std::vector<float> w;
    if (Take(name + ".weight", conv.torch_weight_shape(), &w)) {
      conv.SetTorchWeight(w);
    }
    Take(name + ".bias", {conv.out_channels()}, &conv.mutable_bias());
  }
  void Linear(const std::string& name, model::Linear& linear) {
    std::vector<float> w;
    if (Take(name + ".weight", linear.torch_weight_shape(), &w)) {
      linear.SetTorchWeight(w);
    }
    Take(name + ".bias", {linear.out_features()}, &linear.mutable_bias());
  }
  void Norm(const std::string& name, LayerNorm& norm) {
    Take(name + ".weight", {norm.dim()}, &norm.mutable_weight());
    Take(name + ".bias", {norm.dim()}, &norm.mutable_bias());
  }
  void Vector(const std::string& name, Vec& v) {
    Take(name, {static_cast<int64_t>(v.size())}, &v);
  }

  // Reference quaternions [joints, 4] as (w, x, y, z), unit length.
  template <size_t N>
  void Quaternions(const std::string& name,
                   std::array<Eigen::Quaterniond, N>& out) {
    std::vector<float> q;
    if (!Take(name, {static_cast<int64_t>(N), 4}, &q)) return;
    for (size_t j = 0; j < N; ++j) {
      Eigen::Quaterniond r(q[4 * j], q[4 * j + 1], q[4 * j + 2], q[4 * j + 3]);
      const double norm = r.norm();
      if (std::abs(norm - 1.0) > 1e-3) {
        Fail(absl::StrCat("tensor '", name, "' row ", j,
                          " is not a unit quaternion (norm ", norm, ")"));
        return;
      }
      out[j] = r.normalized();
    }
  }

  // Whether the file holds `name` (an optional tensor); Take it if so.
  bool Has(const std::string& name) const {
    return file_.tensors.contains(name);
  }

  // After every expected tensor was taken: refuse the rest.
  void RefuseUnexpected() {
    for (const auto& [name, tensor] : file_.tensors) {
      if (taken_.count(name) == 0) {
        Fail(absl::StrCat("unexpected tensor '", name, "' of shape ",
                          ShapeString(tensor.shape)));
        return;
      }
    }
  }

  const absl::Status& status() const { return status_; }

 private:
  void Fail(const std::string& message) {
    if (status_.ok()) {
      status_ = absl::InvalidArgumentError(
          absl::StrCat("model ", source_, ": ", message));
    }
  }

  const Tensor* Find(const std::string& name,
                     const std::vector<int64_t>& shape) {
    if (!status_.ok()) return nullptr;
    taken_.insert(name);
    const auto it = file_.tensors.find(name);
    if (it == file_.tensors.end()) {
      Fail(absl::StrCat("missing tensor '", name, "' (expected shape ",
                        ShapeString(shape), ")"));
      return nullptr;
    }
    const Tensor& t = it->second;
    if (t.shape != shape) {
      Fail(absl::StrCat("tensor '", name, "' has shape ", ShapeString(t.shape),
                        ", expected ", ShapeString(shape)));
      return nullptr;
    }
    if (static_cast<int64_t>(t.data.size()) != t.numel()) {
      Fail(absl::StrCat("tensor '", name, "' holds ", t.data.size(),
                        " values for shape ", ShapeString(t.shape)));
      return nullptr;
    }
    for (size_t i = 0; i < t.data.size(); ++i) {
      if (!std::isfinite(t.data[i])) {
        Fail(absl::StrCat("tensor '", name, "' element ", i, " is not finite"));
        return nullptr;
      }
    }
    return &t;
  }

  bool Take(const std::string& name, const std::vector<int64_t>& shape,
            std::vector<float>* out) {
    const Tensor* t = Find(name, shape);
    if (t == nullptr) return false;
    *out = t->data;
    return true;
  }
  bool Take(const std::string& name, const std::vector<int64_t>& shape,
            Vec* out) {
    const Tensor* t = Find(name, shape);
    if (t == nullptr) return false;
    *out = Eigen::Map<const Vec>(t->data.data(),
                                 static_cast<Eigen::Index>(t->data.size()));
    return true;
  }

  const TensorFile& file_;
  std::string source_;
  std::set<std::string> taken_;
  absl::Status status_;
};

// Writes modules to tensors.
class Saver {
 public:
  explicit Saver(TensorFile* file) : file_(file) {}

  void Conv(const std::string& name, const Conv1d& conv) {
    Put(name + ".weight", conv.torch_weight_shape(), conv.TorchWeight());
    Put(name + ".bias", conv.bias());
  }
  void Linear(const std::string& name, const model::Linear& linear) {
    Put(name + ".weight", linear.torch_weight_shape(), linear.TorchWeight());
    Put(name + ".bias", linear.bias());
  }
  void Norm(const std::string& name, const LayerNorm& norm) {
    Put(name + ".weight", norm.weight());
    Put(name + ".bias", norm.bias());
  }
  void Vector(const std::string& name, const Vec& v) { Put(name, v); }

  template <size_t N>
  void Quaternions(const std::string& name,
                   const std::array<Eigen::Quaterniond, N>& q) {
    std::vector<float> data;
    data.reserve(4 * N);
    for (const Eigen::Quaterniond& r : q) {
      data.push_back(static_cast<float>(r.w()));
      data.push_back(static_cast<float>(r.x()));
      data.push_back(static_cast<float>(r.y()));
      data.push_back(static_cast<float>(r.z()));
    }
    Put(name, {static_cast<int64_t>(N), 4}, std::move(data));
  }

 private:
  void Put(const std::string& name, std::vector<int64_t> shape,
           std::vector<float> data) {
    Tensor t;
    t.shape = std::move(shape);
    t.data = std::move(data);
    file_->tensors[name] = std::move(t);
  }
  void Put(const std::string& name, const Vec& v) {
    Put(name, {static_cast<int64_t>(v.size())},
        std::vector<float>(v.data(), v.data() + v.size()));
  }

  TensorFile* file_;
};

// splitmix64 (Steele, Lea, Flood 2014): a portable, seedable generator whose
// output is fixed by the algorithm, unlike std:: distributions.
class SplitMix64 {
 public:
  explicit SplitMix64(uint64_t seed) : state_(seed) {}
  uint64_t Next() {
    uint64_t z = (state_ += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  // Uniform in [-bound, bound); every step is exact IEEE arithmetic.
  float Uniform(double bound) {
    const double u = static_cast<double>(Next() >> 11) * 0x1.0p-53;
    return static_cast<float>((2.0 * u - 1.0) * bound);
  }

 private:
  uint64_t state_;
};

// PyTorch's default initialisation bounds (kaiming_uniform(a=sqrt(5)) for
// weights, and the same 1/sqrt(fan_in) for biases).
class Randomizer {
 public:
  explicit Randomizer(uint64_t seed) : rng_(seed) {}

  void Conv(const std::string&, Conv1d& conv) {
    const double bound =
        1.0 /
        std::sqrt(static_cast<double>(conv.in_channels() * conv.kernel()));
    std::vector<float> w(static_cast<size_t>(conv.weight().size()));
    for (float& x : w) x = rng_.Uniform(bound);
    conv.SetTorchWeight(w);
    for (Eigen::Index i = 0; i < conv.bias().size(); ++i) {
      conv.mutable_bias()[i] = rng_.Uniform(bound);
    }
  }
  void Linear(const std::string&, model::Linear& linear) {
    const double bound =
        1.0 / std::sqrt(static_cast<double>(linear.in_features()));
    std::vector<float> w(static_cast<size_t>(linear.weight().size()));
    for (float& x : w) x = rng_.Uniform(bound);
    linear.SetTorchWeight(w);
    for (Eigen::Index i = 0; i < linear.bias().size(); ++i) {
      linear.mutable_bias()[i] = rng_.Uniform(bound);
    }
  }
  void Norm(const std::string&, LayerNorm& norm) {
    norm.mutable_weight().setOnes();
    norm.mutable_bias().setZero();
  }
  void Vector(const std::string&, Vec& v) {
    for (Eigen::Index i = 0; i < v.size(); ++i) v[i] = rng_.Uniform(1.0);
  }

 private:
  SplitMix64 rng_;
};

absl::Status CheckMetadata(const std::map<std::string, std::string>& metadata,
                           absl::string_view source) {
  const std::vector<std::pair<std::string, std::string>> expected = {
      {"format", kModelFormat},
      {"version", kModelVersion},
      {"skeleton", kSkeletonName},
      {"joints_upper", absl::StrJoin(ProfileUpper(), ",")},
      {"joints_lower", absl::StrJoin(ProfileLower(), ",")},
      {"fps", absl::StrCat(kModelFps)},
      {"omega", absl::StrCat(kOmega)},
      {"dz", absl::StrCat(kLatentDim)},
      {"w", absl::StrCat(kTokenLatents)},
      {"h", absl::StrCat(kTokenStride)},
      {"dg", absl::StrCat(kTokenDim)},
  };
  for (const auto& [key, value] : expected) {
    const auto it = metadata.find(key);
    if (it == metadata.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("model ", source, ": metadata lacks '", key,
                       "' (expected \"", value, "\")"));
    }
    if (it->second != value) {
      return absl::InvalidArgumentError(
          absl::StrCat("model ", source, ": metadata '", key, "' is \"",
                       it->second, "\", expected \"", value, "\""));
    }
  }
  return absl::OkStatus();
}

std::string MetadataOr(const std::map<std::string, std::string>& metadata,
                       const std::string& key) {
  const auto it = metadata.find(key);
  return it == metadata.end() ? std::string() : it->second;
}

// The optional "geometry" key: absent (every file before the causal
// geometry) is the paper's.
absl::StatusOr<Geometry> GeometryOf(
    const std::map<std::string, std::string>& metadata,
    absl::string_view source) {
  const std::string value = MetadataOr(metadata, "geometry");
  if (value.empty() || value == GeometryName(Geometry::kCentered)) {
    return Geometry::kCentered;
  }
  if (value == GeometryName(Geometry::kCausal)) return Geometry::kCausal;
  return absl::InvalidArgumentError(
      absl::StrCat("model ", source, ": metadata 'geometry' is \"", value,
                   "\", expected \"centered\" or \"causal\""));
}

}  // namespace

const char* GeometryName(Geometry geometry) {
  return geometry == Geometry::kCausal ? "causal" : "centered";
}

// Builds Models from Parts; a friend of Model.
struct ModelBuilder {
  static Model Assemble(Parts parts, motion::ReferencePose reference,
                        ModelMetadata metadata, std::string id) {
    Model m;
    m.id_ = std::move(id);
    m.metadata_ = std::move(metadata);
    m.encoder_ = std::make_unique<Encoder>(std::move(parts.encoder));
    m.upper_ = std::make_unique<Decoder>(std::move(parts.upper));
    m.lower_ = std::make_unique<Decoder>(std::move(parts.lower));
    m.transformer_ = std::make_unique<StyleTransformer>(
        StyleEncoder(std::move(parts.te), std::move(parts.cls)),
        StyleDecoder(std::move(parts.td)));
    m.reference_ = std::make_unique<motion::ReferencePose>(reference);
    return m;
  }

  static absl::StatusOr<Model> FromFile(const TensorFile& file, std::string id,
                                        absl::string_view source) {
    absl::Status s = CheckMetadata(file.metadata, source);
    if (!s.ok()) return s;
    absl::StatusOr<Geometry> geometry = GeometryOf(file.metadata, source);
    if (!geometry.ok()) return geometry.status();
    Parts parts(*geometry);
    motion::ReferencePose reference = motion::ReferencePose::Identity();
    Loader loader(file, source);
    VisitModules(parts.encoder, parts.upper, parts.lower, parts.cls, parts.te,
                 parts.td, loader);
    loader.Quaternions(kReferenceUpper, reference.upper);
    loader.Quaternions(kReferenceLower, reference.lower);
    std::optional<Eigen::VectorXf> neutral;
    if (loader.Has(kNeutralSpeed)) {
      neutral = Eigen::VectorXf::Zero(motion::kUpperJoints);
      loader.Vector(kNeutralSpeed, *neutral);
      if (loader.status().ok() && (neutral->array() < 0).any()) {
        return absl::InvalidArgumentError(
            absl::StrCat("model ", source, ": tensor '", kNeutralSpeed,
                         "' holds a negative speed"));
      }
    }
    loader.RefuseUnexpected();
    if (!loader.status().ok()) return loader.status();

    ModelMetadata metadata;
    metadata.joints_upper = ProfileUpper();
    metadata.joints_lower = ProfileLower();
    metadata.provenance = MetadataOr(file.metadata, "provenance");
    metadata.holdout_styles = MetadataOr(file.metadata, "holdout_styles");
    metadata.geometry = *geometry;
    Model m = Assemble(std::move(parts), reference, std::move(metadata),
                       std::move(id));
    m.neutral_ = std::move(neutral);
    return m;
  }
};

absl::StatusOr<Model> Model::Load(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return absl::NotFoundError(
        absl::StrCat("model file '", path, "' does not exist"));
  }
  if (!std::filesystem::is_regular_file(path, ec)) {
    return absl::InvalidArgumentError(
        absl::StrCat("model file '", path, "' is not a regular file"));
  }
  const uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) {
    return absl::InvalidArgumentError(absl::StrCat(
        "model file '", path, "': cannot read its size: ", ec.message()));
  }
  if (size > kMaxFileBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("model file '", path, "' has ", size,
                     " bytes, more than the limit of ", kMaxFileBytes));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::InvalidArgumentError(
        absl::StrCat("model file '", path, "' cannot be opened"));
  }
  std::string bytes(static_cast<size_t>(size), '\0');
  in.read(bytes.data(), static_cast<std::streamsize>(size));
  if (in.gcount() != static_cast<std::streamsize>(size)) {
    return absl::InvalidArgumentError(
        absl::StrCat("model file '", path, "': short read"));
  }
  absl::StatusOr<TensorFile> file = ParseSafetensors(bytes, path);
  if (!file.ok()) return file.status();
  return ModelBuilder::FromFile(*file, ModelId(*file), path);
}

absl::StatusOr<Model> Model::FromTensorFile(const TensorFile& file,
                                            std::string id) {
  const std::string source = absl::StrCat("<", id, ">");
  return ModelBuilder::FromFile(file, std::move(id), source);
}

Model Model::RandomInit(uint64_t seed, Geometry geometry) {
  Parts parts(geometry);
  Randomizer randomizer(seed);
  VisitModules(parts.encoder, parts.upper, parts.lower, parts.cls, parts.te,
               parts.td, randomizer);
  ModelMetadata metadata;
  metadata.joints_upper = ProfileUpper();
  metadata.joints_lower = ProfileLower();
  metadata.provenance = absl::StrCat("RandomInit(seed=", seed, ")");
  metadata.geometry = geometry;
  Model m = ModelBuilder::Assemble(std::move(parts),
                                   motion::ReferencePose::Identity(),
                                   std::move(metadata), "");
  m.id_ = ModelId(m.ToTensorFile());
  return m;
}

TensorFile Model::ToTensorFile() const {
  TensorFile file;
  Saver saver(&file);
  const StyleEncoder& te = transformer_->encoder();
  const StyleDecoder& td = transformer_->decoder();
  const Encoder& encoder = *encoder_;
  const Decoder& upper = *upper_;
  const Decoder& lower = *lower_;
  VisitModules(encoder, upper, lower, te.cls(), te.block(), td.block(), saver);
  saver.Quaternions(kReferenceUpper, reference_->upper);
  saver.Quaternions(kReferenceLower, reference_->lower);
  if (neutral_.has_value()) saver.Vector(kNeutralSpeed, *neutral_);
  file.metadata = {
      {"format", kModelFormat},
      {"version", metadata_.version},
      {"skeleton", metadata_.skeleton},
      {"joints_upper", absl::StrJoin(metadata_.joints_upper, ",")},
      {"joints_lower", absl::StrJoin(metadata_.joints_lower, ",")},
      {"fps", absl::StrCat(metadata_.fps)},
      {"omega", absl::StrCat(metadata_.omega)},
      {"dz", absl::StrCat(kLatentDim)},
      {"w", absl::StrCat(kTokenLatents)},
      {"h", absl::StrCat(kTokenStride)},
      {"dg", absl::StrCat(kTokenDim)},
      {"provenance", metadata_.provenance},
      {"holdout_styles", metadata_.holdout_styles},
  };
  // Only when not the paper's: files (and ids) from before it are unchanged.
  if (metadata_.geometry != Geometry::kCentered) {
    file.metadata["geometry"] = GeometryName(metadata_.geometry);
  }
  return file;
}

absl::StatusOr<Model> Model::WithNeutralSpeed(const Eigen::VectorXf& speed,
                                              std::string provenance) const {
  TensorFile file = ToTensorFile();
  file.metadata["provenance"] = std::move(provenance);
  Saver saver(&file);
  saver.Vector(kNeutralSpeed, speed);
  return ModelBuilder::FromFile(file, ModelId(file), "<with style code>");
}

absl::Status Model::Save(const std::string& path) const {
  return WriteSafetensorsFile(ToTensorFile(), path);
}

int64_t Model::AutoencoderParameterCount() const {
  return encoder_->ParameterCount() + upper_->ParameterCount() +
         lower_->ParameterCount();
}

int64_t Model::ParameterCount() const {
  return AutoencoderParameterCount() + transformer_->ParameterCount();
}

}  // namespace gestyle::model
