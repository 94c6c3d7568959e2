#include "gestyle/model/tokens.h"

#include <algorithm>
#include <cassert>

namespace gestyle::model {

void Tokenize(const ConstMatRef& latents, MatRef tokens) {
  const Eigen::Index l = latents.cols();
  const Eigen::Index n_tokens = TokenCount(l);
  assert(latents.rows() == kLatentDim && l >= kTokenStride &&
         "Tokenize input shape");
  assert(tokens.rows() == kTokenDim && tokens.cols() == n_tokens &&
         "Tokenize output shape");
  for (Eigen::Index n = 0; n < n_tokens; ++n) {
    for (int j = 0; j < kTokenLatents; ++j) {
      const Eigen::Index k =
          std::min<Eigen::Index>(n * kTokenStride + j, l - 1);
      tokens.col(n).segment(j * kLatentDim, kLatentDim) = latents.col(k);
    }
  }
}

Mat Tokenize(const ConstMatRef& latents) {
  Mat tokens(kTokenDim, TokenCount(latents.cols()));
  Tokenize(latents, tokens);
  return tokens;
}

void Merge(const ConstMatRef& tokens, MatRef latents, Geometry geometry) {
  const Eigen::Index n_tokens = tokens.cols();
  const Eigen::Index l = latents.cols();
  assert(tokens.rows() == kTokenDim && n_tokens >= 1 && "Merge input shape");
  assert(latents.rows() == kLatentDim && TokenCount(l) == n_tokens &&
         "Merge output shape");
  for (Eigen::Index k = 0; k < l; ++k) {
    // Tokens n with 2n <= k <= 2n + 3 (the causal geometry: the first).
    const Eigen::Index first = FirstTokenOfLatent(k);
    const Eigen::Index last =
        std::min<Eigen::Index>(n_tokens - 1, LastTokenOfLatent(k, geometry));
    float total = 0.f;
    for (Eigen::Index n = first; n <= last; ++n) {
      total += kMergeWeights[k - n * kTokenStride];
    }
    // Written as a cross-fade from the first covering token, so that tokens
    // which agree (Merge(Tokenize(z))) reproduce z bit for bit.
    const Eigen::Index j0 = k - first * kTokenStride;
    const auto base = tokens.col(first).segment(j0 * kLatentDim, kLatentDim);
    auto out = latents.col(k);
    out = base;
    for (Eigen::Index n = first + 1; n <= last; ++n) {
      const Eigen::Index j = k - n * kTokenStride;
      out += (kMergeWeights[j] / total) *
             (tokens.col(n).segment(j * kLatentDim, kLatentDim) - base);
    }
  }
}

Mat Merge(const ConstMatRef& tokens, int64_t latent_length, Geometry geometry) {
  Mat latents(kLatentDim, latent_length);
  Merge(tokens, latents, geometry);
  return latents;
}

}  // namespace gestyle::model
