#include "train/modules.h"

#include <cstdint>
#include <iostream>
#include <map>
#include <memory>
#include <string>
#include <utility>

#include "absl/strings/match.h"
#include "gestyle/model/config.h"
#include "gestyle/model/model.h"
#include "gestyle/model/tokens.h"
#include "gestyle/motion/representation.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/train/train_testing.h"
#include "train/export.h"
#include "train/losses.h"

namespace gestyle::train {
namespace {

using testing::ChannelsToEigen;
using testing::EigenToChannels;
using testing::EigenToRows;
using testing::MaxAbsDiff;
using testing::RowsToEigen;

// Parity tolerance between libtorch and the core runtime (DESIGN.md).
constexpr float kParity = 1e-4f;

void Report(const std::string& what, float diff) {
  std::cout << "[parity] " << what << ": max |torch - core| = " << diff
            << std::endl;
  ::testing::Test::RecordProperty("parity." + what, std::to_string(diff));
}

// The runtime's side of the whole-model parity: the core model's parts on
// a clip (kUpperChannels x T), composed as Transfer (train/modules.h)
// composes the torch modules: encode, tokenize, TE and TD against the style
// clip's bank (positions from 0), the soft swap, merge, decode both bodies.
struct CoreOutput {
  Eigen::MatrixXf upper;
  Eigen::MatrixXf lower;
};
absl::StatusOr<CoreOutput> CoreTransfer(const model::Model& m,
                                        const Eigen::MatrixXf& content,
                                        const Eigen::MatrixXf& style,
                                        int future_limit) {
  absl::StatusOr<std::shared_ptr<const model::StyleBank>> bank =
      model::StyleBank::Build(
          m.transformer(), model::Tokenize(m.encoder().Forward(style)), m.id());
  if (!bank.ok()) return bank.status();
  const model::Mat latents = m.encoder().Forward(content);
  const model::Mat tokens = model::Tokenize(latents);
  model::Mat decoded(model::kTokenDim, tokens.cols()),
      swapped(model::kTokenDim, tokens.cols());
  if (absl::Status s = m.transformer().EncodeDecode(tokens, 0, future_limit,
                                                    **bank, decoded);
      !s.ok()) {
    return s;
  }
  model::StyleTransformer::SoftSwap(decoded, **bank, swapped);
  const model::Mat merged = model::Merge(swapped, latents.cols(), m.geometry());
  return CoreOutput{m.upper_decoder().Decode(merged, content.cols()),
                    m.lower_decoder().Decode(merged, content.cols())};
}

class ParityTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    torch::set_num_threads(1);
    torch::manual_seed(7);
    net_ = new GestyleNet();
    // Larger than initial CLS and LayerNorm values, so that their paths
    // matter in the comparison.
    {
      torch::NoGradGuard no_grad;
      (*net_)->te->cls.uniform_(-1.0, 1.0);
      (*net_)->te->norm->weight.uniform_(0.5, 1.5);
      (*net_)->te->norm->bias.uniform_(-0.3, 0.3);
      (*net_)->td->norm->weight.uniform_(0.5, 1.5);
      (*net_)->td->norm->bias.uniform_(-0.3, 0.3);
    }
    const motion::Motion content = testing::BundledMotion("bye_normal_001");
    const motion::Motion style = testing::BundledMotion("bye_happy_001");
    const motion::Motion* motions[] = {&content, &style};
    const motion::ReferencePose reference = motion::MeanReferencePose(
        motions, *motion::ProfileBinding::Bind(content.skeleton));
    content_ =
        new Eigen::MatrixXf(motion::EncodeClip(content, reference)->upper);
    style_ = new Eigen::MatrixXf(motion::EncodeClip(style, reference)->upper);
    absl::StatusOr<model::Model> m = model::Model::FromTensorFile(
        ToTensorFile(*net_, reference, {"parity", ""}), "parity");
    ASSERT_TRUE(m.ok()) << m.status();
    model_ = new model::Model(*std::move(m));
  }
  static void TearDownTestSuite() {
    delete net_;
    delete model_;
    delete content_;
    delete style_;
  }

  static torch::Tensor Batch(const Eigen::MatrixXf& channels) {
    return EigenToChannels(channels).unsqueeze(0);
  }
  static Eigen::MatrixXf RandomTokens(int64_t n, uint64_t seed) {
    torch::manual_seed(seed);
    return RowsToEigen(torch::rand({n, model::kTokenDim}) * 2.0 - 1.0);
  }

