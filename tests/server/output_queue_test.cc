// The stream's output queue without gRPC: what is written next, how frames
// coalesce while a write is in flight, and the byte accounting the
// backpressure and the stall cancellation rely on.
#include "output_queue.h"

#include <cstdint>
#include <vector>

#include "absl/time/time.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::server {
namespace {

using ::testing::ElementsAre;

constexpr int kJoints = 2;

// `count` frames from `first`: each float of frame f is f (rotations,
// translations) and its time code f / 10.
v1::StylizeResponse Frames(int first, int count) {
  v1::StylizeResponse response;
  v1::PoseBlock* block = response.mutable_frames();
  block->set_first_frame(first);
  block->set_frame_count(count);
  for (int f = first; f < first + count; ++f) {
    for (int i = 0; i < 4 * kJoints; ++i) block->add_rotations(f);
    for (int i = 0; i < 3; ++i) block->add_hips_translations(f);
    block->add_time_codes(f / 10.0);
  }
  return response;
}

v1::StylizeResponse Ready() {
  v1::StylizeResponse response;
  response.mutable_ready()->set_latency_frames(7);
  return response;
}

int64_t Bytes(const v1::StylizeResponse& response) {
  return static_cast<int64_t>(response.ByteSizeLong());
}

std::vector<double> TimeCodes(const PendingWrite& write) {
  const auto& codes = write.response.frames().time_codes();
  return {codes.begin(), codes.end()};
}

const absl::Time kT0 = absl::UnixEpoch();

TEST(OutputQueueTest, OneWriteInFlightAtATime) {
  OutputQueue queue(1 << 20);
  EXPECT_EQ(queue.StartNext(), nullptr) << "nothing queued";
  ASSERT_TRUE(queue.Push(Ready(), kT0, kT0, {}));
  const PendingWrite* first = queue.StartNext();
  ASSERT_NE(first, nullptr);
  EXPECT_TRUE(first->response.has_ready());
  EXPECT_TRUE(queue.write_in_flight());
  ASSERT_TRUE(queue.Push(Frames(0, 2), kT0, kT0, {}));
  EXPECT_EQ(queue.StartNext(), nullptr) << "the first write is in flight";
  const PendingWrite done = queue.CompleteWrite();
  EXPECT_TRUE(done.response.has_ready());
  EXPECT_FALSE(queue.write_in_flight());
  const PendingWrite* second = queue.StartNext();
  ASSERT_NE(second, nullptr);
  EXPECT_EQ(second->response.frames().first_frame(), 0u);
}

TEST(OutputQueueTest, FramesCoalesceBehindTheWriteInFlightNeverIntoIt) {
  OutputQueue queue(1 << 20);
  const v1::StylizeResponse a = Frames(0, 2), b = Frames(2, 3),
                            c = Frames(5, 1);
  const absl::Time ta = kT0, tb = kT0 + absl::Seconds(1),
                   tc = kT0 + absl::Seconds(2);
  ASSERT_TRUE(queue.Push(a, ta, ta, {{ta, 2}}));
  ASSERT_NE(queue.StartNext(), nullptr);  // a is being written
  ASSERT_TRUE(queue.Push(b, tb, tb, {{tb, 3}}));
  ASSERT_TRUE(queue.Push(c, tc, tc, {{tc, 1}}));
  ASSERT_EQ(queue.size(), 2u) << "b and c in one message behind a";
  EXPECT_EQ(queue.unsent_bytes(), Bytes(a) + Bytes(b) + Bytes(c));

  const PendingWrite& back = queue.back();
  EXPECT_EQ(back.response.frames().first_frame(), 2u);
  EXPECT_EQ(back.response.frames().frame_count(), 4u);
  EXPECT_EQ(back.response.frames().rotations_size(), 4 * 4 * kJoints);
  EXPECT_EQ(back.response.frames().hips_translations_size(), 4 * 3);
  EXPECT_THAT(TimeCodes(back), ElementsAre(0.2, 0.3, 0.4, 0.5));
  EXPECT_EQ(back.response.frames().rotations(4 * kJoints * 3), 5.0f)
      << "c's frame follows b's";
  EXPECT_EQ(back.handed_over, tb) << "first queued";
  EXPECT_EQ(back.first_received, tb);
  EXPECT_EQ(back.bytes, Bytes(b) + Bytes(c));
  EXPECT_EQ(back.arrivals.size(), 2u);

  const PendingWrite written = queue.CompleteWrite();
  EXPECT_EQ(written.response.frames().frame_count(), 2u) << "a untouched";
  EXPECT_EQ(queue.unsent_bytes(), Bytes(b) + Bytes(c));
}

TEST(OutputQueueTest, OnlyFramesCoalesceAndOnlyUpToTheLimit) {
  OutputQueue queue(1 << 20, /*max_coalesced_frames=*/4);
  ASSERT_TRUE(queue.Push(Ready(), kT0, kT0, {}));
  ASSERT_NE(queue.StartNext(), nullptr);
  ASSERT_TRUE(queue.Push(Ready(), kT0, kT0, {}));
  ASSERT_TRUE(queue.Push(Frames(0, 3), kT0, kT0, {}));
  EXPECT_EQ(queue.size(), 3u) << "frames never join a ready message";
  ASSERT_TRUE(queue.Push(Frames(3, 3), kT0, kT0, {}));
  EXPECT_EQ(queue.size(), 3u) << "3 < 4 frames: joined";
  ASSERT_TRUE(queue.Push(Frames(6, 1), kT0, kT0, {}));
  EXPECT_EQ(queue.size(), 4u) << "6 frames reached the limit";
  EXPECT_EQ(queue.back().response.frames().first_frame(), 6u);
}

TEST(OutputQueueTest, BackpressureStopsPastTheBoundAndResumesAtHalf) {
  // Frames 1..5 serialize to the same size (frame 0's first_frame is not
  // written at all).
  const int64_t one = Bytes(Frames(1, 1));
  // Room for four one-frame messages: a fifth passes the bound.
  OutputQueue queue(4 * one, /*max_coalesced_frames=*/1);
  for (int f = 0; f < 4; ++f) {
    ASSERT_TRUE(queue.Push(Frames(1 + f, 1), kT0, kT0, {}));
    EXPECT_FALSE(queue.over_limit()) << f;
  }
  ASSERT_TRUE(queue.Push(Frames(5, 1), kT0, kT0, {}));
  EXPECT_TRUE(queue.over_limit());
  EXPECT_FALSE(queue.drained());
  for (int written = 1; written <= 3; ++written) {
    ASSERT_NE(queue.StartNext(), nullptr);
    queue.CompleteWrite();
    EXPECT_EQ(queue.unsent_bytes(), (5 - written) * one);
    EXPECT_FALSE(queue.over_limit());
    EXPECT_EQ(queue.drained(), written == 3) << written << " written";
  }
}

TEST(OutputQueueTest, ClosedTakesNothingAndDropWaitingKeepsTheWriteInFlight) {
  OutputQueue queue(1 << 20, /*max_coalesced_frames=*/1);
  const v1::StylizeResponse a = Frames(0, 1);
  ASSERT_TRUE(queue.Push(a, kT0, kT0, {}));
  ASSERT_TRUE(queue.Push(Frames(1, 1), kT0, kT0, {}));
  ASSERT_TRUE(queue.Push(Frames(2, 1), kT0, kT0, {}));
  ASSERT_NE(queue.StartNext(), nullptr);
  queue.Close();
  EXPECT_FALSE(queue.Push(Frames(3, 1), kT0, kT0, {}));
  EXPECT_EQ(queue.size(), 3u) << "what was queued stays";
  queue.DropWaiting();
  ASSERT_EQ(queue.size(), 1u);
  EXPECT_EQ(queue.unsent_bytes(), Bytes(a));
  EXPECT_TRUE(queue.write_in_flight());
  queue.CompleteWrite();
  EXPECT_TRUE(queue.empty());
  EXPECT_EQ(queue.unsent_bytes(), 0);
  queue.DropWaiting();  // nothing in flight: nothing kept
  EXPECT_TRUE(queue.empty());
}

TEST(AppendPoseBlockTest, AnEmptyBlockTakesTheFramesAndTheirFirstFrame) {
  v1::PoseBlock to;
  v1::StylizeResponse from = Frames(8, 2);
  AppendPoseBlock(std::move(*from.mutable_frames()), &to);
  EXPECT_EQ(to.first_frame(), 8u);
  EXPECT_EQ(to.frame_count(), 2u);
  v1::StylizeResponse more = Frames(10, 1);
  AppendPoseBlock(std::move(*more.mutable_frames()), &to);
  EXPECT_EQ(to.first_frame(), 8u);
  EXPECT_EQ(to.frame_count(), 3u);
  EXPECT_EQ(to.rotations_size(), 3 * 4 * kJoints);
  EXPECT_EQ(to.hips_translations(6), 10.0f);
  EXPECT_EQ(to.time_codes(2), 1.0);
  v1::PoseBlock none;
  AppendPoseBlock(std::move(none), &to);
  EXPECT_EQ(to.frame_count(), 3u) << "an empty block adds nothing";
}

}  // namespace
}  // namespace gestyle::server
