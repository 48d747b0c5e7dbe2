// The steady-gain observer's step (observer.hpp).
#include "observer.hpp"

#include <stdexcept>
#include <utility>

namespace coopctl {

LinearObserver::LinearObserver(Eigen::MatrixXd A, Eigen::MatrixXd B, Eigen::MatrixXd C,
                               Eigen::MatrixXd D, Eigen::MatrixXd M, Eigen::VectorXd y0)
    : A_(std::move(A)), B_(std::move(B)), C_(std::move(C)), D_(std::move(D)),
      M_(std::move(M)), y0_(std::move(y0)) {
  const auto nz = A_.rows(), a = B_.cols(), ny = C_.rows();
  if (A_.cols() != nz || B_.rows() != nz || C_.cols() != nz || D_.rows() != ny ||
      D_.cols() != a || M_.rows() != nz || M_.cols() != ny || y0_.size() != ny)
    throw std::invalid_argument("observer matrices of inconsistent shapes");
}

void LinearObserver::step(const Eigen::Ref<const Eigen::VectorXd>& z,
                          const Eigen::Ref<const Eigen::VectorXd>& inputs, int pre,
                          const Eigen::Ref<const Eigen::VectorXd>& u_corr,
                          const Eigen::Ref<const Eigen::VectorXd>& y,
                          Eigen::Ref<Eigen::VectorXd> z_s, Eigen::Ref<Eigen::VectorXd> z_n) const {
  const Eigen::Index nz = A_.rows(), a = B_.cols();
  if (z.size() != nz || u_corr.size() != a || y.size() != C_.rows() || z_s.size() != nz ||
      z_n.size() != nz || inputs.size() % a != 0 || pre < 1 || pre > inputs.size() / a)
    throw std::invalid_argument("observer step of the wrong sizes");
  const Eigen::Index steps = inputs.size() / a;
  Eigen::VectorXd w = z, next(nz);
  for (Eigen::Index j = 0; j < pre; ++j) {
    next.noalias() = A_ * w;
    next.noalias() += B_ * inputs.segment(j * a, a);
    w.swap(next);
  }
  Eigen::VectorXd innovation = y - y0_;
  innovation.noalias() -= C_ * w;
  innovation.noalias() -= D_ * u_corr;
  w.noalias() += M_ * innovation;
  z_s = w;
  for (Eigen::Index j = pre; j < steps; ++j) {
    next.noalias() = A_ * w;
    next.noalias() += B_ * inputs.segment(j * a, a);
    w.swap(next);
  }
  z_n = w;
}

}  // namespace coopctl
