#include "gestyle/model/streaming.h"

#include <algorithm>
#include <cstdint>
#include <random>
#include <thread>
#include <vector>

#include "gestyle/model/autoencoder.h"
#include "gestyle/model/config.h"
#include "gestyle/model/layers.h"
#include "gestyle/model/model.h"
#include "gestyle/model/tokens.h"
#include "gestyle/model/transformer.h"
#include "gtest/gtest.h"

namespace gestyle::model {
namespace {

Mat RandomMat(Eigen::Index rows, Eigen::Index cols, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  Mat m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

float MaxAbsDiff(const Mat& a, const Mat& b) {
  return (a - b).cwiseAbs().maxCoeff();
}

// Every layer kind and geometry of the model, with random weights
// (Model::RandomInit), plus a convolution of another geometry.
class StepperTest : public ::testing::Test {
 protected:
  StepperTest()
      : model_(Model::RandomInit(7)),
        causal_model_(Model::RandomInit(8, Geometry::kCausal)),
        odd_conv_(5, 6, 5, 3, 2),
        encoder_(model_.encoder().stack()),
        upper_(model_.upper_decoder().stack()),
        causal_encoder_(causal_model_.encoder().stack()),
        causal_upper_(causal_model_.upper_decoder().stack()) {
    Mat w = RandomMat(6, 25, 3);
    odd_conv_.SetTorchWeight(
        absl::MakeConstSpan(w.data(), static_cast<size_t>(w.size())));
    odd_conv_.mutable_bias() = RandomMat(6, 1, 4);
  }

  std::vector<Layer> Layers() const {
    std::vector<Layer> layers(encoder_.begin(), encoder_.end());
    layers.insert(layers.end(), upper_.begin(), upper_.end());
    layers.insert(layers.end(), causal_encoder_.begin(), causal_encoder_.end());
    layers.insert(layers.end(), causal_upper_.begin(), causal_upper_.end());
    layers.push_back(
        Layer{LayerShape::Conv(5, 6, 5, 3, 2, Activation::kGelu), &odd_conv_});
    return layers;
  }

  // Pushes `in` in batches of random sizes 1..max_push, collecting every
  // output; Finish at the end.
  static Mat Stepped(const Layer& layer, const Mat& in, int max_push,
                     uint32_t seed) {
    LayerStepper stepper(layer, max_push);
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> batch(1, max_push);
    Mat out(layer.shape.out_channels, layer.shape.OutputLength(in.cols()));
    int64_t made = 0;
    auto take = [&] {
      const ConstMatRef m = stepper.made();
      out.middleCols(made, m.cols()) = m;
      made += m.cols();
    };
    for (Eigen::Index c = 0; c < in.cols();) {
      const Eigen::Index n = std::min<Eigen::Index>(batch(rng), in.cols() - c);
      stepper.Push(in.middleCols(c, n));
      stepper.Step();
      take();
      c += n;
    }
    stepper.Finish();
    stepper.Step();
    take();
    EXPECT_EQ(made, out.cols());
    return out;
  }

  Model model_;
  Model causal_model_;  // the real-time model's geometry
  Conv1d odd_conv_;
  std::array<Layer, Encoder::kStackLayers> encoder_;
  std::array<Layer, Decoder::kStackLayers> upper_;
  std::array<Layer, Encoder::kStackLayers> causal_encoder_;
  std::array<Layer, Decoder::kStackLayers> causal_upper_;
};

TEST_F(StepperTest, ReceptiveFieldAndDelayOfEachLayerKind) {
  // conv k1: output i reads input i.
  const LayerShape k1 = encoder_[0].shape;
  EXPECT_EQ(k1.Delay(), 0);
  // conv k3 s2 p1: inputs 2i-1 .. 2i+1.
  const LayerShape s2 = encoder_[1].shape;
  EXPECT_EQ(s2.Delay(), 1);
  // upsample: output 2j reads inputs j-1, j; 2j+1 reads j, j+1.
  const LayerShape up = upper_[0].shape;
  EXPECT_EQ(up.Delay(), 1);
  // conv k3 s1 p1: inputs i-1 .. i+1.
  const LayerShape k3 = upper_[1].shape;
  EXPECT_EQ(k3.Delay(), 1);
  for (int64_t i = 0; i < 20; ++i) {
    EXPECT_EQ(k1.LastInput(i), i);
    EXPECT_EQ(s2.LastInput(i), 2 * i + 1);
    EXPECT_EQ(up.LastInput(i), (i + 1) / 2);
    EXPECT_EQ(k3.LastInput(i), i + 1);
  }
  // The stacks compose them: latent l reads frames up to 4l + 3, decoded
  // frame t latents up to floor((floor(t / 2) + 3) / 2).
  for (int64_t i = 0; i < 40; ++i) {
    EXPECT_EQ(StackLastInput(encoder_, i), 4 * i + 3);
    EXPECT_EQ(StackLastInput(upper_, i), (i / 2 + 3) / 2);
  }
}

// The causal geometry reads no later input: each layer waits for nothing
// beyond its own position, latent l for frames up to 4l, decoded frame t for
// latents up to floor(t / 4).
TEST_F(StepperTest, CausalLayersReadNoLaterInput) {
  for (const Layer& layer : causal_encoder_) EXPECT_EQ(layer.shape.Delay(), 0);
  for (const Layer& layer : causal_upper_) EXPECT_EQ(layer.shape.Delay(), 0);
  const LayerShape up = causal_upper_[0].shape;
  const LayerShape k3 = causal_upper_[1].shape;
  const LayerShape s2 = causal_encoder_[1].shape;
  for (int64_t i = 0; i < 20; ++i) {
    EXPECT_EQ(up.LastInput(i), i / 2);
    EXPECT_EQ(k3.LastInput(i), i);
    EXPECT_EQ(s2.LastInput(i), 2 * i);
  }
  for (int64_t i = 0; i < 40; ++i) {
    EXPECT_EQ(StackLastInput(causal_encoder_, i), 4 * i);
    EXPECT_EQ(StackLastInput(causal_upper_, i), i / 4);
  }
  // Same output lengths as the paper's geometry: the shapes of the tensors
  // and of every buffer are the same.
  for (int64_t t : {1, 2, 3, 7, 8, 33}) {
    EXPECT_EQ(StackOutputLength(causal_encoder_, t),
              StackOutputLength(encoder_, t));
    EXPECT_EQ(StackOutputLength(causal_upper_, t),
              StackOutputLength(upper_, t));
  }
}

// The receptive field is exact: output i changes with input LastInput(i)
// and not with any later input.
TEST_F(StepperTest, ReceptiveFieldIsTightOnRandomInput) {
  for (const Layer& layer : Layers()) {
    const LayerShape& s = layer.shape;
    SCOPED_TRACE(::testing::Message() << s.in_channels << "->" << s.out_channels
                                      << " k" << s.kernel);
    const int64_t t = 24;
    const Mat in = RandomMat(s.in_channels, t, 11);
    Mat out(s.out_channels, s.OutputLength(t));
    ForwardStack({layer}, in, out);
    for (int64_t i = 0; i < out.cols(); ++i) {
      const int64_t last = s.LastInput(i);
      if (last >= t - 1) continue;  // its window reaches the trail
      Mat later = in;
      later.rightCols(t - last - 1).setRandom();
      Mat out_later(s.out_channels, out.cols());
      ForwardStack({layer}, later, out_later);
      EXPECT_EQ(out_later.col(i), out.col(i)) << "output " << i;
      Mat moved = in;
      moved.col(last).array() += 0.5f;
      Mat out_moved(s.out_channels, out.cols());
      ForwardStack({layer}, moved, out_moved);
      EXPECT_NE(out_moved.col(i), out.col(i)) << "output " << i;
    }
  }
}

TEST_F(StepperTest, SteppedEqualsOfflineInAnyBatching) {
  for (const Layer& layer : Layers()) {
    const LayerShape& s = layer.shape;
    for (int64_t t : {1, 2, 3, 7, 8, 33, 100}) {
      SCOPED_TRACE(::testing::Message()
                   << s.in_channels << "->" << s.out_channels << " k"
                   << s.kernel << " T=" << t);
      const Mat in = RandomMat(s.in_channels, t, static_cast<uint32_t>(t));
      const int64_t length = s.OutputLength(t);
      if (length == 0) continue;
      Mat offline(s.out_channels, length);
      ForwardStack({layer}, in, offline);
      for (int max_push : {1, 3, 8, 32}) {
        EXPECT_LE(MaxAbsDiff(Stepped(layer, in, max_push, 5), offline), 1e-5f)
            << "max_push " << max_push;
      }
    }
  }
}

// Output i is made by the Push of input LastInput(i), not before.
TEST_F(StepperTest, OutputIsMadeAsSoonAsItsInputsArrive) {
  for (const Layer& layer : Layers()) {
    const LayerShape& s = layer.shape;
    LayerStepper stepper(layer, 1);
    const Mat in = RandomMat(s.in_channels, 40, 2);
    for (int64_t c = 0; c < in.cols(); ++c) {
      stepper.Push(in.col(c));
      EXPECT_TRUE(stepper.Ready() || s.LastInput(stepper.outputs()) > c);
      stepper.Step();
      EXPECT_FALSE(stepper.Ready());
      // Made: every output whose last input is c or earlier.
      if (stepper.outputs() > 0) {
        EXPECT_LE(s.LastInput(stepper.outputs() - 1), c);
      }
      EXPECT_GT(s.LastInput(stepper.outputs()), c);
    }
    stepper.Finish();
    // The outputs whose windows reach into the trailing padding remain.
    EXPECT_EQ(stepper.Ready(), stepper.outputs() < s.OutputLength(in.cols()));
    stepper.Step();
    EXPECT_EQ(stepper.outputs(), s.OutputLength(in.cols()));
    // Reset starts a new sequence from scratch.
    stepper.Reset();
    EXPECT_EQ(stepper.outputs(), 0);
    EXPECT_EQ(stepper.inputs(), 0);
  }
}

TEST_F(StepperTest, StacksSteppedEqualTheOfflineEncoderAndDecoders) {
  for (const Model* model : {&model_, &causal_model_}) {
    SCOPED_TRACE(GeometryName(model->geometry()));
    const Mat frames = RandomMat(kInputChannels, 203, 9);
    const Mat latents = model->encoder().Forward(frames);
    const Mat upper =
        model->upper_decoder().Decode(latents, 4 * latents.cols());
    const Mat lower =
        model->lower_decoder().Decode(latents, 4 * latents.cols());
    const std::array<Layer, Decoder::kStackLayers> upper_stack =
        model->upper_decoder().stack();
    for (int batch : {1, 8, 13}) {
      SCOPED_TRACE(::testing::Message() << "batch " << batch);
      StackStepper enc(model->encoder().stack(), batch);
      StackWorkspace work;
      Mat stepped_latents(kLatentDim, latents.cols());
      int64_t made = 0;
      auto take = [&](Mat& into, const ConstMatRef& m) {
        into.middleCols(made, m.cols()) = m;
        made += m.cols();
      };
      for (Eigen::Index c = 0; c < frames.cols(); c += batch) {
        const Eigen::Index n = std::min<Eigen::Index>(batch, frames.cols() - c);
        take(stepped_latents, enc.Push(frames.middleCols(c, n), work));
      }
      take(stepped_latents, enc.Finish(work));
      ASSERT_EQ(made, latents.cols());
      EXPECT_LE(MaxAbsDiff(stepped_latents, latents), 1e-5f);

      const std::array<Layer, Decoder::kStackLayers> lower_stack =
          model->lower_decoder().stack();
      for (const Mat* expected : {&upper, &lower}) {
        StackStepper dec(expected == &upper ? absl::MakeConstSpan(upper_stack)
                                            : absl::MakeConstSpan(lower_stack),
                         batch);
        Mat stepped(expected->rows(), expected->cols());
        made = 0;
        for (Eigen::Index c = 0; c < latents.cols(); c += batch) {
          const Eigen::Index n =
              std::min<Eigen::Index>(batch, latents.cols() - c);
          take(stepped, dec.Push(latents.middleCols(c, n), work));
        }
        take(stepped, dec.Finish(work));
        ASSERT_EQ(made, expected->cols());
        EXPECT_LE(MaxAbsDiff(stepped, *expected), 1e-5f);
      }
    }
  }
}

// Stacks work in their owner's workspace (StackStepper::Push) and keep only
// their own columns between pushes: two stacks taking turns in one
// workspace (each finding the other's columns in it), each push on a thread
// of its own, give bit for bit what each gives stepped alone.
TEST_F(StepperTest, StacksTakingTurnsOnAnyThreadKeepTheirOwnState) {
  const Mat a_frames = RandomMat(kInputChannels, 67, 21);
  const Mat b_frames = RandomMat(kInputChannels, 67, 22);
  constexpr int kBatch = 8;
  auto alone = [&](const Mat& frames) {
    StackStepper enc(model_.encoder().stack(), kBatch);
    StackWorkspace work(enc.work_size());
    Mat out(kLatentDim, 0);
    auto take = [&](const ConstMatRef& m) {
      out.conservativeResize(Eigen::NoChange, out.cols() + m.cols());
      out.rightCols(m.cols()) = m;
    };
    for (Eigen::Index c = 0; c < frames.cols(); c += kBatch) {
      take(enc.Push(frames.middleCols(
                        c, std::min<Eigen::Index>(kBatch, frames.cols() - c)),
                    work));
    }
    take(enc.Finish(work));
    return out;
  };
  const Mat a_alone = alone(a_frames);
  const Mat b_alone = alone(b_frames);

  StackStepper a(model_.encoder().stack(), kBatch);
  StackStepper b(model_.encoder().stack(), kBatch);
  StackWorkspace shared;
  Mat a_turns(kLatentDim, 0), b_turns(kLatentDim, 0);
  auto on_new_thread = [&shared](StackStepper& stack, const Mat& frames,
                                 Eigen::Index c, Mat& out) {
    std::thread([&] {
      const ConstMatRef m =
          c < frames.cols()
              ? stack.Push(frames.middleCols(c, std::min<Eigen::Index>(
                                                    kBatch, frames.cols() - c)),
                           shared)
              : stack.Finish(shared);
      out.conservativeResize(Eigen::NoChange, out.cols() + m.cols());
      out.rightCols(m.cols()) = m;
    }).join();
  };
  for (Eigen::Index c = 0; c < a_frames.cols() + kBatch; c += kBatch) {
    on_new_thread(a, a_frames, c, a_turns);
    on_new_thread(b, b_frames, c, b_turns);
  }
  ASSERT_EQ(a_turns.cols(), a_alone.cols());
  ASSERT_EQ(b_turns.cols(), b_alone.cols());
  EXPECT_TRUE(a_turns == a_alone);
  EXPECT_TRUE(b_turns == b_alone);
  EXPECT_FALSE(a_alone == b_alone);  // the two streams differ
}

TEST(TokenStepperTest, SteppedTokensAreTokenizeOfTheWholeSequence) {
  for (int64_t l : {2, 3, 4, 37, 38}) {
    SCOPED_TRACE(::testing::Message() << "L=" << l);
    const Mat latents = RandomMat(kLatentDim, l, static_cast<uint32_t>(l));
    const Mat expected = Tokenize(latents);
    TokenStepper stepper(8, kMaxBandTokens + 1);
    int64_t checked = 0;
    for (Eigen::Index c = 0; c < l; c += 3) {
      const Eigen::Index n = std::min<Eigen::Index>(3, l - c);
      stepper.Push(latents.middleCols(c, n));
      // Token n exists as soon as latent LastLatentOfToken(n) does.
      const int64_t pushed = c + n;
      EXPECT_EQ(stepper.tokens(),
                pushed >= kTokenLatents
                    ? (pushed - kTokenLatents) / kTokenStride + 1
                    : 0);
      // Each new token as Tokenize makes it (its latents are copies).
      for (; checked < stepper.tokens(); ++checked) {
        EXPECT_EQ(Mat(stepper.Tokens(checked, 1)), expected.col(checked))
            << "token " << checked;
      }
    }
    stepper.Finish();
    ASSERT_EQ(stepper.tokens(), expected.cols());
    // The window: any run of the newest tokens as one block.
    const int64_t first = std::max<int64_t>(0, expected.cols() - 5);
    const ConstMatRef window = stepper.Tokens(first, expected.cols() - first);
    EXPECT_EQ(Mat(window), expected.rightCols(expected.cols() - first));
    stepper.Reset();
    EXPECT_EQ(stepper.tokens(), 0);
  }
}

TEST(MergeStepperTest, SteppedLatentsAreMergeOfTheWholeSequence) {
  for (Geometry g : {Geometry::kCentered, Geometry::kCausal}) {
    for (int64_t n : {1, 2, 5, 30}) {
      for (int64_t l : {2 * n, 2 * n + 1}) {
        SCOPED_TRACE(::testing::Message()
                     << GeometryName(g) << " N=" << n << " L=" << l);
        const Mat tokens = RandomMat(kTokenDim, n, static_cast<uint32_t>(l));
        const Mat expected = Merge(tokens, l, g);
        MergeStepper stepper(g);
        Mat stepped(kLatentDim, l);
        int64_t made = 0;
        for (int64_t t = 0; t < n; ++t) {
          // While streaming, token t is made once latents up to 2t + 3
          // exist (the last tokens, at the end, with fewer).
          const ConstMatRef m =
              stepper.Push(tokens.col(t), std::min(l, 2 * t + 4));
          // Each token completes the two latents it ends (the causal
          // geometry: the two after its own first two; token 0 four).
          if (g == Geometry::kCentered) {
            ASSERT_EQ(m.cols(), kTokenStride);
          } else if (2 * t + 4 <= l) {
            ASSERT_EQ(m.cols(), t == 0 ? 4 : kTokenStride);
          }
          stepped.middleCols(made, m.cols()) = m;
          made += m.cols();
        }
        const ConstMatRef rest = stepper.Finish(l);
        ASSERT_EQ(made + rest.cols(), l);
        stepped.rightCols(rest.cols()) = rest;
        EXPECT_LE(MaxAbsDiff(stepped, expected), 1e-6f);
      }
    }
  }
}

}  // namespace
}  // namespace gestyle::model
