// The closed chain's terms and direct dynamics (paper eqs. 11-24), compiled.
//
// The same algorithm as coopctl/model/terms.py and direct_dynamics.py, whose
// docstrings give the maths: with nu = [V_p; qd_e] (d + N), each arm's Cartesian
// inertia A_x = J^-T A J^-1 and bias c_x = J^-T c - A_x Jdot qd at its grasp,
// W_L = W L and h_L = L^T h stacked over the grasps,
//   M_sys = M_o + W_L A_x W_L^T,  b_sys = b_o + W_L (A_x h_L + c_x),  W_s = W_L J_a^-T,
// and the direct model M_sys nudot = W_s tau - b_sys (+ an external force).
// The arms' terms come from Pinocchio's algorithms (crba, nonLinearEffects, the frame
// Jacobian and classical acceleration, LOCAL_WORLD_ALIGNED); the object's come either
// from the rigid body below or, for the other objects, from the Python model.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <stdexcept>
#include <string>
#include <vector>

#include "flexible.hpp"

#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

namespace coopctl {

using Eigen::MatrixXd;
using Eigen::VectorXd;
using Eigen::VectorXi;
using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;
// A grasp's square Jacobian and its vectors: at most 6 x 6, on the stack.
using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6>;
using SmallVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 6, 1>;

// A grasp Jacobian too ill-conditioned (or singular): grasp index and 1-norm condition.
struct SingularJacobian : std::runtime_error {
  SingularJacobian(int grasp, double cond)
      : std::runtime_error(std::to_string(grasp) + " " + std::to_string(cond)),
        grasp(grasp), cond(cond) {}
  int grasp;
  double cond;
};

// M_sys is not positive definite (the Cholesky factorisation failed).
struct NotPositiveDefinite : std::runtime_error {
  NotPositiveDefinite() : std::runtime_error("M_sys is not positive definite") {}
};

// The object's pieces at a state, in 6-D coordinates [v; w; qd_e] (world axes):
// M_o (6+N, 6+N), b_o (6+N), and per grasp W_i (6+N, 6), h_i (6) and r_i (3).
struct ObjectTerms {
  MatrixXd M6;
  VectorXd b6;
  std::vector<MatrixXd> W6;
  std::vector<VectorXd> h6;
  std::vector<Vec3> r;
};

// Every matrix of evaluate_terms (coopctl/model/state.py: ClosedChainTerms).
struct Terms {
  MatrixXd W_L, A_x, Ja_invT, W_s, M_o, M_sys;
  VectorXd c_x, h_L, b_o, b_sys;
  std::vector<MatrixXd> J;        // per grasp, rows L_i of the frame Jacobian (c_i, m_i)
  std::vector<Small> J_inv;       // per grasp, J_i^-1 (terms(); empty for given terms)
  std::vector<VectorXd> Jdot_qd;  // per grasp (c_i)
  std::vector<Vec3> points;       // grasp points, world [m]
  std::vector<MatrixXd> transports;  // per grasp, W_i's task block transposed (d, d)
};

// One arm: its Pinocchio model and workspace, grasp frame and actuated joints.
struct ArmCore {
  pinocchio::Model model;
  pinocchio::Data data;
  pinocchio::FrameIndex frame;
  std::vector<int> actuated;
  MatrixXd A, J6;
  VectorXd c;
  Vec6 jdot6;
};

// How an arm's joints follow from its grasp frame's pose (coopctl/model/arms.py,
// IKSettings): the planar 3R closed form, or damped Newton on the frame error.
struct IkSpec {
  bool planar = false;
  int elbow = 0;
  int elbow_joint = 1;
  int max_iterations = 100;
  double tolerance = 1e-12;
  double l0 = 0.0, l1 = 0.0, l2 = 0.0, l3 = 0.0;  // planar link lengths [m]
  Mat3 base_rt = Mat3::Identity();                  // frame 0 of the planar IK, (R^T, p)
  Vec3 base_p = Vec3::Zero();
};

// What stopped close() or step(): the Python backend's own step, run again from the
// same state, names it (its error messages are the reference).
enum Status : int {
  kOk = 0,
  kUnreachable = 1,     // an arm's IK found no solution (or the wrong elbow branch)
  kSingular = 2,        // a grasp Jacobian too ill-conditioned
  kNotPositive = 3,     // M_sys or the Newton matrix not positive definite
  kNotFinite = 4,       // NaN or infinity in the state or the velocity
  kNoConvergence = 5,   // Newton did not converge
  kNotRotation = 6,     // a spatial pose's rotation drifted from orthonormal
  kUnsupported = 7,     // a case the core leaves to Python (two coincident grasp points,
                        // an input a binding cannot read as it is)
};

// The arms' joints and rates at an object state, per grasp.
struct Closure {
  std::vector<VectorXd> q, qd;
};

// fit_state's result: the object's pose (a planar one's heading, unwrapped), q_e and
// nu = [twist; qd_e], and the Gauss-Newton iterations taken.
struct Fit {
  Mat3 rotation;
  Vec3 position;
  double heading = 0.0;
  VectorXd q_e, nu;
  int iterations = 0;
  Closure arms;  // the closure at the fitted state, warm-started at the readings
};

// The distribution QP's weights and bounds (distribution_qp.py, DistributionSettings):
// the torque box (a), the rate limit times the period (a; empty: none) and the
// grasp-wrench bounds (c), +-1e20 where absent.
struct QpLimits {
  double w_internal = 1.0, w_effort = 0.0, w_rate = 0.0;
  VectorXd tau_lo, tau_hi, rate_step, wrench_lo, wrench_hi;
};

// The QP of one tick (distribution_qp.py, DistributionProblem): P (a, a), q (a),
// E = W_s (d, a), b (d), C (a + c, a), lower and upper (a + c), Y_tau (k, a), y0 (k),
// f0 (c).
struct QpPieces {
  MatrixXd P, E, C, Y_tau;
  VectorXd q, b, lower, upper, y0, f0;
};

// One implicit-midpoint step of the plant (coopctl/sim/plant.py, Plant.step).
struct StepOut {
  Mat3 rotation;
  Vec3 position;
  VectorXd twist, q_e, qd_e;
  Closure arms;
  int iterations = 0;
  double power = 0.0;          // tau . qd_a + f_ext . nu at the last midpoint [W]
  double damping_power = 0.0;  // qd_e^T D qd_e at the step's mean velocity [W]
  double energy = 0.0;         // the system's energy at the step's end [J]
};

class Chain {
 public:
  // models: each arm's Pinocchio model as Model::saveToString() gives it.
  Chain(const std::vector<std::string>& models, const std::vector<int>& frames,
        const std::vector<VectorXi>& actuated, const std::vector<int>& grasp_arm,
        const std::vector<VectorXi>& grasp_rows, const VectorXi& nu_rows, int dim,
        int n_elastic, double max_condition);

