// The control tick's model part, compiled: the encoders' state fit and the
// internal-wrench projector.
//
// The same algorithms as coopctl/control/kinematic_estimate.py (KinematicEstimator)
// and coopctl/model/internal.py (internal_projector), whose docstrings give the maths:
//   - fit_state(): Gauss-Newton on the grasp frames' closure error, each step the
//     minimum-norm least-squares solution on the stacked rows W_i^T (an SVD with
//     numpy.linalg.lstsq's cut-off, eps * max(m, n) of the largest singular value),
//     then the twist and elastic rates by least squares of W_i^T nu = L_i^T J_i qd_i;
//   - internal_projector(): Y = E^+ (I - G^# G) with the virtual-body inverse
//     G^# = M_v G^T (G M_v G^T)^-1 and the named basis E of two full grasps.
// A case these do not cover, or a failure, returns a Status: the caller runs the
// Python code, whose errors name what failed.
#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <cmath>
#include <limits>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/spatial/explog.hpp>

#include "chain.hpp"

namespace coopctl {

namespace {

// numpy.linalg.lstsq(a, b, rcond=None): the minimum-norm solution, singular values
// below eps * max(m, n) times the largest treated as zero.
//
// Where a (m >= n) has full column rank by a wide margin, that solution is the unique
// least-squares one, which a column-pivoted QR gives at a fraction of the SVD's cost.
// With column pivoting sigma_min >= 3 |R_nn| / sqrt(4^n + 6n - 1) (Faddeev,
// Kublanovskaya and Faddeeva; Higham, Accuracy and Stability of Numerical Algorithms,
// ch. 19) and sigma_max <= ||R||_F <= n |R_00|, so every |R_jj| above 1e-9 |R_00|
// puts sigma_min / sigma_max above 2.9e-13 for n <= 10: far above the cut-off
// eps * max(m, n) (6.7e-15 at m = 30).  Any other a goes to the SVD.
// The QR of lstsq in a matrix type M: true and x where the rank test passes.
template <class M>
bool qr_solve(const MatrixXd& a, const VectorXd& b, VectorXd& x) {
  const Eigen::ColPivHouseholderQR<M> qr{M(a)};
  const auto r = qr.matrixR().diagonal().cwiseAbs();
  if (!(r(0) > 0.0 && r.minCoeff() > 1e-9 * r(0) && std::isfinite(r(0)))) return false;
  using V = Eigen::Matrix<double, M::RowsAtCompileTime, 1, 0, M::MaxRowsAtCompileTime, 1>;
  x = qr.solve(V(b));
  return true;
}

VectorXd lstsq(const MatrixXd& a, const VectorXd& b) {
  if (a.rows() >= a.cols() && a.cols() > 0 && a.cols() <= 10 && a.rows() <= 30) {
    VectorXd x;
    // A rigid object's fit (at most two full spatial grasps on 6 coordinates) in
    // storage of fixed capacity, without heap allocations.
    using Fit = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 12, 6>;
    const bool ok = a.rows() <= 12 && a.cols() <= 6 ? qr_solve<Fit>(a, b, x)
                                                    : qr_solve<MatrixXd>(a, b, x);
    if (ok) return x;
  }
  Eigen::JacobiSVD<MatrixXd> svd(a, Eigen::ComputeThinU | Eigen::ComputeThinV);
  svd.setThreshold(std::numeric_limits<double>::epsilon() *
                   static_cast<double>(std::max(a.rows(), a.cols())));
  return svd.solve(b);
}

}  // namespace

void Chain::grasp_frame(int k, const Mat3& rotation, const VectorXd& q_e, MatrixXd& w6,
                        Vec3& r, Mat3& grot) const {
  const std::size_t i = static_cast<std::size_t>(k);
  VectorXd h6;
  if (rigid_) {
    rigid_grasp(k, rotation, Vec6::Zero(), w6, h6, r);
    grot = rotation * grasp_rotation_[i];
  } else {
    flex_.grasp_map(k, rotation, Vec6::Zero(), q_e, VectorXd::Zero(n_elastic_), w6, h6, r);
    grot = rotation * pinocchio::exp3(Vec3(flex_.Pr[i] * q_e)) * grasp_rotation_[i];
  }
}

int Chain::fit_state(const std::vector<VectorXd>& q, const std::vector<VectorXd>& qd,
                     const std::vector<int>& pose_grasps, const std::vector<int>& rate_grasps,
                     const Mat3& rotation, const Vec3& position, double heading,
                     const VectorXd& q_e, const VectorXd& nu, double tolerance,
                     int max_iterations, Fit& out) {
  if (!closure_set_) throw std::logic_error("no closure set");
  const int d = dim_, nm = n_elastic_, n = d + nm;
  if (q.size() != arms_.size() || qd.size() != arms_.size())
    throw std::invalid_argument("one joint vector per arm");
  if (q_e.size() != nm || nu.size() != n) throw std::invalid_argument("q_e or nu of the wrong size");
  for (std::size_t a = 0; a < arms_.size(); ++a)
    if (q[a].size() != arms_[a].model.nq || qd[a].size() != arms_[a].model.nv)
      throw std::invalid_argument("arm joint vector of the wrong size");
  for (const std::vector<int>* set : {&pose_grasps, &rate_grasps})
    for (int k : *set)
      if (k < 0 || k >= n_grasps()) throw std::invalid_argument("grasp index out of range");
  if (pose_grasps.empty()) throw std::invalid_argument("no grasp to fit");
  // The grasp frames the encoders give (Arm.grasp_placement).
  std::vector<pinocchio::SE3> target(static_cast<std::size_t>(n_grasps()));
  int m = 0;
  for (int k : pose_grasps) {
    ArmCore& arm = arms_[static_cast<std::size_t>(grasp_arm_[static_cast<std::size_t>(k)])];
    pinocchio::forwardKinematics(arm.model, arm.data, q[static_cast<std::size_t>(k)]);
    pinocchio::updateFramePlacement(arm.model, arm.data, arm.frame);
    target[static_cast<std::size_t>(k)] = arm.data.oMf[arm.frame];
    m += static_cast<int>(grasp_rows_[static_cast<std::size_t>(k)].size());
  }
  MatrixXd rows(m, n), w6;
  VectorXd err(m);
  Vec6 e6;
  Vec3 r;
  Mat3 grot, rot = rotation;
  Vec3 pos = position;
  double theta = heading;
  if (d == 3) {  // Pose.of((x, y, theta)): Rz(theta), z = 0
    const double c = std::cos(theta), s = std::sin(theta);
    rot << c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0;
    pos(2) = 0.0;
  }
  VectorXd qe = q_e;
  // The stacked rows W_i^T (c_i, d + N) of the grasps in `set` at (rot, qe), and with
  // `err` the closure errors (arm's frame minus the object's).
  auto stack = [&](const std::vector<int>& set, MatrixXd& out_rows, VectorXd* out_err) {
    int off = 0;
    for (int k : set) {
      const VectorXi& gr = grasp_rows_[static_cast<std::size_t>(k)];
      grasp_frame(k, rot, qe, w6, r, grot);
      if (out_err != nullptr) {
        const pinocchio::SE3& t = target[static_cast<std::size_t>(k)];
        e6.head<3>() = t.translation() - (pos + r);
        e6.tail<3>() = pinocchio::log3(Mat3(t.rotation() * grot.transpose()));
      }
      for (int i = 0; i < gr.size(); ++i) {
        if (out_err != nullptr) (*out_err)(off + i) = e6(gr(i));
        for (int j = 0; j < n; ++j) out_rows(off + i, j) = w6(nu_rows_(j), gr(i));
      }
      off += static_cast<int>(gr.size());
    }
  };
  double step = std::numeric_limits<double>::infinity();
  int it = 1;
  for (; it <= max_iterations; ++it) {
    stack(pose_grasps, rows, &err);
    const VectorXd delta = lstsq(rows, err);
    // Pose.retract: a planar heading advances exactly, a rotation by exp3.
    const Vec6 xi6 = twist_6d(delta.head(d));
    pos += xi6.head<3>();
    if (d == 3) {
      theta += xi6(5);
      const double c = std::cos(theta), s = std::sin(theta);
      rot << c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0;
    } else {
      rot = Mat3(pinocchio::exp3(Vec3(xi6.tail<3>())) * rot);
    }
    qe += delta.tail(nm);
    step = delta.norm();
    if (step < tolerance) break;
    if (!std::isfinite(step)) return kNotFinite;
  }
  if (it > max_iterations) return kNoConvergence;
  out.iterations = it;
  out.rotation = rot;
  out.position = pos;
  out.heading = theta;
  out.q_e = qe;
  out.nu = nu;
  if (!rate_grasps.empty()) {
    int m2 = 0;
    for (int k : rate_grasps) m2 += static_cast<int>(grasp_rows_[static_cast<std::size_t>(k)].size());
    MatrixXd rows2(m2, n);
    VectorXd measured(m2);
    int off = 0;
    for (int k : rate_grasps) {
      const std::size_t i = static_cast<std::size_t>(k);
      ArmCore& arm = arms_[static_cast<std::size_t>(grasp_arm_[i])];
      pinocchio::computeJointJacobians(arm.model, arm.data, q[i]);
      arm.J6.setZero(6, arm.model.nv);
      pinocchio::getFrameJacobian(arm.model, arm.data, arm.frame,
                                  pinocchio::LOCAL_WORLD_ALIGNED, arm.J6);
      const Vec6 v6 = arm.J6 * qd[i];
      const VectorXi& gr = grasp_rows_[i];
      for (int j = 0; j < gr.size(); ++j) measured(off + j) = v6(gr(j));
      off += static_cast<int>(gr.size());
    }
    stack(rate_grasps, rows2, nullptr);
    out.nu += lstsq(rows2, VectorXd(measured - rows2 * nu));
  }
  if (!out.nu.allFinite() || !out.q_e.allFinite()) return kNotFinite;
  // As state_at checks a spatial pose's rotation (exp3 steps keep it one to round-off).
  if (d == 6 && !is_rotation(out.rotation)) return kNotRotation;
  return close(out.rotation, out.position, VectorXd(out.nu.head(d)), out.q_e,
               VectorXd(out.nu.tail(nm)), q, out.arms);
}

void Chain::set_internal(std::vector<MatrixXd> selections, std::vector<double> shares) {
  if (static_cast<int>(selections.size()) != n_grasps() ||
      static_cast<int>(shares.size()) != n_grasps())
    throw std::invalid_argument("one selection and one share per grasp");
  for (int k = 0; k < n_grasps(); ++k) {
    const MatrixXd& sel = selections[static_cast<std::size_t>(k)];
    if (sel.rows() != dim_ ||
        sel.cols() != grasp_rows_[static_cast<std::size_t>(k)].size())
      throw std::invalid_argument("selection L_i must be (d, c_i)");
  }
  selections_ = std::move(selections);
  shares_ = std::move(shares);
  internal_set_ = true;
}

bool Chain::has_internal() const {
  // internal.py's analytic basis: a rigid object held by two full grasps.
  if (!internal_set_ || !rigid_ || n_elastic_ != 0 || n_grasps() != 2) return false;
  for (const MatrixXd& sel : selections_)
    if (sel.cols() != dim_) return false;
  return true;
}

int Chain::internal_projector(const Mat3& rotation, const Vec3& position,
                              const std::vector<Vec3>& points, MatrixXd& y) const {
  if (!has_internal()) throw std::logic_error("no internal split here");
  if (static_cast<int>(points.size()) != n_grasps())
    throw std::invalid_argument("one point per grasp");
  const int d = dim_;
  if (!rotation.allFinite() || !position.allFinite() || !points[0].allFinite() ||
      !points[1].allFinite())
    return kNotFinite;
  // Two full grasps (has_internal): c = 2d components and k = d internal directions,
  // so every size is fixed by d.
  if (dim_ == 3) return projector<3>(rotation, position, points, y);
  if (dim_ == 6) return projector<6>(rotation, position, points, y);
  throw std::logic_error("a task of dimension 3 or 6");
}

template <int D>
int Chain::projector(const Mat3& rotation, const Vec3& position,
                     const std::vector<Vec3>& points, MatrixXd& y) const {
  constexpr int C = 2 * D;
  using MatD = Eigen::Matrix<double, D, D>;
  using MatDC = Eigen::Matrix<double, D, C>;
  using MatCD = Eigen::Matrix<double, C, D>;
  using MatC = Eigen::Matrix<double, C, C>;
  // M_p: the object's rigid spatial inertia about R_p's origin (objects/rigid.py).
  const Vec3 c = rotation * com_;
  const Mat3 cx = skew(c);
  const Mat3 ic = rotation * inertia_ * rotation.transpose();
  Mat6 m6;
  m6.topLeftCorner<3, 3>() = mass_ * Mat3::Identity();
  m6.topRightCorner<3, 3>() = -mass_ * cx;
  m6.bottomLeftCorner<3, 3>() = mass_ * cx;
  m6.bottomRightCorner<3, 3>() = ic - mass_ * cx * cx;
  MatD mp;
  for (int i = 0; i < D; ++i)
    for (int j = 0; j < D; ++j) mp(i, j) = m6(nu_rows_(i), nu_rows_(j));
  // Per grasp at its point: the transport S_ip (task block of W_i^T), G's columns
  // W_i's (task rows, grasp rows) block, and the virtual body's inertia.
  MatDC g_mat, g;
  MatC m_v = MatC::Zero();
  Mat6 w6;
  for (int k = 0; k < 2; ++k) {
    const std::size_t i = static_cast<std::size_t>(k);
    const VectorXi& gr = grasp_rows_[i];
    const int off = k * D;
    w6.setIdentity();
    w6.bottomLeftCorner<3, 3>() = skew(Vec3(points[i] - position));
    MatD s;
    for (int a = 0; a < D; ++a)
      for (int b = 0; b < D; ++b) s(a, b) = w6(nu_rows_(b), nu_rows_(a));
    for (int a = 0; a < D; ++a)
      for (int j = 0; j < D; ++j) g_mat(a, off + j) = w6(nu_rows_(a), gr(j));
    const MatD s_inv = s.inverse();
    const MatD sel = selections_[i];
    m_v.template block<D, D>(off, off) =
        shares_[i] * sel.transpose() * (s_inv.transpose() * mp * s_inv) * sel;
    g.template middleCols<D>(off) = s.transpose() * sel;
  }
  const MatDC gmv = g * m_v;
  MatD gmg = gmv * g.transpose();
  const double scale = gmg.cwiseAbs().maxCoeff();
  gmg = 0.5 * (gmg + gmg.transpose()).eval();
  Eigen::LLT<MatD> llt(gmg);
  if (llt.info() != Eigen::Success) return kSingular;
  const MatD lmat = llt.matrixL();
  const double min_diag = lmat.diagonal().cwiseAbs().minCoeff();
  if (!(min_diag * min_diag >= 1e-12 * scale)) return kSingular;
  const MatCD g_sharp = llt.solve(gmv).transpose();  // (c, d)
  // The named basis E (c, k): internal.py's _planar_two and _spatial_two.
  const Vec3 p1 = points[0], p2 = points[1];
  MatCD e = MatCD::Zero();
  if constexpr (D == 3) {
    const Eigen::Vector2d dv = (p2 - p1).head<2>();
    const double ell = dv.norm();
    if (!(ell > 1e-9)) return kUnsupported;
    const Eigen::Vector2d u = dv / ell, t(-u(1), u(0));
    e.template block<2, 1>(0, 0) = u;
    e.template block<2, 1>(3, 0) = -u;
    e.template block<2, 1>(0, 1) = t;
    e(2, 1) = ell / 2.0;
    e.template block<2, 1>(3, 1) = -t;
    e(5, 1) = ell / 2.0;
    e(2, 2) = 1.0;
    e(5, 2) = -1.0;
  } else {
    const Vec3 dv = p2 - p1;
    const double ell = dv.norm();
    if (!(ell > 1e-9)) return kUnsupported;
    const Vec3 u = dv / ell;
    Vec3 t1 = rotation.col(1) - rotation.col(1).dot(u) * u;
    if (t1.norm() < 1e-6) t1 = rotation.col(2) - rotation.col(2).dot(u) * u;
    t1 /= t1.norm();
    const Vec3 t2 = u.cross(t1);
    e.col(0) << u, Vec3::Zero(), -u, Vec3::Zero();
    int col = 1;
    for (const Vec3& t : {t1, t2}) {
      const Vec3 mo = 0.5 * ell * u.cross(t);
      e.col(col++) << t, mo, -t, mo;
    }
    for (const Vec3& ax : {u, t1, t2}) e.col(col++) << Vec3::Zero(), ax, Vec3::Zero(), -ax;
  }
  const MatC proj = MatC::Identity() - g_sharp * g_mat;
  y = (e.transpose() * e).partialPivLu().solve(e.transpose() * proj);
  return y.allFinite() ? kOk : kNotFinite;
}

}  // namespace coopctl