  static GestyleNet* net_;
  static model::Model* model_;
  static Eigen::MatrixXf* content_;
  static Eigen::MatrixXf* style_;
};
GestyleNet* ParityTest::net_ = nullptr;
model::Model* ParityTest::model_ = nullptr;
Eigen::MatrixXf* ParityTest::content_ = nullptr;
Eigen::MatrixXf* ParityTest::style_ = nullptr;

TEST(ModulesTest, ParameterNamesAndCountsAreTheRuntimes) {
  GestyleNet net;
  std::map<std::string, int64_t> counts;
  for (const auto& p : net->named_parameters()) {
    for (const char* prefix : {"ae.", "te.", "td."}) {
      if (absl::StartsWith(p.key(), prefix))
        counts[prefix] += p.value().numel();
    }
  }
  EXPECT_EQ(counts["ae."], model::kAutoencoderParams);
  EXPECT_EQ(counts["te."], model::kTransformerEncoderParams);
  EXPECT_EQ(counts["td."], model::kTransformerDecoderParams);
  const model::TensorFile reference =
      model::Model::RandomInit(1).ToTensorFile();
  const model::TensorFile exported =
      ToTensorFile(net, motion::ReferencePose::Identity(), {});
  ASSERT_EQ(exported.tensors.size(), reference.tensors.size());
  for (const auto& [name, tensor] : reference.tensors) {
    const auto it = exported.tensors.find(name);
    ASSERT_NE(it, exported.tensors.end()) << name;
    EXPECT_EQ(it->second.shape, tensor.shape) << name;
  }
}

TEST(ModulesTest, MatMulMatchesTorchInValueAndGradient) {
  torch::manual_seed(3);
  for (bool transpose_b : {false, true}) {
    for (int rank : {2, 3}) {
      std::vector<int64_t> sa = {5, 7}, sb = transpose_b
                                                 ? std::vector<int64_t>{4, 7}
                                                 : std::vector<int64_t>{7, 4};
      if (rank == 3) {
        sa.insert(sa.begin(), 3);
        sb.insert(sb.begin(), 3);
      }
      const torch::Tensor a = torch::randn(sa).requires_grad_(true);
      const torch::Tensor b = torch::randn(sb).requires_grad_(true);
      const torch::Tensor w =
          torch::randn(rank == 3 ? std::vector<int64_t>{3, 5, 4}
                                 : std::vector<int64_t>{5, 4});
      const torch::Tensor ours = MatMul(a, b, transpose_b);
      (ours * w).sum().backward();
      const torch::Tensor ga = a.grad().clone(), gb = b.grad().clone();
      a.grad().zero_();
      b.grad().zero_();
      const torch::Tensor theirs =
          torch::matmul(a, transpose_b ? b.transpose(-1, -2) : b);
      (theirs * w).sum().backward();
      EXPECT_TRUE(torch::allclose(ours, theirs, 1e-5, 1e-5));
      EXPECT_TRUE(torch::allclose(ga, a.grad(), 1e-5, 1e-5));
      EXPECT_TRUE(torch::allclose(gb, b.grad(), 1e-5, 1e-5));
    }
  }
}

TEST(ModulesTest, EncoderMaskFollowsTheBandAndClsRules) {
  // Token i (absolute index first + i) is row i + 1; CLS is row/column 0.
  const int64_t first = 15, n = 30;
  const int f = 3;
  const torch::Tensor mask = EncoderMask(first, n, f);
  auto m = mask.accessor<bool, 2>();
  for (int64_t j = 0; j <= n; ++j) EXPECT_TRUE(m[0][j]);
  for (int64_t i = 0; i < n; ++i) {
    EXPECT_EQ(m[i + 1][0], first + i + 1 <= model::kOmega) << i;
    for (int64_t j = 0; j < n; ++j) {
      EXPECT_EQ(m[i + 1][j + 1], j - i >= -model::kOmega && j - i <= f)
          << i << " " << j;
    }
  }
}

TEST_F(ParityTest, Autoencoder) {
  const torch::Tensor frames = Batch(*content_);
  const torch::Tensor latents = (*net_)->ae->encoder(frames);
  const model::Mat core_latents = model_->encoder().Forward(*content_);
  const float enc = MaxAbsDiff(ChannelsToEigen(latents[0]), core_latents);
  Report("ae.encoder", enc);
  EXPECT_LT(enc, kParity);
  const int64_t t = content_->cols();
  // Decode the core latents in both, so that each layer is compared alone.
  const torch::Tensor z = EigenToChannels(core_latents).unsqueeze(0);
  const float upper =
      MaxAbsDiff(ChannelsToEigen((*net_)->ae->upper(z, t)[0]),
                 model_->upper_decoder().Decode(core_latents, t));
  const float lower =
      MaxAbsDiff(ChannelsToEigen((*net_)->ae->lower(z, t)[0]),
                 model_->lower_decoder().Decode(core_latents, t));
  Report("ae.upper", upper);
  Report("ae.lower", lower);
  EXPECT_LT(upper, kParity);
  EXPECT_LT(lower, kParity);
}

