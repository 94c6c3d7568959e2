#include "gestyle/model/safetensors.h"

#include <unistd.h>

#include <bit>
#include <cctype>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace gestyle::model {
namespace {

using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::Pair;
using ::testing::SizeIs;
using ::testing::StartsWith;

// The 8-byte little-endian size field, spelled out byte by byte.
std::string Le64(uint64_t v) {
  std::string out;
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>(v >> (8 * i)));
  return out;
}

std::string Image(absl::string_view header, absl::string_view buffer = {}) {
  return absl::StrCat(Le64(header.size()), header, buffer);
}

std::vector<uint32_t> Bits(const std::vector<float>& v) {
  std::vector<uint32_t> out;
  for (float f : v) out.push_back(std::bit_cast<uint32_t>(f));
  return out;
}

float FromBits(uint32_t u) { return std::bit_cast<float>(u); }

// Tensors and metadata equal, float data compared bit for bit (NaN too).
void ExpectSameFile(const TensorFile& actual, const TensorFile& expected) {
  EXPECT_EQ(actual.metadata, expected.metadata);
  ASSERT_EQ(actual.tensors.size(), expected.tensors.size());
  for (const auto& [name, t] : expected.tensors) {
    auto it = actual.tensors.find(name);
    ASSERT_NE(it, actual.tensors.end()) << name;
    EXPECT_EQ(it->second.shape, t.shape) << name;
    EXPECT_EQ(Bits(it->second.data), Bits(t.data)) << name;
  }
}

TensorFile SampleFile() {
  TensorFile f;
  f.tensors["encoder.0.weight"] = {{2, 3}, {1, 2, 3, 4, 5, 6}};
  f.tensors["encoder.0.bias"] = {{4}, {-0.0f, 1e-30f, -7.25f, 3e38f}};
  f.tensors["scalar"] = {{}, {42.5f}};
  f.tensors["empty"] = {{0, 5}, {}};
  f.tensors["special"] = {{2, 2},
                          {FromBits(0x7fc00001), FromBits(0x7f800000),
                           FromBits(0xff800000), FromBits(0x00000001)}};
  f.tensors["\xc3\xa9t\xc3\xa9/\"q\"\n"] = {{1, 1, 1}, {0.125f}};
  f.metadata["fps"] = "60";
  f.metadata["skeleton"] = "Hips,Spine,Chest";
  f.metadata["provenance"] = std::string("quote \" backslash \\ tab \t nul ") +
                             '\0' + " \x01 \xe2\x9c\x93";
  return f;
}

TEST(SafetensorsTest, RoundTripKeepsTensorsAndMetadata) {
  const TensorFile f = SampleFile();
  ASSERT_TRUE(CheckSerializable(f).ok());
  absl::StatusOr<TensorFile> parsed =
      ParseSafetensors(SerializeSafetensors(f), "mem");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  ExpectSameFile(*parsed, f);
  EXPECT_EQ(parsed->tensors.at("scalar").numel(), 1);
  EXPECT_EQ(parsed->tensors.at("empty").numel(), 0);
  EXPECT_EQ(parsed->tensors.at("encoder.0.weight").numel(), 6);
}

TEST(SafetensorsTest, EmptyFileRoundTrips) {
  const std::string bytes = SerializeSafetensors(TensorFile{});
  absl::StatusOr<TensorFile> parsed = ParseSafetensors(bytes, "mem");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_THAT(parsed->tensors, IsEmpty());
  EXPECT_THAT(parsed->metadata, IsEmpty());
}

TEST(SafetensorsTest, SerializationIsByteExactAndCanonical) {
  TensorFile f;
  f.tensors["w"] = {{2}, {1.0f, -2.0f}};
  f.metadata["k"] = "v";
  // Compact JSON, metadata first, padded with one space to 80 bytes so the
  // buffer starts at file offset 88.
  const std::string expected = absl::StrCat(
      Le64(80),
      R"({"__metadata__":{"k":"v"},"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}} )",
      std::string("\x00\x00\x80\x3f\x00\x00\x00\xc0", 8));
  EXPECT_EQ(SerializeSafetensors(f), expected);
}

