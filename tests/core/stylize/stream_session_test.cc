#include "gestyle/stylize/stream_session.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <new>
#include <string>
#include <thread>
#include <tuple>
#include <utility>
#include <vector>

#include "absl/strings/str_format.h"
#include "gestyle/model/config.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/motion/rotation.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/stylize/style.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

// Counts operator new calls made by this thread while counting is on, so the
// steady-state test can assert that Push and Pop do not allocate. Everything
// else in the binary allocates through it unchanged.
namespace {
thread_local bool g_count_allocations = false;
thread_local int64_t g_allocations = 0;

void* CountedAlloc(std::size_t size) {
  if (g_count_allocations) ++g_allocations;
  void* p = std::malloc(size == 0 ? 1 : size);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
}  // namespace

void* operator new(std::size_t size) { return CountedAlloc(size); }
void* operator new[](std::size_t size) { return CountedAlloc(size); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace gestyle::stylize {

class StreamSessionTestPeer {
 public:
  static std::vector<int64_t> Capacities(const StreamSession& s) {
    return s.BufferCapacities();
  }
};

namespace {

using ::testing::HasSubstr;

constexpr double kMaxAngle = 1e-4;        // rad
constexpr double kMaxTranslation = 1e-3;  // cm

motion::Motion LoadClip(const std::string& name) {
  absl::StatusOr<motion::Motion> m =
      motion::ReadBvhFile(gestyle::testing::BundledClip(name).string());
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? *std::move(m) : motion::Motion();
}

// `clip` repeated (frames appended as they are) up to `frames` frames.
motion::Motion Loop(const motion::Motion& clip, int frames) {
  motion::Motion out = clip;
  out.Resize(frames);
  const size_t n = static_cast<size_t>(clip.num_joints());
  for (int f = 0; f < frames; ++f) {
    const size_t src = static_cast<size_t>(f % clip.num_frames) * n;
    std::copy_n(clip.rotations.begin() + src, n, out.rotations.begin() + f * n);
    std::copy_n(clip.translations.begin() + src, n,
                out.translations.begin() + f * n);
  }
  return out;
}

// `a` followed by `b` (same joints), on a's skeleton: b's bone lengths
// differ slightly (LowerLeg_R), so its translations other than the Hips' are
// replaced by a's offsets, which is the pose a stream of them describes.
motion::Motion Concat(const motion::Motion& a, const motion::Motion& b) {
  motion::Motion out = a;
  out.num_frames = a.num_frames + b.num_frames;
  out.rotations.insert(out.rotations.end(), b.rotations.begin(),
                       b.rotations.end());
  out.translations.insert(out.translations.end(), b.translations.begin(),
                          b.translations.end());
  const int hips = *a.skeleton.Find("Hips");
  for (int f = a.num_frames; f < out.num_frames; ++f) {
    for (int j = 0; j < out.num_joints(); ++j) {
      if (j != hips) out.translation(f, j) = a.skeleton.joint(j).offset;
    }
  }
  return out;
}

motion::Motion AtRate(const motion::Motion& clip, double fps) {
  absl::StatusOr<motion::Motion> r = motion::Resample(clip, fps);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? *std::move(r) : motion::Motion();
}

struct Frame {
  int64_t index = 0;
  std::vector<Eigen::Quaterniond> rotations;
  Eigen::Vector3d hips;
};

void PopAll(StreamSession& s, std::vector<Frame>* out) {
  OutputFrame f;
  while (s.Pop(&f)) {
    out->push_back({f.index,
                    {f.rotations.begin(), f.rotations.end()},
                    f.hips_translation});
  }
}

// Pushes every frame of `clip`, popping after each push; available[p] is the
// number of output frames popped once input frame p has been pushed.
struct StreamResult {
  std::vector<Frame> frames;
  std::vector<int64_t> available;
  absl::Status finish;
};
StreamResult Stream(StreamSession& s, const motion::Motion& clip) {
  StreamResult r;
  const int hips = *clip.skeleton.Find("Hips");
  for (int f = 0; f < clip.num_frames; ++f) {
    absl::Status st =
        s.Push(motion::FrameRotations(clip, f), clip.translation(f, hips));
    EXPECT_TRUE(st.ok()) << "frame " << f << ": " << st;
    PopAll(s, &r.frames);
    r.available.push_back(static_cast<int64_t>(r.frames.size()));
  }
  r.finish = s.Finish();
  PopAll(s, &r.frames);
  return r;
}

// Last model input frame model output frame t needs, from the receptive
// fields (encoder latent l: frames <= 4l+3; token n: latents <= 2n+3;
// transfer of n: tokens <= n+f; merged latent m: tokens <= m/2; decoder frame
// t: latents <= (t/2+1)/2+1).
int64_t ModelNeed(int64_t t, int f) {
  const int64_t latent = (t / 2 + 1) / 2 + 1;
  const int64_t token = latent / 2 + f;
  return 4 * (2 * token + 3) + 3;
}

// The input frame output frame n needs at `fps`, through Resample's index
// arithmetic on both sides.
int64_t InputNeed(int64_t n, int f, double fps) {
  if (IsModelRate(fps)) return ModelNeed(n, f);
  const motion::ResampleTap out = motion::ResampleTapAt(
      n, model::kModelFps / fps, std::numeric_limits<int64_t>::max());
  const int64_t t = out.first + (out.alpha > 0 ? 1 : 0);
  const motion::ResampleTap in =
      motion::ResampleTapAt(ModelNeed(t, f), fps / model::kModelFps,
                            std::numeric_limits<int64_t>::max());
  return in.first + (in.alpha > 0 ? 1 : 0);
}

class StreamSessionTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { SetUpWith(model::Geometry::kCentered); }
  static void SetUpWith(model::Geometry geometry) {
    content_ = new motion::Motion(LoadClip("bye_normal_001"));
    // A model with a style code (neutral speeds from the content clip),
    // so that every comparison with the offline pipeline covers the code's
    // causal track too (styles of the soft and hard swaps carry a code).
    const model::Model random = model::Model::RandomInit(1, geometry);
    absl::StatusOr<motion::ModelClip> neutral_clip =
        motion::EncodeClip(*content_, random.reference());
    ASSERT_TRUE(neutral_clip.ok()) << neutral_clip.status();
    const std::vector<const Eigen::MatrixXf*> neutral_clips = {
        &neutral_clip->upper};
    absl::StatusOr<model::UpperStatistics> neutral =
        model::PoolUpperStatistics(neutral_clips, content_->fps);
    ASSERT_TRUE(neutral.ok()) << neutral.status();
    absl::StatusOr<model::Model> with_code =
        random.WithNeutralSpeed(neutral->speed, "stream session test");
    ASSERT_TRUE(with_code.ok()) << with_code.status();
    model_ = new std::shared_ptr<const model::Model>(
        std::make_shared<const model::Model>(*std::move(with_code)));
    absl::StatusOr<std::shared_ptr<const Style>> style =
        BuildStyle(**model_, LoadClip("bye_happy_001"));
    ASSERT_TRUE(style.ok()) << style.status();
    ASSERT_TRUE((*style)->code.has_value());
    style_ = new std::shared_ptr<const Style>(*std::move(style));
    // 2 x (111 + 150) frames at 30 fps: ~130 tokens, so that bands are
    // windows of the stream rather than the whole clip.
    const motion::Motion both = Concat(*content_, LoadClip("guide_normal_001"));
    long_content_ = new motion::Motion(Concat(both, both));
  }
  static void TearDownTestSuite() {
    delete model_;
    delete style_;
    delete content_;
    delete long_content_;
  }
  static const std::shared_ptr<const model::Model>& model() { return *model_; }
  static const std::shared_ptr<const Style>& style() { return *style_; }
  static const motion::Motion& content() { return *content_; }
  static const motion::Motion& long_content() { return *long_content_; }

  static StreamSession MakeSession(
      Method method, int f, double fps,
      const std::shared_ptr<const Style>& with_style = nullptr,
      float strength = kDefaultStrength,
      LowerBody lower_body = LowerBody::kEstimated) {
    StreamOptions options;
    options.method = method;
    options.lookahead_tokens = f;
    options.input_fps = fps;
    options.strength = strength;
    options.lower_body = lower_body;
    absl::StatusOr<StreamSession> s = StreamSession::Create(
        model(), with_style != nullptr ? with_style : style(),
        content().skeleton, options);
    EXPECT_TRUE(s.ok()) << s.status();
    return *std::move(s);
  }

  // Streams `clip` and compares every frame with StylizeOffline.
  static void ExpectMatchesOffline(
      const motion::Motion& clip, Method method, int f,
      const std::shared_ptr<const Style>& with_style = nullptr,
      float strength = kDefaultStrength,
      LowerBody lower_body = LowerBody::kEstimated) {
    const std::shared_ptr<const Style>& st =
        with_style != nullptr ? with_style : style();
    StylizeOptions options;
    options.method = method;
    options.lookahead_tokens = f;
    options.strength = strength;
    options.lower_body = lower_body;
    absl::StatusOr<motion::Motion> offline =
        StylizeOffline(*model(), *st, clip, options);
    ASSERT_TRUE(offline.ok()) << offline.status();
    StreamSession s =
        MakeSession(method, f, clip.fps, st, strength, lower_body);
    const StreamResult r = Stream(s, clip);
    ASSERT_TRUE(r.finish.ok()) << r.finish;
    ASSERT_EQ(r.frames.size(), static_cast<size_t>(offline->num_frames));
    ASSERT_EQ(offline->num_frames, clip.num_frames);
    const int hips = *clip.skeleton.Find("Hips");
    double worst_angle = 0, worst_translation = 0;
    for (int n = 0; n < offline->num_frames; ++n) {
      const Frame& fr = r.frames[static_cast<size_t>(n)];
      ASSERT_EQ(fr.index, n);
      ASSERT_EQ(fr.rotations.size(), static_cast<size_t>(clip.num_joints()));
      for (int j = 0; j < clip.num_joints(); ++j) {
        worst_angle =
            std::max(worst_angle,
                     motion::GeodesicAngle(fr.rotations[static_cast<size_t>(j)],
                                           offline->rotation(n, j)));
      }
      worst_translation = std::max(
          worst_translation,
          (fr.hips - offline->translation(n, hips)).cwiseAbs().maxCoeff());
    }
    EXPECT_LE(worst_angle, kMaxAngle);
    EXPECT_LE(worst_translation, kMaxTranslation);
    const std::string key = absl::StrFormat(
        "%s_f%d_%gfps_%dframes_%dclips_s%g", MethodName(method), f, clip.fps,
        clip.num_frames, st->num_clips(), strength);
    RecordProperty("worst_angle_rad_" + key,
                   absl::StrFormat("%.3g", worst_angle));
    RecordProperty("worst_hips_cm_" + key,
                   absl::StrFormat("%.3g", worst_translation));
  }

 private:
  static std::shared_ptr<const model::Model>* model_;
  static std::shared_ptr<const Style>* style_;
  static motion::Motion* content_;
  static motion::Motion* long_content_;
};

std::shared_ptr<const model::Model>* StreamSessionTest::model_ = nullptr;
std::shared_ptr<const Style>* StreamSessionTest::style_ = nullptr;
motion::Motion* StreamSessionTest::content_ = nullptr;
motion::Motion* StreamSessionTest::long_content_ = nullptr;

// The real-time model's geometry (model/config.h Geometry): the same
// fixture on a causal model.
class CausalStreamSessionTest : public StreamSessionTest {
 protected:
  static void SetUpTestSuite() { SetUpWith(model::Geometry::kCausal); }
};

// Last model input frame causal model output frame t needs, from the
// receptive fields, independently of the library's composition: in the
// padded stream (p = t + 24), decoded frame p reads latent floor(p / 4),
// merged latent k the oldest token covering it, floor((k - 2) / 2),
// transfer of token n tokens up to n + f, token n latents up to 2n + 3,
// latent l frames up to 4l. (Less than t for some frames: the output frame
// also waits for its own input frame.)
int64_t CausalModelNeed(int64_t t, int f) {
  const int64_t p = t + kEdgePaddingFrames;
  const int64_t token = (p / 4 - 2) / 2 + f;
  return 4 * (2 * token + 3) - kEdgePaddingFrames;
}

// ---------------------------------------------------------------- latency

TEST(ModelLatencyTest, CausalGeometryFourFramesPlusEightPerLookaheadToken) {
  for (int f = 0; f <= model::kMaxLookahead; ++f) {
    EXPECT_EQ(ModelLatencyFrames(f, model::Geometry::kCausal), 4 + 8 * f)
        << "f = " << f;
    int64_t worst = 0;
    for (int64_t t = 0; t < 64; ++t) {
      worst = std::max(worst, CausalModelNeed(t, f) - t);
    }
    EXPECT_EQ(ModelLatencyFrames(f, model::Geometry::kCausal), worst);
  }
  // The real-time target (issue 32): at most 100 ms at lookahead 0, at 60
  // and at 30 fps input (6 and 3 frames).
  EXPECT_LE(InputLatencyFrames(0, 60.0, model::Geometry::kCausal), 6);
  EXPECT_LE(InputLatencyFrames(0, 30.0, model::Geometry::kCausal), 3);
}

// Every frame of a causal stream as soon as its last input exists (from the
// first frame on: the first content token starts before the content), the
// stream equal to the offline result.
TEST_F(CausalStreamSessionTest, LatencyAt60IsExactAndTight) {
  const motion::Motion clip = Loop(AtRate(content(), 60.0), 500);
  for (int f : {0, 3}) {
    StreamSession s = MakeSession(Method::kSoft, f, 60.0);
    EXPECT_EQ(s.latency_frames(), 4 + 8 * f);
    const StreamResult r = Stream(s, clip);
    ASSERT_TRUE(r.finish.ok()) << r.finish;
    ASSERT_EQ(r.frames.size(), static_cast<size_t>(clip.num_frames));
    const int64_t pushed = clip.num_frames;
    for (int64_t p = 0; p < pushed; ++p) {
      int64_t expected = 0;
      // An output frame also needs its own input frame (the anchoring).
      while (expected < pushed &&
             std::max(CausalModelNeed(expected, f), expected) <= p) {
        ++expected;
      }
      EXPECT_EQ(r.available[static_cast<size_t>(p)], expected)
          << "f = " << f << ", after input " << p;
    }
  }
}

TEST_F(CausalStreamSessionTest, LatencyAt30FpsIsAtMostThreeFrames) {
  motion::Motion exact30 = Loop(content(), 300);
  exact30.fps = 30.0;
  StreamSession s = MakeSession(Method::kSoft, 0, 30.0);
  const int latency = s.latency_frames();
  EXPECT_LE(latency, 3);
  const StreamResult r = Stream(s, exact30);
  ASSERT_TRUE(r.finish.ok()) << r.finish;
  for (int64_t n = 0; n + latency < exact30.num_frames; ++n) {
    EXPECT_GT(r.available[static_cast<size_t>(n + latency)], n)
        << "frame " << n;
  }
}

TEST_F(CausalStreamSessionTest, MatchesOffline) {
  for (int f : {0, 3, 20}) {
    SCOPED_TRACE(::testing::Message() << "f = " << f);
    ExpectMatchesOffline(long_content(), Method::kSoft, f);
    ExpectMatchesOffline(AtRate(long_content(), 60.0), Method::kSoft, f);
  }
  ExpectMatchesOffline(content(), Method::kHard, 0);
  ExpectMatchesOffline(AtRate(content(), 24.0), Method::kAdaIN, 0);
}

TEST_F(CausalStreamSessionTest, MatchesOfflineForStrengthsAndLowerBodies) {
  for (float strength : {0.f, 1.f}) {
    for (LowerBody lower : {LowerBody::kContent, LowerBody::kEstimated}) {
      SCOPED_TRACE(::testing::Message()
                   << "strength " << strength << ", " << LowerBodyName(lower));
      ExpectMatchesOffline(AtRate(content(), 60.0), Method::kSoft, 0, nullptr,
                           strength, lower);
    }
  }
}

TEST_F(CausalStreamSessionTest, ShortStreamsMatchOffline) {
  for (int frames : {1, 2, 5, 9, 17}) {
    SCOPED_TRACE(::testing::Message() << frames << " frames");
    motion::Motion in = content();
    in.Resize(frames);
    std::copy_n(content().rotations.begin(), in.rotations.size(),
                in.rotations.begin());
    std::copy_n(content().translations.begin(), in.translations.size(),
                in.translations.begin());
    ExpectMatchesOffline(in, Method::kSoft, 0);
  }
}

TEST(ModelLatencyTest, TwentyOneFramesPlusEightPerLookaheadToken) {
  for (int f = 0; f <= model::kMaxLookahead; ++f) {
    EXPECT_EQ(ModelLatencyFrames(f), 21 + 8 * f) << "f = " << f;
    // The worst frame of the receptive-field chain, independently.
    int64_t worst = 0;
    for (int64_t t = 0; t < 64; ++t)
      worst = std::max(worst, ModelNeed(t, f) - t);
    EXPECT_EQ(ModelLatencyFrames(f), worst);
  }
}

// latency_frames() against the supremum of InputNeed(n) - n over a long
// stream, for rates of every kind. Where both resampling steps are exact in
// double (and at the model rate) the bound is attained; elsewhere it may
// exceed the observed worst by one frame (see latency_frames()).
TEST_F(StreamSessionTest, InputLatencyBoundsTheNeedAtEveryRate) {
  struct Case {
    double fps;
    bool tight;
    int64_t scan;
  };
  const Case cases[] = {
      {60.0, true, 4000},
      {30.0, true, 4000},
      {120.0, true, 4000},
      {15.0, true, 4000},
      {240.0, true, 4000},
      {45.0, false, 4000},
      {24.0, false, 4000},
      {25.0, false, 4000},
      {50.0, false, 4000},
      {29.97, false, 20000},
      {59.94, false, 20000},
      {1.0, true, 400},
      {1000.0, false, 40000},
      // The bundled clips' rate (1 / 0.0333333 s): its worst phase comes
      // ~5e5 frames (4.6 hours) into the stream.
      {1.0 / 0.0333333, true, 600000},
  };
  for (const Case& c : cases) {
    for (int f : {0, 7, 20}) {
      StreamSession s = MakeSession(Method::kSoft, f, c.fps);
      int64_t worst = 0;
      for (int64_t n = 0; n < c.scan; ++n) {
        worst = std::max(worst, InputNeed(n, f, c.fps) - n);
      }
      EXPECT_GE(s.latency_frames(), worst) << c.fps << " fps, f = " << f;
      if (c.tight) {
        EXPECT_EQ(s.latency_frames(), worst) << c.fps << " fps, f = " << f;
      } else {
        EXPECT_LE(s.latency_frames(), worst + 1) << c.fps << " fps, f = " << f;
      }
    }
  }
}

// At the model rate every output frame appears exactly when its receptive
// field is complete: never later than latency_frames() after it, and the
// frames t = 2 mod 8 not one frame earlier.
TEST_F(StreamSessionTest, LatencyAt60IsExactAndTight) {
  const motion::Motion clip = Loop(AtRate(content(), 60.0), 700);
  for (int f : {0, 7, 20}) {
    StreamSession s = MakeSession(Method::kSoft, f, 60.0);
    const int latency = s.latency_frames();
    EXPECT_EQ(latency, ModelLatencyFrames(f));
    const StreamResult r = Stream(s, clip);
    ASSERT_TRUE(r.finish.ok()) << r.finish;
    ASSERT_EQ(r.frames.size(), static_cast<size_t>(clip.num_frames));
    const int64_t pushed = clip.num_frames;
    int tight_checks = 0;
    for (int64_t n = 0; n < pushed; ++n) {
      ASSERT_EQ(r.frames[static_cast<size_t>(n)].index, n);
      if (n + latency < pushed) {
        EXPECT_GT(r.available[static_cast<size_t>(n + latency)], n)
            << "f = " << f << ", frame " << n;
      }
      if (n % 8 == 2 && n + latency - 1 < pushed) {
        EXPECT_LE(r.available[static_cast<size_t>(n + latency - 1)], n)
            << "f = " << f << ", frame " << n << " came early";
        ++tight_checks;
      }
    }
    EXPECT_GT(tight_checks, 10);
    // Every frame as soon as its last input exists, not later.
    for (int64_t p = 0; p < pushed; ++p) {
      int64_t expected = 0;
      while (expected < pushed && ModelNeed(expected, f) <= p) ++expected;
      EXPECT_EQ(r.available[static_cast<size_t>(p)], expected)
          << "f = " << f << ", after input " << p;
    }
  }
}

// The same at 30 fps (exact), where the latency is ceil((21 + 8f) / 2) input
// frames and the worst frames are n = 1 mod 4; and at the bundled clips' own
// rate, which is not quite 30.
TEST_F(StreamSessionTest, LatencyAt30Fps) {
  motion::Motion exact30 = Loop(content(), 400);
  exact30.fps = 30.0;
  motion::Motion native = Loop(content(), 400);
  for (const motion::Motion* clip : {&exact30, &native}) {
    for (int f : {0, 20}) {
      StreamSession s = MakeSession(Method::kSoft, f, clip->fps);
      const int latency = s.latency_frames();
      if (clip == &exact30) {
        EXPECT_EQ(latency, (ModelLatencyFrames(f) + 1) / 2);
      }
      const StreamResult r = Stream(s, *clip);
      ASSERT_TRUE(r.finish.ok()) << r.finish;
      ASSERT_EQ(r.frames.size(), static_cast<size_t>(clip->num_frames));
      const int64_t pushed = clip->num_frames;
      for (int64_t n = 0; n + latency < pushed; ++n) {
        EXPECT_GT(r.available[static_cast<size_t>(n + latency)], n)
            << clip->fps << " fps, f = " << f << ", frame " << n;
      }
      for (int64_t p = 0; p < pushed; ++p) {
        int64_t expected = 0;
        while (expected < pushed && InputNeed(expected, f, clip->fps) <= p) {
          ++expected;
        }
        EXPECT_EQ(r.available[static_cast<size_t>(p)], expected)
            << clip->fps << " fps, f = " << f << ", after input " << p;
      }
      if (clip == &exact30) {
        for (int64_t n = 1; n + latency - 1 < pushed; n += 4) {
          EXPECT_LE(r.available[static_cast<size_t>(n + latency - 1)], n)
              << "f = " << f << ", frame " << n << " came early";
        }
      }
    }
  }
}

// ------------------------------------------------------------- exactness

TEST_F(StreamSessionTest, MatchesOfflineAt30FpsWithFullLookahead) {
  ExpectMatchesOffline(content(), Method::kSoft, model::kMaxLookahead);
  ExpectMatchesOffline(long_content(), Method::kSoft, model::kMaxLookahead);
}

TEST_F(StreamSessionTest, MatchesOfflineWithShortLookahead) {
  for (int f : {0, 7}) {
    SCOPED_TRACE(::testing::Message() << "f = " << f);
    ExpectMatchesOffline(long_content(), Method::kSoft, f);
  }
}

TEST_F(StreamSessionTest, MatchesOfflineAt60Fps) {
  const motion::Motion clip60 = AtRate(long_content(), 60.0);
  for (int f : {0, 20}) {
    SCOPED_TRACE(::testing::Message() << "f = " << f);
    ExpectMatchesOffline(clip60, Method::kSoft, f);
  }
}

TEST_F(StreamSessionTest, MatchesOfflineAtOtherRates) {
  for (double fps : {24.0, 100.0}) {
    SCOPED_TRACE(::testing::Message() << fps << " fps");
    ExpectMatchesOffline(AtRate(long_content(), fps), Method::kSoft, 7);
  }
}

TEST_F(StreamSessionTest, MatchesOfflineForEveryMethod) {
  for (Method method : {Method::kHard, Method::kAvatarNet, Method::kAdaIN}) {
    for (int f : {3, 20}) {
      SCOPED_TRACE(::testing::Message() << MethodName(method) << ", f = " << f);
      ExpectMatchesOffline(long_content(), method, f);
    }
  }
}

// Streaming is exact for style libraries and every strength as well: both
// paths share TokenTransfer's blend.
TEST_F(StreamSessionTest, MatchesOfflineForLibrariesAndStrengths) {
  const motion::Motion clips[] = {LoadClip("bye_happy_001"),
                                  LoadClip("bye_old_001"),
                                  LoadClip("guide_tired_001")};
  absl::StatusOr<std::shared_ptr<const Style>> library =
      BuildStyle(*model(), absl::MakeConstSpan(clips));
  ASSERT_TRUE(library.ok()) << library.status();
  ASSERT_EQ((*library)->num_clips(), 3);
  for (float strength : {0.f, 0.3f, 1.f}) {
    SCOPED_TRACE(strength);
    ExpectMatchesOffline(long_content(), Method::kSoft, 4, *library, strength);
    ExpectMatchesOffline(long_content(), Method::kAdaIN, 0, *library, strength);
  }
  ExpectMatchesOffline(content(), Method::kHard, model::kMaxLookahead, *library,
                       0.75f);
}

// The Hips and legs from the content stream as offline; and with the
// estimated legs, the foot lock's state (contacts, steps) runs frame by
// frame in both paths.
TEST_F(StreamSessionTest, MatchesOfflineForEitherLowerBody) {
  ExpectMatchesOffline(long_content(), Method::kSoft, 0, nullptr, 1.f,
                       LowerBody::kContent);
  ExpectMatchesOffline(AtRate(long_content(), 60.0), Method::kSoft, 3, nullptr,
                       1.f, LowerBody::kContent);
}

// With the shipped model the estimated feet touch the floor, so the foot lock
// holds and releases them (on the bundled guide clip it steps): streaming
// still equals offline.
// Both shipped models: the default one and the real-time one (causal).
TEST_F(StreamSessionTest, MatchesOfflineWithTheShippedModelsFootLock) {
  for (const char* file : {"default", "realtime"}) {
    SCOPED_TRACE(file);
    absl::StatusOr<model::Model> loaded = model::Model::Load(
        absl::StrCat(GESTYLE_SOURCE_DIR, "/models/", file, ".safetensors"));
    ASSERT_TRUE(loaded.ok()) << loaded.status();
    const bool realtime = std::string(file) == "realtime";
    EXPECT_EQ(loaded->geometry(),
              realtime ? model::Geometry::kCausal : model::Geometry::kCentered);
    auto shipped = std::make_shared<const model::Model>(*std::move(loaded));
    const motion::Motion clip = LoadClip("guide_normal_001");
    absl::StatusOr<std::shared_ptr<const Style>> st =
        BuildStyle(*shipped, LoadClip("bye_happy_001"));
    ASSERT_TRUE(st.ok()) << st.status();
    StylizeOptions options;
    options.lookahead_tokens = 0;
    absl::StatusOr<motion::Motion> offline =
        StylizeOffline(*shipped, **st, clip, options);
    ASSERT_TRUE(offline.ok()) << offline.status();
    options.foot_lock = false;
    absl::StatusOr<motion::Motion> unlocked =
        StylizeOffline(*shipped, **st, clip, options);
    ASSERT_TRUE(unlocked.ok()) << unlocked.status();
    StreamOptions stream_options;
    stream_options.lookahead_tokens = 0;
    stream_options.input_fps = clip.fps;
    absl::StatusOr<StreamSession> session =
        StreamSession::Create(shipped, *st, clip.skeleton, stream_options);
    ASSERT_TRUE(session.ok()) << session.status();
    // At the bundled clips' ~30 fps: 11 frames (367 ms), and at most 100 ms
    // for the real-time model.
    if (realtime) {
      EXPECT_LE(session->latency_frames() / clip.fps, 0.1);
    } else {
      EXPECT_EQ(session->latency_frames(), 11);
    }
    const StreamResult r = Stream(*session, clip);
    ASSERT_TRUE(r.finish.ok()) << r.finish;
    ASSERT_EQ(r.frames.size(), static_cast<size_t>(clip.num_frames));
    double worst = 0, locked = 0;
    for (int n = 0; n < clip.num_frames; ++n) {
      for (int j = 0; j < clip.num_joints(); ++j) {
        worst = std::max(
            worst, motion::GeodesicAngle(r.frames[static_cast<size_t>(n)]
                                             .rotations[static_cast<size_t>(j)],
                                         offline->rotation(n, j)));
        locked =
            std::max(locked, motion::GeodesicAngle(offline->rotation(n, j),
                                                   unlocked->rotation(n, j)));
      }
    }
    EXPECT_GT(locked, 0.01) << "the premise: the lock changed the legs";
    EXPECT_LE(worst, kMaxAngle);
  }
}

// A stream shorter than one token (model::kMinFrames model frames), down to
// one frame, comes back whole, all of it at Finish, equal to the offline
// result of the same clip (itself padded inside, pipeline.h).
TEST_F(StreamSessionTest, ShortStreamsPassThroughAndMatchOffline) {
  const motion::Motion clip60 = AtRate(content(), 60.0);
  for (const motion::Motion* clip : {&content(), &clip60}) {
    for (int frames : {1, 5, 15}) {
      SCOPED_TRACE(::testing::Message()
                   << frames << " frames at " << clip->fps << " fps");
      motion::Motion in = *clip;
      in.Resize(frames);
      std::copy_n(clip->rotations.begin(), in.rotations.size(),
                  in.rotations.begin());
      std::copy_n(clip->translations.begin(), in.translations.size(),
                  in.translations.begin());
      StreamSession s = MakeSession(Method::kSoft, 0, in.fps);
      const StreamResult r = Stream(s, in);
      ASSERT_TRUE(r.finish.ok()) << r.finish;
      EXPECT_EQ(r.frames.size(), static_cast<size_t>(frames));
      EXPECT_EQ(s.frames_out(), frames);
      ExpectMatchesOffline(in, Method::kSoft, 0);
      ExpectMatchesOffline(in, Method::kSoft, model::kMaxLookahead);
      ExpectMatchesOffline(in, Method::kAdaIN, 0);
    }
  }
}

TEST_F(StreamSessionTest, ShortestStreamIsStylized) {
  const motion::Motion clip60 = AtRate(content(), 60.0);
  motion::Motion shortest = clip60;
  shortest.Resize(model::kMinFrames);
  std::copy_n(clip60.rotations.begin(), shortest.rotations.size(),
              shortest.rotations.begin());
  std::copy_n(clip60.translations.begin(), shortest.translations.size(),
              shortest.translations.begin());
  ExpectMatchesOffline(shortest, Method::kSoft, 20);
  ExpectMatchesOffline(shortest, Method::kAdaIN, 0);
}

// ---------------------------------------------------------------- memory

TEST_F(StreamSessionTest, LongStreamKeepsItsBuffersAndDoesNotAllocate) {
  const motion::Motion clip60 = AtRate(content(), 60.0);
  constexpr int kFrames = 20000;
  StreamSession s = MakeSession(Method::kSoft, 20, 60.0);
  const std::vector<int64_t> before = StreamSessionTestPeer::Capacities(s);
  const int hips = *clip60.skeleton.Find("Hips");
  OutputFrame out;
  int64_t popped = 0, bad_index = 0, bad_status = 0, allocations = 0;
  for (int i = 0; i < kFrames; ++i) {
    const int f = i % clip60.num_frames;
    const auto rotations = motion::FrameRotations(clip60, f);
    const Eigen::Vector3d& hips_translation = clip60.translation(f, hips);
    const bool steady = i >= 1000;
    g_allocations = 0;
    g_count_allocations = steady;
    if (!s.Push(rotations, hips_translation).ok()) ++bad_status;
    while (s.Pop(&out)) {
      if (out.index != popped) ++bad_index;
      ++popped;
    }
    g_count_allocations = false;
    allocations += g_allocations;
  }
  EXPECT_EQ(bad_status, 0);
  EXPECT_EQ(allocations, 0) << "Push / Pop allocated in steady state";
  int64_t expected = 0;
  while (ModelNeed(expected, 20) < kFrames) ++expected;
  EXPECT_EQ(popped, expected);
  EXPECT_GE(popped, kFrames - s.latency_frames());
  ASSERT_TRUE(s.Finish().ok());
  while (s.Pop(&out)) {
    if (out.index != popped) ++bad_index;
    ++popped;
  }
  EXPECT_EQ(bad_index, 0);
  EXPECT_EQ(popped, kFrames);
  EXPECT_EQ(s.frames_in(), kFrames);
  EXPECT_EQ(s.frames_out(), kFrames);
  EXPECT_EQ(StreamSessionTestPeer::Capacities(s), before);
}

// Sessions taking turns on one StreamWorkspace, as a server worker drives
// its streams: pure scratch, so each gives the bits it gives alone, also
// when a later session's larger style bank makes the workspace grow.
TEST_F(StreamSessionTest, SessionsTakingTurnsOnOneWorkspaceGiveTheirOwnBits) {
  absl::StatusOr<std::shared_ptr<const Style>> larger =
      BuildStyle(*model(), long_content());
  ASSERT_TRUE(larger.ok()) << larger.status();
  ASSERT_GT((*larger)->bank->size(), style()->bank->size());
  const motion::Motion& clip = content();
  const int hips = *clip.skeleton.Find("Hips");
  std::vector<StreamSession> sessions;
  sessions.push_back(MakeSession(Method::kSoft, 20, clip.fps));
  sessions.push_back(MakeSession(Method::kHard, 0, clip.fps));
  sessions.push_back(MakeSession(Method::kSoft, 5, clip.fps, *larger));
  std::vector<StreamResult> alone;
  alone.push_back(Stream(sessions[0], clip));
  alone.push_back(Stream(sessions[1], clip));
  alone.push_back(Stream(sessions[2], clip));
  StreamWorkspace work;
  std::vector<std::vector<Frame>> shared(sessions.size());
  for (StreamSession& s : sessions) s.Reset();
  // The third session starts late, on a workspace the others warmed.
  const std::vector<int> start = {0, 0, clip.num_frames / 2};
  for (int t = 0; t < start[2] + clip.num_frames; ++t) {
    for (size_t i = 0; i < sessions.size(); ++i) {
      const int f = t - start[i];
      if (f < 0 || f >= clip.num_frames) continue;
      ASSERT_TRUE(sessions[i]
                      .Push(motion::FrameRotations(clip, f),
                            clip.translation(f, hips), work)
                      .ok());
      PopAll(sessions[i], &shared[i]);
    }
  }
  for (size_t i = 0; i < sessions.size(); ++i) {
    ASSERT_TRUE(sessions[i].Finish(work).ok());
    PopAll(sessions[i], &shared[i]);
    ASSERT_EQ(shared[i].size(), alone[i].frames.size()) << i;
    for (size_t n = 0; n < shared[i].size(); ++n) {
      EXPECT_EQ(shared[i][n].hips, alone[i].frames[n].hips) << i << ", " << n;
      for (size_t j = 0; j < shared[i][n].rotations.size(); ++j) {
        ASSERT_EQ(shared[i][n].rotations[j].coeffs(),
                  alone[i].frames[n].rotations[j].coeffs())
            << i << ", " << n << ", " << j;
      }
    }
  }
}

// A server worker's workspace, warmed by one stream, serves the next
// stream of the same model and bank without allocating: its Push, Pop and
// Finish allocate nothing from its first frame on.
TEST_F(StreamSessionTest, ASessionOnAWarmedWorkspaceDoesNotAllocate) {
  const motion::Motion& clip = content();
  const int hips = *clip.skeleton.Find("Hips");
  StreamWorkspace work;
  StreamSession warm = MakeSession(Method::kSoft, 20, clip.fps);
  for (int f = 0; f < clip.num_frames; ++f) {
    ASSERT_TRUE(warm.Push(motion::FrameRotations(clip, f),
                          clip.translation(f, hips), work)
                    .ok());
    OutputFrame out;
    while (warm.Pop(&out)) {
    }
  }
  ASSERT_TRUE(warm.Finish(work).ok());
  StreamSession s = MakeSession(Method::kSoft, 20, clip.fps);
  OutputFrame out;
  int64_t popped = 0, bad_status = 0;
  g_allocations = 0;
  g_count_allocations = true;
  for (int f = 0; f < clip.num_frames; ++f) {
    if (!s.Push(motion::FrameRotations(clip, f), clip.translation(f, hips),
                work)
             .ok()) {
      ++bad_status;
    }
    while (s.Pop(&out)) ++popped;
  }
  if (!s.Finish(work).ok()) ++bad_status;
  while (s.Pop(&out)) ++popped;
  g_count_allocations = false;
  EXPECT_EQ(bad_status, 0);
  EXPECT_EQ(g_allocations, 0)
      << "Push / Pop / Finish allocated on a warmed workspace";
  EXPECT_EQ(popped, clip.num_frames);
}

TEST_F(StreamSessionTest, ResetStartsAFreshStream) {
  StreamSession s = MakeSession(Method::kSoft, 5, content().fps);
  const std::vector<int64_t> before = StreamSessionTestPeer::Capacities(s);
  const StreamResult first = Stream(s, content());
  ASSERT_TRUE(first.finish.ok());
  s.Reset();
  EXPECT_EQ(s.frames_in(), 0);
  EXPECT_EQ(s.frames_out(), 0);
  const StreamResult second = Stream(s, content());
  ASSERT_TRUE(second.finish.ok());
  ASSERT_EQ(first.frames.size(), second.frames.size());
  EXPECT_EQ(first.available, second.available);
  for (size_t n = 0; n < first.frames.size(); ++n) {
    EXPECT_EQ(first.frames[n].index, second.frames[n].index);
    EXPECT_EQ(first.frames[n].hips, second.frames[n].hips) << n;
    for (size_t j = 0; j < first.frames[n].rotations.size(); ++j) {
      EXPECT_EQ(first.frames[n].rotations[j].coeffs(),
                second.frames[n].rotations[j].coeffs())
          << n << ", " << j;
    }
  }
  EXPECT_EQ(StreamSessionTestPeer::Capacities(s), before);
  // A reset in mid-stream, too.
  s.Reset();
  const int hips = *content().skeleton.Find("Hips");
  for (int f = 0; f < 50; ++f) {
    ASSERT_TRUE(s.Push(motion::FrameRotations(content(), f),
                       content().translation(f, hips))
                    .ok());
  }
  s.Reset();
  const StreamResult third = Stream(s, content());
  ASSERT_TRUE(third.finish.ok());
  ASSERT_EQ(third.frames.size(), first.frames.size());
  for (size_t n = 0; n < first.frames.size(); ++n) {
    EXPECT_EQ(first.frames[n].hips, third.frames[n].hips) << n;
  }
}

// A session keeps all its state, its layers' and transfer's work memory
// included, to itself (StackWorkspace, TransferWorkspace): two sessions
// taking turns a message of 8 frames at a time, each message on a thread of
// its own, give bit for bit what each gives streamed alone.
TEST_F(StreamSessionTest, SessionsTakingTurnsOnAnyThreadEqualEachAlone) {
  const motion::Motion a = AtRate(content(), 60.0);
  const motion::Motion b = AtRate(long_content(), 60.0);
  StreamSession alone_a = MakeSession(Method::kSoft, 0, 60.0);
  StreamSession alone_b = MakeSession(Method::kSoft, 0, 60.0);
  const StreamResult expected_a = Stream(alone_a, a);
  const StreamResult expected_b = Stream(alone_b, b);
  ASSERT_TRUE(expected_a.finish.ok());
  ASSERT_TRUE(expected_b.finish.ok());

  StreamSession turns_a = MakeSession(Method::kSoft, 0, 60.0);
  StreamSession turns_b = MakeSession(Method::kSoft, 0, 60.0);
  std::vector<Frame> got_a, got_b;
  int bad_pushes = 0;
  // Frames [first, first + 8) of `clip`, or the end once they are past it.
  auto message = [&bad_pushes](StreamSession& s, const motion::Motion& clip,
                               int first, std::vector<Frame>* out) {
    std::thread([&] {
      const int hips = *clip.skeleton.Find("Hips");
      if (first >= clip.num_frames) {
        if (!s.Finish().ok()) ++bad_pushes;
      }
      for (int f = first; f < std::min(first + 8, clip.num_frames); ++f) {
        if (!s.Push(motion::FrameRotations(clip, f), clip.translation(f, hips))
                 .ok()) {
          ++bad_pushes;
        }
      }
      PopAll(s, out);
    }).join();
  };
  for (int first = 0;; first += 8) {
    const bool a_left = first < a.num_frames + 8;
    const bool b_left = first < b.num_frames + 8;
    if (!a_left && !b_left) break;
    if (a_left) message(turns_a, a, std::min(first, a.num_frames), &got_a);
    if (b_left) message(turns_b, b, std::min(first, b.num_frames), &got_b);
  }
  EXPECT_EQ(bad_pushes, 0);
  for (const auto& [got, expected] :
       {std::pair(&got_a, &expected_a), std::pair(&got_b, &expected_b)}) {
    ASSERT_EQ(got->size(), expected->frames.size());
    for (size_t n = 0; n < got->size(); ++n) {
      const Frame& g = (*got)[n];
      const Frame& e = expected->frames[n];
      ASSERT_EQ(g.index, e.index);
      EXPECT_EQ(g.hips, e.hips) << n;
      for (size_t j = 0; j < g.rotations.size(); ++j) {
        ASSERT_EQ(g.rotations[j].coeffs(), e.rotations[j].coeffs())
            << "frame " << n << ", joint " << j;
      }
    }
  }
}

// ----------------------------------------------------------------- edges

// Steps between consecutive frames: d[j][t] = the geodesic angle between
// joint j's local rotations in frames t and t + 1.
using Steps = std::vector<std::vector<double>>;
template <typename RotationAt>
Steps FrameSteps(int frames, int joints, RotationAt rotation) {
  Steps d(static_cast<size_t>(joints));
  for (int j = 0; j < joints; ++j) {
    for (int f = 0; f + 1 < frames; ++f) {
      d[static_cast<size_t>(j)].push_back(
          motion::GeodesicAngle(rotation(f, j), rotation(f + 1, j)));
    }
  }
  return d;
}
Steps FrameSteps(const motion::Motion& m) {
  return FrameSteps(m.num_frames, m.num_joints(),
                    [&](int f, int j) { return m.rotation(f, j); });
}
Steps FrameSteps(const std::vector<Frame>& frames) {
  return FrameSteps(
      static_cast<int>(frames.size()),
      static_cast<int>(frames.front().rotations.size()), [&](int f, int j) {
        return frames[static_cast<size_t>(f)].rotations[static_cast<size_t>(j)];
      });
}

// The largest step into, within or out of the first and the last
// kEdgeFrames frames.
constexpr int kEdgeFrames = 4;
double EdgeStep(const std::vector<double>& d) {
  double worst = 0;
  for (size_t i = 0; i < d.size(); ++i) {
    if (i < kEdgeFrames || i + kEdgeFrames >= d.size()) {
      worst = std::max(worst, d[i]);
    }
  }
  return worst;
}

// Over all joints: the largest edge step, and the 99th percentile of the
// per-frame largest step over the clip (for the record).
double EdgeStepOverJoints(const Steps& d) {
  double worst = 0;
  for (const std::vector<double>& joint : d) {
    worst = std::max(worst, EdgeStep(joint));
  }
  return worst;
}
double Percentile99OverJoints(const Steps& d) {
  std::vector<double> per_frame(d.front().size(), 0.0);
  for (const std::vector<double>& joint : d) {
    for (size_t t = 0; t < joint.size(); ++t) {
      per_frame[t] = std::max(per_frame[t], joint[t]);
    }
  }
  std::sort(per_frame.begin(), per_frame.end());
  return per_frame[static_cast<size_t>(
      0.99 * static_cast<double>(per_frame.size() - 1))];
}

double Degrees(double rad) { return rad * 180 / M_PI; }

struct EdgeCase {
  const char* content;
  const char* style;
};

class EdgePopTest : public ::testing::TestWithParam<EdgeCase> {};

// A clip must start and end as smoothly as the content moves: the model's
// zero padding, strided convolutions and end tokens must not show as a jump
// in the first or last frames (issue 12). Per joint, because a pop of a
// joint that barely moves (15 degrees in one frame of an upper arm whose
// content never moves a degree a frame) hides under the largest step of
// the fastest joint. 1.5x that joint's largest content step plus 2.5
// degrees: the stylized motion may move a still joint somewhat (up to 1.9
// degrees a frame near the ends with the shipped model), a pop moves it
// 4-20. With the shipped model, whose trained weights make the artefacts
// what users see, offline and streaming, at strengths 0, 0.5 and 1. The
// foot lock is off: a step it makes near an end is the body's motion, not a
// padding artefact (its steps are judged by the pops figure of
// eval/quality.h, and foot_lock_test.cc bounds their speed).
TEST_P(EdgePopTest, FirstAndLastFramesMoveNoMoreThanTheContent) {
  const std::string path =
      std::string(GESTYLE_SOURCE_DIR) + "/models/default.safetensors";
  absl::StatusOr<model::Model> loaded = model::Model::Load(path);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  auto model = std::make_shared<const model::Model>(*std::move(loaded));
  const motion::Motion content = LoadClip(GetParam().content);
  absl::StatusOr<std::shared_ptr<const Style>> style =
      BuildStyle(*model, LoadClip(GetParam().style));
  ASSERT_TRUE(style.ok()) << style.status();
  const Steps content_steps = FrameSteps(content);
  constexpr double kTolerance = 2.5 * M_PI / 180;
  for (float strength : {0.f, 0.5f, 1.f}) {
    StylizeOptions options;
    options.strength = strength;
    options.foot_lock = false;
    absl::StatusOr<motion::Motion> offline =
        StylizeOffline(*model, **style, content, options);
    ASSERT_TRUE(offline.ok()) << offline.status();
    StreamOptions stream_options;
    stream_options.strength = strength;
    stream_options.foot_lock = false;
    stream_options.input_fps = content.fps;
    absl::StatusOr<StreamSession> session =
        StreamSession::Create(model, *style, content.skeleton, stream_options);
    ASSERT_TRUE(session.ok()) << session.status();
    const StreamResult streamed = Stream(*session, content);
    ASSERT_TRUE(streamed.finish.ok()) << streamed.finish;
    ASSERT_EQ(streamed.frames.size(), static_cast<size_t>(content.num_frames));
    const std::pair<const char*, Steps> outputs[] = {
        {"offline", FrameSteps(*offline)},
        {"stream", FrameSteps(streamed.frames)}};
    for (const auto& [name, steps] : outputs) {
      for (int j = 0; j < content.num_joints(); ++j) {
        const std::vector<double>& c = content_steps[static_cast<size_t>(j)];
        const double bound =
            1.5 * *std::max_element(c.begin(), c.end()) + kTolerance;
        EXPECT_LE(EdgeStep(steps[static_cast<size_t>(j)]), bound)
            << name << ", strength " << strength << ", joint "
            << content.skeleton.joint(j).name;
      }
      const std::string key = absl::StrFormat("%s_s%g", name, strength);
      RecordProperty(
          "edge_deg_" + key,
          absl::StrFormat("%.2f", Degrees(EdgeStepOverJoints(steps))));
      RecordProperty(
          "p99_deg_" + key,
          absl::StrFormat("%.2f", Degrees(Percentile99OverJoints(steps))));
    }
  }
  RecordProperty(
      "edge_deg_content",
      absl::StrFormat("%.2f", Degrees(EdgeStepOverJoints(content_steps))));
  RecordProperty(
      "p99_deg_content",
      absl::StrFormat("%.2f", Degrees(Percentile99OverJoints(content_steps))));
}

INSTANTIATE_TEST_SUITE_P(
    BundledPairs, EdgePopTest,
    ::testing::Values(EdgeCase{"bye_normal_001", "bye_old_001"},
                      EdgeCase{"guide_normal_001", "guide_tired_001"}),
    [](const ::testing::TestParamInfo<EdgeCase>& info) {
      return std::string(info.param.content);
    });

// --------------------------------------------------------------- refusals

class StreamSessionRefusalTest : public StreamSessionTest {
 protected:
  std::vector<Eigen::Quaterniond> Pose(int f = 0) const {
    const auto r = motion::FrameRotations(content(), f);
    return {r.begin(), r.end()};
  }
  Eigen::Vector3d HipsAt(int f = 0) const {
    return content().translation(f, *content().skeleton.Find("Hips"));
  }
};

TEST_F(StreamSessionRefusalTest, WrongSpanSize) {
  StreamSession s = MakeSession(Method::kSoft, 20, 30.0);
  std::vector<Eigen::Quaterniond> pose = Pose();
  pose.pop_back();
  absl::Status st = s.Push(pose, HipsAt());
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("21 rotations"));
  EXPECT_THAT(st.message(), HasSubstr("22 joints"));
  pose = Pose();
  pose.push_back(Eigen::Quaterniond::Identity());
  EXPECT_EQ(s.Push(pose, HipsAt()).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(s.frames_in(), 0);
}

// Issue 29 item 14: a quaternion of norm 1.002 (or 0.97) is a rotation a
// transport rounded: it is normalised, and the stream's output equals the
// output of the unit input.
TEST_F(StreamSessionRefusalTest, SmallNormDriftIsNormalised) {
  StreamSession unit = MakeSession(Method::kSoft, 0, 30.0);
  StreamSession drift = MakeSession(Method::kSoft, 0, 30.0);
  std::vector<Frame> a, b;
  for (int f = 0; f < content().num_frames; ++f) {
    std::vector<Eigen::Quaterniond> pose = Pose(f);
    ASSERT_TRUE(unit.Push(pose, HipsAt(f)).ok());
    for (size_t j = 0; j < pose.size(); ++j) {
      pose[j].coeffs() *= j % 2 == 0 ? 1.002 : 0.97;
    }
    ASSERT_TRUE(drift.Push(pose, HipsAt(f)).ok()) << f;
    PopAll(unit, &a);
    PopAll(drift, &b);
  }
  ASSERT_TRUE(unit.Finish().ok());
  ASSERT_TRUE(drift.Finish().ok());
  PopAll(unit, &a);
  PopAll(drift, &b);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.size(), static_cast<size_t>(content().num_frames));
  double worst = 0;
  for (size_t n = 0; n < a.size(); ++n) {
    for (size_t j = 0; j < a[n].rotations.size(); ++j) {
      worst = std::max(
          worst, motion::GeodesicAngle(a[n].rotations[j], b[n].rotations[j]));
    }
  }
  EXPECT_LT(worst, 1e-6);
}

TEST_F(StreamSessionRefusalTest, NonUnitOrNonFiniteQuaternionNamesTheJoint) {
  StreamSession s = MakeSession(Method::kSoft, 20, 30.0);
  ASSERT_TRUE(s.Push(Pose(0), HipsAt(0)).ok());
  const int hand = *content().skeleton.Find("Hand_L");
  std::vector<Eigen::Quaterniond> pose = Pose(1);
  pose[static_cast<size_t>(hand)].coeffs() *= 0.5;
  absl::Status st = s.Push(pose, HipsAt(1));
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(
      st.message(),
      HasSubstr("joint 'Hand_L': quaternion norm 0.5 is not a rotation"));
  EXPECT_THAT(st.message(), HasSubstr("input frame 1"));

  pose = Pose(1);
  const int spine = *content().skeleton.Find("Spine");
  pose[static_cast<size_t>(spine)].x() = std::nan("");
  st = s.Push(pose, HipsAt(1));
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("joint 'Spine'"));
  EXPECT_THAT(st.message(), HasSubstr("not finite"));

  Eigen::Vector3d bad = HipsAt(1);
  bad.y() = std::numeric_limits<double>::infinity();
  st = s.Push(Pose(1), bad);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("translation"));
  // Refused frames are not counted.
  EXPECT_EQ(s.frames_in(), 1);
}

