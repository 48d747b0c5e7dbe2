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
                 const QpLimits& lim, double time_limit, SenseOut& out) {
  const int d = chain.dim();
  out.fit_status = chain.fit_state(in.q, in.qd, in.pose_grasps, in.rate_grasps, in.rotation,
                                   in.position, in.heading, in.q_e, in.nu, in.tolerance,
                                   in.max_iterations, out.fit);
  out.measured_status = out.build_status = kUnsupported;
  if (out.fit_status != kOk) return;
  const Fit& f = out.fit;
  out.measured_status = chain.measured_internal(f.rotation, f.position, in.q, in.wrists,
                                                out.measured);
  if (out.measured_status != kOk) return;
  // The motion task at the fitted pose and twist.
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
  out.build_status = chain.distribution(f.rotation, f.position, twist, f.arms.q, f.arms.qd,
                                        out.acc, in.demand, in.last_safe, lim, solver.pieces);
  if (out.build_status != kOk) return;
  solver.solve(solver.pieces, in.last_safe, time_limit, out.solve);
}

}  // namespace coopctl
