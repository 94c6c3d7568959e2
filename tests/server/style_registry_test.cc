#include "style_registry.h"

#include <sys/resource.h>

#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <optional>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server_fixture.h"
#include "style_id.h"
#include "testing/files.h"

namespace gestyle::server {
namespace {

using ::gestyle::testing::FileSizeLimit;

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

// Issue 29 item 8: two servers on one bank directory both accepted the
// name "shared" for different clips, and after a restart one style had
// silently lost it. A second registry on a locked directory is refused
// naming the holder's pid (flock locks of two open files conflict within
// one process too); once the first is gone the directory can be taken.
// Servers that share a directory on purpose lock it shared, and exclude
// (and are excluded by) one that holds it alone.
TEST_F(StyleRegistryTest, ASecondServerOnALockedBankDirIsRefusedNamingThePid) {
  const std::string pid = "pid " + std::to_string(::getpid());
  {
    StyleRegistry first(model_, Opts(true));
    ASSERT_TRUE(first.LockBankDirectory().ok());
    ASSERT_TRUE(first.Register("shared", happy_).ok());
    StyleRegistry second(model_, Opts(true));
    const absl::Status refused = second.LockBankDirectory();
    EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_THAT(refused.message(), HasSubstr(dir_.string()));
    EXPECT_THAT(refused.message(), HasSubstr(pid));
    EXPECT_THAT(refused.message(), HasSubstr("its own --bank-dir"));
    StyleRegistry::Options shared_options = Opts(true);
    shared_options.bank_dir_shared = true;
    StyleRegistry shared(model_, shared_options);
    const absl::Status alone = shared.LockBankDirectory();
    EXPECT_EQ(alone.code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_THAT(alone.message(), HasSubstr("holds it alone"));
  }
  StyleRegistry::Options shared_options = Opts(true);
  shared_options.bank_dir_shared = true;
  StyleRegistry replica_a(model_, shared_options);
  StyleRegistry replica_b(model_, shared_options);
  EXPECT_TRUE(replica_a.LockBankDirectory().ok());
  EXPECT_TRUE(replica_b.LockBankDirectory().ok());
  StyleRegistry alone(model_, Opts(true));
  const absl::Status refused = alone.LockBankDirectory();
  EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(refused.message(), HasSubstr("--bank-dir-shared"));
  EXPECT_THAT(refused.message(), HasSubstr(pid));
  // The lock file is no style: a restart loads the one registered.
  std::vector<std::string> skipped;
  EXPECT_EQ(replica_a.LoadBankDirectory(&skipped), 1);
  EXPECT_THAT(skipped, ::testing::IsEmpty());
}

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
  EXPECT_TRUE(*registry.Delete(id));
  EXPECT_FALSE(*registry.Delete(id));
  EXPECT_EQ(registry.Get(id).status().code(), absl::StatusCode::kNotFound);
  StyleRegistry restarted(model_, Opts(true));
  EXPECT_EQ(restarted.Get(id).status().code(), absl::StatusCode::kNotFound);
}

size_t FilesUnder(const std::filesystem::path& dir) {
  size_t n = 0;
  std::error_code ec;
  for (auto it = std::filesystem::recursive_directory_iterator(dir, ec);
       !ec && it != std::filesystem::recursive_directory_iterator();
       it.increment(ec)) {
    n += it->is_regular_file() ? 1 : 0;
  }
  return n;
}

// Issue 29 item 6: with the bank directory full, every registration was
// answered OK and most were gone after a restart. A style that cannot be
// stored is refused, saying why (without the server's paths), leaves no
// file behind, and is not served from memory either; once there is room
// it registers and survives a restart.
TEST_F(StyleRegistryTest, AStyleThatCannotBeStoredIsNotRegistered) {
  {
    StyleRegistry registry(model_, Opts(true));
    absl::StatusOr<StyleRegistry::Registered> r;
    {
      FileSizeLimit full(64);
      r = registry.Register("happy", happy_);
    }
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), absl::StatusCode::kResourceExhausted);
    EXPECT_THAT(std::string(r.status().message()),
                HasSubstr("could not store the style"));
    EXPECT_THAT(std::string(r.status().message()), HasSubstr("not registered"));
    EXPECT_THAT(std::string(r.status().message()),
                ::testing::Not(HasSubstr(dir_.string())));
    EXPECT_EQ(registry.Resolve("happy", "style_id").status().code(),
              absl::StatusCode::kNotFound);
    EXPECT_TRUE(registry.List().empty());
    EXPECT_EQ(FilesUnder(dir_), 0u) << "no clip or temporary file is left";
    ASSERT_TRUE(registry.Register("happy", happy_).ok());
  }
  StyleRegistry restarted(model_, Opts(true));
  std::vector<std::string> skipped;
  EXPECT_EQ(restarted.LoadBankDirectory(&skipped), 1);
  EXPECT_TRUE(restarted.Resolve("happy", "style_id").ok());
}

// A rename is acknowledged only once the manifest holds it (item 9: a
// renamed style's name must survive a restart); one that cannot be stored
// is refused and the style keeps its old name, in memory and after a
// restart.
TEST_F(StyleRegistryTest, ARenameThatCannotBeStoredKeepsTheOldName) {
  std::string id;
  {
    StyleRegistry registry(model_, Opts(true));
    absl::StatusOr<StyleRegistry::Registered> r =
        registry.Register("first", happy_);
    ASSERT_TRUE(r.ok()) << r.status();
    id = r->record.id;
    absl::StatusOr<StyleRegistry::Registered> renamed;
    {
      FileSizeLimit full(16);
      renamed = registry.Register("second", happy_);
    }
    ASSERT_FALSE(renamed.ok());
    EXPECT_EQ(renamed.status().code(), absl::StatusCode::kResourceExhausted);
    EXPECT_THAT(std::string(renamed.status().message()),
                HasSubstr("not renamed"));
    EXPECT_EQ(*registry.Resolve("first", "style_id"), id);
    EXPECT_EQ(registry.Resolve("second", "style_id").status().code(),
              absl::StatusCode::kNotFound);
    absl::StatusOr<StyleRegistry::Registered> again =
        registry.Register("second", happy_);
    ASSERT_TRUE(again.ok()) << again.status();
    EXPECT_TRUE(again->renamed);
  }
  StyleRegistry restarted(model_, Opts(true));
  std::vector<std::string> skipped;
  EXPECT_EQ(restarted.LoadBankDirectory(&skipped), 1);
  EXPECT_EQ(*restarted.Resolve("second", "style_id"), id);
}

