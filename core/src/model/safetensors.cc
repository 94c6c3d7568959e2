#include "gestyle/model/safetensors.h"

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstdio>
#include <limits>
#include <memory>
#include <tuple>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/string_view.h"
#include "gestyle/atomic_file.h"
#include "gestyle/text.h"

namespace gestyle::model {
namespace {

constexpr absl::string_view kMetadataKey = "__metadata__";
constexpr size_t kSizeFieldBytes = 8;
// Names quoted in messages are cut here: a message never grows with the file.
constexpr size_t kMaxQuotedBytes = 200;

void AppendUtf8(uint32_t cp, std::string* out) {
  if (cp < 0x80) {
    out->push_back(static_cast<char>(cp));
  } else if (cp < 0x800) {
    out->push_back(static_cast<char>(0xC0 | (cp >> 6)));
    out->push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  } else if (cp < 0x10000) {
    out->push_back(static_cast<char>(0xE0 | (cp >> 12)));
    out->push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  } else {
    out->push_back(static_cast<char>(0xF0 | (cp >> 18)));
    out->push_back(static_cast<char>(0x80 | ((cp >> 12) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  }
}

// A name as it appears in an error message: quoted, control characters and
// invalid UTF-8 as \xNN, cut after kMaxQuotedBytes.
std::string Quote(absl::string_view s) {
  std::string out = "\"";
  size_t i = 0;
  while (i < s.size() && i < kMaxQuotedBytes) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c == '"' || c == '\\') {
      out.push_back('\\');
      out.push_back(static_cast<char>(c));
      ++i;
    } else if (c < 0x20 || c == 0x7F) {
      absl::StrAppendFormat(&out, "\\x%02x", c);
      ++i;
    } else if (c < 0x80) {
      out.push_back(static_cast<char>(c));
      ++i;
    } else if (const size_t n = Utf8SequenceLength(s, i); n > 0) {
      out.append(s.data() + i, n);
      i += n;
    } else {
      absl::StrAppendFormat(&out, "\\x%02x", c);
      ++i;
    }
  }
  out.push_back('"');
  if (i < s.size()) absl::StrAppend(&out, "...");
  return out;
}

std::string ShapeString(const std::vector<int64_t>& shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ", "), "]");
}

// Element count of a shape with non-negative dimensions, or false when the
// product of its non-zero dimensions exceeds int64. Bounding that product
// (not only the result) keeps every prefix product in range too, so
// Tensor::numel() and any loop over the dimensions cannot overflow.
bool CheckedNumel(const std::vector<int64_t>& shape, int64_t* numel) {
  uint64_t product = 1;
  bool has_zero = false;
  constexpr uint64_t kMax = std::numeric_limits<int64_t>::max();
  for (const int64_t d : shape) {
    if (d == 0) {
      has_zero = true;
      continue;
    }
    const uint64_t u = static_cast<uint64_t>(d);
    if (product > kMax / u) return false;
    product *= u;
  }
  *numel = has_zero ? 0 : static_cast<int64_t>(product);
  return true;
}

uint64_t LoadU64Le(const unsigned char* p) {
  uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

void AppendU64Le(uint64_t v, std::string* out) {
  for (int i = 0; i < 8; ++i) out->push_back(static_cast<char>(v >> (8 * i)));
}

// A tensor entry as read from the header, before its data are checked.
struct Entry {
  std::string dtype;
  std::vector<int64_t> shape;
  uint64_t begin = 0;
  uint64_t end = 0;
};

struct JsonInt {
  bool negative = false;
  uint64_t magnitude = 0;
};

// Schema-driven, non-recursive parser of the header JSON. Positions in
// messages are byte offsets from the start of the file.
class HeaderParser {
 public:
  HeaderParser(absl::string_view json, absl::string_view source)
      : json_(json), source_(source) {}

  absl::Status Parse(std::map<std::string, Entry>* entries,
                     std::map<std::string, std::string>* metadata) {
    SkipWhitespace();
    if (Peek() != '{') return SyntaxError("the header must be a JSON object");
    ++pos_;
    SkipWhitespace();
    bool seen_metadata = false;
    if (Peek() == '}') {
      ++pos_;
    } else {
      while (true) {
        std::string key;
        if (absl::Status s = ParseKey(&key); !s.ok()) return s;
        if (key == kMetadataKey) {
          if (seen_metadata) {
            return Error(absl::StrCat("duplicate key ", Quote(kMetadataKey)));
          }
          seen_metadata = true;
          if (absl::Status s = ParseMetadata(metadata); !s.ok()) return s;
        } else {
          if (entries->count(key) > 0) {
            return Error(absl::StrCat("duplicate tensor ", Quote(key)));
          }
          Entry entry;
          if (absl::Status s = ParseEntry(key, &entry); !s.ok()) return s;
          entries->emplace(std::move(key), std::move(entry));
        }
        bool done = false;
        if (absl::Status s = ParseSeparator('}', &done); !s.ok()) return s;
        if (done) break;
      }
    }
    SkipWhitespace();
    if (pos_ != json_.size()) {
      return SyntaxError("unexpected bytes after the header object");
    }
    return absl::OkStatus();
  }

 private:
  int Peek() const {
    return pos_ < json_.size() ? static_cast<unsigned char>(json_[pos_]) : -1;
  }

  void SkipWhitespace() {
    while (pos_ < json_.size() &&
           (json_[pos_] == ' ' || json_[pos_] == '\t' || json_[pos_] == '\n' ||
            json_[pos_] == '\r')) {
      ++pos_;
    }
  }

  uint64_t FileOffset(size_t pos) const { return kSizeFieldBytes + pos; }

  absl::Status SyntaxError(absl::string_view what) const {
    return SyntaxErrorAt(pos_, what);
  }
  absl::Status SyntaxErrorAt(size_t pos, absl::string_view what) const {
    return absl::InvalidArgumentError(absl::StrCat(
        source_, ": malformed header JSON at byte ", FileOffset(pos), ": ",
        pos >= json_.size() ? "unexpected end of header; " : "", what));
  }
  absl::Status Error(absl::string_view what) const {
    return absl::InvalidArgumentError(absl::StrCat(source_, ": ", what));
  }
  // A well-formed header that does not follow the schema, at the current
  // position.
  absl::Status SchemaError(absl::string_view where,
                           absl::string_view what) const {
    return absl::InvalidArgumentError(absl::StrCat(
        source_, ": ", where, ": ", what, " (at byte ", FileOffset(pos_), ")"));
  }

  // Consumes ',' (then whitespace) or `close`; sets *done on `close`.
  absl::Status ParseSeparator(char close, bool* done) {
    SkipWhitespace();
    if (Peek() == ',') {
      ++pos_;
      SkipWhitespace();
      *done = false;
      return absl::OkStatus();
    }
    if (Peek() == close) {
      ++pos_;
      *done = true;
      return absl::OkStatus();
    }
    return SyntaxError(
        absl::StrCat("expected ',' or '", std::string(1, close), "'"));
  }

  // Parses `"key" :` and the whitespace after it.
  absl::Status ParseKey(std::string* key) {
    if (Peek() != '"') return SyntaxError("expected a string key");
    if (absl::Status s = ParseString(key); !s.ok()) return s;
    SkipWhitespace();
    if (Peek() != ':') return SyntaxError("expected ':' after the key");
    ++pos_;
    SkipWhitespace();
    return absl::OkStatus();
  }

  absl::Status ParseHex4(uint32_t* out) {
    uint32_t v = 0;
    for (int k = 0; k < 4; ++k) {
      const int c = Peek();
      uint32_t digit;
      if (c >= '0' && c <= '9') {
        digit = static_cast<uint32_t>(c - '0');
      } else if (c >= 'a' && c <= 'f') {
        digit = static_cast<uint32_t>(c - 'a' + 10);
      } else if (c >= 'A' && c <= 'F') {
        digit = static_cast<uint32_t>(c - 'A' + 10);
      } else {
        return SyntaxError("\\u must be followed by 4 hex digits");
      }
      v = (v << 4) | digit;
      ++pos_;
    }
    *out = v;
    return absl::OkStatus();
  }

  // Precondition: Peek() == '"'.
  absl::Status ParseString(std::string* out) {
    const size_t start = pos_;
    ++pos_;
    out->clear();
    while (true) {
      const int c = Peek();
      if (c < 0) return SyntaxErrorAt(start, "unterminated string");
      if (c == '"') {
        ++pos_;
        return absl::OkStatus();
      }
      if (c < 0x20) {
        return SyntaxError("control character in a string (escape it)");
      }
      if (c >= 0x80) {
        const size_t n = Utf8SequenceLength(json_, pos_);
        if (n == 0) return SyntaxError("invalid UTF-8 in a string");
        out->append(json_.data() + pos_, n);
        pos_ += n;
        continue;
      }
      if (c != '\\') {
        out->push_back(static_cast<char>(c));
        ++pos_;
        continue;
      }
      const size_t escape = pos_;
      ++pos_;
      const int e = Peek();
      if (e < 0) return SyntaxErrorAt(start, "unterminated string");
      ++pos_;
      switch (e) {
        case '"':
          out->push_back('"');
          break;
        case '\\':
          out->push_back('\\');
          break;
        case '/':
          out->push_back('/');
          break;
        case 'b':
          out->push_back('\b');
          break;
        case 'f':
          out->push_back('\f');
          break;
        case 'n':
          out->push_back('\n');
          break;
        case 'r':
          out->push_back('\r');
          break;
        case 't':
          out->push_back('\t');
          break;
        case 'u': {
          uint32_t cp = 0;
          if (absl::Status s = ParseHex4(&cp); !s.ok()) return s;
          if (cp >= 0xDC00 && cp <= 0xDFFF) {
            return SyntaxErrorAt(escape, "unpaired low surrogate escape");
          }
          if (cp >= 0xD800 && cp <= 0xDBFF) {
            if (json_.substr(pos_, 2) != "\\u") {
              return SyntaxErrorAt(escape, "unpaired high surrogate escape");
            }
            pos_ += 2;
            uint32_t low = 0;
            if (absl::Status s = ParseHex4(&low); !s.ok()) return s;
            if (low < 0xDC00 || low > 0xDFFF) {
              return SyntaxErrorAt(escape, "unpaired high surrogate escape");
            }
            cp = 0x10000 + ((cp - 0xD800) << 10) + (low - 0xDC00);
          }
          AppendUtf8(cp, out);
          break;
        }
        default:
          return SyntaxErrorAt(escape, "invalid escape sequence");
      }
    }
  }

  // Precondition: Peek() is '-' or a digit.
  absl::Status ParseInteger(JsonInt* out) {
    out->negative = Peek() == '-';
    if (out->negative) ++pos_;
    const int first = Peek();
    if (first < '0' || first > '9') return SyntaxError("expected a digit");
    const size_t start = pos_;
    uint64_t v = 0;
    while (Peek() >= '0' && Peek() <= '9') {
      const uint64_t digit = static_cast<uint64_t>(Peek() - '0');
      if (v > (std::numeric_limits<uint64_t>::max() - digit) / 10) {
        return SyntaxErrorAt(start, "integer does not fit in 64 bits");
      }
      v = v * 10 + digit;
      ++pos_;
    }
    if (first == '0' && pos_ - start > 1) {
      return SyntaxErrorAt(start, "leading zeros are not allowed");
    }
    out->magnitude = v;
    return absl::OkStatus();
  }

  // Parses an array of at most `max_len` integers for `field` of `where`.
  absl::Status ParseIntArray(absl::string_view where, absl::string_view field,
                             size_t max_len, std::vector<JsonInt>* out) {
    const std::string what =
        absl::StrCat(Quote(field), " must be an array of integers");
    if (Peek() != '[') return SchemaError(where, what);
    ++pos_;
    SkipWhitespace();
    if (Peek() == ']') {
      ++pos_;
      return absl::OkStatus();
    }
    while (true) {
      const int c = Peek();
      if (c != '-' && (c < '0' || c > '9')) return SchemaError(where, what);
      if (out->size() == max_len) {
        return SchemaError(where, absl::StrCat(Quote(field), " has more than ",
                                               max_len, " entries"));
      }
      JsonInt v;
      if (absl::Status s = ParseInteger(&v); !s.ok()) return s;
      if (Peek() == '.' || Peek() == 'e' || Peek() == 'E') {
        return SchemaError(where,
                           absl::StrCat(what, ", got a fraction or exponent"));
      }
      out->push_back(v);
      bool done = false;
      if (absl::Status s = ParseSeparator(']', &done); !s.ok()) return s;
      if (done) return absl::OkStatus();
    }
  }

  absl::Status ParseEntry(const std::string& name, Entry* entry) {
    const std::string where = absl::StrCat("tensor ", Quote(name));
    if (Peek() != '{') return SchemaError(where, "the entry must be an object");
    ++pos_;
    SkipWhitespace();
    bool has_dtype = false, has_shape = false, has_offsets = false;
    if (Peek() == '}') {
      ++pos_;
    } else {
      while (true) {
        const size_t key_pos = pos_;
        std::string key;
        if (absl::Status s = ParseKey(&key); !s.ok()) return s;
        const auto duplicate = [&](bool* seen) {
          const bool was = *seen;
          *seen = true;
          return was;
        };
        if (key == "dtype") {
          if (duplicate(&has_dtype)) {
            return Error(absl::StrCat(where, ": duplicate key \"dtype\""));
          }
          if (Peek() != '"') {
            return SchemaError(where, "\"dtype\" must be a string");
          }
          if (absl::Status s = ParseString(&entry->dtype); !s.ok()) return s;
        } else if (key == "shape") {
          if (duplicate(&has_shape)) {
            return Error(absl::StrCat(where, ": duplicate key \"shape\""));
          }
          std::vector<JsonInt> dims;
          if (absl::Status s = ParseIntArray(where, "shape", kMaxRank, &dims);
              !s.ok()) {
            return s;
          }
          for (const JsonInt& d : dims) {
            if (d.negative && d.magnitude > 0) {
              return Error(absl::StrCat(where, ": negative dimension -",
                                        d.magnitude, " in \"shape\""));
            }
            if (d.magnitude >
                static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
              return Error(absl::StrCat(where, ": dimension ", d.magnitude,
                                        " in \"shape\" exceeds int64"));
            }
            entry->shape.push_back(static_cast<int64_t>(d.magnitude));
          }
        } else if (key == "data_offsets") {
          if (duplicate(&has_offsets)) {
            return Error(
                absl::StrCat(where, ": duplicate key \"data_offsets\""));
          }
          std::vector<JsonInt> offsets;
          if (absl::Status s =
                  ParseIntArray(where, "data_offsets", 2, &offsets);
              !s.ok()) {
            return s;
          }
          if (offsets.size() != 2) {
            return Error(absl::StrCat(
                where, ": \"data_offsets\" must be [begin, end], got ",
                offsets.size(), " entries"));
          }
          for (const JsonInt& o : offsets) {
            if (o.negative && o.magnitude > 0) {
              return Error(absl::StrCat(where, ": negative offset -",
                                        o.magnitude, " in \"data_offsets\""));
            }
          }
          entry->begin = offsets[0].magnitude;
          entry->end = offsets[1].magnitude;
        } else {
          return Error(absl::StrCat(where, ": unknown field ", Quote(key),
                                    " at byte ", FileOffset(key_pos),
                                    " (expected dtype, shape, data_offsets)"));
        }
        bool done = false;
        if (absl::Status s = ParseSeparator('}', &done); !s.ok()) return s;
        if (done) break;
      }
    }
    if (!has_dtype) return Error(absl::StrCat(where, ": missing \"dtype\""));
    if (!has_shape) return Error(absl::StrCat(where, ": missing \"shape\""));
    if (!has_offsets) {
      return Error(absl::StrCat(where, ": missing \"data_offsets\""));
    }
    if (entry->dtype != "F32") {
      return Error(absl::StrCat(where, ": dtype ", Quote(entry->dtype),
                                " is not supported (only F32)"));
    }
    return absl::OkStatus();
  }

  absl::Status ParseMetadata(std::map<std::string, std::string>* metadata) {
    const std::string where(kMetadataKey);
    if (Peek() != '{') return SchemaError(where, "must be an object");
    ++pos_;
    SkipWhitespace();
    if (Peek() == '}') {
      ++pos_;
      return absl::OkStatus();
    }
    while (true) {
      std::string key;
      if (absl::Status s = ParseKey(&key); !s.ok()) return s;
      if (metadata->count(key) > 0) {
        return Error(absl::StrCat(where, ": duplicate key ", Quote(key)));
      }
      if (Peek() != '"') {
        return SchemaError(absl::StrCat(where, " key ", Quote(key)),
                           "the value must be a string");
      }
      std::string value;
      if (absl::Status s = ParseString(&value); !s.ok()) return s;
      metadata->emplace(std::move(key), std::move(value));
      bool done = false;
      if (absl::Status s = ParseSeparator('}', &done); !s.ok()) return s;
      if (done) return absl::OkStatus();
    }
  }

  absl::string_view json_;
  absl::string_view source_;
  size_t pos_ = 0;
};

// Checks every entry against the buffer and against each other: exact size,
// in bounds, and together tiling the buffer without overlaps or holes.
absl::Status CheckLayout(const std::map<std::string, Entry>& entries,
                         uint64_t buffer_size, absl::string_view source) {
  const auto error = [&](const std::string& name, absl::string_view what) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": tensor ", Quote(name), ": ", what));
  };
  std::vector<std::pair<const std::string*, const Entry*>> order;
  order.reserve(entries.size());
  for (const auto& [name, e] : entries) {
    const std::string offsets =
        absl::StrCat("data_offsets [", e.begin, ", ", e.end, "]");
    int64_t numel;
    if (!CheckedNumel(e.shape, &numel)) {
      return error(name, absl::StrCat("shape ", ShapeString(e.shape),
                                      " has more elements than int64 holds"));
    }
    if (e.end < e.begin) {
      return error(name, absl::StrCat(offsets, " end before they begin"));
    }
    if (e.end > buffer_size) {
      return error(
          name,
          absl::StrCat(offsets, " reach past the end of the data buffer (",
                       buffer_size, " bytes)"));
    }
    const uint64_t span = e.end - e.begin;
    if (span % 4 != 0 || span / 4 != static_cast<uint64_t>(numel)) {
      return error(name,
                   absl::StrCat(offsets, " span ", span, " bytes, but shape ",
                                ShapeString(e.shape), " needs ", numel,
                                " floats of 4 bytes"));
    }
    order.emplace_back(&name, &e);
  }
  std::sort(order.begin(), order.end(), [](const auto& a, const auto& b) {
    return std::tie(a.second->begin, a.second->end, *a.first) <
           std::tie(b.second->begin, b.second->end, *b.first);
  });
  uint64_t cursor = 0;
  const std::pair<const std::string*, const Entry*>* previous = nullptr;
  for (const auto& item : order) {
    const Entry& e = *item.second;
    if (e.begin < cursor) {
      return error(*item.first,
                   absl::StrCat("data_offsets [", e.begin, ", ", e.end,
                                "] overlap tensor ", Quote(*previous->first),
                                " [", previous->second->begin, ", ",
                                previous->second->end, "]"));
    }
    if (e.begin > cursor) {
      return error(*item.first,
                   absl::StrCat("buffer bytes [", cursor, ", ", e.begin,
                                ") before it belong to no tensor"));
    }
    cursor = e.end;
    previous = &item;
  }
  if (cursor != buffer_size) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": buffer bytes [", cursor, ", ", buffer_size,
                     ") after the last tensor belong to no tensor"));
  }
  return absl::OkStatus();
}

