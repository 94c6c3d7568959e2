#include "gestyle/model/model.h"

#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <random>
#include <string>

#include "absl/strings/match.h"
#include "gestyle/model/tokens.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::model {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

Mat RandomClip(Eigen::Index rows, Eigen::Index frames, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  Mat m(rows, frames);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

// The parts of a model composed on a clip in the model representation
// (kUpperChannels x T) as the offline pipeline composes them, without its
// edge padding: encode, tokenize, TE and TD against the bank (positions from
// 0), a swap, merge, decode both bodies cropped to T.
using SwapFn = void (*)(const ConstMatRef&, const StyleBank&, MatRef, Mat*);
constexpr struct {
  const char* name;
  SwapFn swap;
} kSwaps[] = {{"soft", &StyleTransformer::SoftSwap},
              {"hard", &StyleTransformer::HardSwap}};

struct ModelOutput {
  Mat upper;    // kUpperChannels x T
  Mat lower;    // kLowerChannels x T
  Mat weights;  // M x N swap weights
};

std::shared_ptr<const StyleBank> BankOf(const Model& m, const Mat& style) {
  absl::StatusOr<std::shared_ptr<const StyleBank>> bank = StyleBank::Build(
      m.transformer(), Tokenize(m.encoder().Forward(style)), m.id());
  EXPECT_TRUE(bank.ok()) << bank.status();
  return bank.ok() ? *std::move(bank) : nullptr;
}

ModelOutput RunModel(const Model& m, const Mat& content, const StyleBank& bank,
                     SwapFn swap, int future_limit) {
  const Mat latents = m.encoder().Forward(content);
  const Mat tokens = Tokenize(latents);
  Mat decoded(kTokenDim, tokens.cols()), swapped(kTokenDim, tokens.cols());
  const absl::Status s =
      m.transformer().EncodeDecode(tokens, 0, future_limit, bank, decoded);
  EXPECT_TRUE(s.ok()) << s;
  ModelOutput out;
  swap(decoded, bank, swapped, &out.weights);
  const Mat merged = Merge(swapped, latents.cols());
  out.upper = m.upper_decoder().Decode(merged, content.cols());
  out.lower = m.lower_decoder().Decode(merged, content.cols());
  return out;
}

std::filesystem::path TempPath(const std::string& name) {
  return std::filesystem::temp_directory_path() /
         ("gestyle_model_test_" + std::to_string(::getpid()) + "_" + name);
}

int64_t CountParams(const TensorFile& file, const std::string& prefix) {
  int64_t n = 0;
  for (const auto& [name, t] : file.tensors) {
    if (absl::StartsWith(name, prefix)) n += t.numel();
  }
  return n;
}

TEST(ModelTest, ParameterCountsFromTheTensors) {
  const Model m = Model::RandomInit(1);
  const TensorFile file = m.ToTensorFile();
  EXPECT_EQ(CountParams(file, "ae."), kAutoencoderParams);
  EXPECT_EQ(CountParams(file, "te."), kTransformerEncoderParams);
  EXPECT_EQ(CountParams(file, "td."), kTransformerDecoderParams);
  EXPECT_EQ(CountParams(file, "ae.") + CountParams(file, "te.") +
                CountParams(file, "td."),
            kModelParams);
  EXPECT_EQ(CountParams(file, "reference."), 4 * (13 + 8));
  EXPECT_EQ(m.ParameterCount(), kModelParams);
  EXPECT_EQ(m.AutoencoderParameterCount(), kAutoencoderParams);
  EXPECT_EQ(file.tensors.size(), 49u);
}

TEST(ModelTest, TensorNamesAndShapesFollowTheModulePaths) {
  const TensorFile file = Model::RandomInit(1).ToTensorFile();
  const std::vector<std::pair<std::string, std::vector<int64_t>>> expected = {
      {"ae.encoder.0.weight", {64, 39, 1}},
      {"ae.encoder.1.weight", {32, 64, 3}},
      {"ae.encoder.2.weight", {16, 32, 3}},
      {"ae.encoder.2.bias", {16}},
      {"ae.upper.0.weight", {32, 16, 3}},
      {"ae.upper.1.weight", {64, 32, 3}},
      {"ae.upper.2.weight", {39, 64, 1}},
      {"ae.lower.0.weight", {16, 16, 3}},
      {"ae.lower.1.weight", {32, 16, 3}},
      {"ae.lower.2.weight", {24, 32, 1}},
      {"te.cls", {64}},
      {"te.norm.weight", {64}},
      {"te.attn.q.weight", {64, 64}},
      {"te.attn.out.bias", {64}},
      {"te.mlp.2.weight", {64, 64}},
      {"td.attn.v.weight", {64, 64}},
      {"td.mlp.0.bias", {64}},
      {"reference.upper", {13, 4}},
      {"reference.lower", {8, 4}},
  };
  for (const auto& [name, shape] : expected) {
    const auto it = file.tensors.find(name);
    ASSERT_NE(it, file.tensors.end()) << name;
    EXPECT_EQ(it->second.shape, shape) << name;
  }
  EXPECT_EQ(file.metadata.at("format"), "gestyle-model");
  EXPECT_EQ(file.metadata.at("skeleton"), "bandai-namco-1");
  EXPECT_EQ(file.metadata.at("joints_upper"),
            "Hips,Spine,Chest,Neck,Head,Shoulder_L,UpperArm_L,LowerArm_L,"
            "Hand_L,Shoulder_R,UpperArm_R,LowerArm_R,Hand_R");
  EXPECT_EQ(file.metadata.at("fps"), "60");
  EXPECT_EQ(file.metadata.at("omega"), "20");
}

TEST(ModelTest, RandomInitIsDeterministicAndSeedDependent) {
  const Model a = Model::RandomInit(42);
  const Model b = Model::RandomInit(42);
  const Model c = Model::RandomInit(43);
  const std::string bytes_a = SerializeSafetensors(a.ToTensorFile());
  EXPECT_EQ(bytes_a, SerializeSafetensors(b.ToTensorFile()));
  EXPECT_EQ(a.id(), b.id());
  EXPECT_EQ(a.id(), ModelId(a.ToTensorFile()));
  EXPECT_NE(a.id(), c.id());
  EXPECT_NE(a.encoder().layer(0).weight(), c.encoder().layer(0).weight());
  EXPECT_NE(a.transformer().encoder().cls(), c.transformer().encoder().cls());
  // PyTorch-style bounds: |w| <= 1/sqrt(fan_in).
  EXPECT_LE(a.encoder().layer(1).weight().cwiseAbs().maxCoeff(),
            1.f / std::sqrt(64.f * 3.f));
  EXPECT_LE(a.transformer().decoder().block().q.weight().cwiseAbs().maxCoeff(),
            1.f / 8.f);
  EXPECT_GT(a.transformer().decoder().block().q.weight().cwiseAbs().maxCoeff(),
            0.1f);
}

TEST(ModelTest, SaveLoadRoundTripGivesIdenticalOutputs) {
  const Model m = Model::RandomInit(7);
  const std::filesystem::path path = TempPath("roundtrip.safetensors");
  ASSERT_TRUE(m.Save(path.string()).ok());
  absl::StatusOr<Model> loaded = Model::Load(path.string());
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)),
                          std::istreambuf_iterator<char>());
  EXPECT_EQ(loaded->id(), m.id());
  EXPECT_FALSE(bytes.empty());
  // Issue 28 item 7: the id covers what determines the output, not the
  // provenance text: the same tensors with another provenance share it; a
  // changed tensor or held-out style list does not.
  TensorFile retold = m.ToTensorFile();
  retold.metadata["provenance"] = "trained again, bit for bit";
  EXPECT_EQ(ModelId(retold), m.id());
  TensorFile changed = m.ToTensorFile();
  changed.tensors.at("te.cls").data[0] += 1e-3f;
  EXPECT_NE(ModelId(changed), m.id());
  TensorFile other_holdout = m.ToTensorFile();
  other_holdout.metadata["holdout_styles"] = "old";
  EXPECT_NE(ModelId(other_holdout), m.id());
  EXPECT_EQ(loaded->metadata().provenance, "RandomInit(seed=7)");
  // The counts hold for the tensors as read back from disk.
  absl::StatusOr<TensorFile> read = ReadSafetensorsFile(path.string());
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(CountParams(*read, "ae."), kAutoencoderParams);
  EXPECT_EQ(CountParams(*read, "te."), kTransformerEncoderParams);
  EXPECT_EQ(CountParams(*read, "td."), kTransformerDecoderParams);
  EXPECT_EQ(loaded->ParameterCount(), kModelParams);
  std::filesystem::remove(path);

  const Mat style = RandomClip(kUpperChannels, 200, 1);
  const Mat content = RandomClip(kUpperChannels, 150, 2);
  const std::shared_ptr<const StyleBank> bank_a = BankOf(m, style);
  const std::shared_ptr<const StyleBank> bank_b = BankOf(*loaded, style);
  ASSERT_TRUE(bank_a != nullptr && bank_b != nullptr);
  for (const auto& [name, swap] : kSwaps) {
    const ModelOutput out_a = RunModel(m, content, *bank_a, swap, kOmega);
    const ModelOutput out_b = RunModel(*loaded, content, *bank_b, swap, kOmega);
    EXPECT_EQ(out_a.upper, out_b.upper) << name;
    EXPECT_EQ(out_a.lower, out_b.lower) << name;
  }
}

