#include "gestyle/model/autoencoder.h"

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::model {
namespace {

using MatD = Eigen::MatrixXd;

Mat RandomMat(Eigen::Index rows, Eigen::Index cols, uint32_t seed,
              float scale = 1.f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-scale, scale);
  Mat m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

void Randomize(Conv1d& conv, uint32_t seed) {
  std::mt19937 rng(seed);
  const float bound =
      1.f / std::sqrt(static_cast<float>(conv.in_channels() * conv.kernel()));
  std::uniform_real_distribution<float> u(-bound, bound);
  std::vector<float> w(static_cast<size_t>(conv.weight().size()));
  for (float& x : w) x = u(rng);
  conv.SetTorchWeight(w);
  for (Eigen::Index i = 0; i < conv.bias().size(); ++i) {
    conv.mutable_bias()[i] = u(rng);
  }
}

Encoder RandomEncoder(uint32_t seed) {
  Encoder e;
  for (int i = 0; i < 3; ++i) Randomize(e.mutable_layer(i), seed + i);
  return e;
}

Decoder RandomDecoder(Decoder d, uint32_t seed) {
  for (int i = 0; i < 3; ++i) Randomize(d.mutable_layer(i), seed + i);
  return d;
}

// Reference implementation in double, straight from the definitions.
MatD NaiveConv(const MatD& in, const Conv1d& conv) {
  const std::vector<float> w = conv.TorchWeight();
  const int cin = conv.in_channels(), cout = conv.out_channels();
  const int k = conv.kernel(), s = conv.stride(), p = conv.padding();
  const int t_in = static_cast<int>(in.cols());
  const int t_out = (t_in + 2 * p - k) / s + 1;
  MatD out(cout, t_out);
  for (int o = 0; o < cout; ++o) {
    for (int t = 0; t < t_out; ++t) {
      double acc = conv.bias()[o];
      for (int i = 0; i < cin; ++i) {
        for (int j = 0; j < k; ++j) {
          const int src = t * s + j - p;
          if (src >= 0 && src < t_in)
            acc += w[(o * cin + i) * k + j] * in(i, src);
        }
      }
      out(o, t) = acc;
    }
  }
  return out;
}

MatD NaiveGelu(MatD x) {
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    const double v = x.data()[i];
    x.data()[i] = 0.5 * v * (1 + std::erf(v / std::sqrt(2.0)));
  }
  return x;
}

MatD NaiveUpsample(const MatD& in) {
  const Eigen::Index l = in.cols();
  MatD out(in.rows(), 2 * l);
  for (Eigen::Index j = 0; j < l; ++j) {
    out.col(2 * j) =
        0.75 * in.col(j) + 0.25 * in.col(std::max<Eigen::Index>(j - 1, 0));
    out.col(2 * j + 1) =
        0.75 * in.col(j) + 0.25 * in.col(std::min<Eigen::Index>(j + 1, l - 1));
  }
  return out;
}

MatD NaiveEncode(const Encoder& e, const Mat& frames) {
  MatD h = frames.cast<double>();
  for (int i = 0; i < 3; ++i) h = NaiveGelu(NaiveConv(h, e.layer(i)));
  return h;
}

MatD NaiveDecode(const Decoder& d, const Mat& latents) {
  MatD h =
      NaiveGelu(NaiveConv(NaiveUpsample(latents.cast<double>()), d.layer(0)));
  h = NaiveGelu(NaiveConv(NaiveUpsample(h), d.layer(1)));
  return NaiveConv(h, d.layer(2));
}

double RelErr(const Mat& a, const MatD& b) {
  EXPECT_EQ(a.rows(), b.rows());
  EXPECT_EQ(a.cols(), b.cols());
  if (a.rows() != b.rows() || a.cols() != b.cols()) return 1e30;
  return ((a.cast<double>() - b).array().abs() / (1 + b.array().abs()))
      .maxCoeff();
}

TEST(AutoencoderTest, ParameterCountsMatchThePaper) {
  const Encoder e;
  const Decoder up = Decoder::Upper();
  const Decoder low = Decoder::Lower();
  EXPECT_EQ(e.ParameterCount(), 10288);
  EXPECT_EQ(up.ParameterCount(), 10311);
  EXPECT_EQ(low.ParameterCount(), 3144);
  EXPECT_EQ(e.ParameterCount() + up.ParameterCount() + low.ParameterCount(),
            kAutoencoderParams);
  EXPECT_EQ(up.out_channels(), kUpperChannels);
  EXPECT_EQ(low.out_channels(), kLowerChannels);
}

TEST(EncoderTest, LatentLengthIsCeilOfQuarter) {
  for (int64_t t = 1; t <= 40; ++t) {
    EXPECT_EQ(LatentLength(t), (t + 3) / 4) << t;
  }
}

TEST(EncoderTest, MatchesNaiveForwardForManyLengths) {
  const Encoder e = RandomEncoder(1);
  for (int t : {1, 2, 3, 5, 16, 17, 18, 19, 64, 101}) {
    const Mat frames = RandomMat(kInputChannels, t, 20 + t);
    const Mat latents = e.Forward(frames);
    ASSERT_EQ(latents.rows(), kLatentDim);
    ASSERT_EQ(latents.cols(), LatentLength(t));
    EXPECT_LT(RelErr(latents, NaiveEncode(e, frames)), 1e-5) << "T=" << t;
  }
}

TEST(EncoderTest, LatentDependsOnlyOnItsReceptiveField) {
  const Encoder e = RandomEncoder(3);
  const int t = 64;
  const Mat frames = RandomMat(kInputChannels, t, 5);
  const Mat base = e.Forward(frames);
  const int k = 7;  // frames [25, 31]
  for (int f = 0; f < t; ++f) {
    Mat changed = frames;
    changed.col(f).array() += 0.5f;
    const Mat out = e.Forward(changed);
    if (f < 4 * k - 3 || f > 4 * k + 3) {
      EXPECT_EQ(out.col(k), base.col(k)) << "frame " << f;
    } else {
      EXPECT_NE(out.col(k), base.col(k)) << "frame " << f;
    }
  }
}

TEST(EncoderTest, WindowsReproduceTheClipPastTheirFirstLatent) {
  const Encoder e = RandomEncoder(4);
  const int t = 90;  // L = 23
  const Mat frames = RandomMat(kInputChannels, t, 6);
  const Mat full = e.Forward(frames);
  // Interior window [4a, 4b), the clip's start and its end.
  struct Window {
    int a, end_frame, first_exact;
  };
  for (const Window w :
       {Window{5, 48, 6}, Window{0, 32, 0}, Window{10, t, 11}}) {
    const Mat part =
        e.Forward(frames.middleCols(4 * w.a, w.end_frame - 4 * w.a));
    for (Eigen::Index j = w.first_exact - w.a; j < part.cols(); ++j) {
      EXPECT_LT((part.col(j) - full.col(w.a + j)).cwiseAbs().maxCoeff(), 1e-6)
          << "window at " << w.a << ", latent " << w.a + j;
    }
  }
}

TEST(DecoderTest, MatchesNaiveForwardAndCrops) {
  for (const bool upper : {true, false}) {
    const Decoder d = RandomDecoder(upper ? Decoder::Upper() : Decoder::Lower(),
                                    upper ? 10 : 20);
    for (int l : {1, 2, 4, 5, 25}) {
      const Mat latents = RandomMat(kLatentDim, l, 30 + l);
      const MatD expected = NaiveDecode(d, latents);
      ASSERT_EQ(expected.cols(), 4 * l);
      for (int64_t frames : {int64_t{4} * l, int64_t{4} * l - 3}) {
        if (frames < 1) continue;
        const Mat out = d.Decode(latents, frames);
        ASSERT_EQ(out.rows(), d.out_channels());
        ASSERT_EQ(out.cols(), frames);
        EXPECT_LT(RelErr(out, expected.leftCols(frames)), 1e-5)
            << (upper ? "upper" : "lower") << " L=" << l << " T=" << frames;
      }
    }
  }
}

// Decode computes only what the frames asked for read (ForwardStack); the
// result is the prefix of the whole decode.
TEST(DecoderTest, FewerFramesAreThePrefixOfTheWholeDecode) {
  const Decoder d = RandomDecoder(Decoder::Upper(), 40);
  for (int l : {1, 4, 33, 100}) {
    const Mat latents = RandomMat(kLatentDim, l, l);
    const Mat whole = d.Decode(latents, 4 * l);
    for (int frames : {1, 2 * l, 4 * l - 1}) {
      if (frames < 1) continue;
      const Mat out = d.Decode(latents, frames);
      ASSERT_EQ(out.cols(), frames);
      EXPECT_LT((out - whole.leftCols(frames)).cwiseAbs().maxCoeff(), 1e-6f)
          << "L=" << l << " frames=" << frames;
    }
  }
}

TEST(DecoderTest, FramesDependOnlyOnFiveLatents) {
  const Decoder d = RandomDecoder(Decoder::Lower(), 50);
  const int l = 20;
  const Mat latents = RandomMat(kLatentDim, l, 7);
  const Mat base = d.Decode(latents, 4 * l);
  const int j = 9;
  for (int k = 0; k < l; ++k) {
    Mat changed = latents;
    changed.col(k).array() += 0.5f;
    const Mat out = d.Decode(changed, 4 * l);
    const bool same = out.middleCols(4 * j, 4) == base.middleCols(4 * j, 4);
    EXPECT_EQ(same, k < j - 2 || k > j + 2) << "latent " << k;
  }
}

TEST(DecoderTest, WindowsReproduceTheClipTwoLatentsIn) {
  const Decoder d = RandomDecoder(Decoder::Upper(), 60);
  const int l = 30;
  const Mat latents = RandomMat(kLatentDim, l, 8);
  const Mat full = d.Decode(latents, 4 * l);
  struct Window {
    int a, b, first_exact, last_exact;
  };
  for (const Window w :
       {Window{6, 16, 8, 13}, Window{0, 10, 0, 7}, Window{21, l, 23, l - 1}}) {
    const Mat part =
        d.Decode(latents.middleCols(w.a, w.b - w.a), 4 * (w.b - w.a));
    for (int j = w.first_exact; j <= w.last_exact; ++j) {
      EXPECT_LT((part.middleCols(4 * (j - w.a), 4) - full.middleCols(4 * j, 4))
                    .cwiseAbs()
                    .maxCoeff(),
                1e-6)
          << "window [" << w.a << ", " << w.b << "), latent " << j;
    }
    // Just outside the exact range the window's edge shows.
    if (w.a > 0) {
      EXPECT_NE(part.middleCols(4 * (w.first_exact - 1 - w.a), 4),
                full.middleCols(4 * (w.first_exact - 1), 4));
    }
    if (w.b < l) {
      EXPECT_NE(part.middleCols(4 * (w.last_exact + 1 - w.a), 4),
                full.middleCols(4 * (w.last_exact + 1), 4));
    }
  }
}

}  // namespace
}  // namespace gestyle::model
