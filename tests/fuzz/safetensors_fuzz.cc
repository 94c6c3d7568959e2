// Whatever ParseSafetensors accepts must be serializable and survive
// Serialize -> Parse unchanged (tensor data compared bit for bit), and the
// serialization must be a fixed point.
#include <bit>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include "gestyle/model/safetensors.h"

namespace {

void Fail(const char* what) {
  std::fprintf(stderr, "safetensors_fuzz: %s\n", what);
  std::abort();
}

bool SameTensors(const gestyle::model::TensorFile& a,
                 const gestyle::model::TensorFile& b) {
  if (a.metadata != b.metadata || a.tensors.size() != b.tensors.size()) {
    return false;
  }
  for (auto ia = a.tensors.begin(), ib = b.tensors.begin();
       ia != a.tensors.end(); ++ia, ++ib) {
    const auto& [name_a, ta] = *ia;
    const auto& [name_b, tb] = *ib;
    if (name_a != name_b || ta.shape != tb.shape ||
        ta.data.size() != tb.data.size()) {
      return false;
    }
    for (size_t i = 0; i < ta.data.size(); ++i) {
      if (std::bit_cast<uint32_t>(ta.data[i]) !=
          std::bit_cast<uint32_t>(tb.data[i])) {
        return false;
      }
    }
  }
  return true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  auto parsed = gestyle::model::ParseSafetensors(bytes, "<fuzz>");
  if (!parsed.ok()) return 0;
  if (!gestyle::model::CheckSerializable(*parsed).ok()) {
    Fail("a parsed file is not serializable");
  }
  const std::string out = gestyle::model::SerializeSafetensors(*parsed);
  auto again = gestyle::model::ParseSafetensors(out, "<reserialized>");
  if (!again.ok()) Fail("the serialized file does not parse");
  if (!SameTensors(*parsed, *again)) Fail("the round trip changed the file");
  if (gestyle::model::SerializeSafetensors(*again) != out) {
    Fail("serialization is not a fixed point");
  }
  return 0;
}
