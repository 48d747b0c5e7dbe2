// The rigid class's control tick on a cell's sensors in one call (rigid_tick.cpp):
// coopctl/control/controller.py's RigidController.sense for readings of every joint
// and every wrist.  The steps and their Python counterparts:
//   1. the state fit to the encoders (KinematicEstimator.estimate: Chain::fit_state);
//   2. the internal wrench the wrist sensors measure at it (measured_internal_wrench:
//      Chain::measured_internal, the sensor frames from the encoders);
//   3. the motion task a* = a_ref + kd (V_ref - V) + kp (pose_ref - pose)
//      (Controller.motion_task, trajectory.pose_error: planar (dx, dy, dtheta wrapped
//      to [-pi, pi)), spatial (p_ref - p, log3(R_ref R^T)));
//   4. the distribution QP built and solved for the given demand
//      (TorqueDistributor.solve: Chain::distribution, DistributionSolver::solve).
// The rate filter before and the internal-wrench integral after stay in Python.
#pragma once

#include "chain.hpp"
#include "qp.hpp"

namespace coopctl {

struct SenseIn {
  std::vector<VectorXd> q, qd;       // per arm: the encoders' joints, the fit's rates
  std::vector<int> pose_grasps, rate_grasps;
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
  VectorXd demand;                   // (k): the demand the QP is given
  VectorXd last_safe;                // (a) [N m]
};

struct SenseOut {
  Fit fit;
  VectorXd measured;                 // (k) [N, N m]
  VectorXd acc;                      // a* (d)
  SolveOut solve;
  int fit_status = kOk, measured_status = kOk, build_status = kOk;
};

// Steps 1 to 4 above; stops at the first step whose status is not kOk (the caller runs
// the Python tick, whose errors name it).  Throws SingularJacobian from the build.
void rigid_sense(Chain& chain, DistributionSolver& solver, const SenseIn& in,
                 const QpLimits& lim, double time_limit, SenseOut& out);

}  // namespace coopctl
