#include "gestyle/text.h"

#include <string>

#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace gestyle {
namespace {

TEST(Utf8Test, AcceptsWellFormedTextOnly) {
  EXPECT_TRUE(IsValidUtf8(""));
  EXPECT_TRUE(IsValidUtf8("plain"));
  EXPECT_TRUE(IsValidUtf8("b\xc3\xa9 \xe2\x82\xac \xf0\x9f\x98\x80"));
  // Truncated, a stray continuation byte, overlong, a surrogate, past
  // U+10FFFF.
  for (const char* bad : {"\xc3", "a\x80", "\xc0\xaf", "\xe0\x80\xaf",
                          "\xed\xa0\x80", "\xf4\x90\x80\x80", "\xff"}) {
    SCOPED_TRACE(bad);
    EXPECT_FALSE(IsValidUtf8(bad));
  }
  EXPECT_EQ(Utf8SequenceLength("\xe2\x82\xac", 0), 3u);
  EXPECT_EQ(Utf8SequenceLength("\xe2\x82", 0), 0u);
}

TEST(Utf8Test, CutsNeverInsideACharacter) {
  const std::string euro = "ab\xe2\x82\xac";  // 5 bytes
  EXPECT_EQ(Utf8CutLength(euro, 10), 5u);
  EXPECT_EQ(Utf8CutLength(euro, 5), 5u);
  EXPECT_EQ(Utf8CutLength(euro, 4), 2u);
  EXPECT_EQ(Utf8CutLength(euro, 3), 2u);
  EXPECT_EQ(Utf8CutLength(euro, 2), 2u);
  EXPECT_EQ(Utf8CutLength(euro, 0), 0u);
}

TEST(JsonStringTest, WritesAStringAJsonParserReadsBack) {
  const std::string tricky = "q\"b\\s\n\t\x1b[2J \xc3\xa9 </script>";
  std::string out = "x=";
  AppendJsonString(tricky, &out);
  EXPECT_EQ(out.substr(0, 3), "x=\"");
  EXPECT_NE(out.find("\\u001b"), std::string::npos);
  EXPECT_EQ(nlohmann::json::parse(out.substr(2)).get<std::string>(), tricky);
  EXPECT_NE(out.find("\\t"), std::string::npos);
  // Bytes are passed as they are, ill-formed UTF-8 included.
  out.clear();
  AppendJsonString("a\xff", &out);
  EXPECT_EQ(out, "\"a\xff\"");
}

}  // namespace
}  // namespace gestyle