// The header JSON, padded with spaces so that 8 + size is a multiple of 8.
std::string BuildHeader(const TensorFile& file) {
  std::string json = "{";
  bool first = true;
  const auto comma = [&] {
    if (!first) json.push_back(',');
    first = false;
  };
  if (!file.metadata.empty()) {
    comma();
    AppendJsonString(kMetadataKey, &json);
    json.append(":{");
    bool first_key = true;
    for (const auto& [key, value] : file.metadata) {
      if (!first_key) json.push_back(',');
      first_key = false;
      AppendJsonString(key, &json);
      json.push_back(':');
      AppendJsonString(value, &json);
    }
    json.push_back('}');
  }
  uint64_t offset = 0;
  for (const auto& [name, tensor] : file.tensors) {
    comma();
    const uint64_t bytes = uint64_t{4} * tensor.data.size();
    AppendJsonString(name, &json);
    absl::StrAppend(&json, ":{\"dtype\":\"F32\",\"shape\":[",
                    absl::StrJoin(tensor.shape, ","), "],\"data_offsets\":[",
                    offset, ",", offset + bytes, "]}");
    offset += bytes;
  }
  json.push_back('}');
  json.append((8 - json.size() % 8) % 8, ' ');
  return json;
}

absl::StatusOr<std::string> ReadWholeFile(const std::string& path) {
  std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(path.c_str(), "rb"),
                                          &std::fclose);
  if (f == nullptr) {
    return absl::ErrnoToStatus(errno, absl::StrCat(path, ": cannot open"));
  }
  std::string bytes;
  char chunk[1 << 16];
  while (true) {
    const size_t n = std::fread(chunk, 1, sizeof(chunk), f.get());
    if (bytes.size() + n > kMaxFileBytes) {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": file is larger than the ", kMaxFileBytes, "-byte limit"));
    }
    bytes.append(chunk, n);
    if (n < sizeof(chunk)) break;
  }
  if (std::ferror(f.get())) {
    return absl::ErrnoToStatus(errno, absl::StrCat(path, ": read failed"));
  }
  return bytes;
}

}  // namespace