TEST_F(ParityTest, TokenizeAndMergeAreExact) {
  for (int64_t length : {2, 3, 9, 10, 57}) {
    torch::manual_seed(length);
    const torch::Tensor z = torch::randn({1, model::kLatentDim, length});
    const model::Mat core_z = ChannelsToEigen(z[0]);
    const model::Mat core_tokens = model::Tokenize(core_z);
    const torch::Tensor tokens = Tokenize(z);
    EXPECT_EQ(MaxAbsDiff(RowsToEigen(tokens[0]), core_tokens), 0.f) << length;
    // Merge of distinct tokens exercises the cross-fade weights.
    const torch::Tensor other = torch::randn_like(tokens);
    const float merge = MaxAbsDiff(ChannelsToEigen(Merge(other, length)[0]),
                                   model::Merge(RowsToEigen(other[0]), length));
    EXPECT_LT(merge, 1e-6f) << length;
  }
}

TEST_F(ParityTest, StyleEncoderOverPositionsAndFutureLimits) {
  const model::Mat tokens = RandomTokens(50, 11);
  const torch::Tensor t = EigenToRows(tokens).unsqueeze(0);
  float worst = 0.f, worst_cls = 0.f;
  for (const auto& [first, f] :
       std::vector<std::pair<int64_t, int>>{{0, model::kOmega},
                                            {0, 0},
                                            {3, 7},
                                            {17, 5},
                                            {1'000'003, model::kOmega}}) {
    const EncoderOutput ours = (*net_)->te(t, first, f);
    model::Mat out(model::kTokenDim, tokens.cols());
    model::Vec cls;
    model_->transformer().encoder().Forward(tokens, first, f, out, &cls);
    const float d = MaxAbsDiff(RowsToEigen(ours.tokens[0]), out);
    const float dc = MaxAbsDiff(ChannelsToEigen(ours.cls), cls.transpose());
    EXPECT_LT(d, kParity) << "first " << first << " f " << f;
    EXPECT_LT(dc, kParity) << "first " << first << " f " << f;
    worst = std::max(worst, d);
    worst_cls = std::max(worst_cls, dc);
  }
  Report("te", worst);
  Report("te.cls_output", worst_cls);
}

