// The bundled clips and the shipped model as the stylize tests use them:
// loaded once per test binary and shared.
#ifndef GESTYLE_TESTS_TESTING_SHIPPED_H_
#define GESTYLE_TESTS_TESTING_SHIPPED_H_

#include <memory>
#include <string>
#include <utility>

#include "absl/status/statusor.h"
#include "gestyle/model/model.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/stylize/style.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::testing {

// A bundled clip by its short name ("bye_normal_001").
inline motion::Motion ShippedClip(const std::string& name) {
  absl::StatusOr<motion::Motion> m =
      motion::ReadBvhFile(BundledClip(name).string());
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? *std::move(m) : motion::Motion();
}

// models/default.safetensors, loaded once.
inline std::shared_ptr<const model::Model> ShippedModel() {
  static const auto* model = [] {
    absl::StatusOr<model::Model> loaded = model::Model::Load(
        std::string(GESTYLE_SOURCE_DIR) + "/models/default.safetensors");
    EXPECT_TRUE(loaded.ok()) << loaded.status();
    return new std::shared_ptr<const model::Model>(
        std::make_shared<const model::Model>(*std::move(loaded)));
  }();
  return *model;
}

// The bundled bye_happy_001 as a style of the shipped model, built once.
inline std::shared_ptr<const stylize::Style> ShippedHappyStyle() {
  static const auto* style = [] {
    absl::StatusOr<std::shared_ptr<const stylize::Style>> s =
        stylize::BuildStyle(*ShippedModel(), ShippedClip("bye_happy_001"));
    EXPECT_TRUE(s.ok()) << s.status();
    return new std::shared_ptr<const stylize::Style>(*s);
  }();
  return *style;
}

}  // namespace gestyle::testing

#endif  // GESTYLE_TESTS_TESTING_SHIPPED_H_