int64_t Tensor::numel() const {
  // Unsigned arithmetic: a hand-built out-of-range shape wraps instead of
  // being undefined behaviour.
  uint64_t n = 1;
  for (const int64_t d : shape) n *= static_cast<uint64_t>(d);
  return static_cast<int64_t>(n);
}

absl::StatusOr<TensorFile> ParseSafetensors(std::string_view bytes_in,
                                            std::string_view source_in) {
  // Abseil here is built with its own string_view type.
  const absl::string_view bytes(bytes_in.data(), bytes_in.size());
  const absl::string_view source(source_in.data(), source_in.size());
  if (bytes.size() < kSizeFieldBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": file is ", bytes.size(),
                     " bytes, shorter than the 8-byte header size field"));
  }
  const uint64_t header_size =
      LoadU64Le(reinterpret_cast<const unsigned char*>(bytes.data()));
  if (header_size > kMaxHeaderBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": header size ", header_size,
                     " exceeds the limit of ", kMaxHeaderBytes, " bytes"));
  }
  const uint64_t rest = bytes.size() - kSizeFieldBytes;
  if (header_size > rest) {
    return absl::InvalidArgumentError(absl::StrCat(
        source, ": header size ", header_size,
        " is larger than the rest of the file (", rest, " bytes)"));
  }
  const absl::string_view json = bytes.substr(kSizeFieldBytes, header_size);
  const absl::string_view buffer = bytes.substr(kSizeFieldBytes + header_size);

  std::map<std::string, Entry> entries;
  TensorFile file;
  HeaderParser parser(json, source);
  if (absl::Status s = parser.Parse(&entries, &file.metadata); !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckLayout(entries, buffer.size(), source); !s.ok()) {
    return s;
  }
  // Every size below has been checked against the buffer.
  const auto* base = reinterpret_cast<const unsigned char*>(buffer.data());
  for (auto& [name, e] : entries) {
    Tensor t;
    t.shape = std::move(e.shape);
    const size_t n = static_cast<size_t>((e.end - e.begin) / 4);
    t.data.resize(n);
    const unsigned char* p = base + e.begin;
    for (size_t i = 0; i < n; ++i, p += 4) {
      const uint32_t u = uint32_t{p[0]} | (uint32_t{p[1]} << 8) |
                         (uint32_t{p[2]} << 16) | (uint32_t{p[3]} << 24);
      t.data[i] = std::bit_cast<float>(u);
    }
    file.tensors.emplace(name, std::move(t));
  }
  return file;
}