TEST(SafetensorsTest, SerializationIsDeterministic) {
  const TensorFile f = SampleFile();
  const std::string a = SerializeSafetensors(f);
  EXPECT_EQ(SerializeSafetensors(f), a);

  // Built in another insertion order.
  TensorFile g;
  for (auto it = f.tensors.rbegin(); it != f.tensors.rend(); ++it) {
    g.tensors.emplace(it->first, it->second);
  }
  for (auto it = f.metadata.rbegin(); it != f.metadata.rend(); ++it) {
    g.metadata.emplace(it->first, it->second);
  }
  EXPECT_EQ(SerializeSafetensors(g), a);

  absl::StatusOr<TensorFile> parsed = ParseSafetensors(a, "mem");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(SerializeSafetensors(*parsed), a);

  // Header padded with spaces: the buffer is 8-byte aligned in the file.
  uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = (n << 8) | static_cast<unsigned char>(a[i]);
  EXPECT_EQ((8 + n) % 8, 0u);
  const std::string header = a.substr(8, n);
  EXPECT_EQ(header.find_first_not_of(' ', header.rfind('}') + 1),
            std::string::npos);
}

TEST(SafetensorsTest, ParsesHandAssembledFile) {
  // Written the way another tool might: whitespace, unsorted keys, escapes,
  // metadata last, padding after the object.
  const std::string header =
      R"({ "b\u00e9\ud83d\ude00" : {"shape": [2, 2], "dtype": "F32", "data_offsets": [4, 20]},)"
      "\r\n\t"
      R"("a\n\"q\"": {"dtype":"F32","shape":[],"data_offsets":[0,4]},)"
      R"("z\/empty": {"dtype":"F32","shape":[3,0],"data_offsets":[20,20]},)"
      R"("__metadata__": {"format": "pt", "note": "tab\there \u0041\\"}})"
      "     ";
  const std::string buffer(
      "\x00\x00\x80\x3f"  // a = 1.0
      "\x00\x00\x20\xc0"  // b = -2.5, 0.5, 3.0, -0.0
      "\x00\x00\x00\x3f"
      "\x00\x00\x40\x40"
      "\x00\x00\x00\x80",
      20);
  absl::StatusOr<TensorFile> f = ParseSafetensors(Image(header, buffer), "h");
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_THAT(f->metadata,
              ElementsAre(Pair("format", "pt"), Pair("note", "tab\there A\\")));
  ASSERT_THAT(f->tensors, SizeIs(3));
  const Tensor& a = f->tensors.at("a\n\"q\"");
  EXPECT_THAT(a.shape, IsEmpty());
  EXPECT_THAT(a.data, ElementsAre(1.0f));
  const Tensor& b = f->tensors.at("b\xc3\xa9\xf0\x9f\x98\x80");
  EXPECT_THAT(b.shape, ElementsAre(2, 2));
  EXPECT_THAT(
      Bits(b.data),
      ElementsAre(std::bit_cast<uint32_t>(-2.5f), std::bit_cast<uint32_t>(0.5f),
                  std::bit_cast<uint32_t>(3.0f), 0x80000000u));
  const Tensor& z = f->tensors.at("z/empty");
  EXPECT_THAT(z.shape, ElementsAre(3, 0));
  EXPECT_THAT(z.data, IsEmpty());
}

struct CorruptCase {
  std::string name;
  std::string bytes;
  std::vector<std::string> expected;  // substrings of the message
};

// A valid single-tensor header with `entry` as the body of tensor "w".
std::string W(absl::string_view entry, absl::string_view buffer = "12345678") {
  return Image(absl::StrCat(R"({"w":{)", entry, "}}"), buffer);
}
constexpr absl::string_view kOk =
    R"("dtype":"F32","shape":[2],"data_offsets":[0,8])";

