#include "resume.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "gestyle/model/model.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/stylize/style.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::client {
namespace {

using ::testing::HasSubstr;

constexpr int kOmega = 20;
constexpr double kModelFps = 60;
constexpr int kLatencyF0 = 21;  // model frames at lookahead 0

// Smallest number of input frames that spans whole tokens (8 model frames).
int64_t SmallestTokenSpan(double fps) {
  for (int64_t l = 1; l < 100000; ++l) {
    const double model_frames = l * kModelFps / fps;
    if (std::abs(model_frames / 8 - std::round(model_frames / 8)) < 1e-9 &&
        model_frames >= 8 - 1e-9) {
      return l;
    }
  }
  return 1;
}

TEST(ResumePolicyTest, ContextCoversTheBandOnTheTokenGrid) {
  for (double fps : {60.0, 30.0, 25.0, 24.0, 120.0, 50.0}) {
    SCOPED_TRACE(fps);
    const ResumePolicy p =
        MakeResumePolicy(fps, kModelFps, kOmega, kLatencyF0, 1, 0);
    EXPECT_EQ(p.grid_frames, SmallestTokenSpan(fps));
    EXPECT_EQ(p.context_frames % p.grid_frames, 0);
    // The resent input spans at least the band's 20 tokens plus the
    // receptive field around them, in model frames.
    EXPECT_GE(p.context_frames * kModelFps / fps, 8.0 * kOmega + 24);
    // ... and not a grid step more than needed.
    EXPECT_LT((p.context_frames - p.grid_frames) * kModelFps / fps,
              8.0 * kOmega + 32);
    // A window of 0 is raised to what a resume cannot do without.
    EXPECT_GE(p.window_frames,
              p.context_frames + std::ceil(kLatencyF0 * fps / kModelFps));
  }
}

TEST(ResumePolicyTest, WindowGrowsWithLatencyAndChunkButKeepsALargerRequest) {
  const ResumePolicy f0 = MakeResumePolicy(60, kModelFps, kOmega, 21, 1, 0);
  const ResumePolicy f20 = MakeResumePolicy(60, kModelFps, kOmega, 181, 1, 0);
  const ResumePolicy chunked =
      MakeResumePolicy(60, kModelFps, kOmega, 21, 64, 0);
  EXPECT_EQ(f20.window_frames - f0.window_frames, 160);
  EXPECT_EQ(chunked.window_frames - f0.window_frames, 2 * 63);
  EXPECT_EQ(
      MakeResumePolicy(60, kModelFps, kOmega, 21, 1, 100000).window_frames,
      100000);
}

TEST(ResumeStartTest, FromTheStartWhileTheWholeStreamFitsTheWindow) {
  const ResumePolicy p = MakeResumePolicy(60, kModelFps, kOmega, 21, 1, 3600);
  for (int64_t sent : {0, 1, 500, 3600}) {
    absl::StatusOr<int64_t> start = ResumeStart(p, sent / 2, sent);
    ASSERT_TRUE(start.ok()) << start.status();
    EXPECT_EQ(*start, 0) << "sent " << sent;
  }
}

TEST(ResumeStartTest, BeyondTheWindowResendsTheContextOnTheGrid) {
  for (double fps : {60.0, 30.0, 25.0}) {
    const ResumePolicy p = MakeResumePolicy(fps, kModelFps, kOmega, 21, 1, 0);
    for (int64_t next : {p.window_frames, p.window_frames + 1,
                         p.window_frames + 7, int64_t{1} << 30}) {
      SCOPED_TRACE(::testing::Message() << fps << " fps, next " << next);
      const int64_t sent = next + 30;  // less than the latency ahead
      absl::StatusOr<int64_t> start = ResumeStart(p, next, sent);
      ASSERT_TRUE(start.ok()) << start.status();
      EXPECT_EQ(*start % p.grid_frames, 0);
      EXPECT_GE(next - *start, p.context_frames);
      EXPECT_LT(next - *start, p.context_frames + p.grid_frames);
      EXPECT_GE(*start, sent - p.window_frames);
    }
  }
}

TEST(ResumeStartTest, RefusesWhenTheWindowNoLongerHoldsTheMissingFrame) {
  const ResumePolicy p = MakeResumePolicy(60, kModelFps, kOmega, 21, 1, 0);
  const int64_t sent = 10 * p.window_frames;
  absl::StatusOr<int64_t> start =
      ResumeStart(p, sent - p.window_frames - 1, sent);
  EXPECT_EQ(start.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(start.status().message(), HasSubstr("cannot resume"));
  // Just inside: the window start, even though the context is cut short.
  absl::StatusOr<int64_t> edge =
      ResumeStart(p, sent - p.window_frames + 3, sent);
  ASSERT_TRUE(edge.ok()) << edge.status();
  EXPECT_GE(*edge, sent - p.window_frames);
  EXPECT_LE(*edge, sent - p.window_frames + 3);
}

TEST(ClassifyTest, ResumesOnlyWhatAnotherReplicaCanServe) {
  using grpc::StatusCode;
  struct Case {
    StatusCode code;
    bool had_ready;
    bool by_client;
    Recovery want;
  };
  const Case cases[] = {
      {StatusCode::UNAVAILABLE, false, false, Recovery::kRetryElsewhere},
      {StatusCode::UNAVAILABLE, true, false, Recovery::kRetryElsewhere},
      {StatusCode::CANCELLED, true, false, Recovery::kRetryElsewhere},
      {StatusCode::CANCELLED, true, true, Recovery::kFail},
      {StatusCode::UNAVAILABLE, true, true, Recovery::kFail},
      {StatusCode::RESOURCE_EXHAUSTED, false, false, Recovery::kRetryElsewhere},
      {StatusCode::RESOURCE_EXHAUSTED, true, false, Recovery::kFail},
      {StatusCode::NOT_FOUND, false, false, Recovery::kRegisterAndRetry},
      {StatusCode::NOT_FOUND, true, false, Recovery::kFail},
      {StatusCode::INVALID_ARGUMENT, false, false, Recovery::kFail},
      {StatusCode::UNAUTHENTICATED, false, false, Recovery::kFail},
      {StatusCode::DEADLINE_EXCEEDED, true, false, Recovery::kFail},
      {StatusCode::INTERNAL, true, false, Recovery::kFail},
  };
  for (const Case& c : cases) {
    EXPECT_EQ(Classify(c.code, c.had_ready, c.by_client), c.want)
        << "code " << static_cast<int>(c.code) << " ready " << c.had_ready
        << " by client " << c.by_client;
  }
}

TEST(RetryDelayTest, NoneFirstThenDoublingToOneSecond) {
  EXPECT_EQ(RetryDelay(0).count(), 0);
  EXPECT_GT(RetryDelay(1).count(), 0);
  for (int f = 2; f < 12; ++f) {
    EXPECT_GE(RetryDelay(f), RetryDelay(f - 1));
    EXPECT_LE(RetryDelay(f).count(), 1000);
  }
  EXPECT_EQ(RetryDelay(2).count(), 2 * RetryDelay(1).count());
  EXPECT_EQ(RetryDelay(50).count(), 1000);
}

TEST(OutputSequencerTest, MapsResumedCallsBackAndDropsRepeats) {
  OutputSequencer s(100);
  s.BeginCall(0);
  absl::StatusOr<OutputSequencer::Accepted> a = s.Add(0, 30);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->skip, 0);
  EXPECT_EQ(a->count, 30);
  EXPECT_EQ(a->first, 0);
  // The call breaks; the next resends from input frame 16: its frames
  // 0..13 repeat stream frames 16..29.
  s.BeginCall(16);
  a = s.Add(0, 8);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->count, 0);
  a = s.Add(8, 20);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->skip, 6);
  EXPECT_EQ(a->count, 14);
  EXPECT_EQ(a->first, 30);
  a = s.Add(28, 56);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->first, 44);
  EXPECT_TRUE(s.complete());
  EXPECT_EQ(s.duplicates(), 14);
  EXPECT_EQ(s.calls(), 2);
  EXPECT_EQ(s.gaps(), 0);
  EXPECT_EQ(s.out_of_order(), 0);
}

