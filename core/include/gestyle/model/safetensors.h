// Reading and writing safetensors files
// (https://huggingface.co/docs/safetensors), the container of gestyle's model
// weights.
//
// Layout: an 8-byte little-endian u64 header size N, N bytes of UTF-8 JSON
//   {"<tensor name>": {"dtype": "F32", "shape": [d0, ...],
//                      "data_offsets": [begin, end]},
//    ..., "__metadata__": {"<key>": "<string value>", ...}}
// (optionally padded with spaces), then the byte buffer. Offsets are relative
// to the start of the buffer; tensor data are row-major, little endian.
//
// Only float32 ("F32") tensors are accepted. The reader is strict: it refuses
//   - a file shorter than 8 bytes, a header size above kMaxHeaderBytes or
//     beyond the end of the file;
//   - malformed JSON (the message gives the byte offset from the start of the
//     file): syntax errors, invalid UTF-8, control characters in strings, bad
//     escapes or unpaired \u surrogates, fractions or exponents where an
//     integer is expected, integers beyond 64 bits, trailing bytes after the
//     header object other than whitespace;
//   - values of the wrong type and nesting beyond the schema (the schema is 3
//     levels deep: header object > tensor entry > shape array), so parsing
//     needs no recursion and no depth beyond that;
//   - duplicate keys at any level, unknown fields in a tensor entry, a missing
//     dtype/shape/data_offsets, a dtype other than F32, a negative dimension,
//     a rank above kMaxRank, a shape whose element count overflows int64;
//   - data_offsets that are not [begin, end] with begin <= end <= buffer size,
//     or whose span is not 4 * numel bytes;
//   - overlapping tensors, and buffer bytes that belong to no tensor (the
//     spec requires the buffer to be fully indexed, without holes);
//   - a __metadata__ that is not an object of string values.
// Every error is InvalidArgument with a message "<source>: ..." that names
// the tensor or metadata key concerned. Nothing is allocated by a size read
// from the file before that size has been checked against the file length.
#ifndef GESTYLE_MODEL_SAFETENSORS_H_
#define GESTYLE_MODEL_SAFETENSORS_H_

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace gestyle::model {

// Header size limit of the reference implementation.
inline constexpr uint64_t kMaxHeaderBytes = 100u << 20;
// PyTorch's own limit on tensor rank.
inline constexpr int kMaxRank = 64;
// ReadSafetensorsFile holds the whole file and the decoded floats in memory;
// gestyle's models are well under 1 MB, so anything this large is not one.
inline constexpr uint64_t kMaxFileBytes = 1u << 30;

// A dense float32 tensor in row-major (C) order. A scalar has an empty shape
// (numel 1); a tensor with a zero dimension is empty (numel 0).
struct Tensor {
  std::vector<int64_t> shape;
  std::vector<float> data;  // numel() elements

  // Product of the dimensions. Defined for every tensor ParseSafetensors
  // returns; for hand-built tensors the caller keeps the product in range.
  int64_t numel() const;
};

struct TensorFile {
  std::map<std::string, Tensor> tensors;        // name (module path) -> tensor
  std::map<std::string, std::string> metadata;  // the __metadata__ object
};

// Parses a safetensors image. `source` names the input in error messages (a
// path, or e.g. "<request>").
absl::StatusOr<TensorFile> ParseSafetensors(std::string_view bytes,
                                            std::string_view source);

// Reads and parses a file of at most kMaxFileBytes; errors name the path
// (NotFound when it does not exist).
absl::StatusOr<TensorFile> ReadSafetensorsFile(const std::string& path);

// OK when SerializeSafetensors(file) produces a file that ParseSafetensors
// accepts and that round-trips to `file`: names, keys and values are valid
// UTF-8, no tensor is named "__metadata__", every shape has rank <= kMaxRank,
// non-negative dimensions whose product fits int64 and equals data.size(),
// and the header fits kMaxHeaderBytes. Errors name the tensor or key.
absl::Status CheckSerializable(const TensorFile& file);

// Serializes deterministically: __metadata__ (omitted when empty) and then
// the tensors in name order, compact JSON, tensors packed in the same order
// from offset 0, the header padded with spaces to a multiple of 8 bytes so
// that the buffer is 8-byte aligned in the file. Equal files give equal
// bytes. For a file that fails CheckSerializable the result is a file that
// ParseSafetensors refuses (never undefined behaviour).
std::string SerializeSafetensors(const TensorFile& file);

// Checks (CheckSerializable), serializes and writes to `path` through a
// temporary file in the same directory that is flushed to disk and then
// renamed over `path`, so readers see either the old or the new file.
absl::Status WriteSafetensorsFile(const TensorFile& file,
                                  const std::string& path);

// Content id of a byte string (the model id is ContentHash of the model
// file): 64-bit FNV-1a (offset basis 0xcbf29ce484222325, prime
// 0x100000001b3) over the bytes, as 16 lowercase hex digits, most significant
// first. Stable across platforms and releases; not collision-resistant
// against an adversary, which a cache key for operator-supplied files need
// not be.
std::string ContentHash(std::string_view bytes);

// The model id: ContentHash of `file` serialized without its `provenance`
// metadata, so that the id covers what determines the output (every tensor,
// the hyper-parameters, the skeleton, the held-out styles) and not the text
// that says how it was made: two bit-identical trainings share an id
// (issue 28 item 7).
std::string ModelId(const TensorFile& file);

}  // namespace gestyle::model

#endif  // GESTYLE_MODEL_SAFETENSORS_H_
