// Gesture tokens (paper §3.3, eq. 1): windows of kTokenLatents = 4 latent
// frames taken with stride kTokenStride = 2 and flattened to kTokenDim = 64.
//
// Token n (n = 0 .. N-1, N = TokenCount(L) = floor(L/2)) is the concatenation
// of latent frames 2n .. 2n+3: latent frame 2n+k' fills elements
// [16k', 16k'+16). Frames past the end (only the last token, when L is even or
// L = 2N+1 leaves it short) replicate the last latent frame.
//
// Merge is the inverse: each latent frame k is the weighted average of the
// tokens covering it, with weight kMergeWeights[k - 2n] by its position in
// token n — a linear cross-fade over the overlap. Replicated frames past the
// end are dropped. Merge(Tokenize(z)) == z.
//
// The causal geometry (config.h) merges without the cross-fade: latent k is
// the oldest covering token's slot, token max(0, floor((k - 2) / 2)), which
// holds it at position 2 or 3 (0 or 1 for latents 0 and 1), so it never
// waits for a token that reads a later latent than k + 1.
//
// Locality (the streaming engine relies on it): token n reads latents
// [2n, 2n+3]; merged latent k reads tokens [ceil((k-3)/2), floor(k/2)].
// Merging a window of tokens [n0, n1) (as if it were a whole sequence of
// n1-n0 tokens) gives latents 2n0 .., of which 2n0+2 .. 2n1-1 are exactly the
// full sequence's (from 2n0 when n0 = 0).
#ifndef GESTYLE_MODEL_TOKENS_H_
#define GESTYLE_MODEL_TOKENS_H_

#include <array>
#include <cstdint>

#include "gestyle/model/config.h"
#include "gestyle/model/layers.h"

namespace gestyle::model {

inline constexpr std::array<float, kTokenLatents> kMergeWeights = {1.f, 2.f,
                                                                   2.f, 1.f};

// latents: kLatentDim x L with L >= kTokenStride. tokens: kTokenDim x
// TokenCount(L).
// The locality above as receptive fields: the last latent token n reads
// and the last token merged latent k reads.
constexpr int64_t LastLatentOfToken(int64_t n) {
  return n * kTokenStride + kTokenLatents - 1;
}
// The oldest token covering latent k.
constexpr int64_t FirstTokenOfLatent(int64_t k) {
  return k < kTokenLatents - 1 ? 0 : (k - (kTokenLatents - 2)) / kTokenStride;
}
constexpr int64_t LastTokenOfLatent(int64_t k,
                                    Geometry geometry = Geometry::kCentered) {
  return geometry == Geometry::kCausal ? FirstTokenOfLatent(k)
                                       : k / kTokenStride;
}

void Tokenize(const ConstMatRef& latents, MatRef tokens);
Mat Tokenize(const ConstMatRef& latents);

// tokens: kTokenDim x N with N >= 1. latents: kLatentDim x L with
// TokenCount(L) == N (L = 2N or 2N+1); `latents` must not alias `tokens`.
void Merge(const ConstMatRef& tokens, MatRef latents,
           Geometry geometry = Geometry::kCentered);
Mat Merge(const ConstMatRef& tokens, int64_t latent_length,
          Geometry geometry = Geometry::kCentered);

}  // namespace gestyle::model

#endif  // GESTYLE_MODEL_TOKENS_H_
