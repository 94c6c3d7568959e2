#include "gestyle/model/kernels.h"

#include <cassert>
#include <cstdlib>
#include <cstring>

#include "Eigen/Core"

namespace gestyle::model {
namespace {

// The baseline (AVX2) product is Eigen's: a hand-written AVX2 kernel of the
// AVX-512 one's shape ran at ~60% of Eigen's speed on wide products (GCC 12
// kept its accumulators in memory), and was not faster on a stream's
// narrow ones.
void GemmEigen(const GemmArgs& a) {
  using Stride = Eigen::OuterStride<>;
  using Mat = Eigen::MatrixXf;
  const Eigen::Map<const Mat, 0, Stride> w(a.w, a.rows, a.depth, Stride(a.ldw));
  // Columns may overlap (a convolution's windows): read-only, so allowed.
  const Eigen::Map<const Mat, 0, Stride> x(a.x, a.depth, a.cols, Stride(a.ldx));
  Eigen::Map<Mat, 0, Stride> out(a.out, a.rows, a.cols, Stride(a.ldo));
  if (a.bias != nullptr) {
    const Eigen::Map<const Eigen::VectorXf> bias(a.bias, a.rows);
    if (a.accumulate) {
      out.colwise() += bias;
    } else {
      out.colwise() = bias;
    }
  } else if (!a.accumulate) {
    out.setZero();
  }
  out.noalias() += w * x;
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
    GemmEigen(args);
  }
}

void Gemm(const GemmArgs& args) { Gemm(ActiveKernelIsa(), args); }

int64_t PackedRows(int64_t rows) {
  return (rows + kGemmRowAlign - 1) / kGemmRowAlign * kGemmRowAlign;
}

}  // namespace gestyle::model