absl::StatusOr<TensorFile> ReadSafetensorsFile(const std::string& path) {
  absl::StatusOr<std::string> bytes = ReadWholeFile(path);
  if (!bytes.ok()) return bytes.status();
  return ParseSafetensors(*bytes, path);
}

absl::Status CheckSerializable(const TensorFile& file) {
  for (const auto& [key, value] : file.metadata) {
    if (!IsValidUtf8(key)) {
      return absl::InvalidArgumentError(absl::StrCat(
          kMetadataKey, " key ", Quote(key), " is not valid UTF-8"));
    }
    if (!IsValidUtf8(value)) {
      return absl::InvalidArgumentError(absl::StrCat(
          kMetadataKey, " key ", Quote(key), ": value is not valid UTF-8"));
    }
  }
  for (const auto& [name, t] : file.tensors) {
    const std::string where = absl::StrCat("tensor ", Quote(name));
    if (name == kMetadataKey) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": the name is reserved for metadata"));
    }
    if (!IsValidUtf8(name)) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": the name is not valid UTF-8"));
    }
    if (t.shape.size() > static_cast<size_t>(kMaxRank)) {
      return absl::InvalidArgumentError(absl::StrCat(
          where, ": rank ", t.shape.size(), " exceeds ", kMaxRank));
    }
    for (const int64_t d : t.shape) {
      if (d < 0) {
        return absl::InvalidArgumentError(absl::StrCat(
            where, ": negative dimension in shape ", ShapeString(t.shape)));
      }
    }
    int64_t numel;
    if (!CheckedNumel(t.shape, &numel)) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": shape ", ShapeString(t.shape),
                       " has more elements than int64 holds"));
    }
    if (t.data.size() != static_cast<uint64_t>(numel)) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": shape ", ShapeString(t.shape), " has ", numel,
                       " elements but data holds ", t.data.size()));
    }
  }
  const size_t header_size = BuildHeader(file).size();
  if (header_size > kMaxHeaderBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("header of ", header_size, " bytes exceeds the limit of ",
                     kMaxHeaderBytes, " bytes"));
  }
  return absl::OkStatus();
}