  // The rigid object of coopctl/model/objects/rigid.py (mass [kg], com in R_p [m],
  // inertia about the com in R_p axes [kg m^2], gravity world [m/s^2]) and each
  // grasp's rest position in R_p [m].
  void set_rigid(double mass, const Vec3& com, const Mat3& inertia, const Vec3& gravity,
                 const std::vector<Vec3>& positions);
  // A modal flexible body (flexible.hpp), its grasps at the nodes given there.
  void set_flexible(FlexibleObject obj);
  // True when the object's own terms are computed here (rigid or flexible).
  bool has_own() const { return rigid_ || flex_set_; }

  // The object's terms, written into `o` (its storage reused when the sizes repeat).
  void rigid_object(const Mat3& rotation, const Vec6& twist6, ObjectTerms& o) const;
  void own_object(const Mat3& rotation, const VectorXd& twist, const VectorXd& q_e,
                  const VectorXd& qd_e, ObjectTerms& o) const;
  ObjectTerms own_object(const Mat3& rotation, const VectorXd& twist, const VectorXd& q_e,
                         const VectorXd& qd_e) const;
  // A task-coordinate twist (d) embedded in 6-D [v; w] (zeros outside the task).
  Vec6 twist_6d(const VectorXd& twist) const;
  // The closed-chain terms, written into `t` (no allocation when its sizes repeat).
  void terms(const ObjectTerms& obj, const std::vector<VectorXd>& q,
             const std::vector<VectorXd>& qd, Terms& t);
  Terms terms(const ObjectTerms& obj, const std::vector<VectorXd>& q,
              const std::vector<VectorXd>& qd);