// A resumed call numbered from its StreamConfig.start_frame (issue 29 item
// 10): its blocks map back through the start frame, and one that restarts
// at 0 regardless is a protocol error, not silently shifted output.
TEST(OutputSequencerTest, MapsACallNumberedFromItsStartFrame) {
  OutputSequencer s(100);
  s.BeginCall(0, 0);
  ASSERT_TRUE(s.Add(0, 30).ok());
  // Resent from stream frame 16, in a segment that began at frame 4: the
  // call numbers that frame 12.
  const int64_t start = CallStartFrame(16, 4);
  EXPECT_EQ(start, 12);
  s.BeginCall(16, start);
  absl::StatusOr<OutputSequencer::Accepted> a = s.Add(12, 20);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->skip, 14);  // stream frames 16..29 are repeats
  EXPECT_EQ(a->count, 6);
  EXPECT_EQ(a->first, 30);
  a = s.Add(32, 64);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->first, 36);
  EXPECT_TRUE(s.complete());
  EXPECT_EQ(s.duplicates(), 14);

  OutputSequencer restarted(100);
  restarted.BeginCall(0, 0);
  ASSERT_TRUE(restarted.Add(0, 30).ok());
  restarted.BeginCall(16, CallStartFrame(16, 0));
  EXPECT_FALSE(restarted.Add(0, 8).ok());
  EXPECT_EQ(restarted.out_of_order(), 1);
  EXPECT_EQ(restarted.next_output(), 30);
}

