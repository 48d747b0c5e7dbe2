// The torque-distribution QP solved in the core: coopctl/control/distribution.py's
// TorqueDistributor.solve and qp_backend.py's ProxQP QPBackend, compiled against
// ProxSuite's dense ProxQP (the headers the `proxsuite` wheel ships, a build
// requirement).  The Python classes' docstrings give the rules; in short:
//   - one persistent solver object per problem shape (the main QP with the motion
//     equality, the relaxed one with it as a cost term), set up at its first solve and
//     updated and warm-started after;
//   - each solve in chunks of kChunk outer iterations, the thread's CPU time checked
//     before each chunk against the tick's deadline (a set-up's own CPU time extends
//     it; a chunk's end reading, a system call of about a microsecond, serves as the
//     next chunk's check), so no chunk starts past the cap;
//   - a false infeasibility after a warm start retried once from the equality-
//     constrained guess;
//   - main, then relaxed (P + 2 w E^T E, q - 2 w E^T b, no equality), then the last
//     safe torque; a problem holding NaN or infinity goes to the last safe torque with
//     no solver called.
#pragma once

#include <Eigen/Core>
#include <memory>

#include "chain.hpp"

namespace coopctl {

// distribution.FAILURES, by index (-1: none).
enum Failure : int {
  kNoFailure = -1,
  kNonFinite = 0,
  kIterationLimit = 1,
  kTimeLimit = 2,
  kInfeasible = 3,
  kSolverError = 4,
};

// What one tick's solves gave (TorqueDistributor.solve's DistributionResult).
struct SolveOut {
  VectorXd tau;                 // (a) [N m]
  VectorXd internal;            // Y_tau tau + y0 (k) [N, N m]
  double motion_residual = 0.;  // |E tau - b| [N, N m]
  int status = 0;               // 0 optimal, 1 relaxed, 2 fallback
  int failure[2] = {kNoFailure, kNoFailure};
  int bad = 0;                  // bit i: non_finite part i of P, q, E, b, C, lower, upper
  VectorXi at_bound;            // (a + c): torque or grasp-wrench component at a bound
  double solve_time = 0.;       // wall time of the solves [s]
  double solve_cpu = 0.;        // the thread's CPU time in them, set-ups excluded [s]
};

class QpSolver;  // one ProxQP object (qp.cpp)

class DistributionSolver {
 public:
  // a unknowns, d equality rows, n_in inequality rows; the solver settings of
  // DistributionSettings (tolerance, max_iter, w_motion_slack).
  DistributionSolver(int a, int d, int n_in, double tolerance, int max_iter,
                     double w_motion_slack);
  ~DistributionSolver();
  DistributionSolver(const DistributionSolver&) = delete;
  DistributionSolver& operator=(const DistributionSolver&) = delete;
  // One tick's solves of the problem p, last_safe (a) the torque of the fallback,
  // time_limit [s of CPU time] the cap of the tick's solves together.
  void solve(const QpPieces& p, const VectorXd& last_safe, double time_limit, SolveOut& out);
  int setup_calls() const;
  double chunk_cost() const;  // the longest chunk so far [s of CPU time]

  // A binding's workspace: the problem it builds and the result it reads, reused.
  QpPieces pieces;
  SolveOut result;

 private:
  std::unique_ptr<QpSolver> main_, relaxed_;
  double w_motion_slack_;
  MatrixXd p2_;
  VectorXd q2_, ax_;
};

// The thread's CPU time [s] (Python's time.thread_time) and a monotonic wall clock [s]
// (time.perf_counter).
double thread_time();
double wall_time();

}  // namespace coopctl