std::vector<CorruptCase> CorruptCases() {
  std::vector<CorruptCase> c;
  c.push_back({"short file", "\x01\x02\x03", {"3 bytes", "shorter than"}});
  c.push_back({"header over limit",
               Le64(kMaxHeaderBytes + 1) + "{}",
               {"header size 104857601", "exceeds the limit"}});
  c.push_back({"header past end of file",
               Le64(100) + "{}",
               {"header size 100", "larger than the rest of the file (2"}});
  c.push_back({"empty header", Image(""), {"must be a JSON object"}});
  c.push_back({"top level array", Image("[]"), {"must be a JSON object"}});
  // `{"w" {` : the '{' where ':' belongs is header byte 5 = file byte 13.
  c.push_back({"missing colon",
               Image(R"({"w" {}})"),
               {"malformed header JSON at byte 13", "expected ':'"}});
  c.push_back({"truncated json",
               Image(R"({"w":{"dtype":"F32")"),
               {"unexpected end of header"}});
  c.push_back({"unterminated string",
               Image(R"({"w)"),
               {"at byte 9", "unterminated string"}});
  c.push_back({"trailing comma",
               Image(absl::StrCat(R"({"w":{)", kOk, "},}"), "12345678"),
               {"expected a string key"}});
  c.push_back({"bytes after object",
               Image(absl::StrCat(R"({"w":{)", kOk, "}} x"), "12345678"),
               {"after the header object"}});
  c.push_back(
      {"bad escape", Image(R"({"w\x":{}})"), {"at byte 11", "invalid escape"}});
  c.push_back(
      {"lone high surrogate", Image(R"({"\ud800":{}})"), {"unpaired high"}});
  c.push_back({"high surrogate with non-low",
               Image(R"({"\ud800\u0041":{}})"),
               {"unpaired high"}});
  c.push_back(
      {"lone low surrogate", Image(R"({"\udc00":{}})"), {"unpaired low"}});
  c.push_back({"bad hex", Image(R"({"\u12g4":{}})"), {"4 hex digits"}});
  c.push_back(
      {"invalid utf8", Image("{\"w\xff\":{}}"), {"at byte 11", "UTF-8"}});
  c.push_back({"overlong utf8", Image("{\"\xc0\xaf\":{}}"), {"UTF-8"}});
  c.push_back(
      {"utf8 encoded surrogate", Image("{\"\xed\xa0\x80\":{}}"), {"UTF-8"}});
  c.push_back({"truncated utf8", Image("{\"\xe2\x9c\":{}}"), {"UTF-8"}});
  c.push_back(
      {"raw control character", Image("{\"a\nb\":{}}"), {"control character"}});
  c.push_back({"entry not an object",
               Image(R"({"w":[1]})"),
               {"tensor \"w\"", "must be an object"}});
  c.push_back({"missing dtype",
               W(R"("shape":[2],"data_offsets":[0,8])"),
               {"tensor \"w\"", "missing \"dtype\""}});
  c.push_back({"missing shape",
               W(R"("dtype":"F32","data_offsets":[0,8])"),
               {"tensor \"w\"", "missing \"shape\""}});
  c.push_back({"missing data_offsets",
               W(R"("dtype":"F32","shape":[2])"),
               {"tensor \"w\"", "missing \"data_offsets\""}});
  c.push_back({"dtype F16",
               W(R"("dtype":"F16","shape":[4],"data_offsets":[0,8])"),
               {"tensor \"w\"", "dtype \"F16\"", "not supported"}});
  c.push_back({"dtype not a string",
               W(R"("dtype":true,"shape":[2],"data_offsets":[0,8])"),
               {"tensor \"w\"", "\"dtype\" must be a string"}});
  c.push_back({"unknown field",
               W(absl::StrCat(kOk, R"(,"foo":1)")),
               {"tensor \"w\"", "unknown field \"foo\""}});
  c.push_back({"duplicate field",
               W(absl::StrCat(kOk, R"(,"dtype":"F32")")),
               {"tensor \"w\"", "duplicate key \"dtype\""}});
  c.push_back({"negative dimension",
               W(R"("dtype":"F32","shape":[-2],"data_offsets":[0,8])"),
               {"tensor \"w\"", "negative dimension -2"}});
  c.push_back({"shape overflows int64",
               W(R"("dtype":"F32","shape":[4294967296,4294967296],)"
                 R"("data_offsets":[0,8])"),
               {"tensor \"w\"", "more elements than int64"}});
  c.push_back({"dimension beyond int64",
               W(R"("dtype":"F32","shape":[9223372036854775808],)"
                 R"("data_offsets":[0,8])"),
               {"tensor \"w\"", "exceeds int64"}});
  c.push_back({"integer beyond 64 bits",
               W(R"("dtype":"F32","shape":[18446744073709551616],)"
                 R"("data_offsets":[0,8])"),
               {"does not fit in 64 bits"}});
  c.push_back({"fractional dimension",
               W(R"("dtype":"F32","shape":[2.0],"data_offsets":[0,8])"),
               {"tensor \"w\"", "fraction"}});
  c.push_back({"exponent dimension",
               W(R"("dtype":"F32","shape":[2e0],"data_offsets":[0,8])"),
               {"tensor \"w\"", "exponent"}});
  c.push_back({"leading zero",
               W(R"("dtype":"F32","shape":[02],"data_offsets":[0,8])"),
               {"leading zeros"}});
  c.push_back({"lone minus",
               W(R"("dtype":"F32","shape":[-],"data_offsets":[0,8])"),
               {"expected a digit"}});
  c.push_back({"nested shape array",
               W(R"("dtype":"F32","shape":[[2]],"data_offsets":[0,8])"),
               {"tensor \"w\"", "\"shape\" must be an array of integers"}});
  c.push_back({"shape not an array",
               W(R"("dtype":"F32","shape":"2","data_offsets":[0,8])"),
               {"tensor \"w\"", "\"shape\" must be an array of integers"}});
  {
    std::string ones = "1";
    for (int i = 1; i <= kMaxRank; ++i) ones += ",1";  // rank 65
    c.push_back({"rank over limit",
                 W(absl::StrCat(R"("dtype":"F32","shape":[)", ones,
                                R"(],"data_offsets":[0,4])"),
                   "1234"),
                 {"tensor \"w\"", "more than 64 entries"}});
  }
  c.push_back({"span does not match shape",
               W(R"("dtype":"F32","shape":[3],"data_offsets":[0,8])"),
               {"tensor \"w\"", "span 8 bytes", "needs 3 floats"}});
  c.push_back(
      {"span not a multiple of 4",
       W(R"("dtype":"F32","shape":[2],"data_offsets":[0,7])", "1234567"),
       {"tensor \"w\"", "span 7 bytes"}});
  c.push_back({"offsets past the buffer",
               W(kOk, "1234"),
               {"tensor \"w\"", "past the end of the data buffer (4 bytes)"}});
  c.push_back({"end before begin",
               W(R"("dtype":"F32","shape":[2],"data_offsets":[8,0])"),
               {"tensor \"w\"", "end before"}});
  c.push_back({"three offsets",
               W(R"("dtype":"F32","shape":[2],"data_offsets":[0,8,8])"),
               {"tensor \"w\"", "more than 2 entries"}});
  c.push_back({"one offset",
               W(R"("dtype":"F32","shape":[0],"data_offsets":[0])", ""),
               {"tensor \"w\"", "[begin, end]"}});
  c.push_back({"negative offset",
               W(R"("dtype":"F32","shape":[2],"data_offsets":[-1,7])"),
               {"tensor \"w\"", "negative offset"}});
  c.push_back(
      {"overlapping tensors",
       Image(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
             R"("b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})",
             "123456789012"),
       {"tensor \"b\"", "overlap tensor \"a\" [0, 8]"}});
  c.push_back(
      {"hole between tensors",
       Image(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
             R"("b":{"dtype":"F32","shape":[1],"data_offsets":[8,12]}})",
             "123456789012"),
       {"tensor \"b\"", "[4, 8)", "belong to no tensor"}});
  c.push_back({"unindexed bytes after the last tensor",
               W(kOk, "123456789012"),
               {"[8, 12) after the last tensor"}});
  c.push_back({"duplicate tensor",
               Image(absl::StrCat(R"({"w":{)", kOk, R"(},"w":{)", kOk, "}}"),
                     "12345678"),
               {"duplicate tensor \"w\""}});
  c.push_back({"metadata value not a string",
               Image(R"({"__metadata__":{"k":1}})"),
               {"__metadata__ key \"k\"", "must be a string"}});
  c.push_back({"metadata not an object",
               Image(R"({"__metadata__":"x"})"),
               {"__metadata__", "must be an object"}});
  c.push_back({"duplicate metadata key",
               Image(R"({"__metadata__":{"k":"a","k":"b"}})"),
               {"__metadata__", "duplicate key \"k\""}});
  c.push_back({"duplicate metadata object",
               Image(R"({"__metadata__":{},"__metadata__":{}})"),
               {"duplicate key \"__metadata__\""}});
  return c;
}

