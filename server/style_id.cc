#include "style_id.h"

#include <openssl/evp.h>

#include <algorithm>
#include <cassert>
#include <cstdio>
#include <cstdlib>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace gestyle::server {
namespace {

// An id quoted in an error keeps at most this many input bytes, so a huge
// id cannot push the status past gRPC's metadata limit.
constexpr size_t kMaxQuotedBytes = 64;

bool IsLowerHex(absl::string_view s, size_t digits) {
  return s.size() == digits && std::all_of(s.begin(), s.end(), [](char c) {
           return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
         });
}

std::string Sha256Hex(absl::string_view bytes) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int size = 0;
  const int ok =
      EVP_Digest(bytes.data(), bytes.size(), md, &size, EVP_sha256(), nullptr);
  // Fails only when OpenSSL cannot allocate a digest context; an id made
  // of garbage would alias styles, so stop rather than continue.
  if (ok != 1 || size != 32) {
    std::fprintf(stderr, "gestyle-server: SHA-256 failed\n");
    std::abort();
  }
  return absl::BytesToHexString(
      absl::string_view(reinterpret_cast<const char*>(md), size));
}

}  // namespace

bool IsStyleId(absl::string_view id) { return IsLowerHex(id, kStyleIdDigits); }

bool IsClipDigest(absl::string_view digest) {
  return IsLowerHex(digest, kClipDigestDigits);
}

std::string QuoteId(absl::string_view id) {
  std::string out;
  for (char c : id.substr(0, kMaxQuotedBytes)) {
    const auto u = static_cast<unsigned char>(c);
    if (u >= 0x20 && u < 0x7f && c != '\\') {
      out.push_back(c);
    } else {
      absl::StrAppendFormat(&out, "\\x%02x", u);
    }
  }
  if (id.size() > kMaxQuotedBytes) {
    absl::StrAppend(&out, "... (", id.size(), " bytes)");
  }
  return out;
}

absl::Status CheckStyleId(absl::string_view id, absl::string_view field) {
  if (IsStyleId(id)) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat(field, ": '", QuoteId(id), "' is not a style id (",
                   kStyleIdDigits, " lower-case hex digits)"));
}

std::string ClipDigest(absl::string_view bytes) { return Sha256Hex(bytes); }

std::string StyleIdOf(absl::string_view model_id,
                      absl::Span<const std::string> clip_digests) {
  std::vector<std::string> sorted(clip_digests.begin(), clip_digests.end());
  std::sort(sorted.begin(), sorted.end());
  sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
  // Line-separated fields of fixed alphabets (hex, and a model id without
  // newlines), with a version tag: no two inputs share an encoding.
  std::string input = absl::StrCat("gestyle-style-v1\n", model_id, "\n");
  for (const std::string& d : sorted) {
    assert(IsClipDigest(d) && "clip digests come from ClipDigest");
    absl::StrAppend(&input, d, "\n");
  }
  return Sha256Hex(input).substr(0, kStyleIdDigits);
}

}  // namespace gestyle::server