  // nudot (d + N), stacked grasp wrenches f (c), joint accelerations per arm.
  struct Direct {
    VectorXd nudot, f;
    std::vector<VectorXd> qdd;
  };
  // The direct model from given terms (every size checked): solve_into's numbers.
  Direct direct(const Terms& t, const VectorXd& tau, const VectorXd* external);
  // The direct model of the object's own terms at a state, into `out` (caller-owned):
  // [nudot (d + N); f (c); qdd of each grasp's arm], from the chain's own workspace.
  // Returns kOk, kNotFinite (tau not finite: Python's check names the entry) or
  // kNotPositive (M_sys not positive definite); throws SingularJacobian.
  int direct_into(const Mat3& rotation, const VectorXd& twist, const VectorXd& q_e,
                  const VectorXd& qd_e, const std::vector<VectorXd>& q,
                  const std::vector<VectorXd>& qd, const VectorXd& tau,
                  const VectorXd* external, Eigen::Ref<VectorXd> out);
  // The size direct_into's `out` must have.
  int direct_size() const;
  // direct_into's inputs as a binding copies them out of numpy's arrays (module.cpp's
  // read_state): reused from call to call, so that reading them allocates nothing.
  struct Inputs {
    Mat3 rotation;
    VectorXd twist, q_e, qd_e, tau, external;
    std::vector<VectorXd> q, qd;
  };
  Inputs& inputs() { return in_; }

  // One arm's terms (A, c, J (6, m), Jdot qd (6)) at (q, qd), for the tests.
  const ArmCore& arm_terms(int arm, const VectorXd& q, const VectorXd& qd);

  // The closure (coopctl/model/closure.py): each arm's IK and its grasp rotation in
  // R_p axes (Grasp.rotation); grasp k held by arm k.  Needs an object set here (rigid
  // or flexible).  rotation_tolerance: checks.ROTATION_TOLERANCE, which a spatial
  // step's poses must meet (||R^T R - I||_F below it, det R > 0), as state_at checks.
  void set_closure(std::vector<IkSpec> ik, std::vector<Mat3> grasp_rotation,
                   double rotation_tolerance);
  bool has_closure() const { return closure_set_; }
  // close_chain: the arms at the object pose (rotation, position) moving with the task
  // twist (d) and elastic state, each arm's IK warm-started at warm[k].
  int close(const Mat3& rotation, const Vec3& position, const VectorXd& twist,
            const VectorXd& q_e, const VectorXd& qd_e, const std::vector<VectorXd>& warm,
            Closure& out);
  // Plant.step: the implicit midpoint rule by simplified Newton, tau (a) held and the
  // external generalised force f_ext (d + N) over a step h [s].
  int step(const Mat3& rotation, const Vec3& position, const VectorXd& twist,
           const VectorXd& q_e, const VectorXd& qd_e, const std::vector<VectorXd>& arm_q,
           const VectorXd& tau, const VectorXd& f_ext, double h, double newton_tolerance,
           int max_newton, StepOut& out);
  // CooperativeSystem.energy: kinetic and gravity of arms and object, + elastic [J].
  double energy(const Mat3& rotation, const Vec3& position, const VectorXd& twist,
                const VectorXd& q_e, const VectorXd& qd_e, const std::vector<VectorXd>& q,
                const std::vector<VectorXd>& qd);

  // KinematicEstimator.estimate's fit (estimate.cpp): the pose and q_e by Gauss-Newton
  // on the closure error of the grasps in pose_grasps (their arms' joints q, per arm),
  // from (rotation, position; a planar pose's heading) and q_e, until a step's norm is
  // below tolerance; then nu = [twist; qd_e] from the guess's by least squares on the
  // grasps in rate_grasps (their arms' rates qd, zero after the grasp frame); then the
  // closure there (close(), warm-started at q).  Needs the closure set.  kOk,
  // kNotFinite, kNoConvergence or a status of close() (Python names them).
  int fit_state(const std::vector<VectorXd>& q, const std::vector<VectorXd>& qd,
                const std::vector<int>& pose_grasps, const std::vector<int>& rate_grasps,
                const Mat3& rotation, const Vec3& position, double heading,
                const VectorXd& q_e, const VectorXd& nu, double tolerance, int max_iterations,
                Fit& out);
  // The internal-wrench split of internal.py: each grasp's selection L_i (d, c_i) and
  // load share mu_i.
  void set_internal(std::vector<MatrixXd> selections, std::vector<double> shares);
  // Whether internal_projector covers this system: a rigid object, two full grasps.
  bool has_internal() const;
  // internal_projector: Y (k, c) with the grasps at world points [m] for the object at
  // (rotation, position).  kOk, kSingular (G M_v G^T singular), kNotFinite or
  // kUnsupported (coincident points: Python's general basis).
  int internal_projector(const Mat3& rotation, const Vec3& position,
                         const std::vector<Vec3>& points, MatrixXd& y) const;

