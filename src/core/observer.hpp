// The steady-gain observer's step of coopctl/control/observer.py (StateObserver.estimate
// once its gain has converged), compiled: one call instead of some ten numpy products.
//   z_s  = A^(k_s - k) z + the inputs' terms B u_j, j = k .. k_s - 1   (to the sample)
//   z_s += M (y - y0 - C z_s - D u_{k_s - 1})                          (the correction)
//   z_n  = A^(k_n - k_s) z_s + B u_j, j = k_s .. k_n - 1               (to the present)
// with the products in the order the Python loop takes them (z <- A z + B u, a tick at
// a time).
#pragma once

#include <Eigen/Core>

namespace coopctl {

class LinearObserver {
 public:
  // A (nz, nz), B (nz, a), C (ny, nz), D (ny, a), M (nz, ny), y0 (ny).
  LinearObserver(Eigen::MatrixXd A, Eigen::MatrixXd B, Eigen::MatrixXd C, Eigen::MatrixXd D,
                 Eigen::MatrixXd M, Eigen::VectorXd y0);
  // z: the estimate at tick k (nz); inputs: the torque deviations of ticks k .. k_n - 1,
  // one row of a after another; pre = k_s - k >= 1; u_corr: tick k_s - 1's input (a);
  // y: the readings (ny).  Writes the corrected estimate at k_s into z_s and its
  // prediction to k_n into z_n.
  void step(const Eigen::Ref<const Eigen::VectorXd>& z,
            const Eigen::Ref<const Eigen::VectorXd>& inputs, int pre,
            const Eigen::Ref<const Eigen::VectorXd>& u_corr,
            const Eigen::Ref<const Eigen::VectorXd>& y, Eigen::Ref<Eigen::VectorXd> z_s,
            Eigen::Ref<Eigen::VectorXd> z_n) const;
  int nz() const { return static_cast<int>(A_.rows()); }
  int n_inputs() const { return static_cast<int>(B_.cols()); }
  int ny() const { return static_cast<int>(C_.rows()); }

 private:
  Eigen::MatrixXd A_, B_, C_, D_, M_;
  Eigen::VectorXd y0_;
};

}  // namespace coopctl
