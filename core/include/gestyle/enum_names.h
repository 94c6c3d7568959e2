// An enum's words as one table: the word a value prints as and the value a
// word parses to come from the same rows, so a name and its parse cannot
// disagree. The caller keeps its own error message (each lists its words
// its own way).
#ifndef GESTYLE_ENUM_NAMES_H_
#define GESTYLE_ENUM_NAMES_H_

#include <cstddef>
#include <optional>
#include <string_view>

#include "absl/strings/match.h"
#include "absl/strings/string_view.h"

namespace gestyle {

template <typename E>
struct EnumName {
  E value;
  std::string_view name;
};

// The word of `value`, or `fallback` for a value the table lacks (an enum
// holds any integer of its type).
template <typename E, size_t N>
constexpr std::string_view NameOf(const EnumName<E> (&table)[N], E value,
                                  std::string_view fallback) {
  for (const EnumName<E>& row : table) {
    if (row.value == value) return row.name;
  }
  return fallback;
}

// The value `word` names, compared exactly or ignoring ASCII case; nullopt
// for a word the table lacks.
template <typename E, size_t N>
std::optional<E> ValueOf(const EnumName<E> (&table)[N], std::string_view word,
                         bool ignore_case = false) {
  for (const EnumName<E>& row : table) {
    if (ignore_case ? absl::EqualsIgnoreCase(
                          absl::string_view(word.data(), word.size()),
                          absl::string_view(row.name.data(), row.name.size()))
                    : word == row.name) {
      return row.value;
    }
  }
  return std::nullopt;
}

}  // namespace gestyle

#endif  // GESTYLE_ENUM_NAMES_H_
