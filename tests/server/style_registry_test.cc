#include "style_registry.h"

#include <filesystem>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server_fixture.h"

namespace gestyle::server {
namespace {

using ::testing::HasSubstr;
using testing::ReadText;

class StyleRegistryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    model_ = std::make_shared<const model::Model>(model::Model::RandomInit(5));
    dir_ = std::filesystem::temp_directory_path() /
           ("gestyle_registry_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    happy_ = ReadText(gestyle::testing::BundledClip("bye_happy_001"));
    old_ = ReadText(gestyle::testing::BundledClip("bye_old_001"));
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  StyleRegistry::Options Opts(bool persist, uint64_t max_bytes = 256ull << 20,
                              uint64_t max_clip_bytes = 64ull << 20) const {
    StyleRegistry::Options o;
    if (persist) o.bank_dir = dir_.string();
    o.max_bytes = max_bytes;
    o.max_clip_bytes = max_clip_bytes;
    return o;
  }

  std::shared_ptr<const model::Model> model_;
  std::filesystem::path dir_;
  std::string happy_, old_;
};

TEST_F(StyleRegistryTest, IdDependsOnModelAndClip) {
  StyleRegistry a(model_, {});
  auto other_model =
      std::make_shared<const model::Model>(model::Model::RandomInit(6));
  StyleRegistry b(other_model, {});
  absl::StatusOr<StyleRegistry::Registered> r1 = a.Register("h", happy_);
  absl::StatusOr<StyleRegistry::Registered> r2 = a.Register("h2", happy_);
  absl::StatusOr<StyleRegistry::Registered> r3 = b.Register("h", happy_);
  absl::StatusOr<StyleRegistry::Registered> r4 = a.Register("o", old_);
  ASSERT_TRUE(r1.ok() && r2.ok() && r3.ok() && r4.ok());
  EXPECT_TRUE(r1->newly_created);
  EXPECT_FALSE(r2->newly_created);
  EXPECT_EQ(r1->record.id, r2->record.id);
  EXPECT_NE(r1->record.id, r3->record.id);
  EXPECT_NE(r1->record.id, r4->record.id);
}

TEST_F(StyleRegistryTest, PersistedStylesSurviveARestart) {
  std::string id;
  {
    StyleRegistry first(model_, Opts(true));
    absl::StatusOr<StyleRegistry::Registered> r =
        first.Register("happy", happy_);
    ASSERT_TRUE(r.ok()) << r.status();
    id = r->record.id;
  }
  StyleRegistry second(model_, Opts(true));
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style = second.Get(id);
  ASSERT_TRUE(style.ok()) << style.status();
  absl::StatusOr<StyleRecord> record = second.Describe(id);
  ASSERT_TRUE(record.ok());
  EXPECT_EQ(record->name, "happy");
  EXPECT_EQ(second.stats().misses, 1u);
}

TEST_F(StyleRegistryTest, EvictsLeastRecentlyUsedAndRebuilds) {
  StyleRegistry probe(model_, {});
  const uint64_t one = probe.Register("h", happy_)->record.bank_bytes;
  // Room for one bank: registering a second evicts the first.
  StyleRegistry registry(model_, Opts(true, one + 1));
  std::string happy_id = registry.Register("happy", happy_)->record.id;
  std::string old_id = registry.Register("old", old_)->record.id;
  EXPECT_EQ(registry.stats().evictions, 1u);
  EXPECT_LE(registry.stats().bytes, one + 1);
  // Still listed, and rebuilt from the bank directory on use.
  EXPECT_EQ(registry.List().size(), 2u);
  absl::StatusOr<std::shared_ptr<const stylize::Style>> back =
      registry.Get(happy_id);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(registry.stats().evictions, 2u);  // old made room for happy
  EXPECT_TRUE(registry.Get(old_id).ok());
}

TEST_F(StyleRegistryTest, WithoutBankDirAnEvictedStyleIsForgotten) {
  StyleRegistry probe(model_, {});
  const uint64_t one = probe.Register("h", happy_)->record.bank_bytes;
  StyleRegistry registry(model_, Opts(false, one + 1));
  std::string happy_id = registry.Register("happy", happy_)->record.id;
  ASSERT_TRUE(registry.Register("old", old_).ok());
  absl::StatusOr<std::shared_ptr<const stylize::Style>> gone =
      registry.Get(happy_id);
  EXPECT_EQ(gone.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(gone.status().message()), HasSubstr(happy_id));
}

TEST_F(StyleRegistryTest, RefusesBadAndOversizedClips) {
  StyleRegistry registry(model_, Opts(false, 256ull << 20, 1000));
  absl::StatusOr<StyleRegistry::Registered> big =
      registry.Register("big", happy_);
  EXPECT_EQ(big.status().code(), absl::StatusCode::kResourceExhausted);
  absl::StatusOr<StyleRegistry::Registered> bad =
      registry.Register("bad", "HIERARCHY\nROOT a\n{\n  OFFSET 0 0\n");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad.status().message()), HasSubstr("bad:"));
  EXPECT_TRUE(registry.List().empty());
}

TEST_F(StyleRegistryTest, DeleteRemovesFromMemoryAndDisk) {
  StyleRegistry registry(model_, Opts(true));
  std::string id = registry.Register("happy", happy_)->record.id;
  EXPECT_TRUE(registry.Delete(id));
  EXPECT_FALSE(registry.Delete(id));
  EXPECT_EQ(registry.Get(id).status().code(), absl::StatusCode::kNotFound);
  StyleRegistry restarted(model_, Opts(true));
  EXPECT_EQ(restarted.Get(id).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace gestyle::server
