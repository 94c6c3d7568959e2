// What a swap attends (protocol.h, issue 12): to tell copying by position
// from style matching.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "gestyle/eval/protocol.h"
#include "gestyle/model/config.h"
#include "gestyle/model/tokens.h"
#include "gestyle/model/transformer.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"
#include "gestyle/stylize/pipeline.h"

namespace gestyle::eval {

bool HasSwapWeights(stylize::Method method) {
  return method == stylize::Method::kSoft || method == stylize::Method::kHard;
}

absl::StatusOr<SwapDiagnostics> DiagnoseSwap(
    const model::ConstMatRef& weights, absl::Span<const int> clip_tokens) {
  const int64_t m = weights.rows(), n = weights.cols();
  if (m == 0 || n == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("copying diagnostics: empty weights (", m, " x ", n, ")"));
  }
  if (clip_tokens.empty()) {
    return absl::InvalidArgumentError("copying diagnostics: no clips");
  }
  int64_t total = 0;
  for (size_t k = 0; k < clip_tokens.size(); ++k) {
    if (clip_tokens[k] <= 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "copying diagnostics: clip ", k, " has ", clip_tokens[k], " tokens"));
    }
    total += clip_tokens[k];
  }
  if (total != m) {
    return absl::InvalidArgumentError(
        absl::StrCat("copying diagnostics: the clips hold ", total,
                     " tokens, the weights ", m, " rows"));
  }
  if (!weights.allFinite() || (weights.array() < 0.f).any()) {
    return absl::InvalidArgumentError(
        "copying diagnostics: a weight is negative or not finite");
  }
  // Each bank column's clip and position within that clip.
  std::vector<int> clip_of(static_cast<size_t>(m));
  std::vector<int64_t> position(static_cast<size_t>(m));
  for (int64_t c = 0, k = 0, first = 0; c < m; ++c) {
    if (c - first == clip_tokens[k]) {
      first = c;
      ++k;
    }
    clip_of[c] = static_cast<int>(k);
    position[c] = c - first;
  }
  std::vector<double> clip_total(clip_tokens.size(), 0.0);
  double same = 0, chance = 0, effective = 0;
  for (int64_t t = 0; t < n; ++t) {
    // A swap's columns sum to 1 up to float rounding; normalising makes
    // the figures those of a distribution whatever the rounding.
    const double sum = weights.col(t).cast<double>().sum();
    if (sum <= 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "copying diagnostics: the weights of content token ", t, " are 0"));
    }
    double near_mass = 0, entropy = 0;
    int64_t near_tokens = 0;
    for (int64_t c = 0; c < m; ++c) {
      const double p = weights(c, t) / sum;
      if (std::abs(position[c] - t) <= 1) {
        near_mass += p;
        ++near_tokens;
      }
      if (p > 0) entropy -= p * std::log(p);
      clip_total[clip_of[c]] += p;
    }
    same += near_mass;
    chance += static_cast<double>(near_tokens) / m;
    effective += std::exp(entropy);
  }
  SwapDiagnostics d;
  d.bank_tokens = static_cast<int>(m);
  d.content_tokens = static_cast<int>(n);
  d.same_position_mass = same / n;
  d.same_position_chance = chance / n;
  d.effective_bank_size = effective / n;
  d.top_clip =
      static_cast<int>(std::max_element(clip_total.begin(), clip_total.end()) -
                       clip_total.begin());
  d.top_clip_share = clip_total[d.top_clip] / n;
  d.top_clip_chance = static_cast<double>(*std::max_element(
                          clip_tokens.begin(), clip_tokens.end())) /
                      m;
  return d;
}

absl::StatusOr<SwapDiagnostics> DiagnoseCopying(const model::Model& model,
                                                const stylize::Style& style,
                                                const motion::Motion& content,
                                                stylize::Method method) {
  if (!HasSwapWeights(method)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "copying diagnostics: ", std::string(stylize::MethodName(method)),
        " has no swap weights (soft and hard swaps only)"));
  }
  if (absl::Status s = stylize::CheckTransferArguments(
          &model, &style, model::kMaxLookahead, "copying diagnostics");
      !s.ok()) {
    return s;
  }
  motion::Motion resampled;
  const motion::Motion* at_rate = &content;
  if (!stylize::IsModelRate(content.fps)) {
    absl::StatusOr<motion::Motion> r =
        motion::Resample(content, model::kModelFps);
    if (!r.ok()) return r.status();
    resampled = *std::move(r);
    at_rate = &resampled;
  }
  // The content tokens as StylizeOffline makes them (encoder, then tokens).
  absl::StatusOr<motion::ModelClip> encoded =
      motion::EncodeClip(*at_rate, model.reference());
  if (!encoded.ok()) return encoded.status();
  const model::Mat tokens =
      model::Tokenize(model.encoder().Forward(encoded->upper));
  model::Mat out(model::kTokenDim, tokens.cols());
  model::Mat weights;
  if (absl::Status s =
          stylize::SwapClipTokens(model.transformer(), *style.bank, method,
                                  tokens, model::kMaxLookahead, out, &weights);
      !s.ok()) {
    return s;
  }
  return DiagnoseSwap(weights, style.clip_tokens);
}

}  // namespace gestyle::eval
