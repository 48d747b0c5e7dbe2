// The rigid class's control tick in one call (rigid_tick.hpp).
#include "rigid_tick.hpp"

#include <cmath>

#include <pinocchio/spatial/explog.hpp>

namespace coopctl {

namespace {

// Python's float modulo (the sign of the divisor), as pose_error's wrap computes it.
double py_mod(double x, double m) {
  double r = std::fmod(x, m);
  if (r != 0.0) {
    if ((m < 0) != (r < 0)) r += m;
  } else {
    r = std::copysign(0.0, m);
  }
  return r;
}

}  // namespace

void rigid_sense(Chain& chain, DistributionSolver& solver, const SenseIn& in,
                 const QpLimits& lim, double time_limit, SenseState& state, SenseOut& out) {
  const int d = chain.dim(), n_arm = chain.n_arms();
  out.fit_status = out.measured_status = out.build_status = kUnsupported;
  // Every joint read: the Python tick fills an unread one from the guess.
  for (const VectorXd& q : in.q)
    if (!q.allFinite()) {
      out.fit_status = kNotFinite;
      return;
    }
  // 1. The rates: JointRateFilter.update on every arm (each has a sample and rates).
  const Eigen::Index nq = state.q_prev.size();
  VectorXd rate = state.rate;
  const bool fresh = in.t_sample > state.t_prev;
  if (fresh) {
    const double dt = in.t_sample - state.t_prev;
    const double alpha = std::isfinite(dt) ? -std::expm1(-2.0 * M_PI * in.cutoff * dt) : 1.0;
    Eigen::Index o = 0;
    for (int a = 0; a < n_arm; ++a) {
      const VectorXd& q = in.q[static_cast<std::size_t>(a)];
      for (Eigen::Index j = 0; j < q.size(); ++j, ++o) {
        const double raw = (q(j) - state.q_prev(o)) / dt;
        const double y = state.rate(o);
        rate(o) = std::isnan(y) ? raw : y + alpha * (raw - y);
      }
    }
    if (o != nq) throw std::invalid_argument("filter state of the wrong size");
  }
  // 2. The fit: every grasp fixes the pose; the twist from the arms whose rates are
  // finite where they move the grasp frame (their rates zero after it).
  std::vector<VectorXd> qd(static_cast<std::size_t>(n_arm));
  std::vector<int> pose_grasps, rate_grasps;
  Eigen::Index o = 0;
  for (int a = 0; a < n_arm; ++a) {
    const std::size_t i = static_cast<std::size_t>(a);
    const Eigen::Index m = in.q[i].size();
    const VectorXi& sup = in.supports[i];
    bool finite = true;
    for (Eigen::Index j = 0; j < m; ++j)
      if (sup(j) && !std::isfinite(rate(o + j))) finite = false;
    qd[i] = VectorXd::Zero(m);
    if (finite) {
      for (Eigen::Index j = 0; j < m; ++j)
        if (sup(j)) qd[i](j) = rate(o + j);
      rate_grasps.push_back(a);
    }
    pose_grasps.push_back(a);
    o += m;
  }
  out.fit_status = chain.fit_state(in.q, qd, pose_grasps, rate_grasps, in.rotation, in.position,
                                   in.heading, in.q_e, in.nu, in.tolerance, in.max_iterations,
                                   out.fit);
  if (out.fit_status != kOk) return;
  const Fit& f = out.fit;
  // 3. The wrists' internal wrench, at the sensor frames the encoders give.
  out.measured_status = chain.measured_internal(f.rotation, f.position, in.q, in.wrists,
                                                out.measured);
  if (out.measured_status != kOk) return;
  // 4. The motion task at the fitted pose and twist.
  VectorXd err(d);
  if (d == 3) {
    const double angle = std::atan2(f.rotation(1, 0), f.rotation(0, 0));
    const double pi = M_PI;
    err << in.ref_position(0) - f.position(0), in.ref_position(1) - f.position(1),
        py_mod(in.ref_angle - angle + pi, 2 * pi) - pi;
  } else {
    err.head<3>() = in.ref_position - f.position;
    const Mat3 rel = in.ref_rotation * f.rotation.transpose();
    err.tail<3>() = pinocchio::log3(rel);
  }
  const VectorXd twist = f.nu.head(d);
  out.acc = in.ref_acc + (in.kd.array() * (in.ref_twist - twist).array()).matrix() +
            (in.kp.array() * err.array()).matrix();
  // 5. The demand with the integral's correction, the QP.
  out.commanded = in.demand + in.ki * state.integral;
  out.build_status = chain.distribution(f.rotation, f.position, twist, f.arms.q, f.arms.qd,
                                        out.acc, out.commanded, in.last_safe, lim,
                                        solver.pieces);
  if (out.build_status != kOk) return;
  solver.solve(solver.pieces, in.last_safe, time_limit, out.solve);
  // 6. The state for the next tick: the filter's, then the integral's.
  if (fresh) {
    Eigen::Index w = 0;
    for (const VectorXd& q : in.q) {
      state.q_prev.segment(w, q.size()) = q;
      w += q.size();
    }
    state.rate = rate;
    state.t_prev = in.t_sample;
  }
  const double t_last = state.t_last;
  const bool had_last = state.has_last != 0.0;
  state.t_last = in.t;
  state.has_last = 1.0;
  if (!had_last || in.ki == 0.0 || out.solve.status != 0) return;
  const Eigen::Index a = out.solve.tau.size();
  for (Eigen::Index i = a; i < out.solve.at_bound.size(); ++i)
    if (out.solve.at_bound(i)) return;  // a grasp-wrench component at a bound
  state.integral = state.integral + (in.t - t_last) * (in.demand - out.measured);
}

}  // namespace coopctl