TEST(ModelTest, ReferencePoseRoundTrips) {
  TensorFile file = Model::RandomInit(3).ToTensorFile();
  Tensor& upper = file.tensors.at("reference.upper");
  const Eigen::Quaterniond q = Eigen::Quaterniond(
      Eigen::AngleAxisd(2.5, Eigen::Vector3d(1, 2, 3).normalized()));
  upper.data[4 * 5 + 0] = static_cast<float>(q.w());
  upper.data[4 * 5 + 1] = static_cast<float>(q.x());
  upper.data[4 * 5 + 2] = static_cast<float>(q.y());
  upper.data[4 * 5 + 3] = static_cast<float>(q.z());
  absl::StatusOr<Model> m = Model::FromTensorFile(file, "ref");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_TRUE(m->reference().upper[5].isApprox(q, 1e-6));
  EXPECT_TRUE(m->reference().upper[4].isApprox(Eigen::Quaterniond::Identity()));
  EXPECT_EQ(m->ToTensorFile().tensors.at("reference.upper").data, upper.data);
  EXPECT_EQ(m->id(), "ref");
}

class LoaderRefusalTest : public ::testing::Test {
 protected:
  void ExpectRefused(const TensorFile& file,
                     const std::vector<std::string>& fragments) {
    absl::StatusOr<Model> m = Model::FromTensorFile(file, "bad");
    ASSERT_FALSE(m.ok());
    EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
    for (const std::string& f : fragments) {
      EXPECT_THAT(m.status().message(), HasSubstr(f));
    }
  }
  TensorFile good_ = Model::RandomInit(5).ToTensorFile();
};