TEST_F(ParityTest, StyleDecoderAndSoftSwap) {
  const model::Mat content = RandomTokens(37, 12);
  const model::Mat style = RandomTokens(23, 13);
  const model::StyleDecoder& td = model_->transformer().decoder();
  model::Mat keys(model::kTokenDim, style.cols()),
      values(model::kTokenDim, style.cols()),
      decoded(model::kTokenDim, content.cols());
  td.StyleKeysValues(style, keys, values);
  td.Forward(content, model::PackedMatrix::OfTranspose(keys), values, decoded);
  const torch::Tensor ours = (*net_)->td(EigenToRows(content).unsqueeze(0),
                                         EigenToRows(style).unsqueeze(0));
  const float d = MaxAbsDiff(RowsToEigen(ours[0]), decoded);
  Report("td", d);
  EXPECT_LT(d, kParity);

  // Whole token path with a style bank: TE, TD and the soft swap.
  absl::StatusOr<std::shared_ptr<const model::StyleBank>> bank =
      model::StyleBank::Build(model_->transformer(), style, model_->id());
  ASSERT_TRUE(bank.ok()) << bank.status();
  float worst = 0.f;
  for (const auto& [first, f] : std::vector<std::pair<int64_t, int>>{
           {0, model::kOmega}, {0, 2}, {999'999, model::kOmega}}) {
    model::Mat decoded(model::kTokenDim, content.cols()),
        swapped(model::kTokenDim, content.cols());
    ASSERT_TRUE(model_->transformer()
                    .EncodeDecode(content, first, f, **bank, decoded)
                    .ok());
    model::StyleTransformer::SoftSwap(decoded, **bank, swapped);
    const StyleSide side =
        (*net_)->EncodeStyle(EigenToRows(style).unsqueeze(0));
    const torch::Tensor tokens = (*net_)->TransferTokens(
        EigenToRows(content).unsqueeze(0), first, f, side);
    worst = std::max(worst, MaxAbsDiff(RowsToEigen(tokens[0]), swapped));
  }
  Report("soft_swap", worst);
  EXPECT_LT(worst, kParity);
}

// The content recipe's style side and supervised term: a library encoded by
// GestyleNet::EncodeLibrary swaps like the core's StyleBank::Build(clips),
// and the supervised distance to a target computed on the core's swap
// equals the torch term.
TEST_F(ParityTest, StyleLibraryAndSupervisedTerm) {
  const model::Mat content = RandomTokens(31, 21);
  const std::vector<model::Mat> clips = {
      RandomTokens(17, 22), RandomTokens(9, 23), RandomTokens(26, 24)};
  const model::Mat target = RandomTokens(31, 25);
  absl::StatusOr<std::shared_ptr<const model::StyleBank>> bank =
      model::StyleBank::Build(model_->transformer(), clips, model_->id());
  ASSERT_TRUE(bank.ok()) << bank.status();
  std::vector<torch::Tensor> torch_clips;
  for (const model::Mat& c : clips) {
    torch_clips.push_back(EigenToRows(c).unsqueeze(0));
  }
  const StyleSide side = (*net_)->EncodeLibrary(torch_clips);
  EXPECT_LT(MaxAbsDiff(RowsToEigen(side.encoded[0]), (*bank)->encoded()),
            kParity);
  EXPECT_LT(MaxAbsDiff(RowsToEigen(side.cls), (*bank)->cls()), kParity);

  const int64_t first = 12'345;
  model::Mat decoded(model::kTokenDim, content.cols()),
      swapped(model::kTokenDim, content.cols());
  ASSERT_TRUE(model_->transformer()
                  .EncodeDecode(content, first, model::kOmega, **bank, decoded)
                  .ok());
  model::StyleTransformer::SoftSwap(decoded, **bank, swapped);
  const torch::Tensor tokens = (*net_)->TransferTokens(
      EigenToRows(content).unsqueeze(0), first, model::kOmega, side);
  const float d = MaxAbsDiff(RowsToEigen(tokens[0]), swapped);
  Report("library_soft_swap", d);
  EXPECT_LT(d, kParity);

  const TransformerLosses l = ComputeContentRecipeLosses(
      *net_, EigenToRows(content).unsqueeze(0), side,
      EigenToRows(target).unsqueeze(0), first, model::kOmega,
      {false, false, false, false}, 1.0);
  const double core_term =
      (swapped - target).colwise().norm().cast<double>().mean();
  EXPECT_NEAR(l.supervised.item<double>(), core_term, 1e-4);
  EXPECT_NEAR(l.total.item<double>(), core_term, 1e-4);
  // The weight scales the term in the total only.
  const TransformerLosses w = ComputeContentRecipeLosses(
      *net_, EigenToRows(content).unsqueeze(0), side,
      EigenToRows(target).unsqueeze(0), first, model::kOmega,
      {false, false, false, false}, 3.0);
  EXPECT_NEAR(w.total.item<double>(), 3.0 * core_term, 3e-4);
}

TEST_F(ParityTest, WholeModelTransfer) {
  float worst = 0.f;
  for (int f : {model::kOmega, 4}) {
    absl::StatusOr<CoreOutput> core =
        CoreTransfer(*model_, *content_, *style_, f);
    ASSERT_TRUE(core.ok()) << core.status();
    const TransferOutput ours =
        Transfer(*net_, Batch(*content_), Batch(*style_), f);
    worst = std::max(worst,
                     MaxAbsDiff(ChannelsToEigen(ours.upper[0]), core->upper));
    worst = std::max(worst,
                     MaxAbsDiff(ChannelsToEigen(ours.lower[0]), core->lower));
  }
  Report("model.transfer", worst);
  EXPECT_LT(worst, kParity);
}

// The real-time model's geometry (model/config.h): causal padding, the
// causal upsampling and merge, in torch as in the runtime; the exported
// file says so and the runtime loads it as causal.
TEST(CausalParityTest, AutoencoderMergeAndWholeTransfer) {
  torch::set_num_threads(1);
  torch::manual_seed(11);
  GestyleNet net(model::Geometry::kCausal);
  EXPECT_EQ(net->geometry(), model::Geometry::kCausal);
  const motion::Motion content = testing::BundledMotion("bye_normal_001");
  const motion::Motion style = testing::BundledMotion("bye_happy_001");
  const motion::Motion* motions[] = {&content, &style};
  const motion::ReferencePose reference = motion::MeanReferencePose(
      motions, *motion::ProfileBinding::Bind(content.skeleton));
  const Eigen::MatrixXf c = motion::EncodeClip(content, reference)->upper;
  const Eigen::MatrixXf st = motion::EncodeClip(style, reference)->upper;
  const model::TensorFile file = ToTensorFile(net, reference, {"parity", ""});
  ASSERT_EQ(file.metadata.at("geometry"), "causal");
  absl::StatusOr<model::Model> m =
      model::Model::FromTensorFile(file, "causal parity");
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->geometry(), model::Geometry::kCausal);

  const torch::Tensor frames = EigenToChannels(c).unsqueeze(0);
  const model::Mat core_latents = m->encoder().Forward(c);
  const float enc =
      MaxAbsDiff(ChannelsToEigen(net->ae->encoder(frames)[0]), core_latents);
  const torch::Tensor z = EigenToChannels(core_latents).unsqueeze(0);
  const float upper =
      MaxAbsDiff(ChannelsToEigen(net->ae->upper(z, c.cols())[0]),
                 m->upper_decoder().Decode(core_latents, c.cols()));
  Report("causal.ae.encoder", enc);
  Report("causal.ae.upper", upper);
  EXPECT_LT(enc, kParity);
  EXPECT_LT(upper, kParity);
  // The torch encoder reads no later frame either: changing the frames
  // after 4l leaves latent l as it was.
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor before = net->ae->encoder(frames);
    torch::Tensor later = frames.clone();
    later.narrow(2, 41, later.size(2) - 41).uniform_(-1.0, 1.0);
    const torch::Tensor after = net->ae->encoder(later);
    EXPECT_EQ(MaxAbsDiff(ChannelsToEigen(before[0].narrow(1, 0, 11)),
                         ChannelsToEigen(after[0].narrow(1, 0, 11))),
              0.f);
  }
  for (int64_t length : {2, 3, 9, 10, 57}) {
    const torch::Tensor tokens =
        torch::randn({1, model::TokenCount(length), model::kTokenDim});
    EXPECT_EQ(MaxAbsDiff(ChannelsToEigen(Merge(tokens, length,
                                               model::Geometry::kCausal)[0]),
                         model::Merge(RowsToEigen(tokens[0]), length,
                                      model::Geometry::kCausal)),
              0.f)
        << length;
  }
  absl::StatusOr<CoreOutput> core = CoreTransfer(*m, c, st, 0);
  ASSERT_TRUE(core.ok()) << core.status();
  const TransferOutput ours = Transfer(net, EigenToChannels(c).unsqueeze(0),
                                       EigenToChannels(st).unsqueeze(0), 0);
  const float whole =
      std::max(MaxAbsDiff(ChannelsToEigen(ours.upper[0]), core->upper),
               MaxAbsDiff(ChannelsToEigen(ours.lower[0]), core->lower));
  Report("causal.model.transfer", whole);
  EXPECT_LT(whole, kParity);
}

