// A modal flexible body (coopctl/model/objects/flexible.py, evaluation "fast"): its
// mass matrix and bias in world axes from the precomputed inertia invariants
// (coopctl/model/objects/invariants.py), and its node grasps' maps.
//
// Body axes, nu_b = [v_b; W; qd_e]: M_b(q) is affine-quadratic in q through the
// invariants (M_Omega,v = A0 + sum_j q_j A1_j, M_OmegaOmega = M_oo0 - sum_j q_j (G0 +
// G0^T)_j - sum_ij q_i q_j G1_ij + sum_j q_j (H1 + H1^T)_j, M_Omega,e = B0 + sum_j q_j
// B1_j), and the bias is Mdot nu - [0; dT/dq] + the Lagrangian's ad* terms; world axes
// by Rb = diag(R, R, I); gravity, K q + D qd added.  The same operations as the Python
// model, in C++.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace coopctl {

// The cross-product matrix [v]x (so that [v]x w = v x w), used across the core.
inline Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0.0, -v(2), v(1), v(2), 0.0, -v(0), -v(1), v(0), 0.0;
  return s;
}

struct FlexibleObject {
  int n = 0;                     // elastic coordinates N
  double mass = 0.0;             // [kg]
  Eigen::Vector3d s0;            // first moment at rest [kg m], R_p axes
  Eigen::MatrixXd Mve;           // (3, N)
  Eigen::Matrix3d A0, M_oo0;
  Eigen::MatrixXd A1_r, sym_r, h1s_r, G1_r;  // (N, 9), (N, 9), (N, 9), (N*N, 9)
  Eigen::MatrixXd B0, B1_r;      // (3, N), (N, 3N)
  Eigen::MatrixXd M_template;    // (6+N, 6+N)
  Eigen::MatrixXd h1s_m_sym;     // (3N, 3): row 3j+a, column b
  Eigen::MatrixXd g1s_t;         // (9N, N)
  Eigen::MatrixXd D_template;    // (3N, 6+N): row 3j+a
  Eigen::MatrixXd W_template;    // (6+N, 6)
  Eigen::MatrixXd K, D;          // (N, N)
  Eigen::Vector3d gravity;
  // Per grasp: its node's rest position X_k (R_p) and shapes Phi_d(k), Phi_r(k) (3, N).
  std::vector<Eigen::Vector3d> X;
  std::vector<Eigen::MatrixXd> Pd, Pr;
  // Derived by prepare(): sum_ij q_i q_j G1_ij over i <= j, with S_ii = G1_ii and
  // S_ij = G1_ij + G1_ji (i < j): (N (N + 1) / 2, 9), half the products of G1_r.
  Eigen::MatrixXd G1h_r;

  // Derive G1h_r from G1_r (once, after the invariants are set).
  void prepare();

  // M_b and the body bias at q_e and nu_b (body axes); M_b alone when b is null.
  void body_terms(const Eigen::VectorXd& q, const Eigen::VectorXd& nu, Eigen::MatrixXd& m,
                  Eigen::VectorXd* b) const;
  // (M_o, b_o) in world axes [v; w; qd_e].
  void mass_and_bias(const Eigen::Matrix3d& R, const Eigen::Matrix<double, 6, 1>& tw6,
                     const Eigen::VectorXd& q, const Eigen::VectorXd& qd, Eigen::MatrixXd& m_w,
                     Eigen::VectorXd& b_w) const;
  // Grasp k's W_i (6+N, 6), h_i (6) and r_i (3), world axes.
  void grasp_map(int k, const Eigen::Matrix3d& R, const Eigen::Matrix<double, 6, 1>& tw6,
                 const Eigen::VectorXd& q, const Eigen::VectorXd& qd, Eigen::MatrixXd& w,
                 Eigen::VectorXd& h, Eigen::Vector3d& r) const;
};

}  // namespace coopctl