TEST_F(LoaderRefusalTest, AcceptsTheGoodFile) {
  EXPECT_TRUE(Model::FromTensorFile(good_, "good").ok());
}

TEST_F(LoaderRefusalTest, RenamedTensor) {
  TensorFile f = good_;
  auto node = f.tensors.extract("te.attn.q.weight");
  node.key() = "te.attn.query.weight";
  f.tensors.insert(std::move(node));
  ExpectRefused(f, {"te.attn.q.weight", "missing", "[64, 64]"});
}

TEST_F(LoaderRefusalTest, UnexpectedTensor) {
  TensorFile f = good_;
  f.tensors["te.attn.extra"] = f.tensors.at("te.cls");
  ExpectRefused(f, {"unexpected", "te.attn.extra"});
}

TEST_F(LoaderRefusalTest, WrongShape) {
  TensorFile f = good_;
  Tensor& t = f.tensors.at("ae.encoder.1.weight");
  t.shape = {32, 64, 1};
  t.data.resize(32 * 64);
  ExpectRefused(f, {"ae.encoder.1.weight", "[32, 64, 1]", "[32, 64, 3]"});
}

TEST_F(LoaderRefusalTest, TransposedLinear) {
  TensorFile f = good_;
  f.tensors.at("td.mlp.0.bias").shape = {1, 64};
  ExpectRefused(f, {"td.mlp.0.bias", "[1, 64]", "[64]"});
}

TEST_F(LoaderRefusalTest, NonFiniteValue) {
  TensorFile f = good_;
  f.tensors.at("ae.lower.2.bias").data[3] =
      std::numeric_limits<float>::infinity();
  ExpectRefused(f, {"ae.lower.2.bias", "not finite"});
}