  // build_distribution (distribution.cpp) at the state (pose, twist, the arms' q, qd)
  // for the commanded acceleration acc (d), the internal demand (k) and the previous
  // torque (a).  kOk or a status of internal_projector; throws SingularJacobian.
  int distribution(const Mat3& rotation, const Vec3& position, const VectorXd& twist,
                   const std::vector<VectorXd>& q, const std::vector<VectorXd>& qd,
                   const VectorXd& acc, const VectorXd& demand, const VectorXd& prev,
                   const QpLimits& lim, QpPieces& out);
  // measured_internal_wrench: the wrist readings (sensor axes, (d) each) in world axes
  // at the sensor frames the measured joints give, along each L_i, projected by Y at
  // the grasp points those joints give.  kOk or a status of internal_projector.
  int measured_internal(const Mat3& rotation, const Vec3& position,
                        const std::vector<VectorXd>& joints,
                        const std::vector<VectorXd>& wrists, VectorXd& y);

  int n_grasps() const { return static_cast<int>(grasp_arm_.size()); }
  int dim() const { return dim_; }
  int n_elastic() const { return n_elastic_; }
  int n_actuated() const { return act_.back(); }
  int n_components() const { return comp_.back(); }
  int n_arms() const { return static_cast<int>(arms_.size()); }
  int grasp_arm(int k) const { return grasp_arm_[static_cast<std::size_t>(k)]; }
  int arm_nq(int arm) const { return arms_[static_cast<std::size_t>(arm)].model.nq; }
  int arm_nv(int arm) const { return arms_[static_cast<std::size_t>(arm)].model.nv; }

 private:
  void eval_arm(ArmCore& arm, const VectorXd& q, const VectorXd& qd);
  // Grasp k of the rigid object: W_i (6, 6), h_i (6), r_i (3), world axes.
  void rigid_grasp(int k, const Mat3& rotation, const Vec6& twist6, MatrixXd& w, VectorXd& h,
                   Vec3& r) const;
  // The rows L_i of an arm's frame Jacobian (arm.J6, as last computed): (c_i, m_i).
  static Small grasp_rows(const ArmCore& arm, const VectorXi& rows);
  int solve_ik(int arm, const Mat3& t_rot, const Vec3& t_pos, const VectorXi& rows,
               const VectorXd& warm, VectorXd& q);
  // The pose moved by the task twist xi (d) over unit time (coopctl/model/pose.py).
  void retract(const Mat3& rotation, const Vec3& position, const VectorXd& xi, Mat3& r_out,
               Vec3& p_out) const;
  bool is_rotation(const Mat3& r) const;
  // Grasp k's W_i (6 + N, 6), r_i and world rotation at (rotation, q_e), at rest.
  void grasp_frame(int k, const Mat3& rotation, const VectorXd& q_e, MatrixXd& w6, Vec3& r,
                   Mat3& grot) const;
  // M_sys nudot = W_s tau - b_sys (+ external) by Cholesky, then each grasp's wrench and
  // its arm's joint accelerations, into out (direct_size()); kOk or kNotPositive.
  int solve_into(const Terms& t, const VectorXd& tau, const VectorXd* external,
                 Eigen::Ref<VectorXd> out);

  std::vector<IkSpec> ik_;
  std::vector<Mat3> grasp_rotation_;
  bool closure_set_ = false;
  // internal_projector in the fixed sizes of a d-dimensional task (estimate.cpp).
  template <int D>
  int projector(const Mat3& rotation, const Vec3& position, const std::vector<Vec3>& points,
                MatrixXd& y) const;
  std::vector<MatrixXd> selections_;
  std::vector<double> shares_;
  bool internal_set_ = false;
  double rotation_tolerance_ = 1e-9;

  std::vector<ArmCore> arms_;
  std::vector<int> grasp_arm_;
  std::vector<VectorXi> grasp_rows_;
  VectorXi nu_rows_;
  std::vector<int> comp_, act_;  // cumulative component and actuator offsets
  int dim_, n_elastic_;
  double max_condition_;
  bool rigid_ = false;
  bool flex_set_ = false;
  FlexibleObject flex_;
  double mass_ = 0.0;
  Vec3 com_, gravity_;
  Mat3 inertia_;
  std::vector<Vec3> positions_;
  // direct_into's workspace: reused from call to call, so that it allocates nothing.
  ObjectTerms work_obj_;
  Terms work_terms_;
  Eigen::LLT<MatrixXd> work_llt_;
  VectorXd work_rhs_, work_vdot_;
  MatrixXd work_wa_;  // terms(): one grasp's W_L,i A_x,i (d + N, c_i)
  Inputs in_;
};

}  // namespace coopctl
