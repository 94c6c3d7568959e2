#include "flags.h"

#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::client {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

const FlagSpec kSpecs[] = {
    {"server", "ADDR", ""}, {"out", "FILE", ""}, {"json", "", ""},
    {"streams", "N", ""},   {"fps", "RATE", ""}, {"help", "", ""},
};

absl::StatusOr<Flags> Parse(std::vector<std::string> words) {
  static std::vector<std::vector<std::string>> keep;
  keep.push_back(std::move(words));
  static std::vector<std::vector<char*>> ptrs;
  ptrs.emplace_back();
  for (std::string& w : keep.back()) ptrs.back().push_back(w.data());
  return Flags::Parse(ptrs.back(), kSpecs);
}

TEST(FlagsTest, ParsesValuesSwitchesAliasesAndPositionals) {
  absl::StatusOr<Flags> f = Parse(
      {"list", "--server", "h:1", "--json", "-o", "x.bvh", "--fps=30", "ID"});
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_THAT(f->positional(), ElementsAre("list", "ID"));
  EXPECT_EQ(f->GetOr("server", ""), "h:1");
  EXPECT_EQ(f->GetOr("out", ""), "x.bvh");
  EXPECT_TRUE(f->Has("json"));
  EXPECT_FALSE(f->Has("streams"));
  EXPECT_EQ(*f->GetDouble("fps", 60, 1, 1000), 30);
  EXPECT_EQ(*f->GetInt("streams", 7, 1, 10), 7);
  EXPECT_TRUE(Parse({"-h"})->Has("help"));
}

TEST(FlagsTest, RepeatedOptionsKeepEveryValueInOrder) {
  absl::StatusOr<Flags> f =
      Parse({"--out", "a.bvh", "--server=h:1", "-o", "b.bvh", "--out=c.bvh"});
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_THAT(f->GetAll("out"), ElementsAre("a.bvh", "b.bvh", "c.bvh"));
  EXPECT_EQ(f->GetOr("out", ""), "c.bvh");  // the last one wins for Get
  EXPECT_THAT(f->GetAll("server"), ElementsAre("h:1"));
  EXPECT_TRUE(f->GetAll("streams").empty());
}

TEST(FlagsTest, RefusesUnknownMissingAndMisusedOptions) {
  EXPECT_THAT(Parse({"--sever", "x"}).status().message(),
              HasSubstr("unknown option --sever"));
  EXPECT_THAT(Parse({"-x"}).status().message(), HasSubstr("unknown option -x"));
  EXPECT_THAT(Parse({"--server"}).status().message(),
              HasSubstr("needs a value"));
  EXPECT_THAT(Parse({"--json=1"}).status().message(),
              HasSubstr("takes no value"));
}

TEST(FlagsTest, NumbersAreCheckedAgainstTheirRange) {
  absl::StatusOr<Flags> f = Parse({"--streams", "10001", "--fps", "abc"});
  ASSERT_TRUE(f.ok());
  EXPECT_THAT(f->GetInt("streams", 1, 1, 10000).status().message(),
              HasSubstr("--streams: 10001 is outside 1..10000"));
  EXPECT_THAT(f->GetDouble("fps", 60, 1, 1000).status().message(),
              HasSubstr("not a number"));
  absl::StatusOr<Flags> g = Parse({"--streams", "2.5"});
  EXPECT_THAT(g->GetInt("streams", 1, 1, 10).status().message(),
              HasSubstr("not an integer"));
}

}  // namespace
}  // namespace gestyle::client
