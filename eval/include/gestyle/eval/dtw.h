// Dynamic time warping between two multi-dimensional sequences (rows are
// frames, columns are dimensions), with Euclidean frame distance: exact DTW
// and FastDTW (Salvador & Chan 2007), the linear-order approximation the
// paper's content error uses (eq. 14).
//
// Both find a warping path of index pairs (i, j) from (0, 0) to
// (n - 1, m - 1), each step advancing i, j or both by one, that minimises
// the sum of ||x_i - y_j||. Ties between predecessors are broken in the
// order (i - 1, j), (i, j - 1), (i - 1, j - 1), so the path is deterministic.
//
// FastDTW: sequences shorter than radius + 2 frames are aligned exactly.
// Otherwise both are coarsened by averaging consecutive frame pairs (an odd
// last frame is dropped), aligned recursively, every cell of the coarse path
// is widened by `radius` coarse cells in each direction, and the result is
// projected onto the full resolution (each coarse cell -> 2 x 2 cells) as
// the search window of a constrained DTW. With a radius at least as large as
// the coarse lengths the window is the whole grid and FastDTW is exact.
#ifndef GESTYLE_EVAL_DTW_H_
#define GESTYLE_EVAL_DTW_H_

#include <cstdint>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"

namespace gestyle::eval {

// Largest number of grid cells one (windowed or exact) alignment may hold;
// each cell costs 9 bytes, so this bounds the memory at ~600 MB.
inline constexpr int64_t kMaxDtwCells = int64_t{1} << 26;
// Longest sequence either function accepts, in frames.
inline constexpr int kMaxDtwFrames = 1 << 24;

struct DtwResult {
  double distance = 0.0;                  // sum of ||x_i - y_j|| over the path
  std::vector<std::pair<int, int>> path;  // (i, j), from (0, 0) to the ends
};

// InvalidArgument for: an empty sequence, sequences with different numbers
// of columns or no columns, a non-finite value (naming the sequence and
// frame), a sequence longer than kMaxDtwFrames, and (exact DTW) n x m above
// kMaxDtwCells.
absl::StatusOr<DtwResult> Dtw(const Eigen::Ref<const Eigen::MatrixXd>& x,
                              const Eigen::Ref<const Eigen::MatrixXd>& y);

// As Dtw, plus InvalidArgument for a negative radius or one above
// kMaxDtwFrames.
absl::StatusOr<DtwResult> FastDtw(const Eigen::Ref<const Eigen::MatrixXd>& x,
                                  const Eigen::Ref<const Eigen::MatrixXd>& y,
                                  int radius = 1);

}  // namespace gestyle::eval

#endif  // GESTYLE_EVAL_DTW_H_
