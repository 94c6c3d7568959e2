#include "gestyle/eval/dtw.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace gestyle::eval {
namespace {

using Sequence = Eigen::Ref<const Eigen::MatrixXd>;

// Inclusive column range [lo[i], hi[i]] of y searched for each row i of x.
// Invariants (checked by the callers' construction): lo[0] = 0,
// hi[n - 1] = m - 1, lo and hi non-decreasing, lo[i + 1] <= hi[i] + 1, so a
// warping path through the window always exists.
struct Window {
  std::vector<int> lo;
  std::vector<int> hi;
};

absl::Status CheckSequence(const Sequence& s, const char* name) {
  if (s.rows() == 0) {
    return absl::InvalidArgumentError(absl::StrCat("DTW: ", name, " is empty"));
  }
  if (s.rows() > kMaxDtwFrames) {
    return absl::InvalidArgumentError(
        absl::StrCat("DTW: ", name, " has ", s.rows(), " frames, more than ",
                     kMaxDtwFrames));
  }
  for (Eigen::Index f = 0; f < s.rows(); ++f) {
    if (!s.row(f).allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("DTW: ", name, " frame ", f, " is not finite"));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckPair(const Sequence& x, const Sequence& y) {
  if (absl::Status s = CheckSequence(x, "first sequence"); !s.ok()) return s;
  if (absl::Status s = CheckSequence(y, "second sequence"); !s.ok()) return s;
  if (x.cols() == 0 || x.cols() != y.cols()) {
    return absl::InvalidArgumentError(
        absl::StrCat("DTW: sequences have ", x.cols(), " and ", y.cols(),
                     " dimensions; need the same non-zero number"));
  }
  return absl::OkStatus();
}

int64_t WindowCells(const Window& w) {
  int64_t cells = 0;
  for (size_t i = 0; i < w.lo.size(); ++i) cells += w.hi[i] - w.lo[i] + 1;
  return cells;
}

// Constrained DTW over `w`. Cells of row i are stored contiguously from
// offset[i]; `from` records the chosen predecessor for the backtrack.
absl::StatusOr<DtwResult> WindowedDtw(const Sequence& x, const Sequence& y,
                                      const Window& w) {
  const int n = static_cast<int>(x.rows());
  const int m = static_cast<int>(y.rows());
  const int64_t cells = WindowCells(w);
  if (cells > kMaxDtwCells) {
    return absl::InvalidArgumentError(
        absl::StrCat("DTW: alignment of ", n, " x ", m, " frames needs ", cells,
                     " cells, more than ", kMaxDtwCells));
  }
  enum : uint8_t { kStart, kUp, kLeft, kDiagonal };
  constexpr double kInf = std::numeric_limits<double>::infinity();
  std::vector<int64_t> offset(n + 1, 0);
  for (int i = 0; i < n; ++i) offset[i + 1] = offset[i] + w.hi[i] - w.lo[i] + 1;
  std::vector<double> cost(cells, kInf);
  std::vector<uint8_t> from(cells, kStart);

  auto at = [&](int i, int j) -> double {
    if (i < 0 || j < w.lo[i] || j > w.hi[i]) return kInf;
    return cost[offset[i] + (j - w.lo[i])];
  };
  for (int i = 0; i < n; ++i) {
    for (int j = w.lo[i]; j <= w.hi[i]; ++j) {
      const double d = (x.row(i) - y.row(j)).norm();
      const int64_t c = offset[i] + (j - w.lo[i]);
      if (i == 0 && j == 0) {
        cost[c] = d;
        continue;
      }
      double best = at(i - 1, j);
      uint8_t step = kUp;
      if (const double left = at(i, j - 1); left < best) {
        best = left;
        step = kLeft;
      }
      if (const double diagonal = at(i - 1, j - 1); diagonal < best) {
        best = diagonal;
        step = kDiagonal;
      }
      cost[c] = best + d;
      from[c] = step;
    }
  }
  DtwResult result;
  result.distance = at(n - 1, m - 1);
  if (!std::isfinite(result.distance)) {
    // Unreachable with a window that keeps the invariants and finite inputs.
    return absl::InternalError(absl::StrCat(
        "DTW: no warping path through the window (", n, " x ", m, " frames)"));
  }
  result.path.reserve(n + m);
  int i = n - 1, j = m - 1;
  while (true) {
    result.path.emplace_back(i, j);
    const uint8_t step = from[offset[i] + (j - w.lo[i])];
    if (step == kStart) break;
    if (step != kLeft) --i;
    if (step != kUp) --j;
  }
  std::reverse(result.path.begin(), result.path.end());
  return result;
}

Window FullWindow(int n, int m) {
  return Window{std::vector<int>(n, 0), std::vector<int>(n, m - 1)};
}

// Mean of consecutive frame pairs; an odd last frame is dropped.
Eigen::MatrixXd ReduceByHalf(const Sequence& s) {
  const Eigen::Index half = s.rows() / 2;
  Eigen::MatrixXd out(half, s.cols());
  for (Eigen::Index i = 0; i < half; ++i) {
    out.row(i) = 0.5 * (s.row(2 * i) + s.row(2 * i + 1));
  }
  return out;
}

// The coarse path widened by `radius` coarse cells in both directions and
// projected to n x m. A coarse path is monotone and connected, so the
// widened cells of coarse row ci span the columns from the first column of
// path row ci - radius to the last column of path row ci + radius.
Window ExpandWindow(const std::vector<std::pair<int, int>>& coarse_path, int n,
                    int m, int radius) {
  const int coarse_rows = coarse_path.back().first + 1;
  std::vector<int> first(coarse_rows, std::numeric_limits<int>::max());
  std::vector<int> last(coarse_rows, std::numeric_limits<int>::min());
  for (const auto& [pi, pj] : coarse_path) {
    first[pi] = std::min(first[pi], pj);
    last[pi] = std::max(last[pi], pj);
  }
  const int64_t rows = int64_t{coarse_rows} + radius;
  Window w{std::vector<int>(n), std::vector<int>(n)};
  for (int i = 0; i < n; ++i) {
    const int ci = i / 2;
    if (ci < rows) {
      const int64_t clo = int64_t{first[std::max(0, ci - radius)]} - radius;
      const int64_t chi =
          int64_t{
              last[std::min<int64_t>(coarse_rows - 1, int64_t{ci} + radius)]} +
          radius;
      w.lo[i] = static_cast<int>(std::clamp<int64_t>(2 * clo, 0, m - 1));
      w.hi[i] = static_cast<int>(std::clamp<int64_t>(2 * chi + 1, 0, m - 1));
    } else {
      // Only with radius 0 and an odd n: the last row is not projected.
      w.lo[i] = i > 0 ? w.lo[i - 1] : 0;
      w.hi[i] = m - 1;
    }
  }
  // Radius 0 with an odd m leaves the last column unprojected; these keep
  // the window's invariants and change nothing for radius >= 1.
  w.lo[0] = 0;
  w.hi[n - 1] = m - 1;
  for (int i = 1; i < n; ++i) {
    w.hi[i] = std::max(w.hi[i], w.hi[i - 1]);
    w.lo[i] = std::clamp(w.lo[i], w.lo[i - 1], w.hi[i - 1] + 1);
  }
  return w;
}

absl::StatusOr<DtwResult> FastDtwRecursive(const Sequence& x, const Sequence& y,
                                           int radius) {
  const int n = static_cast<int>(x.rows());
  const int m = static_cast<int>(y.rows());
  const int min_size = radius + 2;
  if (n < min_size || m < min_size) return WindowedDtw(x, y, FullWindow(n, m));
  const Eigen::MatrixXd coarse_x = ReduceByHalf(x);
  const Eigen::MatrixXd coarse_y = ReduceByHalf(y);
  absl::StatusOr<DtwResult> coarse =
      FastDtwRecursive(coarse_x, coarse_y, radius);
  if (!coarse.ok()) return coarse.status();
  return WindowedDtw(x, y, ExpandWindow(coarse->path, n, m, radius));
}

}  // namespace

absl::StatusOr<DtwResult> Dtw(const Sequence& x, const Sequence& y) {
  if (absl::Status s = CheckPair(x, y); !s.ok()) return s;
  if (x.rows() * y.rows() > kMaxDtwCells) {
    return absl::InvalidArgumentError(absl::StrCat(
        "DTW: exact alignment of ", x.rows(), " x ", y.rows(),
        " frames needs more than ", kMaxDtwCells, " cells; use FastDtw"));
  }
  return WindowedDtw(
      x, y, FullWindow(static_cast<int>(x.rows()), static_cast<int>(y.rows())));
}

absl::StatusOr<DtwResult> FastDtw(const Sequence& x, const Sequence& y,
                                  int radius) {
  if (radius < 0 || radius > kMaxDtwFrames) {
    return absl::InvalidArgumentError(absl::StrCat(
        "FastDTW: radius ", radius, " is outside 0..", kMaxDtwFrames));
  }
  if (absl::Status s = CheckPair(x, y); !s.ok()) return s;
  return FastDtwRecursive(x, y, radius);
}

}  // namespace gestyle::eval
