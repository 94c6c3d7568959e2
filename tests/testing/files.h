// Small file and shell helpers shared by the tests that run the binaries.
#ifndef GESTYLE_TESTS_TESTING_FILES_H_
#define GESTYLE_TESTS_TESTING_FILES_H_

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace gestyle::testing {

// The whole file, or "" if it cannot be read.
inline std::string ReadAll(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// `s` single-quoted for /bin/sh.
inline std::string ShellQuote(const std::string& s) {
  std::string q(1, '\'');
  for (char c : s) {
    if (c == '\'') {
      q.append("'\\''");
    } else {
      q.push_back(c);
    }
  }
  q.push_back('\'');
  return q;
}

}  // namespace gestyle::testing

#endif  // GESTYLE_TESTS_TESTING_FILES_H_
