// The closure (grasp inverse kinematics) and the plant's implicit step, compiled.
//
// The same algorithms as coopctl/model/closure.py with coopctl/model/arms.py (the
// arms' IK) and coopctl/sim/plant.py (Plant.step), whose docstrings give the maths:
//   - close(): each arm's joints by IK on its grasp frame's pose (the planar 3R closed
//     form, or damped Newton on Pinocchio's frame placement, log3 and frame Jacobian),
//     its rates qd_i = J_i^-1 L_i^T W_i^T nu, the grasp Jacobian's 1-norm condition
//     checked;
//   - step(): the implicit midpoint rule on nu = [V_p; qd_e], solved by simplified
//     Newton with the matrix W = M_sys + S (h^2/4 K + h/2 D) S^T factored once, and the
//     stopping test of Plant._converged (Hairer and Wanner, Solving ODEs II, IV.8);
//   - energy(): Pinocchio's computeKineticEnergy and computePotentialEnergy for the
//     arms, the object's kinetic, gravity and elastic energy.
// A failure returns a Status and nothing else: the caller runs the Python step, whose
// errors name what failed.
#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <cmath>
#include <limits>

#include <pinocchio/algorithm/energy.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/spatial/explog.hpp>

#include "chain.hpp"

namespace coopctl {

namespace {

constexpr double kPi = 3.14159265358979323846;

// Python's (a + pi) % (2 pi) - pi: the floor modulo, as CPython computes it.
double wrap(double a) {
  const double w = 2.0 * kPi;
  double m = std::fmod(a + kPi, w);
  if (m != 0.0) {
    if ((w < 0) != (m < 0)) m += w;
  } else {
    m = std::copysign(0.0, w);
  }
  return m - kPi;
}

template <class M>
double norm1(const M& a) { return a.cwiseAbs().colwise().sum().maxCoeff(); }

// The grasp Jacobian's 1-norm condition number, and its joint rates J^-1 v into qd, by
// one LU in the matrix type M (fixed sizes for a grasp of 3 or 6 components).
template <class M>
double grasp_rates(const Small& jac, const SmallVec& v, VectorXd& qd) {
  const M j = jac;
  const Eigen::PartialPivLU<M> lu(j);
  using V = Eigen::Matrix<double, M::RowsAtCompileTime, 1, 0, M::MaxRowsAtCompileTime, 1>;
  qd = lu.solve(V(v));
  return norm1(j) * norm1(M(lu.inverse()));
}

Mat3 rot_z(double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  Mat3 r;
  r << c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0;
  return r;
}

}  // namespace

void Chain::set_closure(std::vector<IkSpec> ik, std::vector<Mat3> grasp_rotation,
                        double rotation_tolerance) {
  // The Python side (compiled._closure_supported) offers only closures that pass these.
  if (ik.size() != arms_.size()) throw std::invalid_argument("one IK setting per arm");
  if (static_cast<int>(grasp_rotation.size()) != n_grasps())
    throw std::invalid_argument("one grasp rotation per grasp");
  if (!has_own()) throw std::logic_error("the closure needs the object's own terms");
  for (int k = 0; k < n_grasps(); ++k)
    if (grasp_arm_[static_cast<std::size_t>(k)] != k)
      throw std::invalid_argument("the closure needs grasp k held by arm k");
  for (std::size_t i = 0; i < ik.size(); ++i) {
    const IkSpec& s = ik[i];
    if (s.planar && arms_[i].model.nv != 3)
      throw std::invalid_argument("planar_3r IK needs a 3-joint arm");
    if (!s.planar && s.elbow != 0 && (s.elbow_joint < 0 || s.elbow_joint >= arms_[i].model.nq))
      throw std::invalid_argument("elbow joint out of range");
  }
  ik_ = std::move(ik);
  grasp_rotation_ = std::move(grasp_rotation);
  rotation_tolerance_ = rotation_tolerance;
  closure_set_ = true;
}

bool Chain::is_rotation(const Mat3& r) const {
  // checks.check_rotation: ||R^T R - I||_F below the tolerance and det R > 0.
  const double err = (r.transpose() * r - Mat3::Identity()).norm();
  return err < rotation_tolerance_ && r.determinant() > 0.0;
}

void Chain::retract(const Mat3& rotation, const Vec3& position, const VectorXd& xi,
                    Mat3& r_out, Vec3& p_out) const {
  const Vec6 xi6 = twist_6d(xi);
  const Mat3 rot = pinocchio::exp3(Vec3(xi6.tail<3>())) * rotation;
  p_out = position + xi6.head<3>();
  if (dim_ == 3) {
    // A planar pose passes through (x, y, theta): theta = atan2(R_10, R_00), R = Rz.
    r_out = rot_z(std::atan2(rot(1, 0), rot(0, 0)));
    p_out(2) = 0.0;
  } else {
    r_out = rot;
  }
}

int Chain::solve_ik(int a, const Mat3& t_rot, const Vec3& t_pos, const VectorXi& rows,
                    const VectorXd& warm, VectorXd& q) {
  const IkSpec& s = ik_[static_cast<std::size_t>(a)];
  ArmCore& arm = arms_[static_cast<std::size_t>(a)];
  if (s.planar) {  // arms.py: _ik_planar_3r
    const Vec3 loc = s.base_rt * (t_pos - s.base_p);
    const Eigen::Vector2d rot_x = s.base_rt.topRows<2>() * t_rot.col(0);
    const double x = loc(0), y = loc(1);
    const double phi = std::atan2(rot_x(1), rot_x(0));
    const double wx = x - s.l0 - s.l3 * std::cos(phi), wy = y - s.l3 * std::sin(phi);
    const double c2 = (wx * wx + wy * wy - s.l1 * s.l1 - s.l2 * s.l2) / (2.0 * s.l1 * s.l2);
    if (!(std::abs(c2) <= 1.0)) return kUnreachable;
    const double sign = s.elbow < 0 ? -1.0 : 1.0;
    const double q2 = sign * std::acos(c2);
    const double q1 =
        std::atan2(wy, wx) - std::atan2(s.l2 * std::sin(q2), s.l1 + s.l2 * std::cos(q2));
    const double q3 = phi - q1 - q2;
    q.resize(3);
    q << wrap(q1), wrap(q2), wrap(q3);
    return kOk;
  }
  // arms.py: _ik_newton
  const pinocchio::Model& model = arm.model;
  pinocchio::Data& data = arm.data;
  const int ci = static_cast<int>(rows.size());
  q = warm;
  if (q.size() != model.nq) throw std::invalid_argument("warm start of the wrong size");
  Vec6 err6;
  SmallVec err(ci);
  arm.J6.setZero(6, model.nv);
  for (int it = 0; it < s.max_iterations; ++it) {
    pinocchio::forwardKinematics(model, data, q);
    pinocchio::updateFramePlacement(model, data, arm.frame);
    const pinocchio::SE3& cur = data.oMf[arm.frame];
    err6.head<3>() = t_pos - cur.translation();
    err6.tail<3>() = pinocchio::log3(Mat3(t_rot * cur.rotation().transpose()));
    for (int i = 0; i < ci; ++i) err(i) = err6(rows(i));
    const double resid = err.norm();
    if (!std::isfinite(resid)) return kNotFinite;
    if (resid < s.tolerance) {
      // numpy's sign: a joint at exactly 0 is on neither branch.
      const double qe = q(s.elbow_joint);
      const int side = qe > 0.0 ? 1 : (qe < 0.0 ? -1 : 0);
      if (s.elbow != 0 && side != (s.elbow > 0 ? 1 : -1)) return kUnreachable;
      return kOk;
    }
    pinocchio::computeJointJacobians(model, data, q);
    pinocchio::getFrameJacobian(model, data, arm.frame, pinocchio::LOCAL_WORLD_ALIGNED, arm.J6);
    const Small jac = grasp_rows(arm, rows);
    const double lam = resid < 1e-3 ? 1e-10 : 1e-4;
    const Small normal = jac.transpose() * jac + lam * Small::Identity(model.nv, model.nv);
    q += normal.partialPivLu().solve(SmallVec(jac.transpose() * err));
  }
  return kUnreachable;
}

int Chain::close(const Mat3& rotation, const Vec3& position, const VectorXd& twist,
                 const VectorXd& q_e, const VectorXd& qd_e, const std::vector<VectorXd>& warm,
                 Closure& out) {
  if (!closure_set_) throw std::logic_error("no closure set");
  if (static_cast<int>(warm.size()) != n_grasps())
    throw std::invalid_argument("one warm start per grasp");
  if (q_e.size() != n_elastic_ || qd_e.size() != n_elastic_)
    throw std::invalid_argument("q_e, qd_e of the wrong size");
  if (!rotation.allFinite() || !position.allFinite() || !twist.allFinite() ||
      !q_e.allFinite() || !qd_e.allFinite())
    return kNotFinite;
  const Vec6 tw6 = twist_6d(twist);
  VectorXd nu6(6 + n_elastic_);
  nu6 << tw6, qd_e;
  out.q.resize(static_cast<std::size_t>(n_grasps()));
  out.qd.resize(static_cast<std::size_t>(n_grasps()));
  MatrixXd w6;
  VectorXd h6;
  Vec3 r;
  for (int k = 0; k < n_grasps(); ++k) {
    const std::size_t i = static_cast<std::size_t>(k);
    Mat3 grot;
    if (rigid_) {
      rigid_grasp(k, rotation, tw6, w6, h6, r);
      grot = rotation * grasp_rotation_[i];
    } else {
      flex_.grasp_map(k, rotation, tw6, q_e, qd_e, w6, h6, r);
      grot = rotation * pinocchio::exp3(Vec3(flex_.Pr[i] * q_e)) * grasp_rotation_[i];
    }
    const int a = grasp_arm_[i];
    const VectorXi& rows = grasp_rows_[i];
    const int ci = static_cast<int>(rows.size());
    VectorXd& q = out.q[i];
    const int st = solve_ik(a, grot, position + r, rows, warm[i], q);
    if (st != kOk) return st;
    ArmCore& arm = arms_[static_cast<std::size_t>(a)];
    pinocchio::computeJointJacobians(arm.model, arm.data, q);
    arm.J6.setZero(6, arm.model.nv);
    pinocchio::getFrameJacobian(arm.model, arm.data, arm.frame, pinocchio::LOCAL_WORLD_ALIGNED,
                                arm.J6);
    const Small jac = grasp_rows(arm, rows);
    const VectorXd v6 = w6.transpose() * nu6;
    SmallVec v(ci);
    for (int j = 0; j < ci; ++j) v(j) = v6(rows(j));
    const double cond = ci == 3   ? grasp_rates<Mat3>(jac, v, out.qd[i])
                        : ci == 6 ? grasp_rates<Mat6>(jac, v, out.qd[i])
                                  : grasp_rates<Small>(jac, v, out.qd[i]);
    if (!std::isfinite(cond) || cond > max_condition_) return kSingular;
  }
  return kOk;
}

double Chain::energy(const Mat3& rotation, const Vec3& position, const VectorXd& twist,
                     const VectorXd& q_e, const VectorXd& qd_e, const std::vector<VectorXd>& q,
                     const std::vector<VectorXd>& qd) {
  if (q.size() != arms_.size() || qd.size() != arms_.size())
    throw std::invalid_argument("one joint vector per arm");
  double e = 0.0;
  for (std::size_t i = 0; i < arms_.size(); ++i) {
    ArmCore& arm = arms_[i];
    e += pinocchio::computeKineticEnergy(arm.model, arm.data, q[i], qd[i]);
    e += pinocchio::computePotentialEnergy(arm.model, arm.data, q[i]);
  }
  const Vec6 tw6 = twist_6d(twist);
  const Vec3 w = tw6.tail<3>();
  if (rigid_) {  // objects/rigid.py: energy
    const Vec3 c = rotation * com_;
    const Vec3 v_c = tw6.head<3>() + w.cross(c);
    const Mat3 ic = rotation * inertia_ * rotation.transpose();
    return e + 0.5 * mass_ * v_c.dot(v_c) + 0.5 * w.dot(ic * w) -
           mass_ * gravity_.dot(position + c);
  }
  if (!flex_set_) throw std::logic_error("the object's energy comes from Python");
  // objects/flexible.py: energy, with nu_b = [R^T v; R^T w; qd_e].
  const int nm = n_elastic_;
  VectorXd nu_b(6 + nm);
  nu_b.head<3>() = rotation.transpose() * tw6.head<3>();
  nu_b.segment<3>(3) = rotation.transpose() * w;
  nu_b.tail(nm) = qd_e;
  MatrixXd m_b;
  flex_.body_terms(q_e, nu_b, m_b, nullptr);
  const double t = 0.5 * nu_b.dot(m_b * nu_b);
  const Vec3 s = flex_.s0 + flex_.Mve * q_e;
  const double u = -flex_.gravity.dot(flex_.mass * position + rotation * s);
  return e + t + u + 0.5 * q_e.dot(flex_.K * q_e);
}

int Chain::step(const Mat3& rotation, const Vec3& position, const VectorXd& twist,
                const VectorXd& q_e, const VectorXd& qd_e, const std::vector<VectorXd>& arm_q,
                const VectorXd& tau, const VectorXd& f_ext, double h, double newton_tolerance,
                int max_newton, StepOut& out) {
  const int d = dim_, nm = n_elastic_, n = d + nm;
  if (twist.size() != d || q_e.size() != nm || qd_e.size() != nm)
    throw std::invalid_argument("state of the wrong size");
  if (tau.size() != act_.back() || f_ext.size() != n)
    throw std::invalid_argument("tau or f_ext of the wrong size");
  if (max_newton < 1) throw std::invalid_argument("max_newton must be >= 1");
  for (int k = 0; k < n_grasps(); ++k)
    if (static_cast<std::size_t>(k) >= arm_q.size() ||
        arm_q[static_cast<std::size_t>(k)].size() != arms_[static_cast<std::size_t>(k)].model.nq)
      throw std::invalid_argument("one joint vector per arm, of its size");
  VectorXd nu0(n);
  nu0 << twist, qd_e;
  VectorXd nu1 = nu0;
  Eigen::LLT<MatrixXd> w_llt;
  bool have_w = false;
  double prev = std::numeric_limits<double>::infinity(), size = 0.0, scale = 0.0;
  bool converged = false;
  int it = 1;
  Closure mid;
  Terms& t = work_terms_;
  for (; it <= max_newton; ++it) {
    const VectorXd num = 0.5 * (nu0 + nu1);
    const VectorXd qm = q_e + 0.5 * h * num.tail(nm);
    Mat3 rm;
    Vec3 pm;
    retract(rotation, position, VectorXd((0.5 * h) * num.head(d)), rm, pm);
    if (d == 6 && !is_rotation(rm)) return kNotRotation;
    const VectorXd tw_m = num.head(d), qd_m = num.tail(nm);
    int st = close(rm, pm, tw_m, qm, qd_m, arm_q, mid);
    if (st != kOk) return st;
    try {
      own_object(rm, tw_m, qm, qd_m, work_obj_);
      terms(work_obj_, mid.q, mid.qd, t);
    } catch (const SingularJacobian&) {
      return kSingular;
    }
    Eigen::LLT<MatrixXd> m_llt(t.M_sys);
    if (m_llt.info() != Eigen::Success) return kNotPositive;
    const VectorXd nudot = m_llt.solve(VectorXd(t.W_s * tau - t.b_sys + f_ext));
    const VectorXd resid = nu1 - nu0 - h * nudot;
    if (!have_w) {
      MatrixXd w = t.M_sys;
      if (nm > 0) w.bottomRightCorner(nm, nm) += 0.25 * h * h * flex_.K + 0.5 * h * flex_.D;
      w_llt.compute(w);
      if (w_llt.info() != Eigen::Success) return kNotPositive;
      have_w = true;
    }
    const VectorXd delta = w_llt.solve(VectorXd(t.M_sys * resid));
    nu1 -= delta;
    if (!nu1.allFinite()) return kNotFinite;
    scale = 1.0 + nu1.norm() + h * nudot.norm();
    size = delta.norm();
    // Plant._converged.
    if (size <= newton_tolerance * scale) {
      converged = true;
    } else {
      const double theta = it > 1 ? size / prev : 1.0;
      if (theta < 0.5 && theta / (1.0 - theta) * size <= newton_tolerance * scale)
        converged = true;
      else if (size <= 1e-8 * scale && size > 0.5 * prev)
        converged = true;
    }
    if (converged) break;
    prev = size;
  }
  if (!converged) {
    it = max_newton;
    if (size > 1e-8 * scale) return kNoConvergence;
  }
  const VectorXd num = 0.5 * (nu0 + nu1);
  out.q_e = q_e + h * num.tail(nm);
  retract(rotation, position, VectorXd(h * num.head(d)), out.rotation, out.position);
  if (d == 6 && !is_rotation(out.rotation)) return kNotRotation;
  out.twist = nu1.head(d);
  out.qd_e = nu1.tail(nm);
  const int st = close(out.rotation, out.position, out.twist, out.q_e, out.qd_e, arm_q, out.arms);
  if (st != kOk) return st;
  out.iterations = it;
  // Plant._account: the actuators' power at the last midpoint, the damping's at num.
  double p = f_ext.dot(num);
  for (int k = 0; k < n_grasps(); ++k) {
    const ArmCore& arm = arms_[static_cast<std::size_t>(grasp_arm_[k])];
    const VectorXd& qd = mid.qd[static_cast<std::size_t>(k)];
    for (std::size_t j = 0; j < arm.actuated.size(); ++j)
      p += tau(act_[k] + static_cast<int>(j)) * qd(arm.actuated[j]);
  }
  out.power = p;
  out.damping_power = nm > 0 ? num.tail(nm).dot(flex_.D * num.tail(nm)) : 0.0;
  out.energy = energy(out.rotation, out.position, out.twist, out.q_e, out.qd_e, out.arms.q,
                      out.arms.qd);
  return kOk;
}

}  // namespace coopctl
