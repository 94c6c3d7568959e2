#include "train/trainer.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "gestyle/model/model.h"
#include "gestyle/model/safetensors.h"
#include "gestyle/motion/representation.h"
#include "gestyle/stylize/style.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"
#include "tests/train/train_testing.h"
#include "train/losses.h"
#include "train/modules.h"
#include "train/options.h"

namespace gestyle::train {
namespace {

using ::testing::HasSubstr;

absl::StatusOr<ParsedCommandLine> Parse(std::vector<const char*> args) {
  args.insert(args.begin(), "gestyle-train");
  return ParseCommandLine(static_cast<int>(args.size()), args.data());
}

TEST(OptionsTest, ParsesBothCommands) {
  absl::StatusOr<ParsedCommandLine> ae =
      Parse({"autoencoder", "--data", "d", "--out=o.safetensors", "--steps",
             "12", "--mirror", "--holdout-styles", "old,angry", "--seed", "9"});
  ASSERT_TRUE(ae.ok()) << ae.status();
  EXPECT_EQ(ae->command, Command::kAutoencoder);
  EXPECT_EQ(ae->autoencoder.common.steps, 12);
  EXPECT_TRUE(ae->autoencoder.mirror);
  EXPECT_EQ(ae->autoencoder.common.seed, 9u);
  EXPECT_THAT(*ae->autoencoder.common.holdout_styles,
              ::testing::ElementsAre("angry", "old"));
  EXPECT_THAT(ae->autoencoder.common.command_line,
              HasSubstr("autoencoder --data d --out=o.safetensors"));
  EXPECT_FALSE(ae->autoencoder.common.progress);
  EXPECT_TRUE(Parse({"autoencoder", "--data", "d", "--out", "o", "--progress"})
                  ->autoencoder.common.progress);

  absl::StatusOr<ParsedCommandLine> tr =
      Parse({"transformer", "--ae", "a", "--data", "d", "--out", "m",
             "--lookahead", "3", "--no-cyclic", "--no-appearance"});
  ASSERT_TRUE(tr.ok()) << tr.status();
  EXPECT_EQ(tr->command, Command::kTransformer);
  EXPECT_EQ(tr->transformer.lookahead, 3);
  EXPECT_TRUE(tr->transformer.identity);
  EXPECT_FALSE(tr->transformer.cyclic);
  EXPECT_TRUE(tr->transformer.structure);
  EXPECT_FALSE(tr->transformer.appearance);
  EXPECT_FALSE(tr->transformer.common.holdout_styles.has_value());
  EXPECT_EQ(Parse({})->command, Command::kHelp);
  EXPECT_EQ(Parse({"transformer", "--help"})->command, Command::kHelp);
}

TEST(OptionsTest, RefusesBadCommandLines) {
  const std::vector<std::vector<const char*>> bad = {
      {"autoencoder", "--data", "d"},  // no --out
      {"autoencoder", "--data", "d", "--out", "o", "--lookahead", "2"},
      {"autoencoder", "--data", "d", "--out", "o", "--steps", "0"},
      {"autoencoder", "--data", "d", "--out", "o", "--steps", "5", "--epochs",
       "2"},
      {"autoencoder", "--data", "d", "--out", "o", "--window", "8"},
      {"autoencoder", "--data", "d", "--out", "o", "--batch"},
      {"autoencoder", "--data", "d", "--out", "o", "--mirror=1"},
      {"autoencoder", "--data", "d", "--out", "o", "stray"},
      {"transformer", "--data", "d", "--out", "o"},  // no --ae
      {"transformer", "--ae", "a", "--data", "d", "--out", "o", "--lookahead",
       "21"},
      {"transformer", "--ae", "a", "--data", "d", "--out", "o", "--no-identity",
       "--no-cyclic", "--no-structure", "--no-appearance"},
      {"transformer", "--ae", "a", "--data", "d", "--out", "o", "--min-crop",
       "300", "--max-crop", "200"},
      {"train", "--data", "d"},
      {"autoencoder", "--data", "d", "--out", "o", "--progress", "--quiet"},
  };
  for (const auto& args : bad) {
    EXPECT_EQ(Parse(args).status().code(), absl::StatusCode::kInvalidArgument)
        << args[0] << " " << args.size();
  }
}

TEST(OptionsTest, QuotesArgumentsWithShellCharacters) {
  const char* argv[] = {"gestyle-train", "--data", "my dir", "it's"};
  EXPECT_EQ(JoinCommandLine(4, argv),
            "gestyle-train --data 'my dir' 'it'\\''s'");
}

// ------------------------------------------------------------ Gradients

motion::ModelClip Encoded(const std::string& name,
                          const motion::ReferencePose& reference) {
  return *motion::EncodeClip(testing::BundledMotion(name), reference);
}

void ExpectEveryParameterMoves(
    const std::vector<std::pair<std::string, torch::Tensor>>& params,
    const std::function<torch::Tensor()>& loss) {
  std::vector<torch::Tensor> tensors, before;
  for (const auto& [name, p] : params) {
    tensors.push_back(p);
    before.push_back(p.detach().clone());
  }
  torch::optim::Adam adam(tensors, torch::optim::AdamOptions(1e-3));
  adam.zero_grad();
  loss().backward();
  for (const auto& [name, p] : params) {
    ASSERT_TRUE(p.grad().defined()) << name;
    EXPECT_GT(p.grad().abs().max().item<float>(), 0.f) << name;
  }
  adam.step();
  for (size_t i = 0; i < params.size(); ++i) {
    EXPECT_FALSE(torch::equal(params[i].second, before[i]))
        << params[i].first << " stayed at its initial value";
  }
}

std::vector<std::pair<std::string, torch::Tensor>> Params(
    torch::nn::Module& module, const std::string& prefix) {
  std::vector<std::pair<std::string, torch::Tensor>> out;
  for (const auto& p : module.named_parameters()) {
    out.emplace_back(prefix + p.key(), p.value());
  }
  return out;
}

TEST(GradientTest, AutoencoderLossReachesEveryAutoencoderParameter) {
  torch::manual_seed(1);
  GestyleNet net;
  const motion::ModelClip clip =
      Encoded("bye_normal_001", motion::ReferencePose::Identity());
  const torch::Tensor upper =
      testing::EigenToChannels(clip.upper).narrow(1, 0, 128).unsqueeze(0);
  const torch::Tensor lower =
      testing::EigenToChannels(clip.lower).narrow(1, 0, 128).unsqueeze(0);
  ExpectEveryParameterMoves(Params(*net->ae, "ae."), [&] {
    const AngleSums s = AutoencoderAngles(net->ae, upper, lower);
    return (s.upper_sum + s.lower_sum) / (s.upper_count + s.lower_count);
  });
}

TEST(GradientTest, TransformerLossesReachEveryTransformerParameter) {
  torch::manual_seed(2);
  GestyleNet net;
  const motion::ReferencePose ref = motion::ReferencePose::Identity();
  torch::Tensor gc, gs;
  {
    torch::NoGradGuard no_grad;
    gc = net->EncodeTokens(
        testing::EigenToChannels(Encoded("bye_normal_001", ref).upper)
            .unsqueeze(0));
    gs = net->EncodeTokens(
        testing::EigenToChannels(Encoded("bye_happy_001", ref).upper)
            .unsqueeze(0));
  }
  auto params = Params(*net->te, "te.");
  for (auto& p : Params(*net->td, "td.")) params.push_back(p);
  // A content offset far from 0: te.cls still learns, through the CLS
  // outputs (appearance) and the style side (positions from 0).
  ExpectEveryParameterMoves(params, [&] {
    return ComputeTransformerLosses(net, gc, gs, 500'000, model::kOmega, {})
        .total;
  });
}

// ------------------------------------------------------------- Training

class TrainingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ClearInterrupt();
    dir_ = std::filesystem::temp_directory_path() /
           ("gestyle_trainer_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
    for (const char* name :
         {"bye_normal_001", "bye_happy_001", "bye_old_001"}) {
      files_.push_back(gestyle::testing::BundledClip(name).string());
    }
  }
  void TearDown() override {
    ClearInterrupt();
    std::filesystem::remove_all(dir_);
  }
  std::string Path(const std::string& name) const {
    return (dir_ / name).string();
  }
  AutoencoderOptions Autoencoder(int64_t steps) const {
    AutoencoderOptions o;
    o.common.data_files = files_;
    o.common.out = Path("ae.safetensors");
    o.common.steps = steps;
    o.common.batch = 4;
    o.common.lr = 3e-3;
    o.common.holdout_styles = std::vector<std::string>{"old"};
    o.common.quiet = true;
    o.common.threads = 1;  // the machine is shared; one thread is fastest
    o.common.command_line = "test autoencoder";
    o.window = 64;
    return o;
  }
  TransformerOptions Transformer(int64_t steps) const {
    TransformerOptions o;
    o.common.data_files = files_;
    o.common.out = Path("model.safetensors");
    o.common.steps = steps;
    o.common.batch = 2;
    o.common.lr = 1e-3;
    o.common.quiet = true;
    o.common.threads = 1;
    o.common.command_line = "test transformer";
    o.ae_path = Path("ae.safetensors");
    // Whole clips at offset 0: the same pair every step, so the loss must
    // fall.
    o.min_crop = o.max_crop = 10'000;
    o.zero_offset_probability = 1.0;
    return o;
  }
  static std::map<std::string, std::vector<float>> Tensors(
      const std::string& path) {
    std::map<std::string, std::vector<float>> out;
    const absl::StatusOr<model::TensorFile> file =
        model::ReadSafetensorsFile(path);
    EXPECT_TRUE(file.ok()) << file.status();
    if (!file.ok()) return out;
    for (const auto& [name, t] : file->tensors) out[name] = t.data;
    return out;
  }

  std::filesystem::path dir_;
  std::vector<std::string> files_;
};

TEST_F(TrainingTest, SmokeTrainingLowersTheLossesAndWritesLoadableModels) {
  AutoencoderOptions ae = Autoencoder(40);
  ae.common.log_path = Path("ae.jsonl");
  ae.common.log_every = 10;
  absl::StatusOr<TrainSummary> s = TrainAutoencoder(ae);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->steps, 40);
  EXPECT_LT(s->final_losses["loss"], s->first_losses["loss"]);
  absl::StatusOr<model::Model> ae_model = model::Model::Load(ae.common.out);
  ASSERT_TRUE(ae_model.ok()) << ae_model.status();
  EXPECT_EQ(ae_model->metadata().holdout_styles, "old");
  EXPECT_THAT(ae_model->metadata().provenance, HasSubstr("`test autoencoder`"));
  std::ifstream log(ae.common.log_path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(log, line);) lines.push_back(line);
  ASSERT_EQ(lines.size(), 5u);  // step 1, 10, 20, 30, 40
  EXPECT_THAT(lines.back(), HasSubstr("\"step\":40"));
  EXPECT_THAT(lines.back(), HasSubstr("\"upper\":"));