TEST(CallStartFrameTest, IsTheFramesPlaceInItsSegment) {
  EXPECT_EQ(CallStartFrame(0, 0), 0);      // a fresh stream
  EXPECT_EQ(CallStartFrame(480, 0), 480);  // no flush: the stream's index
  EXPECT_EQ(CallStartFrame(480, 400), 80);
  EXPECT_EQ(CallStartFrame(400, 400), 0);  // a segment's start is fresh
}

TEST(OutputSequencerTest, RefusesHolesBackwardsBlocksAndOverruns) {
  {
    OutputSequencer s(100);
    s.BeginCall(0);
    ASSERT_TRUE(s.Add(0, 10).ok());
    EXPECT_FALSE(s.Add(12, 4).ok());  // a hole within the call
    EXPECT_EQ(s.gaps(), 1);
    EXPECT_FALSE(s.Add(5, 4).ok());  // backwards within the call
    EXPECT_EQ(s.out_of_order(), 1);
    EXPECT_EQ(s.next_output(), 10);
  }
  {
    OutputSequencer s(100);
    s.BeginCall(0);
    ASSERT_TRUE(s.Add(0, 10).ok());
    s.BeginCall(12);  // resumed past the frames still missing
    absl::StatusOr<OutputSequencer::Accepted> a = s.Add(0, 4);
    EXPECT_EQ(a.status().code(), absl::StatusCode::kInternal);
    EXPECT_THAT(a.status().message(), HasSubstr("frame 10 was never received"));
    EXPECT_EQ(s.gaps(), 1);
  }
  {
    OutputSequencer s(20);
    s.BeginCall(0);
    EXPECT_FALSE(s.Add(0, 21).ok());
    EXPECT_EQ(s.next_output(), 0);
    OutputSequencer open(-1);  // length unknown: no overrun check
    open.BeginCall(0);
    EXPECT_TRUE(open.Add(0, 1000).ok());
    EXPECT_FALSE(open.complete());
  }
}

TEST(SliceBlockTest, KeepsTheChosenFramesInOrder) {
  v1::PoseBlock block;
  block.set_first_frame(3);
  block.set_frame_count(4);
  for (int f = 0; f < 4; ++f) {
    for (int k = 0; k < 8; ++k) block.add_rotations(f * 100 + k);
    for (int k = 0; k < 3; ++k) block.add_hips_translations(f * 10 + k);
  }
  const v1::PoseBlock out = SliceBlock(block, 1, 2, 50, 2);
  EXPECT_EQ(out.first_frame(), 50u);
  EXPECT_EQ(out.frame_count(), 2u);
  ASSERT_EQ(out.rotations_size(), 16);
  EXPECT_EQ(out.rotations(0), 100);
  EXPECT_EQ(out.rotations(15), 207);
  ASSERT_EQ(out.hips_translations_size(), 6);
  EXPECT_EQ(out.hips_translations(0), 10);
  EXPECT_EQ(out.hips_translations(5), 22);
}

