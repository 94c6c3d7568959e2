#include "train/export.h"

#include <set>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "gestyle/model/config.h"

namespace gestyle::train {
namespace {

std::string ShapeString(const std::vector<int64_t>& shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ", "), "]");
}

template <size_t N>
model::Tensor QuaternionTensor(const std::array<Eigen::Quaterniond, N>& q) {
  model::Tensor t;
  t.shape = {static_cast<int64_t>(N), 4};
  for (const Eigen::Quaterniond& r : q) {
    t.data.push_back(static_cast<float>(r.w()));
    t.data.push_back(static_cast<float>(r.x()));
    t.data.push_back(static_cast<float>(r.y()));
    t.data.push_back(static_cast<float>(r.z()));
  }
  return t;
}

template <size_t N>
std::string JoinNames(const std::array<std::string_view, N>& names) {
  std::string out;
  for (std::string_view name : names) {
    if (!out.empty()) out += ',';
    out.append(name.data(), name.size());
  }
  return out;
}

}  // namespace

model::TensorFile ToTensorFile(GestyleNet& net,
                               const motion::ReferencePose& reference,
                               const ExportInfo& info) {
  model::TensorFile file;
  for (const auto& item : net->named_parameters(/*recurse=*/true)) {
    const torch::Tensor value =
        item.value().detach().contiguous().to(torch::kFloat32);
    model::Tensor t;
    t.shape = value.sizes().vec();
    const float* data = value.data_ptr<float>();
    t.data.assign(data, data + value.numel());
    file.tensors[item.key()] = std::move(t);
  }
  file.tensors["reference.upper"] = QuaternionTensor(reference.upper);
  file.tensors["reference.lower"] = QuaternionTensor(reference.lower);
  const motion::SkeletonProfile& profile = motion::BandaiProfile();
  file.metadata = {
      {"format", model::kModelFormat},
      {"version", model::kModelVersion},
      {"skeleton", model::kSkeletonName},
      {"joints_upper", JoinNames(profile.upper)},
      {"joints_lower", JoinNames(profile.lower)},
      {"fps", absl::StrCat(model::kModelFps)},
      {"omega", absl::StrCat(model::kOmega)},
      {"dz", absl::StrCat(model::kLatentDim)},
      {"w", absl::StrCat(model::kTokenLatents)},
      {"h", absl::StrCat(model::kTokenStride)},
      {"dg", absl::StrCat(model::kTokenDim)},
      {"provenance", info.provenance},
      {"holdout_styles", info.holdout_styles},
  };
  // As model::Model::ToTensorFile: only when not the paper's.
  if (net->geometry() != model::Geometry::kCentered) {
    file.metadata["geometry"] = model::GeometryName(net->geometry());
  }
  return file;
}

absl::StatusOr<model::Model> ExportModel(GestyleNet& net,
                                         const motion::ReferencePose& reference,
                                         const ExportInfo& info,
                                         const std::string& path) {
  const model::TensorFile file = ToTensorFile(net, reference, info);
  if (absl::StatusOr<model::Model> check =
          model::Model::FromTensorFile(file, "export");
      !check.ok()) {
    return absl::InternalError(
        absl::StrCat("refusing to write '", path,
                     "': the runtime rejects the exported model: ",
                     check.status().message()));
  }
  if (absl::Status s = model::WriteSafetensorsFile(file, path); !s.ok()) {
    return s;
  }
  return model::Model::Load(path);
}

absl::Status LoadParameters(const model::TensorFile& file,
                            const std::string& prefix, GestyleNet& net) {
  torch::NoGradGuard no_grad;
  std::set<std::string> loaded;
  for (auto& item : net->named_parameters(/*recurse=*/true)) {
    const std::string& name = item.key();
    if (!absl::StartsWith(name, prefix)) continue;
    torch::Tensor& param = item.value();
    const auto it = file.tensors.find(name);
    if (it == file.tensors.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("model file lacks tensor '", name, "'"));
    }
    const std::vector<int64_t> expected = param.sizes().vec();
    const model::Tensor& t = it->second;
    if (t.shape != expected ||
        static_cast<int64_t>(t.data.size()) != param.numel()) {
      return absl::InvalidArgumentError(
          absl::StrCat("tensor '", name, "' has shape ", ShapeString(t.shape),
                       ", expected ", ShapeString(expected)));
    }
    param.copy_(torch::from_blob(const_cast<float*>(t.data.data()), expected,
                                 torch::kFloat32));
    loaded.insert(name);
  }
  for (const auto& [name, tensor] : file.tensors) {
    // The reference pose and the style code's neutral speeds are the
    // model file's, not the network's.
    if (absl::StartsWith(name, prefix) &&
        !absl::StartsWith(name, "reference.") &&
        !absl::StartsWith(name, "style_code.") && loaded.count(name) == 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "model file has tensor '", name, "' that the network lacks"));
    }
  }
  return absl::OkStatus();
}

}  // namespace gestyle::train