  TransformerOptions tr = Transformer(20);
  s = TrainTransformer(tr);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_LT(s->final_losses["loss"], s->first_losses["loss"]);
  for (const char* term : {"identity", "cyclic", "structure", "appearance"}) {
    EXPECT_EQ(s->final_losses.count(term), 1u) << term;
  }
  absl::StatusOr<model::Model> m = model::Model::Load(tr.common.out);
  ASSERT_TRUE(m.ok()) << m.status();
  // The held-out style is inherited from the auto-encoder.
  EXPECT_EQ(m->metadata().holdout_styles, "old");
  EXPECT_THAT(m->metadata().provenance, HasSubstr("`test transformer`"));
  EXPECT_THAT(m->metadata().provenance, HasSubstr(ae_model->id()));
  // The auto-encoder is frozen: its tensors are copied unchanged.
  const auto before = Tensors(ae.common.out);
  const auto after = Tensors(tr.common.out);
  EXPECT_EQ(after.at("ae.encoder.1.weight"), before.at("ae.encoder.1.weight"));
  EXPECT_EQ(after.at("reference.upper"), before.at("reference.upper"));
  EXPECT_NE(after.at("te.attn.q.weight"), before.at("te.attn.q.weight"));
}

TEST_F(TrainingTest, InterruptedAndResumedRunsEqualAnUninterruptedOne) {
  AutoencoderOptions straight = Autoencoder(6);
  straight.common.out = Path("straight.safetensors");
  ASSERT_TRUE(TrainAutoencoder(straight).ok());

  AutoencoderOptions split = Autoencoder(6);
  split.common.out = Path("split.safetensors");
  split.common.checkpoint_path = Path("split.ckpt");
  RequestInterrupt();
  absl::StatusOr<TrainSummary> first = TrainAutoencoder(split);
  EXPECT_EQ(first.status().code(), absl::StatusCode::kCancelled);
  EXPECT_TRUE(std::filesystem::exists(split.common.checkpoint_path));
  EXPECT_FALSE(std::filesystem::exists(split.common.out));
  ClearInterrupt();
  split.common.resume = true;
  absl::StatusOr<TrainSummary> second = TrainAutoencoder(split);
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(second->steps, 6);
  EXPECT_EQ(Tensors(split.common.out), Tensors(straight.common.out));

  // A checkpoint resumes only its own run.
  AutoencoderOptions other = split;
  other.common.lr = 1e-2;
  EXPECT_EQ(TrainAutoencoder(other).status().code(),
            absl::StatusCode::kFailedPrecondition);
  AutoencoderOptions missing = split;
  missing.common.checkpoint_path = Path("none.ckpt");
  EXPECT_EQ(TrainAutoencoder(missing).status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(TrainingTest, TransformerResumesAndHonoursSwitchesAndLookahead) {
  ASSERT_TRUE(TrainAutoencoder(Autoencoder(2)).ok());
  TransformerOptions straight = Transformer(4);
  straight.lookahead = 2;
  straight.appearance = false;
  straight.common.out = Path("straight.safetensors");
  absl::StatusOr<TrainSummary> s = TrainTransformer(straight);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->final_losses.count("appearance"), 0u);

  TransformerOptions split = straight;
  split.common.out = Path("split.safetensors");
  RequestInterrupt();
  EXPECT_EQ(TrainTransformer(split).status().code(),
            absl::StatusCode::kCancelled);
  ClearInterrupt();
  split.common.resume = true;
  ASSERT_TRUE(TrainTransformer(split).ok());
  EXPECT_EQ(Tensors(split.common.out), Tensors(straight.common.out));
}

// The style recipe (issue 28): on clips of both data sets it trains the
// transformer against the decoded output with the style code, lowers its
// two terms, pairs contents only within a data set, holds out what it is
// told, and writes the style code's neutral speeds with the model, so that
// the runtime applies the code the losses were computed with.
TEST_F(TrainingTest, StyleRecipeTrainsOnBothDataSetsAndShipsTheStyleCode) {
  GESTYLE_REQUIRE_FULL_DATA();
  const std::filesystem::path d2 = gestyle::testing::Dataset2LocomotionDir();
  if (d2.empty()) GTEST_SKIP() << "dataset-2 locomotion subset not found";
  ASSERT_TRUE(TrainAutoencoder(Autoencoder(2)).ok());
  const std::filesystem::path d1 = gestyle::testing::FullDataDir();
  auto files = [&](std::vector<std::string> d1_names,
                   std::vector<std::string> d2_names) {
    std::vector<std::string> out;
    for (const std::string& n : d1_names) out.push_back((d1 / n).string());
    for (const std::string& n : d2_names) out.push_back((d2 / n).string());
    return out;
  };
  // One sample (bye in happy, a library of guide in happy), whole clips:
  // both terms fall.
  TransformerOptions tr = Transformer(40);
  tr.common.data_files =
      files({"dataset-1_bye_normal_001.bvh", "dataset-1_bye_happy_001.bvh",
             "dataset-1_guide_happy_001.bvh"},
            {});
  tr.recipe = TransformerOptions::Recipe::kStyle;
  tr.lookahead = 0;
  tr.library_clips = 1;
  absl::StatusOr<TrainSummary> s = TrainTransformer(tr);
  ASSERT_TRUE(s.ok()) << s.status();
  for (const char* term : {"frame", "stats"}) {
    ASSERT_EQ(s->final_losses.count(term), 1u) << term;
    EXPECT_LT(s->final_losses[term], s->first_losses[term]) << term;
  }
  EXPECT_EQ(s->final_losses.count("identity"), 0u);
  EXPECT_THAT(s->provenance, HasSubstr("recipe style"));
  absl::StatusOr<model::Model> m = model::Model::Load(tr.common.out);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_TRUE(m->neutral_speed().has_value());
  EXPECT_GT(m->neutral_speed()->minCoeff(), 0.f);
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      stylize::BuildStyle(*m, testing::BundledMotion("bye_happy_001"));
  ASSERT_TRUE(style.ok()) << style.status();
  EXPECT_TRUE((*style)->code.has_value());

  // Both data sets: dataset 2's walk pairs with its own run, never with
  // dataset 1's clips; a held-out content is left out.
  TransformerOptions both = tr;
  both.common.steps = 2;
  both.common.out = Path("both.safetensors");
  both.common.holdout_contents = {"bow"};
  both.common.data_files =
      files({"dataset-1_bye_normal_001.bvh", "dataset-1_bye_happy_001.bvh",
             "dataset-1_guide_normal_001.bvh", "dataset-1_guide_happy_001.bvh",
             "dataset-1_bow_normal_001.bvh", "dataset-1_bow_happy_001.bvh"},
            {"dataset-2_walk_normal_001.bvh", "dataset-2_walk_active_001.bvh",
             "dataset-2_run_normal_001.bvh", "dataset-2_run_active_001.bvh"});
  s = TrainTransformer(both);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_THAT(s->provenance, HasSubstr("(4 content + 4 style clips)"));
}

TEST_F(TrainingTest, ReportsMissingDataAndBadAutoencoderFiles) {
  AutoencoderOptions ae = Autoencoder(1);
  ae.common.data_files.clear();
  ae.common.data_dir = Path("nowhere");
  EXPECT_EQ(TrainAutoencoder(ae).status().code(), absl::StatusCode::kNotFound);
  TransformerOptions tr = Transformer(1);
  EXPECT_EQ(TrainTransformer(tr).status().code(), absl::StatusCode::kNotFound);
  TransformerOptions nowhere = Transformer(1);
  nowhere.common.out = Path("no/such/dir/model.safetensors");
  EXPECT_EQ(TrainTransformer(nowhere).status().code(),
            absl::StatusCode::kInvalidArgument);
  std::ofstream(tr.ae_path) << "not a model";
  EXPECT_EQ(TrainTransformer(tr).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace gestyle::train
