// The closed chain's terms and direct dynamics (chain.hpp gives the maths).
#include "chain.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <cmath>
#include <limits>
#include <type_traits>

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/serialization/model.hpp>

namespace coopctl {

namespace {

// The 1-norm (largest absolute column sum), as LAPACK's dlange("1").
template <class M>
double norm1(const M& a) { return a.cwiseAbs().colwise().sum().maxCoeff(); }

// A square block of N rows (N = Eigen::Dynamic: up to 6): fixed-size for N = 3 and 6,
// so that Eigen unrolls the LU and the products of the per-grasp kernels below.
template <int N>
using Block = std::conditional_t<N == Eigen::Dynamic, Small, Eigen::Matrix<double, N, N>>;
template <int N>
using BlockVec = std::conditional_t<N == Eigen::Dynamic, SmallVec, Eigen::Matrix<double, N, 1>>;

// J^-1 by partial-pivoting LU (numpy's inv), J square (c_i, c_i): arm_blocks' inverse.
template <int N>
Small lu_inverse(const Small& jac) {
  return Block<N>(jac).partialPivLu().inverse();
}

// One grasp's arm blocks from its square Jacobian rows J (c_i, m_i = c_i): J^-1 by
// partial-pivoting LU (numpy's inv), A_x = J^-T A J^-1 and c_x = J^-T c - A_x Jdot qd,
// A_x before its symmetrisation.
template <int N>
void arm_blocks(const Small& jac, const MatrixXd& a, const VectorXd& c, const SmallVec& jdot,
                Small& j_inv, Small& a_x, SmallVec& c_x) {
  const Block<N> ji = lu_inverse<N>(jac);
  const Block<N> jit = ji.transpose();
  const Block<N> ax = jit * Block<N>(a) * ji;
  c_x = jit * BlockVec<N>(c) - ax * BlockVec<N>(jdot);
  j_inv = ji;
  a_x = ax;
}

// One grasp's share of the system terms for a rigid object's R = d task rows, c_i = C
// components and a_i = A actuators, fixed-size so that Eigen unrolls the products:
// M_sys += W_L,i A_x,i W_L,i^T, b_sys += W_L,i (A_x,i h_L,i + c_x,i) and the columns
// W_s,i = W_L,i J_a,i^-T.  (terms() computes any other size in place.)
template <int R, int C, int A>
void system_block(Terms& t, int cs, int as) {
  using WL = Eigen::Matrix<double, R, C>;
  using JA = Eigen::Matrix<double, C, A>;
  using M = Eigen::Matrix<double, R, R>;
  using Vr = Eigen::Matrix<double, R, 1>;
  using Vc = Eigen::Matrix<double, C, 1>;
  const WL wl = t.W_L.block(0, cs, R, C);
  const Eigen::Matrix<double, C, C> ax = t.A_x.block(cs, cs, C, C);
  const WL wa = wl.lazyProduct(ax);
  t.M_sys.template topLeftCorner<R, R>() += M(wa.lazyProduct(wl.transpose()));
  const Vc g = ax * Vc(t.h_L.segment(cs, C)) + Vc(t.c_x.segment(cs, C));
  t.b_sys.template head<R>() += Vr(wl * g);
  const JA ja = t.Ja_invT.block(cs, as, C, A);
  t.W_s.block(0, as, R, A) = wl.lazyProduct(ja);
}

}  // namespace

Chain::Chain(const std::vector<std::string>& models, const std::vector<int>& frames,
             const std::vector<VectorXi>& actuated, const std::vector<int>& grasp_arm,
             const std::vector<VectorXi>& grasp_rows, const VectorXi& nu_rows, int dim,
             int n_elastic, double max_condition)
    : grasp_arm_(grasp_arm), grasp_rows_(grasp_rows), nu_rows_(nu_rows), dim_(dim),
      n_elastic_(n_elastic), max_condition_(max_condition) {
  if (models.size() != frames.size() || models.size() != actuated.size())
    throw std::invalid_argument("one model, frame and actuated list per arm");
  if (grasp_arm.size() != grasp_rows.size())
    throw std::invalid_argument("one arm index and row list per grasp");
  if (nu_rows.size() != dim + n_elastic)
    throw std::invalid_argument("nu_rows must have d + N entries");
  arms_.resize(models.size());
  for (std::size_t i = 0; i < models.size(); ++i) {
    ArmCore& a = arms_[i];
    a.model.loadFromString(models[i]);
    a.data = pinocchio::Data(a.model);
    a.frame = static_cast<pinocchio::FrameIndex>(frames[i]);
    for (int k = 0; k < actuated[i].size(); ++k) a.actuated.push_back(actuated[i](k));
  }
  comp_.push_back(0);
  act_.push_back(0);
  for (std::size_t k = 0; k < grasp_arm.size(); ++k) {
    const ArmCore& a = arms_.at(static_cast<std::size_t>(grasp_arm[k]));
    if (grasp_rows[k].size() != a.model.nv)
      throw std::invalid_argument("each grasp transmits as many components as its arm has joints");
    comp_.push_back(comp_.back() + static_cast<int>(grasp_rows[k].size()));
    act_.push_back(act_.back() + static_cast<int>(a.actuated.size()));
  }
}

void Chain::set_rigid(double mass, const Vec3& com, const Mat3& inertia, const Vec3& gravity,
                      const std::vector<Vec3>& positions) {
  if (n_elastic_ != 0) throw std::invalid_argument("a rigid object has no elastic coordinates");
  if (positions.size() != grasp_arm_.size())
    throw std::invalid_argument("one grasp position per grasp");
  mass_ = mass;
  com_ = com;
  inertia_ = inertia;
  gravity_ = gravity;
  positions_ = positions;
  rigid_ = true;
}

void Chain::set_flexible(FlexibleObject obj) {
  if (obj.n != n_elastic_) throw std::invalid_argument("flexible object of the wrong size");
  if (static_cast<int>(obj.X.size()) != n_grasps() ||
      static_cast<int>(obj.Pd.size()) != n_grasps() ||
      static_cast<int>(obj.Pr.size()) != n_grasps())
    throw std::invalid_argument("one node (X, Phi_d, Phi_r) per grasp");
  if (obj.D_template.rows() != 3 * obj.n || obj.D_template.cols() != 6 + obj.n ||
      !obj.D_template.middleCols(3, 3).isZero(0.0))
    throw std::invalid_argument("D_template: (3N, 6+N) with zero Omega columns");
  if (obj.G1_r.rows() != obj.n * obj.n || obj.G1_r.cols() != 9)
    throw std::invalid_argument("G1_r: (N*N, 9)");
  flex_ = std::move(obj);
  flex_.prepare();
  flex_set_ = true;
}

void Chain::own_object(const Mat3& rotation, const VectorXd& twist, const VectorXd& q_e,
                       const VectorXd& qd_e, ObjectTerms& o) const {
  const Vec6 tw6 = twist_6d(twist);
  if (rigid_) return rigid_object(rotation, tw6, o);
  if (!flex_set_) throw std::logic_error("the object's terms come from Python");
  if (q_e.size() != n_elastic_ || qd_e.size() != n_elastic_)
    throw std::invalid_argument("q_e, qd_e of the wrong size");
  flex_.mass_and_bias(rotation, tw6, q_e, qd_e, o.M6, o.b6);
  const std::size_t ng = static_cast<std::size_t>(n_grasps());
  o.W6.resize(ng);
  o.h6.resize(ng);
  o.r.resize(ng);
  for (std::size_t k = 0; k < ng; ++k)
    flex_.grasp_map(static_cast<int>(k), rotation, tw6, q_e, qd_e, o.W6[k], o.h6[k], o.r[k]);
}

ObjectTerms Chain::own_object(const Mat3& rotation, const VectorXd& twist, const VectorXd& q_e,
                              const VectorXd& qd_e) const {
  ObjectTerms o;
  own_object(rotation, twist, q_e, qd_e, o);
  return o;
}

void Chain::rigid_object(const Mat3& rotation, const Vec6& twist6, ObjectTerms& o) const {
  if (!rigid_) throw std::logic_error("no rigid object set");
  const Vec3 c = rotation * com_;
  const Mat3 cx = skew(c);
  const Mat3 ic = rotation * inertia_ * rotation.transpose();
  o.M6.resize(6, 6);
  o.M6.topLeftCorner<3, 3>() = mass_ * Mat3::Identity();
  o.M6.topRightCorner<3, 3>() = -mass_ * cx;
  o.M6.bottomLeftCorner<3, 3>() = mass_ * cx;
  o.M6.bottomRightCorner<3, 3>() = ic - mass_ * cx * cx;
  const Vec3 w = twist6.tail<3>();
  const Vec3 f = mass_ * w.cross(w.cross(c)) - mass_ * gravity_;
  o.b6.resize(6);
  o.b6.head<3>() = f;
  o.b6.tail<3>() = c.cross(f) + w.cross(ic * w);
  const std::size_t ng = static_cast<std::size_t>(n_grasps());
  o.W6.resize(ng);
  o.h6.resize(ng);
  o.r.resize(ng);
  for (std::size_t k = 0; k < ng; ++k)
    rigid_grasp(static_cast<int>(k), rotation, twist6, o.W6[k], o.h6[k], o.r[k]);
}

void Chain::rigid_grasp(int k, const Mat3& rotation, const Vec6& twist6, MatrixXd& w,
                        VectorXd& h, Vec3& r) const {
  r = rotation * positions_[static_cast<std::size_t>(k)];
  // W_i = S_ip^T with S = [[I, -[r]x], [0, I]].
  w.setIdentity(6, 6);
  w.bottomLeftCorner<3, 3>() = skew(r);
  const Vec3 om = twist6.tail<3>();
  h.setZero(6);
  h.head<3>() = om.cross(om.cross(r));
}

Small Chain::grasp_rows(const ArmCore& arm, const VectorXi& rows) {
  Small jac(rows.size(), arm.model.nv);
  for (int i = 0; i < rows.size(); ++i) jac.row(i) = arm.J6.row(rows(i));
  return jac;
}

Vec6 Chain::twist_6d(const VectorXd& twist) const {
  if (twist.size() != dim_) throw std::invalid_argument("twist of the wrong size");
  // P^T twist as the Python backend's matrix product computes it: every entry is a sum
  // over the task twist, so a NaN anywhere in it reaches every entry (0 * NaN = NaN)
  // and a state that is not finite is not finite in every term.
  Vec6 out = Vec6::Zero();
  for (int r = 0; r < 6; ++r)
    for (int i = 0; i < dim_; ++i) out(r) += (nu_rows_(i) == r ? 1.0 : 0.0) * twist(i);
  return out;
}

void Chain::eval_arm(ArmCore& arm, const VectorXd& q, const VectorXd& qd) {
  const pinocchio::Model& model = arm.model;
  pinocchio::Data& data = arm.data;
  if (q.size() != model.nq || qd.size() != model.nv)
    throw std::invalid_argument("arm joint vector of the wrong size");
  // Three passes: crba in the WORLD convention also gives the joints' placements oMi
  // and the joint Jacobians data.J; nonLinearEffects gives the velocities v_i and the
  // accelerations a_gf at ddq = 0 with gravity.
  pinocchio::crba(model, data, q, pinocchio::Convention::WORLD);
  arm.A = data.M;
  arm.A.triangularView<Eigen::StrictlyLower>() =
      arm.A.transpose().triangularView<Eigen::StrictlyLower>();
  arm.c = pinocchio::nonLinearEffects(model, data, q, qd);
  // The grasp frame's classical acceleration at ddq = 0 (forwardKinematics(q, qd, 0)'s
  // data.a): nonLinearEffects starts from a_gf_0 = -g, so that a_gf_i = a_i - iXo g for
  // the uniform field g; add it back at the frame's joint.
  const pinocchio::JointIndex joint = model.frames[arm.frame].parentJoint;
  data.a[joint] = data.a_gf[joint] + data.oMi[joint].actInv(model.gravity);
  // Only the grasp frame is read (Python's updateFramePlacements updates them all:
  // the same placement of this frame).
  pinocchio::updateFramePlacement(model, data, arm.frame);
  arm.jdot6 = pinocchio::getFrameClassicalAcceleration(model, data, arm.frame,
                                                        pinocchio::LOCAL_WORLD_ALIGNED)
                  .toVector();
  arm.J6.setZero(6, model.nv);
  pinocchio::getFrameJacobian(model, data, arm.frame, pinocchio::LOCAL_WORLD_ALIGNED, arm.J6);
}

const ArmCore& Chain::arm_terms(int arm, const VectorXd& q, const VectorXd& qd) {
  ArmCore& a = arms_.at(static_cast<std::size_t>(arm));
  eval_arm(a, q, qd);
  return a;
}

Terms Chain::terms(const ObjectTerms& obj, const std::vector<VectorXd>& q,
                   const std::vector<VectorXd>& qd) {
  Terms t;
  terms(obj, q, qd, t);
  return t;
}

void Chain::terms(const ObjectTerms& obj, const std::vector<VectorXd>& q,
                  const std::vector<VectorXd>& qd, Terms& t) {
  const int n_nu = dim_ + n_elastic_;
  const int n_c = comp_.back();
  const int n_a = act_.back();
  const int ng = n_grasps();
  if (q.size() != arms_.size() || qd.size() != arms_.size())
    throw std::invalid_argument("one joint vector per arm");
  if (obj.M6.rows() != 6 + n_elastic_ || obj.b6.size() != 6 + n_elastic_ ||
      static_cast<int>(obj.W6.size()) != ng)
    throw std::invalid_argument("object terms of the wrong size");
  t.M_o.resize(n_nu, n_nu);
  t.b_o.resize(n_nu);
  for (int i = 0; i < n_nu; ++i) {
    t.b_o(i) = obj.b6(nu_rows_(i));
    for (int j = 0; j < n_nu; ++j) t.M_o(i, j) = obj.M6(nu_rows_(i), nu_rows_(j));
  }
  t.W_L.resize(n_nu, n_c);
  t.h_L.resize(n_c);
  t.c_x.resize(n_c);
  t.A_x.setZero(n_c, n_c);
  t.Ja_invT.setZero(n_c, n_a);
  const std::size_t ngs = static_cast<std::size_t>(ng);
  t.J.resize(ngs);
  t.J_inv.resize(ngs);
  t.Jdot_qd.resize(ngs);
  t.transports.resize(ngs);
  t.points.resize(ngs);
  for (int k = 0; k < ng; ++k) {
    const std::size_t ks = static_cast<std::size_t>(k);
    ArmCore& arm = arms_[static_cast<std::size_t>(grasp_arm_[k])];
    eval_arm(arm, q[grasp_arm_[k]], qd[grasp_arm_[k]]);
    const VectorXi& rows = grasp_rows_[k];
    const int ci = static_cast<int>(rows.size());
    const int cs = comp_[k];
    const Small jac = grasp_rows(arm, rows);
    SmallVec jdot(ci);
    for (int i = 0; i < ci; ++i) jdot(i) = arm.jdot6(rows(i));
    Small j_inv, a_x;
    SmallVec c_x;
    if (ci == 3)
      arm_blocks<3>(jac, arm.A, arm.c, jdot, j_inv, a_x, c_x);
    else if (ci == 6)
      arm_blocks<6>(jac, arm.A, arm.c, jdot, j_inv, a_x, c_x);
    else
      arm_blocks<Eigen::Dynamic>(jac, arm.A, arm.c, jdot, j_inv, a_x, c_x);
    const double cond = norm1(jac) * norm1(j_inv);
    // A singular J (inverse not finite) reports an infinite condition, as Python's.
    if (!std::isfinite(cond)) throw SingularJacobian(k, std::numeric_limits<double>::infinity());
    if (cond > max_condition_) throw SingularJacobian(k, cond);
    const MatrixXd& w6 = obj.W6[ks];
    for (int i = 0; i < n_nu; ++i)
      for (int j = 0; j < ci; ++j) t.W_L(i, cs + j) = w6(nu_rows_(i), rows(j));
    for (int j = 0; j < ci; ++j) t.h_L(cs + j) = obj.h6[ks](rows(j));
    t.A_x.block(cs, cs, ci, ci) = 0.5 * (a_x + a_x.transpose());
    t.c_x.segment(cs, ci) = c_x;
    for (std::size_t j = 0; j < arm.actuated.size(); ++j)
      t.Ja_invT.block(cs, act_[k] + static_cast<int>(j), ci, 1) =
          j_inv.row(arm.actuated[j]).transpose();
    MatrixXd& tr = t.transports[ks];
    tr.resize(dim_, dim_);
    for (int i = 0; i < dim_; ++i)
      for (int j = 0; j < dim_; ++j) tr(i, j) = w6(nu_rows_(j), nu_rows_(i));
    t.J[ks] = jac;
    t.J_inv[ks] = j_inv;
    t.Jdot_qd[ks] = jdot;
    t.points[ks] = obj.r[ks];
  }
  // A_x and J_a^-T are block diagonal, one block a grasp: W_s = W_L J_a^-T,
  // M_sys = M_o + W_L A_x W_L^T and b_sys = b_o + W_L (A_x h_L + c_x) summed over the
  // grasps' blocks, by coefficient-based products (these sizes are below Eigen's GEMM
  // threshold's benefit).
  t.M_sys = t.M_o;
  t.b_sys = t.b_o;
  t.W_s.setZero(n_nu, n_a);
  for (int k = 0; k < ng; ++k) {
    const int cs = comp_[k], ci = comp_[k + 1] - comp_[k];
    const int as = act_[k], ai = act_[k + 1] - act_[k];
    if (n_nu == 6 && ci == 6 && ai == 6)
      system_block<6, 6, 6>(t, cs, as);
    else if (n_nu == 3 && ci == 3 && ai == 3)
      system_block<3, 3, 3>(t, cs, as);
    else {
      const auto wl = t.W_L.middleCols(cs, ci);
      const auto ax = t.A_x.block(cs, cs, ci, ci);
      work_wa_.noalias() = wl.lazyProduct(ax);
      t.M_sys.noalias() += work_wa_.lazyProduct(wl.transpose());
      const SmallVec g = ax * t.h_L.segment(cs, ci) + t.c_x.segment(cs, ci);
      t.b_sys.noalias() += wl * g;
      t.W_s.middleCols(as, ai).noalias() = wl.lazyProduct(t.Ja_invT.block(cs, as, ci, ai));
    }
  }
  // Symmetrised entry by entry as 0.5 (M + M^T).
  for (int i = 0; i < n_nu; ++i)
    for (int j = i + 1; j < n_nu; ++j) {
      const double m = 0.5 * (t.M_sys(i, j) + t.M_sys(j, i));
      t.M_sys(i, j) = m;
      t.M_sys(j, i) = m;
    }
}

Chain::Direct Chain::direct(const Terms& t, const VectorXd& tau,
                            const VectorXd* external) {
  // Every size checked (the terms may come from Python): Eigen does not check in Release.
  const int n_nu = dim_ + n_elastic_, n_c = comp_.back(), n_a = act_.back();
  auto need = [](bool ok, const char* what) {
    if (!ok) throw std::invalid_argument(std::string(what) + " of the wrong size");
  };
  need(tau.size() == n_a, "tau");
  need(t.M_sys.rows() == n_nu && t.M_sys.cols() == n_nu, "M_sys");
  need(t.W_s.rows() == n_nu && t.W_s.cols() == n_a, "W_s");
  need(t.b_sys.size() == n_nu, "b_sys");
  need(t.W_L.rows() == n_nu && t.W_L.cols() == n_c, "W_L");
  need(t.h_L.size() == n_c && t.c_x.size() == n_c, "h_L or c_x");
  need(t.Ja_invT.rows() == n_c && t.Ja_invT.cols() == n_a, "Ja_invT");
  need(t.A_x.rows() == n_c && t.A_x.cols() == n_c, "A_x");
  need(external == nullptr || external->size() == n_nu, "external");
  need(static_cast<int>(t.J.size()) == n_grasps() &&
           static_cast<int>(t.Jdot_qd.size()) == n_grasps(), "J or Jdot_qd");
  for (int k = 0; k < n_grasps(); ++k) {
    const int ci = comp_[k + 1] - comp_[k];
    const std::size_t i = static_cast<std::size_t>(k);
    need(t.J[i].rows() == ci && t.J[i].cols() == ci && t.Jdot_qd[i].size() == ci,
         "a grasp's J or Jdot_qd");
  }
  VectorXd out(direct_size());
  if (solve_into(t, tau, external, out) != kOk) throw NotPositiveDefinite();
  Direct d;
  d.nudot = out.head(n_nu);
  d.f = out.segment(n_nu, n_c);
  int o = n_nu + n_c;
  for (int k = 0; k < n_grasps(); ++k) {
    const int ci = comp_[k + 1] - comp_[k];
    d.qdd.emplace_back(out.segment(o, ci));
    o += ci;
  }
  return d;
}

int Chain::direct_size() const {
  int n = dim_ + n_elastic_ + comp_.back();
  for (int k = 0; k < n_grasps(); ++k)
    n += arms_[static_cast<std::size_t>(grasp_arm_[k])].model.nv;
  return n;
}

int Chain::direct_into(const Mat3& rotation, const VectorXd& twist, const VectorXd& q_e,
                       const VectorXd& qd_e, const std::vector<VectorXd>& q,
                       const std::vector<VectorXd>& qd, const VectorXd& tau,
                       const VectorXd* external, Eigen::Ref<VectorXd> out) {
  const int n_nu = dim_ + n_elastic_;
  if (tau.size() != act_.back()) throw std::invalid_argument("tau of the wrong size");
  if (external != nullptr && external->size() != n_nu)
    throw std::invalid_argument("external of the wrong size");
  if (out.size() != direct_size()) throw std::invalid_argument("out of the wrong size");
  if (!tau.allFinite()) return kNotFinite;
  own_object(rotation, twist, q_e, qd_e, work_obj_);
  terms(work_obj_, q, qd, work_terms_);
  return solve_into(work_terms_, tau, external, out);
}

int Chain::solve_into(const Terms& t, const VectorXd& tau, const VectorXd* external,
                      Eigen::Ref<VectorXd> out) {
  const int n_nu = dim_ + n_elastic_, n_c = comp_.back();
  work_llt_.compute(t.M_sys);
  if (work_llt_.info() != Eigen::Success) return kNotPositive;
  work_rhs_ = t.W_s * tau - t.b_sys;
  if (external != nullptr) work_rhs_ += *external;
  auto nudot = out.head(n_nu);
  nudot = work_llt_.solve(work_rhs_);
  work_vdot_ = t.h_L;
  work_vdot_.noalias() += t.W_L.transpose() * nudot;
  auto f = out.segment(n_nu, n_c);
  int o = n_nu + n_c;
  for (int k = 0; k < n_grasps(); ++k) {
    const int cs = comp_[k], ci = comp_[k + 1] - comp_[k];
    const int as = act_[k], ai = act_[k + 1] - act_[k];
    const std::size_t ks = static_cast<std::size_t>(k);
    // f_i = J_a,i^-T tau_i - A_x,i vdot_i - c_x,i, one grasp's block (both are
    // block diagonal).
    f.segment(cs, ci).noalias() = t.Ja_invT.block(cs, as, ci, ai) * tau.segment(as, ai);
    f.segment(cs, ci).noalias() -= t.A_x.block(cs, cs, ci, ci) * work_vdot_.segment(cs, ci);
    f.segment(cs, ci) -= t.c_x.segment(cs, ci);
    // qdd_i = J_i^-1 (vdot_i - Jdot_i qd_i), J_i^-1 as terms() computes it (the same
    // bits from given terms).
    const SmallVec rhs_k = work_vdot_.segment(comp_[k], ci) - t.Jdot_qd[ks];
    if (t.J_inv.size() == t.J.size()) {
      out.segment(o, ci).noalias() = t.J_inv[ks] * rhs_k;
    } else {
      const Small jk = t.J[ks];
      const Small ji = ci == 3   ? lu_inverse<3>(jk)
                       : ci == 6 ? lu_inverse<6>(jk)
                                 : lu_inverse<Eigen::Dynamic>(jk);
      out.segment(o, ci).noalias() = ji * rhs_k;
    }
    o += ci;
  }
  return kOk;
}

}  // namespace coopctl
