// The torque-distribution QP's solves (qp.hpp), against ProxSuite's dense ProxQP.
#include "qp.hpp"

#include <time.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <proxsuite/proxqp/dense/dense.hpp>

namespace coopctl {

namespace pq = proxsuite::proxqp;

// qp_backend._PROXQP_CHUNK and _PROXQP_INNER: outer iterations per call between two
// checks of the time cap (a call restarts ProxQP's proximal parameters, so shorter
// chunks stop it converging), and inner iterations per outer one.
constexpr int kChunk = 10;
constexpr int kInner = 200;

namespace {

// A clock's reading [s].
double seconds(clockid_t id) {
  timespec ts{};
  clock_gettime(id, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// A monotonic clock [s] that no NTP adjustment slows (user space, as CLOCK_MONOTONIC).
double raw_time() { return seconds(CLOCK_MONOTONIC_RAW); }

}  // namespace

double thread_time() { return seconds(CLOCK_THREAD_CPUTIME_ID); }

double wall_time() { return seconds(CLOCK_MONOTONIC); }

// The thread's CPU clock as last read, with the wall clock at that reading.  A
// reading of the CPU clock is a system call (1 to 2 us on this machine kind); the wall
// clock is read in user space (tens of ns).  bound() is an upper bound of the CPU
// time now without a system call: a thread spends no more CPU time than wall time.
// passed() reads the CPU clock only where that bound reaches the deadline.
struct Clock {
  double cpu = 0.0, wall = 0.0;
  // The wall clock first, so that the bound also covers the CPU clock's reading;
  // CLOCK_MONOTONIC_RAW, which no time adjustment slows.
  void read() {
    wall = raw_time();
    cpu = thread_time();
  }
  double bound() const { return cpu + (raw_time() - wall); }
  // Whether the CPU time has reached `deadline`: no where the bound is below it, else
  // by a reading, so the answer is a reading's.  `at`: the CPU time the test took.
  bool passed(double deadline, double& at) {
    at = bound();
    if (at < deadline) return false;
    read();
    at = cpu;
    return !(at < deadline);
  }
};

namespace {

bool all_finite(const Eigen::Ref<const MatrixXd>& m) { return m.allFinite(); }
bool has_nan(const VectorXd& v) { return v.hasNaN(); }

}  // namespace

// qp_backend.QPBackend for ProxQP: one object of a fixed shape.
class QpSolver {
 public:
  QpSolver(int n, int n_eq, int n_in, double tolerance, int max_iter)
      : n_(n), n_eq_(n_eq), n_in_(n_in), tolerance_(tolerance), max_iter_(max_iter) {}

  // QPBackend.solve: the solution into x and kNoFailure, or the failure's name.  now:
  // the thread's CPU clock as last read, kept up to date here.  As QPBackend, the cap
  // is checked before the update and before each chunk, and a chunk's end reading of
  // the CPU clock is the next chunk's check.  Where QPBackend reads the CPU clock
  // before the update and before a solve's first chunk, the core reads it only where
  // the last reading plus the wall time since reaches the cap (Clock::passed): the
  // same decisions, without a system call where the cap is far.
  int solve(const MatrixXd& p, const VectorXd& q, const MatrixXd& e, const VectorXd& b,
            const MatrixXd& c, const VectorXd& lo, const VectorXd& hi, double deadline,
            VectorXd& x, Clock& now) {
    bool fresh = false;
    if (!qp_) {
      const double start = thread_time();
      setup(p, q, e, b, c, lo, hi);
      now.read();
      setup_cpu = now.cpu - start;
      deadline += setup_cpu;
      fresh = true;
    } else {
      double at;
      if (now.passed(deadline, at)) return kTimeLimit;
    }
    if (!fresh) {
      if (n_eq_)
        qp_->update(p, q, e, b, c, lo, hi);
      else
        qp_->update(p, q, std::nullopt, std::nullopt, c, lo, hi);
    }
    int why = run(deadline, x, now);
    if (why == kInfeasible) {
      // A warm start from a far previous solution can report a false infeasibility:
      // retry once from the equality-constrained guess.
      qp_->settings.initial_guess = pq::InitialGuessStatus::EQUALITY_CONSTRAINED_INITIAL_GUESS;
      why = run(deadline, x, now);
      qp_->settings.initial_guess = pq::InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
    }
    return why;
  }

  int setup_calls = 0;
  double chunk_cost = 0.0;  // the longest chunk so far [s of CPU time]
  double setup_cpu = 0.0;   // the set-up's CPU time in the last call [s] (0: updated)

 private:
  void setup(const MatrixXd& p, const VectorXd& q, const MatrixXd& e, const VectorXd& b,
             const MatrixXd& c, const VectorXd& lo, const VectorXd& hi) {
    ++setup_calls;
    qp_.emplace(n_, n_eq_, n_in_);
    qp_->settings.eps_abs = tolerance_;
    qp_->settings.eps_rel = 0.0;
    qp_->settings.max_iter = std::min(kChunk, max_iter_);
    qp_->settings.max_iter_in = kInner;
    qp_->settings.initial_guess = pq::InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
    try {
      if (n_eq_)
        qp_->init(p, q, e, b, c, lo, hi);
      else
        qp_->init(p, q, std::nullopt, std::nullopt, c, lo, hi);
    } catch (...) {
      qp_.reset();  // no half-set-up object: the next solve sets it up again
      throw;
    }
  }

  // QPBackend._proxqp_run: chunks of outer iterations, warm-started from the one before.
  int run(double deadline, VectorXd& x, Clock& now) {
    const pq::InitialGuessStatus first = qp_->settings.initial_guess;
    int done = 0, why = kNoFailure;
    // Clock::passed before the first chunk (after the update); then a chunk's end
    // reading serves as the next chunk's check.
    double start;
    bool over = now.passed(deadline, start);
    while (true) {
      if (over) {
        why = kTimeLimit;
        break;
      }
      qp_->settings.max_iter = std::min(kChunk, max_iter_ - done);
      qp_->solve();
      now.read();
      chunk_cost = std::max(chunk_cost, now.cpu - start);
      start = now.cpu;
      over = !(start < deadline);
      const auto& info = qp_->results.info;
      done += std::max<int>(1, static_cast<int>(info.iter_ext));
      if (info.status == pq::QPSolverOutput::PROXQP_SOLVED) {
        x = qp_->results.x;
        break;
      }
      if (info.status != pq::QPSolverOutput::PROXQP_MAX_ITER_REACHED) {
        why = kInfeasible;
        break;
      }
      if (done >= max_iter_) {
        why = kIterationLimit;
        break;
      }
      qp_->settings.initial_guess = pq::InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
    }
    qp_->settings.initial_guess = first;
    return why;
  }

  int n_, n_eq_, n_in_;
  double tolerance_;
  int max_iter_;
  std::optional<pq::dense::QP<double>> qp_;
};

DistributionSolver::DistributionSolver(int a, int d, int n_in, double tolerance, int max_iter,
                                       double w_motion_slack)
    : main_(std::make_unique<QpSolver>(a, d, n_in, tolerance, max_iter)),
      relaxed_(std::make_unique<QpSolver>(a, 0, n_in, tolerance, max_iter)),
      w_motion_slack_(w_motion_slack) {
  if (a <= 0 || d < 0 || n_in < 0 || max_iter <= 0)
    throw std::invalid_argument("a QP of no unknowns or no iterations");
}

DistributionSolver::~DistributionSolver() = default;

int DistributionSolver::setup_calls() const {
  return main_->setup_calls + relaxed_->setup_calls;
}

double DistributionSolver::chunk_cost() const {
  return std::max(main_->chunk_cost, relaxed_->chunk_cost);
}

void DistributionSolver::solve(const QpPieces& p, const VectorXd& last_safe, double time_limit,
                               SolveOut& out) {
  const Eigen::Index a = p.P.rows(), nw = p.C.rows() - a;
  if (last_safe.size() != a) throw std::invalid_argument("last safe torque of the wrong size");
  const double t0 = wall_time();  // the solves' wall time: time.perf_counter's clock
  Clock now;                      // the CPU clock's last reading
  now.read();
  const double cpu0 = now.cpu;
  double deadline = cpu0 + time_limit;
  main_->setup_cpu = relaxed_->setup_cpu = 0.0;
  out.status = 0;
  out.failure[0] = out.failure[1] = kNoFailure;
  int nf = 0;
  out.bad = 0;
  const bool parts[7] = {all_finite(p.P), all_finite(p.q), all_finite(p.E), all_finite(p.b),
                         all_finite(p.C), !has_nan(p.lower), !has_nan(p.upper)};
  for (int i = 0; i < 7; ++i)
    if (!parts[i]) out.bad |= 1 << i;
  bool solved = false;
  if (out.bad) {
    // Never hand NaN to a solver: the relaxed problem is built from the same arrays.
    out.status = 2;
    out.failure[nf++] = kNonFinite;
  } else {
    int why = main_->solve(p.P, p.q, p.E, p.b, p.C, p.lower, p.upper, deadline, out.tau, now);
    deadline += main_->setup_cpu;  // a one-time set-up does not count
    solved = why == kNoFailure && out.tau.allFinite();
    if (!solved) {
      out.failure[nf++] = why == kNoFailure ? kSolverError : why;
      out.status = 1;
      const double w2 = 2.0 * w_motion_slack_;
      p2_ = p.P + (w2 * p.E.transpose()) * p.E;
      q2_ = p.q - (w2 * p.E.transpose()) * p.b;
      const MatrixXd none(0, a);
      const VectorXd none_b(0);
      why = relaxed_->solve(p2_, q2_, none, none_b, p.C, p.lower, p.upper, deadline, out.tau,
                            now);
      solved = why == kNoFailure && out.tau.allFinite();
      if (!solved) {
        out.failure[nf++] = why == kNoFailure ? kSolverError : why;
        out.status = 2;
      }
    }
  }
  if (out.status == 2) out.tau = last_safe;
  out.solve_time = wall_time() - t0;
  // The solves' CPU time: to the last chunk's end (what the cap bounds).
  out.solve_cpu = now.cpu - cpu0 - main_->setup_cpu - relaxed_->setup_cpu;
  // distribution._at_bounds on C's first a + c rows (the torques, the grasp wrenches).
  ax_.noalias() = p.C.topRows(a + nw) * out.tau;
  out.at_bound.resize(a + nw);
  for (Eigen::Index i = 0; i < a + nw; ++i) {
    const double v = ax_(i), tol = 1e-6 * (1.0 + std::abs(v));
    out.at_bound(i) = std::abs(v - p.lower(i)) <= tol || std::abs(v - p.upper(i)) <= tol;
  }
  out.internal = p.Y_tau * out.tau + p.y0;
  out.motion_residual = (p.E * out.tau - p.b).norm();
}

}  // namespace coopctl
