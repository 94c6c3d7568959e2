// The AVX-512 kernels of kernels.h. This file alone is compiled with AVX-512
// flags, so it includes nothing but the intrinsics and kernels.h (plain
// declarations): no inline function of another header gets an AVX-512 body
// that the linker could pick for the rest of the build.
#include <immintrin.h>

#include "gestyle/model/kernels.h"

namespace gestyle::model::internal {
namespace {

constexpr int kLanes = 16;
constexpr int kMaxRowVectors = 4;  // 64 rows
constexpr int kMaxCols = 6;        // 24 accumulators, 4 weights, 1 broadcast

// Rows [row0, row0 + 16 R) x columns [col0, col0 + C); the last row vector
// is masked with `tail`.
template <int R, int C>
void Block(const GemmArgs& a, int64_t row0, int64_t col0, __mmask16 tail) {
  __m512 acc[C][R];
  for (int r = 0; r < R; ++r) {
    const __mmask16 m = r == R - 1 ? tail : static_cast<__mmask16>(0xFFFF);
    const __m512 b = a.bias == nullptr
                         ? _mm512_setzero_ps()
                         : _mm512_maskz_loadu_ps(m, a.bias + row0 + kLanes * r);
    for (int c = 0; c < C; ++c) {
      float* o = a.out + (col0 + c) * a.ldo + row0 + kLanes * r;
      acc[c][r] =
          a.accumulate ? _mm512_add_ps(_mm512_maskz_loadu_ps(m, o), b) : b;
    }
  }
  const float* w = a.w + row0;
  const float* x = a.x + col0 * a.ldx;
  for (int64_t k = 0; k < a.depth; ++k) {
    __m512 wv[R];
    for (int r = 0; r < R; ++r) {
      wv[r] = _mm512_loadu_ps(w + k * a.ldw + kLanes * r);
    }
    for (int c = 0; c < C; ++c) {
      const __m512 xb = _mm512_set1_ps(x[c * a.ldx + k]);
      for (int r = 0; r < R; ++r) {
        acc[c][r] = _mm512_fmadd_ps(wv[r], xb, acc[c][r]);
      }
    }
  }
  for (int r = 0; r < R; ++r) {
    const __mmask16 m = r == R - 1 ? tail : static_cast<__mmask16>(0xFFFF);
    for (int c = 0; c < C; ++c) {
      _mm512_mask_storeu_ps(a.out + (col0 + c) * a.ldo + row0 + kLanes * r, m,
                            acc[c][r]);
    }
  }
}

template <int R>
void Rows(const GemmArgs& a, int64_t row0, __mmask16 tail) {
  int64_t c = 0;
  for (; c + kMaxCols <= a.cols; c += kMaxCols) {
    Block<R, kMaxCols>(a, row0, c, tail);
  }
  switch (a.cols - c) {
    case 5:
      return Block<R, 5>(a, row0, c, tail);
    case 4:
      return Block<R, 4>(a, row0, c, tail);
    case 3:
      return Block<R, 3>(a, row0, c, tail);
    case 2:
      return Block<R, 2>(a, row0, c, tail);
    case 1:
      return Block<R, 1>(a, row0, c, tail);
    default:
      return;
  }
}

}  // namespace

void GemmAvx512(const GemmArgs& a) {
  for (int64_t row0 = 0; row0 < a.rows; row0 += kLanes * kMaxRowVectors) {
    const int64_t left = a.rows - row0;
    const int64_t vectors = left >= kLanes * kMaxRowVectors
                                ? kMaxRowVectors
                                : (left + kLanes - 1) / kLanes;
    const int64_t last = left - kLanes * (vectors - 1);  // 1..16
    const auto tail = static_cast<__mmask16>(
        last >= kLanes ? 0xFFFF : (1u << static_cast<unsigned>(last)) - 1u);
    switch (vectors) {
      case 4:
        Rows<4>(a, row0, tail);
        break;
      case 3:
        Rows<3>(a, row0, tail);
        break;
      case 2:
        Rows<2>(a, row0, tail);
        break;
      default:
        Rows<1>(a, row0, tail);
        break;
    }
  }
}

// The scalar definition's operations in its order (no fused multiply-add:
// the build does not contract), 16 lanes at a time, the tail masked.
void GeluAvx512(float* data, int64_t n, const GeluCoefficients& c) {
  const __m512 half = _mm512_set1_ps(0.5f);
  const __m512 one = _mm512_set1_ps(1.f);
  const __m512 inv_sqrt2 = _mm512_set1_ps(c.inv_sqrt2);
  const __m512 lo = _mm512_set1_ps(-c.clamp);
  const __m512 hi = _mm512_set1_ps(c.clamp);
  const auto all = static_cast<__mmask16>(0xFFFF);
  for (int64_t i = 0; i < n; i += kLanes) {
    const int64_t left = n - i;
    const auto m = static_cast<__mmask16>(
        left >= kLanes ? 0xFFFF : (1u << static_cast<unsigned>(left)) - 1u);
    const __m512 v = _mm512_maskz_loadu_ps(m, data + i);
    // The zero-masked forms of min and max with every lane selected: GCC 12
    // warns about the undefined source operand of the plain ones.
    const __m512 x = _mm512_maskz_min_ps(
        all, _mm512_maskz_max_ps(all, _mm512_mul_ps(v, inv_sqrt2), lo), hi);
    const __m512 x2 = _mm512_mul_ps(x, x);
    __m512 p = _mm512_add_ps(_mm512_mul_ps(x2, _mm512_set1_ps(c.alpha[0])),
                             _mm512_set1_ps(c.alpha[1]));
    for (int k = 2; k < 7; ++k) {
      p = _mm512_add_ps(_mm512_mul_ps(x2, p), _mm512_set1_ps(c.alpha[k]));
    }
    p = _mm512_mul_ps(x, p);
    __m512 q = _mm512_add_ps(_mm512_mul_ps(x2, _mm512_set1_ps(c.beta[0])),
                             _mm512_set1_ps(c.beta[1]));
    for (int k = 2; k < 5; ++k) {
      q = _mm512_add_ps(_mm512_mul_ps(x2, q), _mm512_set1_ps(c.beta[k]));
    }
    const __m512 g = _mm512_mul_ps(_mm512_mul_ps(half, v),
                                   _mm512_add_ps(one, _mm512_div_ps(p, q)));
    _mm512_mask_storeu_ps(data + i, m, g);
  }
}

}  // namespace gestyle::model::internal