// The seam: what a resumed call computes against what the uninterrupted
// stream computed, through the core streaming session the server runs.
class ResumeSeamTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    model_ = new std::shared_ptr<const model::Model>(
        std::make_shared<const model::Model>(model::Model::RandomInit(7)));
    absl::StatusOr<motion::Motion> style = motion::ReadBvhFile(
        gestyle::testing::BundledClip("bye_happy_001").string());
    ASSERT_TRUE(style.ok()) << style.status();
    absl::StatusOr<std::shared_ptr<const stylize::Style>> built =
        stylize::BuildStyle(**model_, *style);
    ASSERT_TRUE(built.ok()) << built.status();
    style_ = new std::shared_ptr<const stylize::Style>(*std::move(built));
    // bye, guide, ... four times each (30 fps): 788 frames, ~190 tokens.
    content_ = new motion::Motion();
    for (int i = 0; i < 8; ++i) {
      absl::StatusOr<motion::Motion> part = motion::ReadBvhFile(
          gestyle::testing::BundledClip(i % 2 == 0 ? "bye_normal_001"
                                                   : "guide_normal_001")
              .string());
      ASSERT_TRUE(part.ok()) << part.status();
      if (i == 0) {
        *content_ = *std::move(part);
        continue;
      }
      const int hips = *content_->skeleton.Find("Hips");
      const int first = content_->num_frames;
      content_->num_frames += part->num_frames;
      content_->rotations.insert(content_->rotations.end(),
                                 part->rotations.begin(),
                                 part->rotations.end());
      content_->translations.insert(content_->translations.end(),
                                    part->translations.begin(),
                                    part->translations.end());
      // The stream's skeleton is the first clip's: its bone offsets.
      for (int f = first; f < content_->num_frames; ++f) {
        for (int j = 0; j < content_->num_joints(); ++j) {
          if (j != hips) {
            content_->translation(f, j) = content_->skeleton.joint(j).offset;
          }
        }
      }
    }
  }
  static void TearDownTestSuite() {
    delete model_;
    delete style_;
    delete content_;
  }

  // Output rotations of a session fed content frames [start, end).
  static std::vector<std::vector<Eigen::Quaterniond>> Stream(
      int64_t start, const std::shared_ptr<const model::Model>* model = nullptr,
      const std::shared_ptr<const stylize::Style>* style = nullptr) {
    if (model == nullptr) model = model_;
    if (style == nullptr) style = style_;
    stylize::StreamOptions options;
    options.lookahead_tokens = 0;
    options.input_fps = content_->fps;
    // The model's seam alone: the foot lock re-plants held feet at a
    // bounded resume by design (deploy/README.md, "The legs after a bounded
    // resume"; replicas_test.cc bounds that).
    options.foot_lock = false;
    absl::StatusOr<stylize::StreamSession> session =
        stylize::StreamSession::Create(*model, *style, content_->skeleton,
                                       options);
    EXPECT_TRUE(session.ok()) << session.status();
    std::vector<std::vector<Eigen::Quaterniond>> out;
    if (!session.ok()) return out;
    const int hips = *content_->skeleton.Find("Hips");
    stylize::OutputFrame frame;
    for (int64_t f = start; f < content_->num_frames; ++f) {
      EXPECT_TRUE(
          session
              ->Push(motion::FrameRotations(*content_, static_cast<int>(f)),
                     content_->translation(static_cast<int>(f), hips))
              .ok());
      while (session->Pop(&frame)) {
        out.emplace_back(frame.rotations.begin(), frame.rotations.end());
      }
    }
    EXPECT_TRUE(session->Finish().ok());
    while (session->Pop(&frame)) {
      out.emplace_back(frame.rotations.begin(), frame.rotations.end());
    }
    return out;
  }

  // Largest joint rotation difference (radians) between the uninterrupted
  // output and a call resumed at `start`, over output frames [from, to).
  static double SeamError(
      const std::vector<std::vector<Eigen::Quaterniond>>& full,
      const std::vector<std::vector<Eigen::Quaterniond>>& resumed,
      int64_t start, int64_t from, int64_t to) {
    double worst = 0;
    for (int64_t n = from; n < to; ++n) {
      for (size_t j = 0; j < full[n].size(); ++j) {
        worst =
            std::max(worst, full[n][j].angularDistance(resumed[n - start][j]));
      }
    }
    return worst;
  }

  static std::shared_ptr<const model::Model>* model_;
  static std::shared_ptr<const stylize::Style>* style_;
  static motion::Motion* content_;
};

std::shared_ptr<const model::Model>* ResumeSeamTest::model_ = nullptr;
std::shared_ptr<const stylize::Style>* ResumeSeamTest::style_ = nullptr;
motion::Motion* ResumeSeamTest::content_ = nullptr;

TEST_F(ResumeSeamTest, ResumingWithinTheWindowContinuesExactly) {
  const auto full = Stream(0);
  ASSERT_EQ(static_cast<int>(full.size()), content_->num_frames);
  const ResumePolicy p =
      MakeResumePolicy(content_->fps, kModelFps, kOmega, kLatencyF0, 1, 3600);
  const int64_t next = 300;
  absl::StatusOr<int64_t> start = ResumeStart(p, next, next + 20);
  ASSERT_TRUE(start.ok()) << start.status();
  ASSERT_EQ(*start, 0);
  const auto resumed = Stream(*start);
  EXPECT_LT(SeamError(full, resumed, *start, next, content_->num_frames), 1e-9);
}

