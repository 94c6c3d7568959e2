#include "gestyle/model/kernels.h"

#include <immintrin.h>

#include <cassert>
#include <cstdlib>
#include <cstring>

namespace gestyle::model {
namespace {

// The AVX2 kernel: the AVX-512 one's structure with 8 lanes and the 16
// registers of AVX2 (12 accumulators, 2 weights, 1 broadcast).
constexpr int kLanes = 8;
constexpr int kMaxRowVectors = 2;
constexpr int kMaxCols = 6;

__m256i TailMask(int64_t last) {
  alignas(32) int lanes[kLanes];
  for (int i = 0; i < kLanes; ++i) lanes[i] = i < last ? -1 : 0;
  return _mm256_load_si256(reinterpret_cast<const __m256i*>(lanes));
}

template <int R, int C>
void Block(const GemmArgs& a, int64_t row0, int64_t col0, __m256i tail) {
  const __m256i all = _mm256_set1_epi32(-1);
  __m256 acc[C][R];
  for (int r = 0; r < R; ++r) {
    const __m256i m = r == R - 1 ? tail : all;
    const __m256 b = a.bias == nullptr
                         ? _mm256_setzero_ps()
                         : _mm256_maskload_ps(a.bias + row0 + kLanes * r, m);
    for (int c = 0; c < C; ++c) {
      const float* o = a.out + (col0 + c) * a.ldo + row0 + kLanes * r;
      acc[c][r] = a.accumulate ? _mm256_add_ps(_mm256_maskload_ps(o, m), b) : b;
    }
  }
  const float* w = a.w + row0;
  const float* x = a.x + col0 * a.ldx;
  for (int64_t k = 0; k < a.depth; ++k) {
    __m256 wv[R];
    for (int r = 0; r < R; ++r) {
      wv[r] = _mm256_loadu_ps(w + k * a.ldw + kLanes * r);
    }
    for (int c = 0; c < C; ++c) {
      const __m256 xb = _mm256_broadcast_ss(x + c * a.ldx + k);
      for (int r = 0; r < R; ++r) {
        acc[c][r] = _mm256_fmadd_ps(wv[r], xb, acc[c][r]);
      }
    }
  }
  for (int r = 0; r < R; ++r) {
    const __m256i m = r == R - 1 ? tail : all;
    for (int c = 0; c < C; ++c) {
      _mm256_maskstore_ps(a.out + (col0 + c) * a.ldo + row0 + kLanes * r, m,
                          acc[c][r]);
    }
  }
}

template <int R>
void Rows(const GemmArgs& a, int64_t row0, __m256i tail) {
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

void GemmAvx2(const GemmArgs& a) {
  for (int64_t row0 = 0; row0 < a.rows; row0 += kLanes * kMaxRowVectors) {
    const int64_t left = a.rows - row0;
    const int64_t vectors = left >= kLanes * kMaxRowVectors
                                ? kMaxRowVectors
                                : (left + kLanes - 1) / kLanes;
    const __m256i tail = TailMask(left - kLanes * (vectors - 1));
    if (vectors == 2) {
      Rows<2>(a, row0, tail);
    } else {
      Rows<1>(a, row0, tail);
    }
  }
}

KernelIsa SelectIsa() {
  const char* forced = std::getenv("GESTYLE_ISA");
  if (forced != nullptr && std::strcmp(forced, "avx2") == 0) {
    return KernelIsa::kAvx2;
  }
  return KernelIsaSupported(KernelIsa::kAvx512) ? KernelIsa::kAvx512
                                                : KernelIsa::kAvx2;
}

}  // namespace

bool KernelIsaSupported(KernelIsa isa) {
  if (isa == KernelIsa::kAvx2) return true;  // the build's baseline
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx512f") != 0;
}

KernelIsa ActiveKernelIsa() {
  static const KernelIsa isa = SelectIsa();
  return isa;
}

const char* KernelIsaName(KernelIsa isa) {
  return isa == KernelIsa::kAvx512 ? "avx512" : "avx2";
}

void Gemm(KernelIsa isa, const GemmArgs& args) {
  assert(args.ldw % kGemmRowAlign == 0 && args.ldw >= args.rows &&
         "Gemm: weights not packed");
  if (args.rows == 0 || args.cols == 0) return;
  if (isa == KernelIsa::kAvx512) {
    internal::GemmAvx512(args);
  } else {
    GemmAvx2(args);
  }
}

void Gemm(const GemmArgs& args) { Gemm(ActiveKernelIsa(), args); }

int64_t PackedRows(int64_t rows) {
  return (rows + kGemmRowAlign - 1) / kGemmRowAlign * kGemmRowAlign;
}

}  // namespace gestyle::model