std::string SerializeSafetensors(const TensorFile& file) {
  const std::string header = BuildHeader(file);
  size_t data_bytes = 0;
  for (const auto& [name, t] : file.tensors) data_bytes += 4 * t.data.size();
  std::string out;
  out.reserve(kSizeFieldBytes + header.size() + data_bytes);
  AppendU64Le(header.size(), &out);
  out.append(header);
  for (const auto& [name, t] : file.tensors) {
    for (const float v : t.data) {
      const uint32_t u = std::bit_cast<uint32_t>(v);
      for (int k = 0; k < 4; ++k)
        out.push_back(static_cast<char>(u >> (8 * k)));
    }
  }
  return out;
}

absl::Status WriteSafetensorsFile(const TensorFile& file,
                                  const std::string& path) {
  if (absl::Status s = CheckSerializable(file); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", s.message()));
  }
  return WriteFileAtomically(path, SerializeSafetensors(file));
}

std::string ContentHash(std::string_view bytes) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (const char c : bytes) {
    h ^= static_cast<unsigned char>(c);
    h *= 0x100000001b3ull;
  }
  return absl::StrFormat("%016x", h);
}

std::string ModelId(const TensorFile& file) {
  TensorFile without = file;
  without.metadata.erase("provenance");
  return ContentHash(SerializeSafetensors(without));
}

}  // namespace gestyle::model