TEST_F(ResumeSeamTest, BoundedContextKeepsTheSeamSmall) {
  const auto full = Stream(0);
  ASSERT_EQ(static_cast<int>(full.size()), content_->num_frames);
  // The smallest window: every resume resends only the band's context.
  const ResumePolicy p =
      MakeResumePolicy(content_->fps, kModelFps, kOmega, kLatencyF0, 1, 0);
  const int64_t end = content_->num_frames;
  double worst_seam = 0, worst_after = 0, worst_bare = 0;
  // Grid points (the new call's first output frame is the missing one
  // when nothing is resent) and points between them.
  for (int64_t next : {250, 300, 351, 400, 480}) {
    SCOPED_TRACE(next);
    absl::StatusOr<int64_t> start = ResumeStart(p, next, next + 20);
    ASSERT_TRUE(start.ok()) << start.status();
    ASSERT_GT(*start, 0);
    const auto resumed = Stream(*start);
    ASSERT_EQ(static_cast<int64_t>(resumed.size()), end - *start);
    const double seam = SeamError(full, resumed, *start, next, next + 30);
    const double after = SeamError(full, resumed, *start, next + 30, end);
    // Resending nothing before the missing frame (the grid point at or
    // before it): what the context is for.
    const int64_t bare_start = next - next % p.grid_frames;
    const auto bare = Stream(bare_start);
    ASSERT_EQ(static_cast<int64_t>(bare.size()), end - bare_start);
    const double bare_seam = SeamError(full, bare, bare_start, next, next + 30);
    worst_seam = std::max(worst_seam, seam);
    worst_after = std::max(worst_after, after);
    worst_bare = std::max(worst_bare, bare_seam);
  }
  // Token positions restart at the resume point, so the output is not
  // bit-exact; with the band's context resent it stays within 0.6 degrees.
  // (Without context it is now small too: the stream's edge padding holds
  // its first pose, so the ratio of the two is no longer asserted.)
  EXPECT_LT(worst_seam, 0.01);
  EXPECT_LT(worst_after, 0.01);
  std::printf(
      "seam error (random model, 30 fps, f=0, %lld frames of context): first "
      "30 frames after the seam %.2e rad, afterwards %.2e rad; without "
      "context %.2e rad\n",
      static_cast<long long>(p.context_frames), worst_seam, worst_after,
      worst_bare);
  RecordProperty("seam_error_rad", std::to_string(worst_seam));
  RecordProperty("after_seam_error_rad", std::to_string(worst_after));
  RecordProperty("no_context_seam_error_rad", std::to_string(worst_bare));
}

TEST_F(ResumeSeamTest, TrainedModelResumesExactlyOnlyFromTheStart) {
  const std::string path = GESTYLE_SOURCE_DIR "/models/default.safetensors";
  absl::StatusOr<model::Model> loaded = model::Model::Load(path);
  if (!loaded.ok()) GTEST_SKIP() << "no trained model: " << loaded.status();
  const auto trained = std::make_shared<const model::Model>(*std::move(loaded));
  absl::StatusOr<motion::Motion> clip = motion::ReadBvhFile(
      gestyle::testing::BundledClip("bye_happy_001").string());
  ASSERT_TRUE(clip.ok()) << clip.status();
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      stylize::BuildStyle(*trained, *clip);
  ASSERT_TRUE(style.ok()) << style.status();
  const auto full = Stream(0, &trained, &*style);
  const int64_t end = content_->num_frames;
  ASSERT_EQ(static_cast<int64_t>(full.size()), end);
  EXPECT_LT(SeamError(full, Stream(0, &trained, &*style), 0, 300, end), 1e-9);
  // Past the window the call restarts token positions, and the trained
  // swapper (cross-attention between content and style positions) then
  // picks other style tokens: a different, not a continued, stylization.
  // Measured, not bounded: deploy/README.md reports it.
  const ResumePolicy p =
      MakeResumePolicy(content_->fps, kModelFps, kOmega, kLatencyF0, 1, 0);
  absl::StatusOr<int64_t> start = ResumeStart(p, 300, 320);
  ASSERT_TRUE(start.ok()) << start.status();
  const auto resumed = Stream(*start, &trained, &*style);
  ASSERT_EQ(static_cast<int64_t>(resumed.size()), end - *start);
  const double seam = SeamError(full, resumed, *start, 300, 310);
  const double after = SeamError(full, resumed, *start, 310, end);
  EXPECT_TRUE(std::isfinite(seam) && std::isfinite(after));
  std::printf(
      "trained model, bounded-context resume: first 10 frames %.2e rad, "
      "afterwards up to %.2e rad\n",
      seam, after);
  RecordProperty("trained_seam_error_rad", std::to_string(seam));
  RecordProperty("trained_after_seam_error_rad", std::to_string(after));
}

}  // namespace
}  // namespace gestyle::client
