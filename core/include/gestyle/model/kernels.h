// The SIMD kernels of the model's layers: the one matrix product (Conv1d,
// Linear), out = bias + W X (or out += bias + W X), column-major float32,
// and the exact GeLU.
//
// The AVX-512 kernel accumulates every output element in one order (bias,
// then one fused multiply-add per k = 0 .. depth-1) whatever the width of
// the product, so a stream (a few columns at a time) and an offline pass
// (thousands) compute the same floats. The baseline (AVX2) path is Eigen's
// product, whose rounding depends on the width and differs from the AVX-512
// kernel's in the last bits (streamed and offline results then agree to
// rounding, as the stream tests require, not bit for bit). The kernel is chosen
// once per process: AVX-512 when the CPU has it (the build's baseline stays
// x86-64-v3), unless GESTYLE_ISA=avx2 is set in the environment. GeLU's AVX-512
// path performs the scalar Gelu's operations in the same order, so it gives the
// same bits as the baseline.
//
// No Eigen in the interface: the AVX-512 kernels are compiled on their own
// with wider ISA flags and must share no inline code with the rest of the
// build.
#ifndef GESTYLE_MODEL_KERNELS_H_
#define GESTYLE_MODEL_KERNELS_H_

#include <cstdint>

namespace gestyle::model {

// Row padding of packed weights: one AVX-512 register of floats.
inline constexpr int kGemmRowAlign = 16;

struct GemmArgs {
  // W: rows x depth, column-major with leading dimension ldw, a multiple of
  // kGemmRowAlign >= rows; rows rows..ldw-1 of each column are zero (read,
  // never used).
  const float* w = nullptr;
  int64_t ldw = 0;
  int64_t rows = 0;
  int64_t depth = 0;
  const float* bias = nullptr;  // rows floats, or null for none
  // X: depth x cols, column c at x + c * ldx.
  const float* x = nullptr;
  int64_t ldx = 0;
  int64_t cols = 0;
  // out: rows x cols, column c at out + c * ldo.
  float* out = nullptr;
  int64_t ldo = 0;
  bool accumulate = false;  // out += bias + W X instead of out = bias + W X
};

enum class KernelIsa { kAvx2, kAvx512 };

// The kernel this process uses.
KernelIsa ActiveKernelIsa();
const char* KernelIsaName(KernelIsa isa);
// Whether this CPU can run `isa`.
bool KernelIsaSupported(KernelIsa isa);

void Gemm(const GemmArgs& args);
// With a given kernel (tests and benchmarks); precondition:
// KernelIsaSupported(isa).
void Gemm(KernelIsa isa, const GemmArgs& args);

// The leading dimension of a packed matrix of `rows` rows.
int64_t PackedRows(int64_t rows);

namespace internal {
// The AVX-512 kernels (kernels_avx512.cc); only called when supported.
void GemmAvx512(const GemmArgs& args);
// GeLU in place of n floats (layers.h: Gelu), with the coefficients given
// (the scalar definition's, so that there is one copy of them).
struct GeluCoefficients {
  float alpha[7];
  float beta[5];
  float inv_sqrt2;
  float clamp;
};
void GeluAvx512(float* data, int64_t n, const GeluCoefficients& c);
}  // namespace internal

}  // namespace gestyle::model

#endif  // GESTYLE_MODEL_KERNELS_H_