class CorruptInputTest : public ::testing::TestWithParam<CorruptCase> {};

TEST_P(CorruptInputTest, IsRefusedWithMessageNamingTheProblem) {
  const CorruptCase& c = GetParam();
  absl::StatusOr<TensorFile> f = ParseSafetensors(c.bytes, "bad.safetensors");
  ASSERT_FALSE(f.ok()) << c.name;
  EXPECT_EQ(f.status().code(), absl::StatusCode::kInvalidArgument);
  const std::string message(f.status().message());
  EXPECT_THAT(message, StartsWith("bad.safetensors: ")) << c.name;
  for (const std::string& s : c.expected) {
    EXPECT_THAT(message, HasSubstr(s)) << c.name;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Cases, CorruptInputTest, ::testing::ValuesIn(CorruptCases()),
    [](const ::testing::TestParamInfo<CorruptCase>& info) {
      std::string n;
      for (char ch : info.param.name) {
        n.push_back(std::isalnum(static_cast<unsigned char>(ch)) ? ch : '_');
      }
      return n;
    });

TEST(SafetensorsTest, TheValidBaseOfTheCorruptCasesParses) {
  absl::StatusOr<TensorFile> f = ParseSafetensors(W(kOk), "ok");
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_THAT(f->tensors.at("w").shape, ElementsAre(2));
}

TEST(SafetensorsTest, LongNamesAreCutInMessages) {
  const std::string name(5000, 'n');
  absl::StatusOr<TensorFile> f = ParseSafetensors(
      Image(absl::StrCat(R"({")", name,
                         R"(":{"shape":[0],"data_offsets":[0,0]}})")),
      "src");
  ASSERT_FALSE(f.ok());
  EXPECT_THAT(std::string(f.status().message()),
              HasSubstr("missing \"dtype\""));
  EXPECT_LT(f.status().message().size(), 400u);
}

