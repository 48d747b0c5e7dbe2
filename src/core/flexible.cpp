// A modal flexible body's terms (flexible.hpp; coopctl/model/objects/flexible.py).
#include "flexible.hpp"

#include <Eigen/Geometry>  // cross products

namespace coopctl {

namespace {

using Eigen::Matrix3d;
using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;

// A 3 x 3 matrix from a row-major 9-vector (numpy's reshape(3, 3)).
Matrix3d mat9(const VectorXd& v) {
  Matrix3d m;
  m << v(0), v(1), v(2), v(3), v(4), v(5), v(6), v(7), v(8);
  return m;
}

}  // namespace

void FlexibleObject::prepare() {
  const int nm = n;
  G1h_r.resize(nm * (nm + 1) / 2, 9);
  int row = 0;
  for (int i = 0; i < nm; ++i)
    for (int j = i; j < nm; ++j, ++row) {
      G1h_r.row(row) = G1_r.row(i * nm + j);
      if (j != i) G1h_r.row(row) += G1_r.row(j * nm + i);
    }
}

void FlexibleObject::body_terms(const VectorXd& q, const VectorXd& nu, MatrixXd& m,
                                VectorXd* bias) const {
  const int nm = n;
  VectorXd qq(nm * (nm + 1) / 2);
  for (int i = 0, row = 0; i < nm; ++i)
    for (int j = i; j < nm; ++j, ++row) qq(row) = q(i) * q(j);
  const Matrix3d m_vo = mat9(A1_r.transpose() * q) + A0;
  const Matrix3d m_oo = M_oo0 - mat9(sym_r.transpose() * q) - mat9(G1h_r.transpose() * qq) +
                        mat9(h1s_r.transpose() * q);
  const VectorXd b1q = B1_r.transpose() * q;  // (3N), row-major (3, N)
  MatrixXd m_oe = B0;
  for (int a = 0; a < 3; ++a)
    for (int j = 0; j < nm; ++j) m_oe(a, j) += b1q(a * nm + j);
  m = M_template;
  m.block<3, 3>(3, 0) = m_vo;
  m.block<3, 3>(0, 3) = m_vo.transpose();
  m.block<3, 3>(3, 3) = 0.5 * (m_oo + m_oo.transpose());
  m.block(3, 6, 3, nm) = m_oe;
  m.block(6, 3, nm, 3) = m_oe.transpose();
  if (bias == nullptr) return;
  VectorXd& b = *bias;
  // dM/dq_j lives in the Omega rows: D_j = [A1_j, dM_OO_j, B1_j] (3, 6+N).
  // D = D_template with its Omega columns (3-5, zero in the template) set to d_oo.
  const VectorXd g1q = g1s_t * q;  // (9N)
  MatrixXd d_oo(3 * nm, 3);
  for (int j = 0; j < nm; ++j)
    for (int a = 0; a < 3; ++a)
      for (int c = 0; c < 3; ++c)
        d_oo(3 * j + a, c) = h1s_m_sym(3 * j + a, c) - g1q(9 * j + 3 * a + c);
  const VectorXd eta = nu.tail(nm);
  const Vector3d w_b = nu.segment<3>(3);
  const Vector3d v_b = nu.head<3>();
  const VectorXd doo_w = d_oo * w_b;  // (3N)
  VectorXd dnu = doo_w;               // D nu (3N): row 3j+a
  dnu.noalias() += D_template * nu;
  VectorXd coef(3 * nm);
  for (int j = 0; j < nm; ++j)
    for (int a = 0; a < 3; ++a) coef(3 * j + a) = eta(j) * w_b(a);
  VectorXd mdot_nu = D_template.transpose() * coef;  // D^T coef
  mdot_nu.segment<3>(3).noalias() += d_oo.transpose() * coef;
  Vector3d e_dnu = Vector3d::Zero(), e_doo = Vector3d::Zero();
  VectorXd dtdq(nm);
  for (int j = 0; j < nm; ++j) {
    const Vector3d dj = dnu.segment<3>(3 * j);
    const Vector3d oj = doo_w.segment<3>(3 * j);
    e_dnu += eta(j) * dj;
    e_doo += eta(j) * oj;
    dtdq(j) = dj.dot(w_b) - 0.5 * oj.dot(w_b);
  }
  mdot_nu.segment<3>(3) += e_dnu - e_doo;
  // The Lagrangian's ad* terms (FlexibleBody._assemble_bias).
  const VectorXd h = m * nu;
  b = mdot_nu;
  b.tail(nm) -= dtdq;
  b.head<3>() += w_b.cross(Vector3d(h.head<3>()));
  b.segment<3>(3) += w_b.cross(Vector3d(h.segment<3>(3))) + v_b.cross(Vector3d(h.head<3>()));
}

void FlexibleObject::mass_and_bias(const Matrix3d& R, const Eigen::Matrix<double, 6, 1>& tw6,
                                   const VectorXd& q, const VectorXd& qd, MatrixXd& m_w,
                                   VectorXd& b_w) const {
  const int nm = n;
  VectorXd nu_b(6 + nm);
  nu_b.head<3>() = R.transpose() * tw6.head<3>();
  nu_b.segment<3>(3) = R.transpose() * tw6.tail<3>();
  nu_b.tail(nm) = qd;
  MatrixXd m_b;
  VectorXd b_b;
  body_terms(q, nu_b, m_b, &b_b);
  m_w = m_b;
  m_w.topRows<3>() = R * m_b.topRows<3>();
  m_w.middleRows<3>(3) = R * m_b.middleRows<3>(3);
  m_w.leftCols<3>() = m_w.leftCols<3>() * R.transpose();
  m_w.middleCols<3>(3) = m_w.middleCols<3>(3) * R.transpose();
  // Gravity in body axes.
  const Vector3d g_b = R.transpose() * gravity;
  const Vector3d s = s0 + Mve * q;
  b_b.head<3>() -= mass * g_b;
  b_b.segment<3>(3) -= s.cross(g_b);
  b_b.tail(nm) -= Mve.transpose() * g_b;
  b_b.tail(nm) += K * q + D * qd;
  VectorXd corr = VectorXd::Zero(6 + nm);
  corr.head<3>() = Vector3d(nu_b.segment<3>(3)).cross(Vector3d(nu_b.head<3>()));
  b_b -= m_b * corr;
  b_w.resize(6 + nm);
  b_w.head<3>() = R * b_b.head<3>();
  b_w.segment<3>(3) = R * b_b.segment<3>(3);
  b_w.tail(nm) = b_b.tail(nm);
}

void FlexibleObject::grasp_map(int k, const Matrix3d& R, const Eigen::Matrix<double, 6, 1>& tw6,
                               const VectorXd& q, const VectorXd& qd, MatrixXd& w, VectorXd& h,
                               Vector3d& r) const {
  const std::size_t i = static_cast<std::size_t>(k);
  r = R * (X[i] + Pd[i] * q);
  const MatrixXd rpd = R * Pd[i], rpr = R * Pr[i];
  w = W_template;
  w.block<3, 3>(3, 0) = skew(r);
  w.block(6, 0, n, 3) = rpd.transpose();
  w.block(6, 3, n, 3) = rpr.transpose();
  const Vector3d ud = rpd * qd, ur = rpr * qd;
  const Vector3d om = tw6.tail<3>();
  // h_i = [w x (w x r) + 2 w x ud; w x ur] (flexible.py: grasp_bias).
  const Vector3d c = om.cross(r);
  h.resize(6);
  h.head<3>() = om.cross(c) + 2.0 * om.cross(ud);
  h.tail<3>() = om.cross(ur);
}

}  // namespace coopctl
