// Helpers shared by the trainer tests: conversions between libtorch tensors
// and core's Eigen matrices, and bundled clips at the model rate.
#ifndef GESTYLE_TESTS_TRAIN_TRAIN_TESTING_H_
#define GESTYLE_TESTS_TRAIN_TRAIN_TESTING_H_

#include <torch/torch.h>

#include <string>

#include "Eigen/Core"
#include "gestyle/model/config.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/motion.h"
#include "gestyle/motion/resample.h"
#include "gtest/gtest.h"
#include "testing/data.h"

namespace gestyle::train::testing {

// [C, T] tensor (channels x time) <-> column-major C x T matrix.
inline Eigen::MatrixXf ChannelsToEigen(const torch::Tensor& t) {
  const torch::Tensor c = t.detach().contiguous();
  return Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic,
                                        Eigen::RowMajor>>(c.data_ptr<float>(),
                                                          c.size(0), c.size(1));
}
inline torch::Tensor EigenToChannels(const Eigen::MatrixXf& m) {
  return torch::from_blob(const_cast<float*>(m.data()), {m.cols(), m.rows()},
                          torch::kFloat32)
      .t()
      .contiguous();
}
// [N, 64] token rows <-> 64 x N matrix (token n = column n).
inline Eigen::MatrixXf RowsToEigen(const torch::Tensor& t) {
  return ChannelsToEigen(t.t());
}
inline torch::Tensor EigenToRows(const Eigen::MatrixXf& m) {
  return EigenToChannels(m).t().contiguous();
}

inline float MaxAbsDiff(const Eigen::MatrixXf& a, const Eigen::MatrixXf& b) {
  EXPECT_EQ(a.rows(), b.rows());
  EXPECT_EQ(a.cols(), b.cols());
  if (a.rows() != b.rows() || a.cols() != b.cols()) return 1e30f;
  return (a - b).cwiseAbs().maxCoeff();
}

// A bundled clip ("bye_normal_001") resampled to the model rate.
inline motion::Motion BundledMotion(const std::string& name) {
  absl::StatusOr<motion::Motion> m =
      motion::ReadBvhFile(gestyle::testing::BundledClip(name).string());
  EXPECT_TRUE(m.ok()) << m.status();
  absl::StatusOr<motion::Motion> r = motion::Resample(*m, model::kModelFps);
  EXPECT_TRUE(r.ok()) << r.status();
  return *std::move(r);
}

}  // namespace gestyle::train::testing

#endif  // GESTYLE_TESTS_TRAIN_TRAIN_TESTING_H_
