// The rigid class's control tick on a cell's sensors in one call (rigid_tick.cpp):
// coopctl/control/controller.py's RigidController.sense for readings of every joint
// and every wrist, once the rate filter has two samples of every arm.  The steps and
// their Python counterparts:
//   1. the joint rates (kinematic_estimate.JointRateFilter.update): at a new sample
//      time t_s > t_prev, r = (q - q_prev) / dt and y = y_prev + alpha (r - y_prev),
//      alpha = -expm1(-2 pi f_c dt) (r where y_prev is NaN); else the last rates;
//   2. the state fit to the encoders (KinematicEstimator.estimate: Chain::fit_state),
//      the twist from the arms whose rates are finite on the joints that move their
//      grasp frame (the rates zero after the grasp frame);
//   3. the internal wrench the wrist sensors measure at it (measured_internal_wrench:
//      Chain::measured_internal, the sensor frames from the encoders);
//   4. the motion task a* = a_ref + kd (V_ref - V) + kp (pose_ref - pose)
//      (Controller.motion_task, trajectory.pose_error: planar (dx, dy, dtheta wrapped
//      to [-pi, pi)), spatial (p_ref - p, log3(R_ref R^T)));
//   5. the demand y* + k_i int e dt (InternalWrenchIntegral.commanded), the QP built
//      and solved (TorqueDistributor.solve: Chain::distribution,
//      DistributionSolver::solve);
//   6. the integral's step (InternalWrenchIntegral.advance): int += (t - t_last)
//      (y* - y_meas) unless first, k_i = 0, or the QP not optimal or at a wrench bound.
// The filter's and the integral's state change only when every step succeeded: a tick
// the core stops runs again in Python from the same state.
#pragma once

#include "chain.hpp"
#include "qp.hpp"

namespace coopctl {

struct SenseIn {
  std::vector<VectorXd> q;           // per arm: the encoders' joints
  std::vector<VectorXi> supports;    // per arm: 1 where the joint moves its grasp frame
  double t = 0.0, t_sample = 0.0;    // the tick's time and the encoders' sample time [s]
  double cutoff = 0.0;               // the rate filter's cut-off [Hz]
  Mat3 rotation;                     // the guess's pose (heading: a planar one's angle),
  Vec3 position;                     //   q_e and nu = [twist; qd_e]
  double heading = 0.0;
  VectorXd q_e, nu;
  double tolerance = 0.0;            // the fit's Gauss-Newton step tolerance and cap
  int max_iterations = 0;
  std::vector<VectorXd> wrists;      // per grasp, the sensor's reading (d), sensor axes
  Mat3 ref_rotation;                 // the reference pose (planar: angle ref_angle)
  Vec3 ref_position;
  double ref_angle = 0.0;
  VectorXd ref_twist, ref_acc, kp, kd;  // (d) each
  VectorXd demand;                   // (k): the configured demand y*
  double ki = 0.0;                   // the integral's gain [1/s]
  VectorXd last_safe;                // (a) [N m]
};

// The state the tick carries to the next one, updated in place on success.
struct SenseState {
  Eigen::Ref<VectorXd> q_prev, rate;  // the filter's last sample and rates, arms stacked
  double& t_prev;                     // its sample time [s]
  Eigen::Ref<VectorXd> integral;      // the internal wrench's integral (k) [N s, N m s]
  double& t_last;                     // the integral's last tick [s]
  double& has_last;                   // 1: t_last holds a tick; 0: none yet
};

struct SenseOut {
  Fit fit;
  VectorXd measured;                 // (k) [N, N m]
  VectorXd acc;                      // a* (d)
  VectorXd commanded;                // the QP's demand (k)
  SolveOut solve;
  int fit_status = kOk, measured_status = kOk, build_status = kOk;
};

// Steps 1 to 6 above; stops at the first step whose status is not kOk (the caller runs
// the Python tick, whose errors name it), the state unchanged.  Throws
// SingularJacobian from the build.
void rigid_sense(Chain& chain, DistributionSolver& solver, const SenseIn& in,
                 const QpLimits& lim, double time_limit, SenseState& state, SenseOut& out);

}  // namespace coopctl