// The shipped, trained model: sharper attention than random weights, and
// the whole file through LoadParameters.
TEST(ShippedModelParityTest, TransferMatchesTheRuntime) {
  const std::string path =
      std::string(GESTYLE_SOURCE_DIR) + "/models/default.safetensors";
  absl::StatusOr<model::Model> m = model::Model::Load(path);
  ASSERT_TRUE(m.ok()) << m.status();
  absl::StatusOr<model::TensorFile> file = model::ReadSafetensorsFile(path);
  ASSERT_TRUE(file.ok()) << file.status();
  torch::set_num_threads(1);
  GestyleNet net;
  ASSERT_TRUE(LoadParameters(*file, "", net).ok());
  const Eigen::MatrixXf content =
      motion::EncodeClip(testing::BundledMotion("guide_normal_001"),
                         m->reference())
          ->upper;
  const Eigen::MatrixXf style =
      motion::EncodeClip(testing::BundledMotion("bye_old_001"), m->reference())
          ->upper;
  float worst = 0.f;
  for (int f : {model::kOmega, 3}) {
    absl::StatusOr<CoreOutput> core = CoreTransfer(*m, content, style, f);
    ASSERT_TRUE(core.ok()) << core.status();
    const TransferOutput ours =
        Transfer(net, EigenToChannels(content).unsqueeze(0),
                 EigenToChannels(style).unsqueeze(0), f);
    worst = std::max(worst,
                     MaxAbsDiff(ChannelsToEigen(ours.upper[0]), core->upper));
    worst = std::max(worst,
                     MaxAbsDiff(ChannelsToEigen(ours.lower[0]), core->lower));
  }
  Report("default_model.transfer", worst);
  EXPECT_LT(worst, kParity);
}

}  // namespace
}  // namespace gestyle::train