TEST(SafetensorsTest, CheckSerializableNamesTheProblem) {
  struct Bad {
    std::string name;
    TensorFile file;
    std::string expected;
  };
  std::vector<Bad> cases;
  cases.push_back({"size mismatch", {}, "has 6 elements but data holds 5"});
  cases.back().file.tensors["x"] = {{2, 3}, std::vector<float>(5)};
  cases.push_back({"negative dim", {}, "negative dimension"});
  cases.back().file.tensors["x"] = {{-1}, {}};
  cases.push_back({"reserved name", {}, "reserved"});
  cases.back().file.tensors["__metadata__"] = {{}, {1.0f}};
  cases.push_back({"invalid utf8 name", {}, "not valid UTF-8"});
  cases.back().file.tensors["x\xff"] = {{}, {1.0f}};
  cases.push_back({"invalid utf8 metadata", {}, "value is not valid UTF-8"});
  cases.back().file.metadata["x"] = "\xc0\x80";
  cases.push_back({"rank", {}, "rank 65"});
  cases.back().file.tensors["x"] = {std::vector<int64_t>(65, 1), {1.0f}};
  for (const Bad& b : cases) {
    const absl::Status s = CheckSerializable(b.file);
    EXPECT_FALSE(s.ok()) << b.name;
    EXPECT_THAT(std::string(s.message()), HasSubstr(b.expected)) << b.name;
    if (!b.file.tensors.empty()) {
      EXPECT_THAT(std::string(s.message()), HasSubstr("tensor \"")) << b.name;
    }
    // The contract: what fails the check serializes to a refused file.
    EXPECT_FALSE(ParseSafetensors(SerializeSafetensors(b.file), "s").ok())
        << b.name;
  }
}

class SafetensorsFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::path(::testing::TempDir()) /
           absl::StrCat("safetensors_test_", ::getpid());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::filesystem::path dir_;
};

TEST_F(SafetensorsFileTest, WriteThenReadRoundTripsAndReplaces) {
  const std::string path = (dir_ / "model.safetensors").string();
  TensorFile first;
  first.tensors["a"] = {{1}, {1.0f}};
  ASSERT_TRUE(WriteSafetensorsFile(first, path).ok());
  const TensorFile second = SampleFile();
  ASSERT_TRUE(WriteSafetensorsFile(second, path).ok());

  absl::StatusOr<TensorFile> read = ReadSafetensorsFile(path);
  ASSERT_TRUE(read.ok()) << read.status();
  ExpectSameFile(*read, second);

  std::ifstream in(path, std::ios::binary);
  const std::string on_disk((std::istreambuf_iterator<char>(in)),
                            std::istreambuf_iterator<char>());
  EXPECT_EQ(on_disk, SerializeSafetensors(second));
  // No temporary file is left behind.
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir_),
                          std::filesystem::directory_iterator()),
            1);
}

