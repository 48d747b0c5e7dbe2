// The torque-distribution QP's matrices and the wrist sensors' internal wrench,
// compiled.
//
// The same algorithms as coopctl/control/distribution_qp.py (build_distribution,
// without friction cones) and coopctl/control/wrench_feedback.py
// (measured_internal_wrench), whose docstrings give the maths: at a state of a rigid
// object held by two full grasps, with the closed-chain terms and the projector
// Y = E^+ (I - G^# G) (estimate.cpp),
//   F_motion = M_sys a* + b_sys,  f0 = -(A_x (W_L^T a* + h_L) + c_x),
//   Y_t = Y J_a^-T,  y0 = Y f0,
//   P = 2 (w_int Y_t^T Y_t + (w_eff + w_rate) I),  q = 2 (w_int Y_t^T (y0 - y*) - w_rate tau_prev),
//   C = [I; J_a^-T], the torque box met with the rate limit, the wrench bounds minus f0.
#include <algorithm>
#include <cmath>
#include <limits>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/kinematics.hpp>

#include "chain.hpp"

namespace coopctl {

namespace {

constexpr double kInf = 1e20;  // distribution_qp._INF: an absent bound

// numpy.maximum and numpy.minimum: a NaN in either gives NaN.
double nan_max(double a, double b) {
  return (std::isnan(a) || std::isnan(b)) ? std::numeric_limits<double>::quiet_NaN()
                                          : std::max(a, b);
}
double nan_min(double a, double b) {
  return (std::isnan(a) || std::isnan(b)) ? std::numeric_limits<double>::quiet_NaN()
                                          : std::min(a, b);
}

}  // namespace

int Chain::distribution(const Mat3& rotation, const Vec3& position, const VectorXd& twist,
                        const std::vector<VectorXd>& q, const std::vector<VectorXd>& qd,
                        const VectorXd& acc, const VectorXd& demand, const VectorXd& prev,
                        const QpLimits& lim, QpPieces& out) {
  if (!has_internal()) throw std::logic_error("no internal split here");
  const int d = dim_, a = act_.back(), c = comp_.back(), k = c - d;
  if (acc.size() != d || demand.size() != k || prev.size() != a)
    throw std::invalid_argument("acceleration, demand or previous torque of the wrong size");
  if (lim.tau_lo.size() != a || lim.tau_hi.size() != a || lim.wrench_lo.size() != c ||
      lim.wrench_hi.size() != c || (lim.rate_step.size() != 0 && lim.rate_step.size() != a))
    throw std::invalid_argument("limits of the wrong size");
  const VectorXd none(0);
  own_object(rotation, twist, none, none, work_obj_);
  terms(work_obj_, q, qd, work_terms_);
  const Terms& t = work_terms_;
  MatrixXd y_map;
  const int st = internal_projector(rotation, position, t.points, y_map);
  if (st != kOk) return st;
  out.E = t.W_s;
  out.b = t.M_sys * acc + t.b_sys;
  out.f0 = -(t.A_x * (t.W_L.transpose() * acc + t.h_L) + t.c_x);
  out.Y_tau = y_map * t.Ja_invT;
  out.y0 = y_map * out.f0;
  MatrixXd p = 2.0 * (lim.w_internal * out.Y_tau.transpose() * out.Y_tau +
                      (lim.w_effort + lim.w_rate) * MatrixXd::Identity(a, a));
  out.P = 0.5 * (p + p.transpose());
  out.q = 2.0 * (lim.w_internal * out.Y_tau.transpose() * (out.y0 - demand) - lim.w_rate * prev);
  out.C.resize(a + c, a);
  out.C.topRows(a).setIdentity();
  out.C.bottomRows(c) = t.Ja_invT;
  out.lower.resize(a + c);
  out.upper.resize(a + c);
  for (int i = 0; i < a; ++i) {
    double lo = lim.tau_lo(i), hi = lim.tau_hi(i);
    if (lim.rate_step.size() != 0) {
      lo = nan_max(lo, prev(i) - lim.rate_step(i));
      hi = nan_min(hi, prev(i) + lim.rate_step(i));
      lo = nan_min(lo, hi);  // a torque outside the box leaves it at the rate limit
    }
    out.lower(i) = nan_max(lo, -kInf);
    out.upper(i) = nan_min(hi, kInf);
  }
  for (int i = 0; i < c; ++i) {
    out.lower(a + i) = nan_max(lim.wrench_lo(i) - out.f0(i), -kInf);
    out.upper(a + i) = nan_min(lim.wrench_hi(i) - out.f0(i), kInf);
  }
  return kOk;
}

int Chain::measured_internal(const Mat3& rotation, const Vec3& position,
                             const std::vector<VectorXd>& joints,
                             const std::vector<VectorXd>& wrists, VectorXd& y) {
  if (!has_internal() || !closure_set_) throw std::logic_error("no internal split here");
  const int d = dim_;
  if (static_cast<int>(joints.size()) != n_grasps() ||
      static_cast<int>(wrists.size()) != n_grasps())
    throw std::invalid_argument("one joint vector and one wrist reading per grasp");
  std::vector<Vec3> points(static_cast<std::size_t>(n_grasps()));
  VectorXd f(comp_.back());
  for (int k = 0; k < n_grasps(); ++k) {
    const std::size_t i = static_cast<std::size_t>(k);
    ArmCore& arm = arms_[static_cast<std::size_t>(grasp_arm_[i])];
    if (joints[i].size() != arm.model.nq || wrists[i].size() != d)
      throw std::invalid_argument("joints or wrist reading of the wrong size");
    pinocchio::forwardKinematics(arm.model, arm.data, joints[i]);
    pinocchio::updateFramePlacement(arm.model, arm.data, arm.frame);
    const pinocchio::SE3& frame = arm.data.oMf[arm.frame];
    points[i] = frame.translation();
    // readings.wrench_to_world, then the components along L_i (L_i^T w).
    const Mat3& rot = frame.rotation();
    VectorXd world(d);
    const VectorXd& w = wrists[i];
    if (d == 6) {
      world.head<3>() = rot * w.head<3>();
      world.tail<3>() = rot * w.tail<3>();
    } else {
      const Vec3 force = rot * Vec3(w(0), w(1), 0.0);
      const Vec3 moment = rot * Vec3(0.0, 0.0, w(2));
      world << force(0), force(1), moment(2);
    }
    f.segment(comp_[i], comp_[i + 1] - comp_[i]) = selections_[i].transpose() * world;
  }
  MatrixXd y_map;
  const int st = internal_projector(rotation, position, points, y_map);
  if (st != kOk) return st;
  y = y_map * f;
  return kOk;
}

}  // namespace coopctl