// Ids that name files outside the bank directory must never reach the file
// system: not through Delete, Get or Describe.
TEST_F(StyleRegistryTest, PathLikeIdsTouchNoFile) {
  const std::filesystem::path victim_dir = dir_ / "victim";
  std::filesystem::create_directories(victim_dir);
  const std::filesystem::path secret = dir_ / "bank" / "secret.txt";
  StyleRegistry::Options o = Opts(true);
  o.bank_dir = (dir_ / "bank").string();
  StyleRegistry registry(model_, o);
  for (const std::filesystem::path& p :
       {victim_dir / "v1.bvh", victim_dir / "v2.bvh", secret}) {
    std::ofstream(p) << "keep me";
  }
  const std::string ids[] = {
      "../victim/v1",
      (victim_dir / "v2").string(),
      std::string("secret.txt\0", 11),
      std::string("0123456789abcdef0123456789abcdef\0", 33),
      "0123456789ABCDEF0123456789ABCDEF",
      "0123456789abcdef0123456789abcde",
      "0123456789abcdef",  // the 16-digit ids of before
      "",
  };
  for (const std::string& id : ids) {
    SCOPED_TRACE(id);
    absl::StatusOr<bool> deleted = registry.Delete(id);
    EXPECT_EQ(deleted.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(deleted.status().message()),
                HasSubstr("is not a style id"));
    EXPECT_EQ(registry.Get(id).status().code(),
              absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(registry.Describe(id).status().code(),
              absl::StatusCode::kInvalidArgument);
  }
  EXPECT_TRUE(std::filesystem::exists(victim_dir / "v1.bvh"));
  EXPECT_TRUE(std::filesystem::exists(victim_dir / "v2.bvh"));
  EXPECT_TRUE(std::filesystem::exists(secret));
}

TEST_F(StyleRegistryTest, QuotedIdsAreBoundedAndPrintable) {
  StyleRegistry registry(model_, {});
  const std::string huge(100'000, 'z');
  const absl::Status s = registry.Get(huge).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_LT(s.message().size(), 300u);
  EXPECT_THAT(std::string(s.message()), HasSubstr("(100000 bytes)"));
  const absl::Status nul = registry.Get(std::string("a\0b", 3)).status();
  EXPECT_THAT(std::string(nul.message()), HasSubstr("a\\x00b"));
}

// Library tests: three bundled style clips.
class StyleLibraryTest : public StyleRegistryTest {
 protected:
  void SetUp() override {
    StyleRegistryTest::SetUp();
    tired_ = ReadText(gestyle::testing::BundledClip("guide_tired_001"));
  }
  // The tokens core's BuildStyle gives the clip on its own.
  int TokensOf(const std::string& text) const {
    absl::StatusOr<motion::Motion> clip = motion::ParseBvh(text, "clip");
    EXPECT_TRUE(clip.ok()) << clip.status();
    absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
        stylize::BuildStyle(*model_, *clip);
    EXPECT_TRUE(style.ok()) << style.status();
    return style.ok() ? (*style)->num_tokens() : -1;
  }
  std::vector<std::filesystem::path> StoredClips() const {
    std::vector<std::filesystem::path> out;
    for (const auto& e : std::filesystem::directory_iterator(dir_ / "clips")) {
      if (e.path().extension() == ".bvh") out.push_back(e.path());
    }
    return out;
  }
  std::string tired_;
};

TEST_F(StyleLibraryTest, IdIsTheSetOfClipsWhateverTheOrder) {
  StyleRegistry registry(model_, {});
  absl::StatusOr<StyleRegistry::Registered> ab =
      registry.Register("lib", std::vector<ClipView>{{happy_, ""}, {old_, ""}});
  ASSERT_TRUE(ab.ok()) << ab.status();
  EXPECT_TRUE(ab->newly_created);
  EXPECT_TRUE(IsStyleId(ab->record.id)) << ab->record.id;
  EXPECT_EQ(ab->record.clips, 2);
  EXPECT_EQ(ab->record.tokens, TokensOf(happy_) + TokensOf(old_));
  EXPECT_EQ(ab->record.clip_digests.size(), 2u);

  absl::StatusOr<StyleRegistry::Registered> ba = registry.Register(
      "lib-again", std::vector<ClipView>{{old_, ""}, {happy_, ""}});
  ASSERT_TRUE(ba.ok()) << ba.status();
  EXPECT_EQ(ba->record.id, ab->record.id);
  EXPECT_FALSE(ba->newly_created);
  EXPECT_EQ(ba->record.name, "lib-again") << "registering again renames";
  EXPECT_TRUE(ba->renamed);

  // A clip given twice is one clip of the set.
  absl::StatusOr<StyleRegistry::Registered> twice = registry.Register(
      "", std::vector<ClipView>{{old_, ""}, {happy_, ""}, {old_, ""}});
  ASSERT_TRUE(twice.ok()) << twice.status();
  EXPECT_EQ(twice->record.id, ab->record.id);

  absl::StatusOr<StyleRegistry::Registered> other =
      registry.Register("", std::vector<ClipView>{{happy_, ""}, {tired_, ""}});
  ASSERT_TRUE(other.ok()) << other.status();
  EXPECT_NE(other->record.id, ab->record.id);
  EXPECT_EQ(registry.List().size(), 2u);
}

TEST_F(StyleLibraryTest, OneClipLibraryIsTheClipAlone) {
  StyleRegistry a(model_, {});
  StyleRegistry b(model_, {});
  absl::StatusOr<StyleRegistry::Registered> alone = a.Register("h", happy_);
  absl::StatusOr<StyleRegistry::Registered> library =
      b.Register("h", std::vector<ClipView>{{happy_, "happy.bvh"}});
  ASSERT_TRUE(alone.ok() && library.ok());
  EXPECT_EQ(alone->record.id, library->record.id);
  EXPECT_EQ(alone->record.clips, 1);
  EXPECT_EQ(alone->record.tokens, TokensOf(happy_));
  const motion::Motion clip = *motion::ParseBvh(happy_, "h");
  EXPECT_EQ(alone->record.frames, clip.num_frames);
  EXPECT_NEAR(alone->record.duration_seconds, clip.num_frames / clip.fps, 1e-9);
}

TEST_F(StyleLibraryTest, ErrorsNameTheClipAndLimitsHoldForTheWhole) {
  StyleRegistry registry(
      model_, Opts(false, 256ull << 20, happy_.size() + old_.size() - 1));
  absl::StatusOr<StyleRegistry::Registered> big =
      registry.Register("big", std::vector<ClipView>{{happy_, ""}, {old_, ""}});
  EXPECT_EQ(big.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_TRUE(registry.Register("h", happy_).ok()) << "each fits alone";

  std::string truncated = old_.substr(0, old_.size() / 2);
  absl::StatusOr<StyleRegistry::Registered> bad = registry.Register(
      "lib", std::vector<ClipView>{{tired_, ""}, {truncated, ""}});
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad.status().message()), HasSubstr("clip 1"));

  absl::StatusOr<StyleRegistry::Registered> empty =
      registry.Register("lib", std::vector<ClipView>{{tired_, ""}, {"", ""}});
  EXPECT_EQ(empty.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(empty.status().message()), HasSubstr("clip 1"));

  EXPECT_EQ(registry.Register("none", std::vector<ClipView>{}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(StyleLibraryTest, ComposedStyleEqualsItsClipsRegisteredTogether) {
  StyleRegistry registry(model_, {});
  const std::string h = registry.Register("h", happy_)->record.id;
  const std::string o = registry.Register("o", old_)->record.id;
  absl::StatusOr<StyleRegistry::Registered> composed =
      registry.Register("ho", {}, std::vector<std::string>{h, o});
  ASSERT_TRUE(composed.ok()) << composed.status();
  EXPECT_EQ(composed->record.clips, 2);

  StyleRegistry fresh(model_, {});
  absl::StatusOr<StyleRegistry::Registered> together =
      fresh.Register("ho", std::vector<ClipView>{{happy_, ""}, {old_, ""}});
  ASSERT_TRUE(together.ok());
  EXPECT_EQ(composed->record.id, together->record.id);

  // New clips and a composed style together; the composed style's clips
  // already in the set count once.
  absl::StatusOr<StyleRegistry::Registered> three = registry.Register(
      "hot", std::vector<ClipView>{{tired_, ""}, {happy_, ""}},
      std::vector<std::string>{composed->record.id});
  ASSERT_TRUE(three.ok()) << three.status();
  EXPECT_EQ(three->record.clips, 3);

  const std::string unknown(kStyleIdDigits, 'e');
  absl::StatusOr<StyleRegistry::Registered> missing =
      registry.Register("x", {}, std::vector<std::string>{h, unknown});
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()),
              HasSubstr("compose_style_ids[1]"));
  // Not an id, so a name, which no style has.
  absl::StatusOr<StyleRegistry::Registered> malformed =
      registry.Register("x", {}, std::vector<std::string>{"../h"});
  EXPECT_EQ(malformed.status().code(), absl::StatusCode::kNotFound);
}

// Issue 29 item 9: a write's temporary file left by a killed server is
// removed at the next start once it is old enough not to be another
// replica's write in progress; a fresh one stays.
TEST_F(StyleLibraryTest, StaleTemporaryFilesAreRemovedAtStart) {
  {
    StyleRegistry first(model_, Opts(true));
    ASSERT_TRUE(first.Register("happy", happy_).ok());
  }
  const std::filesystem::path clips = dir_ / "clips";
  ASSERT_TRUE(std::filesystem::is_directory(clips));
  const std::filesystem::path stale = clips / "abc.bvh.tmp.123.1";
  const std::filesystem::path fresh = clips / "def.bvh.tmp.456.1";
  std::ofstream(stale) << std::string(1000, 'x');
  std::ofstream(fresh) << "y";
  std::filesystem::last_write_time(
      stale,
      std::filesystem::file_time_type::clock::now() - std::chrono::hours(1));
  StyleRegistry scanned(model_, Opts(true));
  std::vector<std::string> skipped;
  EXPECT_EQ(scanned.LoadBankDirectory(&skipped), 1);
  EXPECT_FALSE(std::filesystem::exists(stale));
  EXPECT_TRUE(std::filesystem::exists(fresh));
  ASSERT_THAT(skipped, ::testing::SizeIs(1));
  EXPECT_THAT(skipped[0], HasSubstr("1000 bytes left by an interrupted write"));
}

TEST_F(StyleLibraryTest, LibrarySurvivesARestart) {
  std::string id;
  {
    StyleRegistry first(model_, Opts(true));
    absl::StatusOr<StyleRegistry::Registered> r =
        first.Register("pair", std::vector<ClipView>{{happy_, ""}, {old_, ""}});
    ASSERT_TRUE(r.ok()) << r.status();
    id = r->record.id;
  }
  EXPECT_EQ(StoredClips().size(), 2u);
  StyleRegistry scanned(model_, Opts(true));
  std::vector<std::string> skipped;
  EXPECT_EQ(scanned.LoadBankDirectory(&skipped), 1);
  EXPECT_THAT(skipped, ::testing::IsEmpty());
  absl::StatusOr<StyleRecord> record = scanned.Describe(id);
  ASSERT_TRUE(record.ok()) << record.status();
  EXPECT_EQ(record->name, "pair");
  EXPECT_EQ(record->clips, 2);
  EXPECT_EQ(record->tokens, TokensOf(happy_) + TokensOf(old_));

  // Another replica that never scanned rebuilds it on demand.
  StyleRegistry replica(model_, Opts(true));
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style = replica.Get(id);
  ASSERT_TRUE(style.ok()) << style.status();
  EXPECT_EQ((*style)->num_clips(), 2);
}

TEST_F(StyleLibraryTest, EditedStoredClipIsRefusedOnLoadAndGet) {
  std::string id;
  {
    StyleRegistry first(model_, Opts(true));
    id =
        first.Register("pair", std::vector<ClipView>{{happy_, ""}, {old_, ""}})
            ->record.id;
  }
  // One changed digit in one stored clip: still a valid BVH.
  const std::filesystem::path clip = StoredClips().front();
  std::string text = ReadText(clip);
  const size_t digit = text.find_last_of("123456789");
  ASSERT_NE(digit, std::string::npos);
  text[digit] = text[digit] == '1' ? '2' : '1';
  std::ofstream(clip, std::ios::binary | std::ios::trunc) << text;

  StyleRegistry scanned(model_, Opts(true));
  std::vector<std::string> skipped;
  EXPECT_EQ(scanned.LoadBankDirectory(&skipped), 0);
  ASSERT_EQ(skipped.size(), 1u);
  EXPECT_THAT(skipped[0], HasSubstr(clip.string())) << "the log names it";
  EXPECT_TRUE(scanned.List().empty());

  for (StyleRegistry* registry : {&scanned}) {
    absl::StatusOr<std::shared_ptr<const stylize::Style>> got =
        registry->Get(id);
    EXPECT_EQ(got.status().code(), absl::StatusCode::kDataLoss);
    const std::string message(got.status().message());
    EXPECT_THAT(message, HasSubstr(id));
    EXPECT_THAT(message, HasSubstr("corrupt"));
    EXPECT_THAT(message, ::testing::Not(HasSubstr(dir_.string())));
  }
}

TEST_F(StyleLibraryTest, HandMadeFilesInTheBankAreRefused) {
  std::string real;
  std::string digest;
  {
    StyleRegistry first(model_, Opts(true));
    absl::StatusOr<StyleRegistry::Registered> r = first.Register("h", happy_);
    real = r->record.id;
    digest = r->record.clip_digests.at(0);
  }
  // A well-formed manifest under an id its clips do not make, one that
  // points outside the bank, and a clip dropped where 16-digit ids kept
  // theirs.
  const std::string forged(kStyleIdDigits, 'a');
  const std::string escaping(kStyleIdDigits, 'b');
  const std::string dropped(kStyleIdDigits, 'c');
  std::ofstream(dir_ / (forged + ".style"))
      << "gestyle-style 1\nmodel " << model_->id() << "\nname fake\nclip "
      << digest << "\n";
  std::ofstream(dir_ / (escaping + ".style"))
      << "gestyle-style 1\nmodel " << model_->id()
      << "\nname x\nclip ../../etc/passwd\n";
  std::ofstream(dir_ / (dropped + ".bvh")) << happy_;

  StyleRegistry scanned(model_, Opts(true));
  std::vector<std::string> skipped;
  EXPECT_EQ(scanned.LoadBankDirectory(&skipped), 1);
  EXPECT_EQ(skipped.size(), 3u) << ::testing::PrintToString(skipped);
  ASSERT_EQ(scanned.List().size(), 1u);
  EXPECT_EQ(scanned.List()[0].id, real);

  StyleRegistry replica(model_, Opts(true));
  for (const std::string& id : {forged, escaping}) {
    SCOPED_TRACE(id);
    const absl::Status s = replica.Get(id).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
    EXPECT_THAT(std::string(s.message()), HasSubstr("corrupt"));
    EXPECT_THAT(std::string(s.message()),
                ::testing::Not(HasSubstr(dir_.string())));
  }
  EXPECT_EQ(replica.Get(dropped).status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(replica.Get(real).ok());
}

TEST_F(StyleLibraryTest, ManifestOfAnotherModelIsRefused) {
  std::string id;
  {
    StyleRegistry first(model_, Opts(true));
    id = first.Register("h", happy_)->record.id;
  }
  auto other =
      std::make_shared<const model::Model>(model::Model::RandomInit(6));
  StyleRegistry registry(other, Opts(true));
  std::vector<std::string> skipped;
  EXPECT_EQ(registry.LoadBankDirectory(&skipped), 0);
  ASSERT_EQ(skipped.size(), 1u);
  EXPECT_THAT(skipped[0], HasSubstr(model_->id()));
  EXPECT_EQ(registry.Get(id).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST_F(StyleLibraryTest, DeleteKeepsClipsAnotherStyleUses) {
  StyleRegistry registry(model_, Opts(true));
  const std::string pair =
      registry
          .Register("pair", std::vector<ClipView>{{happy_, ""}, {old_, ""}})
          ->record.id;
  const std::string h = registry.Register("h", happy_)->record.id;
  ASSERT_EQ(StoredClips().size(), 2u);
  EXPECT_TRUE(*registry.Delete(pair));
  EXPECT_EQ(StoredClips().size(), 1u) << "old's clip went, happy's stayed";
  StyleRegistry restarted(model_, Opts(true));
  EXPECT_TRUE(restarted.Get(h).ok());
  EXPECT_EQ(restarted.Get(pair).status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(*restarted.Delete(h));
  EXPECT_TRUE(StoredClips().empty());
}

// Bytes of every file under the bank directory (manifests and clips).
uint64_t DirBytes(const std::filesystem::path& dir) {
  uint64_t total = 0;
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) total += e.file_size();
  }
  return total;
}

TEST_F(StyleLibraryTest, DiskQuotaDeletesTheLeastRecentlyUsedStyle) {
  const std::string normal =
      ReadText(gestyle::testing::BundledClip("bye_normal_001"));
  // The four styles' files without a quota: what the quota counts.
  uint64_t all_four = 0;
  {
    StyleRegistry registry(model_, Opts(true));
    // Names unique, and as long as the ones below (the manifests count).
    const std::pair<const char*, const std::string*> styles[] = {
        {"h", &happy_}, {"o", &old_}, {"t", &tired_}, {"n", &normal}};
    for (const auto& [name, clip] : styles) {
      ASSERT_TRUE(registry.Register(name, *clip).ok());
    }
    all_four = DirBytes(dir_);
    EXPECT_EQ(registry.bank_dir_bytes(), all_four);
  }
  std::filesystem::remove_all(dir_);
  // One byte short: the fourth registration deletes one style, the least
  // recently used (old: happy was used since).
  StyleRegistry::Options options = Opts(true);
  options.bank_dir_max_bytes = all_four - 1;
  StyleRegistry registry(model_, options);
  const std::string h = registry.Register("h", happy_)->record.id;
  const std::string o = registry.Register("o", old_)->record.id;
  const std::string t = registry.Register("t", tired_)->record.id;
  EXPECT_EQ(registry.stats().disk_evictions, 0u);
  ASSERT_TRUE(registry.Get(h).ok());
  // A stream holding old's style keeps it whatever happens to the files.
  absl::StatusOr<std::shared_ptr<const stylize::Style>> held = registry.Get(o);
  ASSERT_TRUE(held.ok());
  ASSERT_TRUE(registry.Get(t).ok());
  ASSERT_TRUE(registry.Get(h).ok());
  const std::string n = registry.Register("n", normal)->record.id;
  EXPECT_EQ(registry.stats().disk_evictions, 1u);
  EXPECT_LE(DirBytes(dir_), options.bank_dir_max_bytes);
  EXPECT_EQ(registry.bank_dir_bytes(), DirBytes(dir_));
  EXPECT_FALSE(std::filesystem::exists(dir_ / (o + ".style")));
  EXPECT_EQ(StoredClips().size(), 3u);
  EXPECT_EQ(registry.Get(o).status().code(), absl::StatusCode::kNotFound);
  EXPECT_GT((*held)->num_tokens(), 0);
  for (const std::string& id : {h, t, n}) {
    EXPECT_TRUE(registry.Get(id).ok()) << id;
    EXPECT_TRUE(std::filesystem::exists(dir_ / (id + ".style"))) << id;
  }
  // Registering it again brings it back, now deleting the least recently
  // used of the others: happy (used before tired and normal above).
  ASSERT_TRUE(registry.Register("o", old_).ok());
  EXPECT_EQ(registry.stats().disk_evictions, 2u);
  EXPECT_EQ(registry.Get(h).status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(registry.Get(o).ok());
  EXPECT_TRUE(registry.Get(t).ok());
  EXPECT_LE(DirBytes(dir_), options.bank_dir_max_bytes);
}

TEST_F(StyleLibraryTest, DiskQuotaKeepsClipsAnotherStyleUses) {
  uint64_t all = 0;
  std::string pair, h, t;
  auto register_all = [&](StyleRegistry& registry) {
    pair =
        registry
            .Register("pair", std::vector<ClipView>{{happy_, ""}, {old_, ""}})
            ->record.id;
    h = registry.Register("h", happy_)->record.id;
    t = registry.Register("t", tired_)->record.id;
  };
  {
    StyleRegistry registry(model_, Opts(true));
    register_all(registry);
    all = DirBytes(dir_);
  }
  std::filesystem::remove_all(dir_);
  StyleRegistry::Options options = Opts(true);
  options.bank_dir_max_bytes = all - 1;
  StyleRegistry registry(model_, options);
  register_all(registry);
  // The pair went whole; happy's clip stays with h, old's went.
  EXPECT_EQ(registry.stats().disk_evictions, 1u);
  EXPECT_FALSE(std::filesystem::exists(dir_ / (pair + ".style")));
  EXPECT_EQ(StoredClips().size(), 2u);
  EXPECT_EQ(registry.bank_dir_bytes(), DirBytes(dir_));
  StyleRegistry restarted(model_, Opts(true));
  std::vector<std::string> skipped;
  EXPECT_EQ(restarted.LoadBankDirectory(&skipped), 2);
  EXPECT_TRUE(skipped.empty());
  EXPECT_TRUE(restarted.Get(h).ok());
  EXPECT_TRUE(restarted.Get(t).ok());
}

TEST_F(StyleLibraryTest, DiskQuotaLoweredBelowTheDirectoryAppliesAtStart) {
  {
    StyleRegistry registry(model_, Opts(true));
    ASSERT_TRUE(registry.Register("h", happy_).ok());
    ASSERT_TRUE(registry.Register("o", old_).ok());
    ASSERT_TRUE(registry.Register("t", tired_).ok());
  }
  const uint64_t all = DirBytes(dir_);
  StyleRegistry::Options options = Opts(true);
  options.bank_dir_max_bytes = all - 1;
  StyleRegistry registry(model_, options);
  std::vector<std::string> skipped;
  EXPECT_EQ(registry.LoadBankDirectory(&skipped), 3);
  EXPECT_EQ(registry.stats().disk_evictions, 1u);
  EXPECT_EQ(registry.List().size(), 2u);
  EXPECT_LE(DirBytes(dir_), options.bank_dir_max_bytes);
  EXPECT_EQ(registry.bank_dir_bytes(), DirBytes(dir_));
}

TEST_F(StyleLibraryTest, DiskQuotaNeverEvictsTheStylesDir) {
  const std::filesystem::path styles = dir_.string() + "_styles";
  std::filesystem::create_directories(styles);
  { std::ofstream(styles / "happy.bvh") << happy_; }
  StyleRegistry::Options options = Opts(true);
  // Room for happy's files and a little more, not for another clip too.
  options.bank_dir_max_bytes = happy_.size() + 1024;
  StyleRegistry registry(model_, options);
  ASSERT_TRUE(registry.RegisterDirectory(styles.string()).ok());
  std::filesystem::remove_all(styles);
  const std::string h = registry.List().at(0).id;
  const std::string o = registry.Register("o", old_)->record.id;
  const std::string t = registry.Register("t", tired_)->record.id;
  // The newest style is kept and older ones go, never the operator's
  // (over the quota with only those two left, the directory stays over it).
  EXPECT_EQ(registry.stats().disk_evictions, 1u);
  EXPECT_TRUE(registry.Get(h).ok());
  EXPECT_TRUE(std::filesystem::exists(dir_ / (h + ".style")));
  EXPECT_EQ(registry.Get(o).status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(registry.Get(t).ok());
}

TEST_F(StyleLibraryTest, ListPagesFollowNameThenIdWithoutGapsOrRepeats) {
  StyleRegistry registry(model_, {});
  // Two styles share a name (names are unique, but for none): the id
  // orders them.
  ASSERT_TRUE(registry.Register("", happy_).ok());
  ASSERT_TRUE(registry.Register("a", old_).ok());
  ASSERT_TRUE(registry.Register("", tired_).ok());
  const std::vector<StyleRecord> all = registry.List();
  ASSERT_EQ(all.size(), 3u);
  std::vector<StyleRecord> paged;
  std::optional<StyleRegistry::ListCursor> after;
  bool more = true;
  int pages = 0;
  while (more) {
    std::vector<StyleRecord> page = registry.ListPage(after, 2, &more);
    ASSERT_FALSE(page.empty());
    ASSERT_LE(page.size(), 2u);
    after = StyleRegistry::ListCursor{page.back().name, page.back().id};
    paged.insert(paged.end(), page.begin(), page.end());
    ASSERT_LT(++pages, 5);
  }
  EXPECT_EQ(pages, 2);
  ASSERT_EQ(paged.size(), all.size());
  for (size_t k = 0; k < all.size(); ++k) EXPECT_EQ(paged[k].id, all[k].id);
  // A cursor past the end: an empty last page.
  EXPECT_TRUE(registry.ListPage(after, 2, &more).empty());
  EXPECT_FALSE(more);
}

TEST_F(StyleLibraryTest, StylesDirSubfolderIsOneLibrary) {
  const std::filesystem::path styles = dir_ / "styles";
  std::filesystem::create_directories(styles / "calm");
  std::filesystem::create_directories(styles / ".hidden");
  std::ofstream(styles / "happy.bvh") << happy_;
  std::ofstream(styles / "calm" / "a.bvh") << old_;
  std::ofstream(styles / "calm" / "b.bvh") << tired_;
  std::ofstream(styles / "calm" / "notes.txt") << "not a clip";
  std::ofstream(styles / ".hidden" / "x.bvh") << "not even BVH";
  StyleRegistry registry(model_, {});
  ASSERT_TRUE(registry.RegisterDirectory(styles.string()).ok());
  const std::vector<StyleRecord> list = registry.List();
  ASSERT_EQ(list.size(), 2u);
  EXPECT_EQ(list[0].name, "calm");
  EXPECT_EQ(list[0].clips, 2);
  EXPECT_EQ(list[0].tokens, TokensOf(old_) + TokensOf(tired_));
  EXPECT_EQ(list[1].name, "happy");
  EXPECT_EQ(list[1].clips, 1);

  // A bad clip in a library, and a library folder without clips, are
  // named in the error.
  std::ofstream(styles / "calm" / "c.bvh") << "HIERARCHY\nROOT a\n{\n";
  const absl::Status bad = registry.RegisterDirectory(styles.string());
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad.message()),
              HasSubstr((styles / "calm" / "c.bvh").string()));
  std::filesystem::remove(styles / "calm" / "c.bvh");
  std::filesystem::create_directories(styles / "empty");
  const absl::Status empty = registry.RegisterDirectory(styles.string());
  EXPECT_EQ(empty.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(empty.message()),
              HasSubstr((styles / "empty").string()));
}

// Issue 29 items 7 and 12: the operator's --styles-dir styles are read-only
// to clients: not deleted, not renamed, so their names keep resolving to
// them; a client's own clips still register under a free name.
TEST_F(StyleLibraryTest, StylesDirStylesAreReadOnly) {
  const std::filesystem::path styles = dir_ / "styles";
  std::filesystem::create_directories(styles);
  std::ofstream(styles / "happy.bvh") << happy_;
  StyleRegistry registry(model_, Opts(true));
  ASSERT_TRUE(registry.RegisterDirectory(styles.string()).ok());
  absl::StatusOr<std::string> id = registry.Resolve("happy", "style_id");
  ASSERT_TRUE(id.ok()) << id.status();

  const absl::StatusOr<bool> deleted = registry.Delete(*id);
  EXPECT_EQ(deleted.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(deleted.status().message()),
              HasSubstr("--styles-dir"));
  const absl::StatusOr<StyleRegistry::Registered> renamed =
      registry.Register("mine", happy_);
  EXPECT_EQ(renamed.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(renamed.status().message()),
              HasSubstr("names are fixed"));
  // The same clips under their own name, or no name: the style as it is.
  EXPECT_TRUE(registry.Register("happy", happy_).ok());
  EXPECT_TRUE(registry.Register("", happy_).ok());
  // Its name still resolves to it; other clips cannot take the name.
  EXPECT_EQ(*registry.Resolve("happy", "style_id"), *id);
  EXPECT_EQ(registry.Register("happy", old_).status().code(),
            absl::StatusCode::kAlreadyExists);
  absl::StatusOr<StyleRegistry::Registered> other =
      registry.Register("calm", old_);
  ASSERT_TRUE(other.ok()) << other.status();
  EXPECT_TRUE(*registry.Delete(other->record.id));
}

// Names (issue 17, point 5): unique, usable wherever an id is, renamed by
// registering the same clips again, kept across a restart.
TEST_F(StyleLibraryTest, RegisteringTheSameClipsUnderANewNameRenames) {
  StyleRegistry registry(model_, Opts(true));
  absl::StatusOr<StyleRegistry::Registered> first =
      registry.Register("dataset-1_bye_happy_001", happy_);
  ASSERT_TRUE(first.ok()) << first.status();
  absl::StatusOr<StyleRegistry::Registered> again =
      registry.Register("cheerful", happy_);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->record.id, first->record.id);
  EXPECT_FALSE(again->newly_created);
  EXPECT_TRUE(again->renamed);
  EXPECT_EQ(again->previous_name, "dataset-1_bye_happy_001");
  EXPECT_EQ(again->record.name, "cheerful");
  EXPECT_EQ(registry.Describe(first->record.id)->name, "cheerful");
  // The new name resolves, the old one no longer does.
  EXPECT_EQ(*registry.Resolve("cheerful", "style_id"), first->record.id);
  EXPECT_EQ(
      registry.Resolve("dataset-1_bye_happy_001", "style_id").status().code(),
      absl::StatusCode::kNotFound);
  // The old name is free for another style now.
  absl::StatusOr<StyleRegistry::Registered> other =
      registry.Register("dataset-1_bye_happy_001", old_);
  ASSERT_TRUE(other.ok()) << other.status();
  // Again under the same name, or with none: no rename, the name stays.
  absl::StatusOr<StyleRegistry::Registered> same =
      registry.Register("cheerful", happy_);
  ASSERT_TRUE(same.ok());
  EXPECT_FALSE(same->renamed);
  absl::StatusOr<StyleRegistry::Registered> unnamed =
      registry.Register("", happy_);
  ASSERT_TRUE(unnamed.ok());
  EXPECT_FALSE(unnamed->renamed);
  EXPECT_EQ(unnamed->record.name, "cheerful");

  // The rename is in the manifest: a restart keeps it, and names resolve.
  StyleRegistry restarted(model_, Opts(true));
  std::vector<std::string> skipped;
  EXPECT_EQ(restarted.LoadBankDirectory(&skipped), 2);
  EXPECT_THAT(skipped, ::testing::IsEmpty());
  absl::StatusOr<std::string> id = restarted.Resolve("cheerful", "style_id");
  ASSERT_TRUE(id.ok()) << id.status();
  EXPECT_EQ(*id, first->record.id);
  EXPECT_EQ(*restarted.Resolve("dataset-1_bye_happy_001", "style_id"),
            other->record.id);
}

TEST_F(StyleLibraryTest, ANameIsUniqueAndCollisionsNameTheHolder) {
  StyleRegistry registry(model_, {});
  absl::StatusOr<StyleRegistry::Registered> happy =
      registry.Register("cheerful", happy_);
  ASSERT_TRUE(happy.ok());
  absl::StatusOr<StyleRegistry::Registered> old =
      registry.Register("cheerful", old_);
  EXPECT_EQ(old.status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_THAT(std::string(old.status().message()), HasSubstr(happy->record.id));
  EXPECT_THAT(std::string(old.status().message()), HasSubstr("'cheerful'"));
  // Nothing was registered, and the name still names the first style; a
  // failed registration leaves no reservation behind.
  EXPECT_EQ(registry.List().size(), 1u);
  EXPECT_EQ(*registry.Resolve("cheerful", "f"), happy->record.id);
  EXPECT_FALSE(registry.Register("fresh", "HIERARCHY\nnot bvh").ok());
  EXPECT_EQ(registry.Resolve("fresh", "f").status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_TRUE(registry.Register("fresh", old_).ok());
  // A rename onto a taken name is refused too, and changes nothing.
  absl::StatusOr<StyleRegistry::Registered> clash =
      registry.Register("fresh", happy_);
  EXPECT_EQ(clash.status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(registry.Describe(happy->record.id)->name, "cheerful");
  // Composing by name.
  const std::string names[] = {"cheerful", "fresh"};
  absl::StatusOr<StyleRegistry::Registered> both =
      registry.Register("both", {}, names);
  ASSERT_TRUE(both.ok()) << both.status();
  EXPECT_EQ(both->record.clips, 2);
  const std::string missing[] = {"nobody"};
  absl::StatusOr<StyleRegistry::Registered> none =
      registry.Register("none", {}, missing);
  EXPECT_EQ(none.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(none.status().message()),
              HasSubstr("compose_style_ids[0]"));
  // Deleting frees the name.
  ASSERT_TRUE(*registry.Delete(happy->record.id));
  EXPECT_EQ(registry.Resolve("cheerful", "f").status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(StyleLibraryTest, NamesThatLookLikeIdsAreRefused) {
  StyleRegistry registry(model_, {});
  const std::string id_like(kStyleIdDigits, 'a');
  absl::StatusOr<StyleRegistry::Registered> r =
      registry.Register(id_like, happy_);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(r.status().message()),
              HasSubstr("looks like a style id"));
  // Not an id: upper case, or another length.
  EXPECT_TRUE(registry.Register(std::string(kStyleIdDigits, 'A'), happy_).ok());
  EXPECT_TRUE(
      registry.Register(std::string(kStyleIdDigits - 1, 'a'), old_).ok());
  // Resolve: an id passes as it is; an empty or invalid value is refused
  // naming the field.
  EXPECT_EQ(*registry.Resolve(id_like, "f"), id_like);
  absl::StatusOr<std::string> empty = registry.Resolve("", "config.style_id");
  EXPECT_EQ(empty.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(empty.status().message()),
              HasSubstr("config.style_id: "));
  EXPECT_EQ(registry.Resolve("\xff", "f").status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(StyleLibraryTest, StylesDirNamesItsStylesAndTakesTheirNames) {
  // A style persisted under "happy" by an earlier run, and a --styles-dir
  // whose happy.bvh is another clip: the folder's style gets the name.
  std::string persisted;
  {
    StyleRegistry first(model_, Opts(true));
    absl::StatusOr<StyleRegistry::Registered> r = first.Register("happy", old_);
    ASSERT_TRUE(r.ok());
    persisted = r->record.id;
  }
  const std::filesystem::path styles = dir_ / "styles";
  std::filesystem::create_directories(styles / "calm");
  std::ofstream(styles / "happy.bvh") << happy_;
  std::ofstream(styles / "calm" / "a.bvh") << tired_;
  StyleRegistry registry(model_, Opts(true));
  std::vector<std::string> skipped;
  ASSERT_EQ(registry.LoadBankDirectory(&skipped), 1);
  ASSERT_TRUE(registry.RegisterDirectory(styles.string()).ok());
  absl::StatusOr<std::string> happy = registry.Resolve("happy", "f");
  ASSERT_TRUE(happy.ok());
  EXPECT_NE(*happy, persisted);
  EXPECT_EQ(registry.Describe(*happy)->clips, 1);
  EXPECT_TRUE(registry.Resolve("calm", "f").ok());
  EXPECT_EQ(registry.Describe(persisted)->name, "");
  // Registering the folder again (a restart) changes nothing.
  ASSERT_TRUE(registry.RegisterDirectory(styles.string()).ok());
  EXPECT_EQ(*registry.Resolve("happy", "f"), *happy);
}

TEST(StyleNameTest, AtMost256BytesOfUtf8) {
  EXPECT_TRUE(CheckStyleName("", "name").ok());
  EXPECT_TRUE(
      CheckStyleName("h\xc3\xa9llo \xe2\x9c\x93 \xf0\x9f\x98\x80", "name")
          .ok());
  EXPECT_TRUE(CheckStyleName(std::string(256, 'x'), "name").ok());
  const std::string bad[] = {
      std::string(257, 'x'),
      "\xff",
      "\xc0\xaf",          // overlong '/'
      "\xed\xa0\x80",      // a UTF-16 surrogate
      "\xf4\x90\x80\x80",  // past U+10FFFF
      "ab\xe2\x9c",        // truncated
  };
  for (const std::string& name : bad) {
    SCOPED_TRACE(name);
    const absl::Status s = CheckStyleName(name, "header.name");
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(s.message()), HasSubstr("header.name"));
  }
}

// Issue 29 item 9: names reach terminals (`gestyle-client styles list`) and
// logs, so control characters and bidirectional marks are refused, naming
// the character and its byte.
TEST(StyleNameTest, ControlCharactersAndBidiMarksAreRefused) {
  const std::pair<std::string, std::string> bad[] = {
      {"a\x1b[2Jb", "U+001B at byte 1"},
      {"bell\x07", "U+0007 at byte 4"},
      {"cr\r", "U+000D at byte 2"},
      {std::string("nul\0x", 5), "U+0000 at byte 3"},
      {"del\x7f", "U+007F at byte 3"},
      {"c1 \xc2\x9b", "U+009B at byte 3"},
      {"rlo \xe2\x80\xae evil", "U+202E at byte 4"},
      {"\xe2\x81\xa6isolate", "U+2066 at byte 0"},
  };
  for (const auto& [name, where] : bad) {
    SCOPED_TRACE(where);
    const absl::Status s = CheckStyleName(name, "header.name");
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(s.message()), HasSubstr("header.name"));
    EXPECT_THAT(std::string(s.message()), HasSubstr(where));
  }
  // Printable text of any script stays accepted.
  EXPECT_TRUE(
      CheckStyleName("\xd9\x85\xd8\xb1\xd8\xad\xd8\xa8\xd8\xa7 happy", "n")
          .ok());
  EXPECT_TRUE(CheckStyleName("tab-free name (v2)", "n").ok());
}

TEST(StyleIdTest, IdsAre32HexDigitsOverTheSetOfDigests) {
  const std::string a = ClipDigest("clip a");
  const std::string b = ClipDigest("clip b");
  EXPECT_TRUE(IsClipDigest(a));
  // SHA-256("abc"), FIPS 180-2 appendix B.1.
  EXPECT_EQ(ClipDigest("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  const std::string ab = StyleIdOf("m", std::vector<std::string>{a, b});
  EXPECT_TRUE(IsStyleId(ab));
  EXPECT_EQ(ab, StyleIdOf("m", std::vector<std::string>{b, a}));
  EXPECT_EQ(ab, StyleIdOf("m", std::vector<std::string>{b, a, b}));
  EXPECT_NE(ab, StyleIdOf("n", std::vector<std::string>{a, b}));
  EXPECT_NE(ab, StyleIdOf("m", std::vector<std::string>{a}));
}

}  // namespace
}  // namespace gestyle::server