TEST_F(LoaderRefusalTest, NonUnitReference) {
  TensorFile f = good_;
  f.tensors.at("reference.lower").data[4 * 2] = 2.f;
  ExpectRefused(f, {"reference.lower", "row 2", "unit"});
}

TEST_F(LoaderRefusalTest, WrongMetadata) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"format", "other"},
      {"version", "2"},
      {"skeleton", "cmu"},
      {"joints_upper", "Hips,Spine"},
      {"joints_lower",
       "UpperLeg_R,LowerLeg_R,Foot_R,Toes_R,UpperLeg_L,LowerLeg_L,Foot_L,"
       "Toes_L"},
      {"fps", "30"},
      {"omega", "10"},
      {"dz", "32"},
      {"dg", "128"},
  };
  for (const auto& [key, value] : cases) {
    SCOPED_TRACE(key);
    TensorFile f = good_;
    f.metadata[key] = value;
    ExpectRefused(f, {key, value});
    f.metadata.erase(key);
    ExpectRefused(f, {key, "lacks"});
  }
}

TEST(ModelLoadTest, MissingAndCorruptFiles) {
  absl::StatusOr<Model> m = Model::Load("/nonexistent/model.safetensors");
  EXPECT_EQ(m.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(m.status().message(),
              HasSubstr("/nonexistent/model.safetensors"));

  m = Model::Load(std::filesystem::temp_directory_path().string());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), HasSubstr("not a regular file"));

  const std::filesystem::path path = TempPath("corrupt.safetensors");
  {
    std::ofstream out(path, std::ios::binary);
    out << "this is not a model";
  }
  m = Model::Load(path.string());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), HasSubstr(path.string()));
  std::filesystem::remove(path);
}

class TransferTest : public ::testing::Test {
 protected:
  Model model_ = Model::RandomInit(11);
};

TEST_F(TransferTest, OutputsCoverEveryContentFrame) {
  const Mat style = RandomClip(kUpperChannels, 120, 3);
  const std::shared_ptr<const StyleBank> bank = BankOf(model_, style);
  ASSERT_NE(bank, nullptr);
  EXPECT_EQ(bank->size(), TokenCount(LatentLength(120)));
  EXPECT_EQ(bank->model_id(), model_.id());
  for (const int frames : {kMinFrames, 17, 31, 100, 257}) {
    const Mat content = RandomClip(kUpperChannels, frames, frames);
    for (const auto& [name, swap] : kSwaps) {
      const ModelOutput out = RunModel(model_, content, *bank, swap, kOmega);
      EXPECT_EQ(out.upper.rows(), kUpperChannels);
      EXPECT_EQ(out.upper.cols(), frames) << name;
      EXPECT_EQ(out.lower.rows(), kLowerChannels);
      EXPECT_EQ(out.lower.cols(), frames) << name;
      EXPECT_TRUE(out.upper.allFinite() && out.lower.allFinite());
      EXPECT_EQ(out.weights.rows(), bank->size());
      EXPECT_EQ(out.weights.cols(), TokenCount(LatentLength(frames))) << name;
    }
  }
}

TEST_F(TransferTest, DecodesTheBlendOfStyleTokens) {
  const Mat style = RandomClip(kUpperChannels, 160, 4);
  const Mat content = RandomClip(kUpperChannels, 203, 5);
  const std::shared_ptr<const StyleBank> bank = BankOf(model_, style);
  ASSERT_NE(bank, nullptr);
  for (const auto& [name, swap] : kSwaps) {
    const ModelOutput out = RunModel(model_, content, *bank, swap, 3);
    // The result is the decode of the merged blend its weights describe.
    const Mat tokens = bank->tokens() * out.weights;
    const Mat latents = Merge(tokens, LatentLength(203));
    EXPECT_LT((out.upper - model_.upper_decoder().Decode(latents, 203))
                  .cwiseAbs()
                  .maxCoeff(),
              1e-5)
        << name;
    EXPECT_LT((out.lower - model_.lower_decoder().Decode(latents, 203))
                  .cwiseAbs()
                  .maxCoeff(),
              1e-5)
        << name;
  }
}

}  // namespace
}  // namespace gestyle::model