TEST_F(SafetensorsFileTest, WriteRefusesInvalidFileWithoutTouchingDisk) {
  const std::string path = (dir_ / "bad.safetensors").string();
  TensorFile f;
  f.tensors["enc.weight"] = {{2}, {1.0f}};
  const absl::Status s = WriteSafetensorsFile(f, path);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()),
              AllOf(HasSubstr(path), HasSubstr("\"enc.weight\"")));
  EXPECT_TRUE(std::filesystem::is_empty(dir_));
}

TEST_F(SafetensorsFileTest, WriteIntoMissingDirectoryFails) {
  const std::string path = (dir_ / "no" / "such" / "m.safetensors").string();
  const absl::Status s = WriteSafetensorsFile(SampleFile(), path);
  EXPECT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.message()), HasSubstr(path));
}

TEST_F(SafetensorsFileTest, ReadErrorsNameThePath) {
  const std::string missing = (dir_ / "missing.safetensors").string();
  absl::StatusOr<TensorFile> f = ReadSafetensorsFile(missing);
  EXPECT_EQ(f.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(f.status().message()), HasSubstr(missing));

  const std::string corrupt = (dir_ / "corrupt.safetensors").string();
  std::ofstream(corrupt, std::ios::binary) << "abc";
  f = ReadSafetensorsFile(corrupt);
  EXPECT_EQ(f.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(f.status().message()), StartsWith(corrupt + ": "));
}

TEST(SafetensorsTest, FuzzSeedsAreValidFiles) {
  const std::filesystem::path dir = std::filesystem::path(GESTYLE_SOURCE_DIR) /
                                    "tests/fuzz/seeds/safetensors";
  int n = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    absl::StatusOr<TensorFile> f = ReadSafetensorsFile(e.path().string());
    EXPECT_TRUE(f.ok()) << f.status();
    EXPECT_LT(std::filesystem::file_size(e.path()), 4096u);
    ++n;
  }
  EXPECT_GE(n, 1);
}

TEST(SafetensorsTest, MatchesAnIndependentCanonicalWriter) {
  // compact.safetensors was written by a separate Python script following
  // the spec (compact JSON, sorted names, space padding).
  const std::string path = std::string(GESTYLE_SOURCE_DIR) +
                           "/tests/fuzz/seeds/safetensors/compact.safetensors";
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)),
                          std::istreambuf_iterator<char>());
  absl::StatusOr<TensorFile> f = ParseSafetensors(bytes, path);
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_THAT(f->tensors.at("encoder.1.weight").shape, ElementsAre(2, 3, 1));
  EXPECT_THAT(f->tensors.at("encoder.0.bias").data,
              ElementsAre(0.5f, -1.0f, 2.0f, 0.0f));
  EXPECT_EQ(f->metadata.at("fps"), "60");
  EXPECT_EQ(SerializeSafetensors(*f), bytes);
}

TEST(ContentHashTest, MatchesFnv1a64ReferenceVectors) {
  // Test vectors of the FNV reference implementation.
  EXPECT_EQ(ContentHash(""), "cbf29ce484222325");
  EXPECT_EQ(ContentHash("a"), "af63dc4c8601ec8c");
  EXPECT_EQ(ContentHash("foobar"), "85944171f73967e8");
}

TEST(ContentHashTest, StableAndSensitiveToEveryByte) {
  const std::string bytes = SerializeSafetensors(SampleFile());
  const std::string h = ContentHash(bytes);
  EXPECT_THAT(h, SizeIs(16));
  EXPECT_EQ(h.find_first_not_of("0123456789abcdef"), std::string::npos);
  EXPECT_EQ(ContentHash(std::string(bytes)), h);
  for (size_t i : {size_t{0}, bytes.size() / 2, bytes.size() - 1}) {
    std::string changed = bytes;
    changed[i] ^= 1;
    EXPECT_NE(ContentHash(changed), h) << i;
  }
  EXPECT_NE(ContentHash(bytes + '\0'), h);
}

}  // namespace
}  // namespace gestyle::model