// A quaternion within the tolerance is normalised: the output is the one of
// the exactly normalised input.
TEST_F(StreamSessionRefusalTest, NearlyUnitQuaternionIsNormalised) {
  motion::Motion scaled = content();
  const int hand = *content().skeleton.Find("Hand_L");
  for (int f = 0; f < scaled.num_frames; ++f) {
    scaled.rotation(f, hand).coeffs() *= 1.0 + 5e-4;
  }
  StreamSession a = MakeSession(Method::kSoft, 20, content().fps);
  StreamSession b = MakeSession(Method::kSoft, 20, content().fps);
  const StreamResult ra = Stream(a, content());
  const StreamResult rb = Stream(b, scaled);
  ASSERT_TRUE(ra.finish.ok());
  ASSERT_TRUE(rb.finish.ok());
  ASSERT_EQ(ra.frames.size(), rb.frames.size());
  for (size_t n = 0; n < ra.frames.size(); ++n) {
    for (size_t j = 0; j < ra.frames[n].rotations.size(); ++j) {
      EXPECT_LE(motion::GeodesicAngle(ra.frames[n].rotations[j],
                                      rb.frames[n].rotations[j]),
                1e-9);
    }
  }
}

TEST_F(StreamSessionRefusalTest, PushAfterFinishAndFinishTwice) {
  StreamSession s = MakeSession(Method::kSoft, 20, content().fps);
  const StreamResult r = Stream(s, content());
  ASSERT_TRUE(r.finish.ok());
  EXPECT_EQ(s.Push(Pose(), HipsAt()).code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(s.Finish().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(s.frames_in(), content().num_frames);
}

TEST_F(StreamSessionRefusalTest, StreamWithoutFramesOutputsNothing) {
  StreamSession s = MakeSession(Method::kSoft, 0, 30.0);
  absl::Status st = s.Finish();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("before its first frame"));
  OutputFrame out;
  EXPECT_FALSE(s.Pop(&out));
  EXPECT_EQ(s.Push(Pose(), HipsAt()).code(),
            absl::StatusCode::kFailedPrecondition);
}

// Push refuses the frame past latency + max_unpopped_frames unpopped ones,
// at the default and at the server's small bound (whose output ring is
// sized for it), and takes it once one frame is popped.
TEST_F(StreamSessionRefusalTest, UnpoppedOutputIsBounded) {
  for (int unpopped : {kDefaultUnpoppedFrames, 8, 1}) {
    StreamOptions options;
    options.lookahead_tokens = 0;
    options.max_unpopped_frames = unpopped;
    absl::StatusOr<StreamSession> created =
        StreamSession::Create(model(), style(), content().skeleton, options);
    ASSERT_TRUE(created.ok()) << created.status();
    StreamSession& s = *created;
    const int limit = s.latency_frames() + unpopped;
    const motion::Motion clip = Loop(content(), limit + 2);
    const int hips = *clip.skeleton.Find("Hips");
    for (int f = 0; f < limit; ++f) {
      ASSERT_TRUE(
          s.Push(motion::FrameRotations(clip, f), clip.translation(f, hips))
              .ok())
          << unpopped << " " << f;
    }
    absl::Status st = s.Push(motion::FrameRotations(clip, limit),
                             clip.translation(limit, hips));
    EXPECT_EQ(st.code(), absl::StatusCode::kResourceExhausted) << unpopped;
    OutputFrame out;
    ASSERT_TRUE(s.Pop(&out));
    EXPECT_EQ(out.index, 0);
    EXPECT_TRUE(s.Push(motion::FrameRotations(clip, limit),
                       clip.translation(limit, hips))
                    .ok())
        << unpopped;
    // Every frame comes back, in order, however small the ring, and
    // ready_frames() counts the Pops that will succeed.
    ASSERT_TRUE(s.Finish().ok());
    EXPECT_EQ(s.ready_frames(), limit) << unpopped;
    int64_t next = 1;
    while (s.Pop(&out)) {
      EXPECT_EQ(out.index, next++) << unpopped;
      EXPECT_EQ(s.ready_frames(), limit + 1 - next) << unpopped;
    }
    EXPECT_EQ(next, limit + 1) << unpopped;
    EXPECT_EQ(s.ready_frames(), 0) << unpopped;
  }
}

TEST_F(StreamSessionRefusalTest, CreateRefusesBadArguments) {
  StreamOptions ok;
  ok.input_fps = 30.0;
  // Skeleton without Hand_L (named as a finger: the automatic mapping
  // would take any hand's name).
  std::vector<motion::Joint> joints = content().skeleton.joints();
  for (motion::Joint& j : joints) {
    if (j.name == "Hand_L") j.name = "Thumb_X";
  }
  absl::StatusOr<StreamSession> s =
      StreamSession::Create(model(), style(), motion::Skeleton(joints), ok);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(s.status().message(), HasSubstr("Hand_L"));

  // Feet that do not hang from the Hips (floor contact moves the Hips).
  joints = content().skeleton.joints();
  const int root = *content().skeleton.Find("joint_Root");
  for (motion::Joint& j : joints) {
    if (j.name == "UpperLeg_R") j.parent = root;
  }
  s = StreamSession::Create(model(), style(), motion::Skeleton(joints), ok);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("UpperLeg_R"));

  // A style of another model.
  auto other =
      std::make_shared<const model::Model>(model::Model::RandomInit(2));
  s = StreamSession::Create(other, style(), content().skeleton, ok);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition);

  s = StreamSession::Create(nullptr, style(), content().skeleton, ok);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  s = StreamSession::Create(model(), nullptr, content().skeleton, ok);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);

  for (int f : {-1, model::kMaxLookahead + 1}) {
    StreamOptions o = ok;
    o.lookahead_tokens = f;
    s = StreamSession::Create(model(), style(), content().skeleton, o);
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument) << f;
    EXPECT_THAT(s.status().message(), HasSubstr("lookahead")) << f;
  }
  for (double fps : {0.0, 0.5, 1000.5, -30.0, std::nan(""),
                     std::numeric_limits<double>::infinity()}) {
    StreamOptions o = ok;
    o.input_fps = fps;
    s = StreamSession::Create(model(), style(), content().skeleton, o);
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument) << fps;
    EXPECT_THAT(s.status().message(), HasSubstr("fps")) << fps;
  }
  for (double fps : {1.0, 1000.0}) {
    StreamOptions o = ok;
    o.input_fps = fps;
    EXPECT_TRUE(
        StreamSession::Create(model(), style(), content().skeleton, o).ok())
        << fps;
  }
  for (int unpopped : {0, -1, kMaxUnpoppedFrames + 1}) {
    StreamOptions o = ok;
    o.max_unpopped_frames = unpopped;
    s = StreamSession::Create(model(), style(), content().skeleton, o);
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument)
        << unpopped;
    EXPECT_THAT(s.status().message(), HasSubstr("max unpopped frames"))
        << unpopped;
  }
}

}  // namespace
}  // namespace gestyle::stylize
