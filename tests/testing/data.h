// Where test data lives. Paths are compile definitions (see
// tests/CMakeLists.txt), never relative to the working directory.
#ifndef GESTYLE_TESTS_TESTING_DATA_H_
#define GESTYLE_TESTS_TESTING_DATA_H_

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

namespace gestyle::testing {

// The clips the repository itself carries (data/bandai-namco-1/).
inline std::filesystem::path BundledDir() {
  return std::filesystem::path(GESTYLE_BUNDLED_DIR) / "bandai-namco-1";
}
// A bundled clip by its name without prefix, e.g. "bye_normal_001"; content
// clips live in content/, style clips in styles/.
inline std::filesystem::path BundledClip(const std::string& name) {
  const std::string file = "dataset-1_" + name + ".bvh";
  std::filesystem::path content = BundledDir() / "content" / file;
  return std::filesystem::exists(content) ? content
                                          : BundledDir() / "styles" / file;
}
// Every bundled .bvh (content and styles), sorted.
inline std::vector<std::filesystem::path> BundledClips() {
  std::vector<std::filesystem::path> out;
  for (const char* sub : {"content", "styles"}) {
    for (const auto& e :
         std::filesystem::directory_iterator(BundledDir() / sub)) {
      if (e.path().extension() == ".bvh") out.push_back(e.path());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The full Bandai Namco set (GESTYLE_DATA_DIR/bandai-namco-1/data), which a
// clone may lack; empty when absent.
inline std::filesystem::path FullDataDir() {
  std::filesystem::path p =
      std::filesystem::path(GESTYLE_DATA_DIR) / "bandai-namco-1" / "data";
  return std::filesystem::is_directory(p) ? p : std::filesystem::path();
}

// The dataset-2 locomotion subset
// (GESTYLE_DATA_DIR/bandai-namco-2-locomotion/data); empty when absent.
inline std::filesystem::path Dataset2LocomotionDir() {
  std::filesystem::path p = std::filesystem::path(GESTYLE_DATA_DIR) /
                            "bandai-namco-2-locomotion" / "data";
  return std::filesystem::is_directory(p) ? p : std::filesystem::path();
}

// Every .bvh under FullDataDir(), sorted; empty when the set is absent.
inline std::vector<std::filesystem::path> FullDataClips() {
  std::vector<std::filesystem::path> out;
  const std::filesystem::path dir = FullDataDir();
  if (dir.empty()) return out;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() == ".bvh") out.push_back(e.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace gestyle::testing

// Skips the current test, with the reason, when the full data set is absent.
#define GESTYLE_REQUIRE_FULL_DATA()                                          \
  do {                                                                       \
    if (::gestyle::testing::FullDataDir().empty()) {                         \
      GTEST_SKIP() << "full data set not found under " GESTYLE_DATA_DIR      \
                      "/bandai-namco-1/data (configure -DGESTYLE_DATA_DIR)"; \
    }                                                                        \
  } while (0)

#endif  // GESTYLE_TESTS_TESTING_DATA_H_
