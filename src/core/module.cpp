// coopctl.model._core: the compiled closed-chain core (issue 17), bound by nanobind.
// The Python side is coopctl/model/compiled.py; chain.hpp gives the maths.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <cstdint>
#include <cstring>
#include <optional>

#include "chain.hpp"
#include "observer.hpp"
#include "qp.hpp"
#include "rigid_tick.hpp"

namespace nb = nanobind;
using namespace coopctl;

namespace {

using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

using TermsTuple =
    std::tuple<MatrixXd, MatrixXd, VectorXd, VectorXd, MatrixXd, MatrixXd, MatrixXd, VectorXd,
               MatrixXd, VectorXd, std::vector<MatrixXd>, std::vector<VectorXd>,
               std::vector<Vec3>, std::vector<MatrixXd>>;
using DirectTuple = std::tuple<VectorXd, VectorXd, std::vector<VectorXd>>;

TermsTuple as_tuple(Terms&& t) {
  return {std::move(t.W_L), std::move(t.A_x), std::move(t.c_x), std::move(t.h_L),
          std::move(t.Ja_invT), std::move(t.W_s), std::move(t.M_o), std::move(t.b_o),
          std::move(t.M_sys), std::move(t.b_sys), std::move(t.J), std::move(t.Jdot_qd),
          std::move(t.points), std::move(t.transports)};
}

// Reads one packed input array of the tick's calls, part by part, its size checked.
struct Packed {
  nb::DRef<const VectorXd> in;
  Eigen::Index o = 0;
  VectorXd take(Eigen::Index n) {
    if (o + n > in.size()) throw std::invalid_argument("in of the wrong size");
    VectorXd v = in.segment(o, n);
    o += n;
    return v;
  }
  // A rotation as numpy keeps it: 9 values, row-major.
  Mat3 rotation() {
    const VectorXd r = take(9);
    return Eigen::Map<const RowMat3>(r.data());
  }
  void done() const {
    if (o != in.size()) throw std::invalid_argument("in of the wrong size");
  }
};

// A float64 array read through the buffer protocol.  nanobind's ndarray and Eigen
// casters import a numpy array by its __dlpack__ capsule, about 0.3 us an argument;
// PyObject_GetBuffer takes a tenth of that.  ok() is false for another dtype (or byte
// order) or a missing buffer: the caller converts and calls again.  Entries are read by
// memcpy, so an unaligned array (a field of a packed record) reads as any other.  The
// view is released at scope end.
class Buffer {
 public:
  Buffer(nb::handle h, bool writable) {
    const int flags = PyBUF_STRIDES | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(h.ptr(), &view_, flags) != 0) {
      PyErr_Clear();
      return;
    }
    held_ = true;
    ok_ = view_.itemsize == 8 && view_.format != nullptr && native_double(view_.format);
  }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  ~Buffer() {
    if (held_) PyBuffer_Release(&view_);
  }
  bool ok() const { return ok_; }
  // Entry (i) of a 1-D array or (i, j) of a 2-D one, by the buffer's strides.
  double at(Py_ssize_t i) const { return load(i * view_.strides[0]); }
  double at(Py_ssize_t i, Py_ssize_t j) const {
    return load(i * view_.strides[0] + j * view_.strides[1]);
  }
  bool is_1d() const { return view_.ndim == 1; }
  bool is_matrix(Py_ssize_t r, Py_ssize_t c) const {
    return view_.ndim == 2 && view_.shape[0] == r && view_.shape[1] == c;
  }
  // A 1-D array's values into v (resized to its length).
  void copy_to(VectorXd& v) const {
    const Py_ssize_t n = view_.shape[0];
    v.resize(n);
    for (Py_ssize_t i = 0; i < n; ++i) v(i) = at(i);
  }
  // An aligned, contiguous 1-D array as a read-only Eigen vector, or an empty map.
  Eigen::Map<const VectorXd> view() const {
    if (!ok_ || view_.ndim != 1 || view_.strides[0] != 8 || view_.shape[0] == 0 ||
        reinterpret_cast<std::uintptr_t>(view_.buf) % alignof(double) != 0)
      return {nullptr, 0};
    return {static_cast<const double*>(view_.buf), view_.shape[0]};
  }
  // A writable, aligned, contiguous 1-D array as an Eigen vector, or an empty map.
  Eigen::Map<VectorXd> contiguous() {
    if (!ok_ || view_.readonly || view_.ndim != 1 || view_.strides[0] != 8 ||
        reinterpret_cast<std::uintptr_t>(view_.buf) % alignof(double) != 0)
      return {nullptr, 0};
    return {static_cast<double*>(view_.buf), view_.shape[0]};
  }

 private:
  // The struct-module codes of a double in this machine's byte order.
  static bool native_double(const char* f) {
    if (std::strcmp(f, "d") == 0 || std::strcmp(f, "@d") == 0 || std::strcmp(f, "=d") == 0)
      return true;
    const uint16_t probe = 1;
    const bool little = *reinterpret_cast<const unsigned char*>(&probe) == 1;
    return std::strcmp(f, little ? "<d" : ">d") == 0;
  }
  double load(Py_ssize_t offset) const {
    double x;
    std::memcpy(&x, static_cast<const char*>(view_.buf) + offset, sizeof x);
    return x;
  }
  Py_buffer view_{};
  bool held_ = false, ok_ = false;
};

// Copies a float64 3 x 3 array into r: false for another dtype or shape, or no array.
bool read_rotation(nb::handle h, Mat3& r) {
  const Buffer b(h, false);
  if (!b.ok() || !b.is_matrix(3, 3)) return false;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = b.at(i, j);
  return true;
}

// Copies one float64 1-D array into v: false for another dtype or shape, or no array.
bool read_vector(nb::handle h, VectorXd& v) {
  const Buffer b(h, false);
  if (!b.ok() || !b.is_1d()) return false;
  b.copy_to(v);
  return true;
}

// nb::cast, its failure a TypeError (as an argument nanobind cannot convert).
template <class T>
T cast_or_type_error(nb::handle h) {
  try {
    return nb::cast<T>(h);
  } catch (const nb::cast_error&) {
    throw nb::type_error("an argument of another type or shape");
  }
}

// A 1-D float64 array's values by the buffer protocol, anything else by nanobind's
// converting caster.
VectorXd vector_of(nb::handle h) {
  VectorXd v;
  if (!read_vector(h, v)) v = cast_or_type_error<VectorXd>(h);
  return v;
}

// Copies a tuple of float64 1-D arrays into vs, one per item (a tuple cannot change
// while its items are read; a list goes the caller's converting way).
bool read_vectors(nb::handle h, std::vector<VectorXd>& vs) {
  PyObject* seq = h.ptr();
  if (!PyTuple_Check(seq)) return false;
  const Py_ssize_t n = PyTuple_GET_SIZE(seq);
  vs.resize(static_cast<std::size_t>(n));
  for (Py_ssize_t i = 0; i < n; ++i)
    if (!read_vector(PyTuple_GET_ITEM(seq, i), vs[static_cast<std::size_t>(i)])) return false;
  return true;
}

// A SystemState's parts (rotation (3, 3), twist, q_e, qd_e, arm_q, arm_qd) and tau into
// the chain's Inputs; false when one is not a native float64 array of its number of
// dimensions (1-D; the rotation 3 x 3) or the joints not a tuple of them.
bool read_state(Chain::Inputs& in, nb::handle rot, nb::handle twist, nb::handle q_e,
                nb::handle qd_e, nb::handle q, nb::handle qd, nb::handle tau) {
  return read_rotation(rot, in.rotation) && read_vector(twist, in.twist) && read_vector(q_e, in.q_e) &&
         read_vector(qd_e, in.qd_e) && read_vectors(q, in.q) && read_vectors(qd, in.qd) &&
         read_vector(tau, in.tau);
}

DirectTuple as_tuple(Chain::Direct&& d) {
  return {std::move(d.nudot), std::move(d.f), std::move(d.qdd)};
}

ObjectTerms given(const MatrixXd& m6, const VectorXd& b6, const std::vector<MatrixXd>& w6,
                  const std::vector<VectorXd>& h6, const std::vector<Vec3>& r) {
  return ObjectTerms{m6, b6, w6, h6, r};
}

// distribution_into's lim: (w_internal, w_effort, w_rate), tau_lo, tau_hi (a),
// wrench_lo, wrench_hi (c), then the rate step (a) or nothing.
QpLimits read_limits(const Chain& c, const nb::DRef<const VectorXd>& lim) {
  const int a = c.n_actuated(), nc = c.n_components();
  const Eigen::Index nl = 3 + 2 * a + 2 * nc;
  if (lim.size() != nl && lim.size() != nl + a)
    throw std::invalid_argument("lim of the wrong size");
  return QpLimits{lim(0), lim(1), lim(2), lim.segment(3, a), lim.segment(3 + a, a),
                  lim.tail(lim.size() - nl), lim.segment(3 + 2 * a, nc),
                  lim.segment(3 + 2 * a + nc, nc)};
}

// distribution_into's inputs read and the QP built (Chain::distribution) into p.
int build_qp(Chain& c, const nb::DRef<const VectorXd>& in, const nb::DRef<const VectorXd>& lim,
             QpPieces& p) {
  const int n_arm = c.n_arms(), d = c.dim(), a = c.n_actuated(), nc = c.n_components(),
            k = nc - d;
  Packed pk{in};
  const Mat3 rot = pk.rotation();
  const Vec3 pos = pk.take(3);
  const VectorXd twist = pk.take(d);
  std::vector<VectorXd> q, qd;
  for (int i = 0; i < n_arm; ++i) q.push_back(pk.take(c.arm_nq(i)));
  for (int i = 0; i < n_arm; ++i) qd.push_back(pk.take(c.arm_nv(i)));
  const VectorXd acc = pk.take(d), demand = pk.take(k), prev = pk.take(a);
  pk.done();
  return c.distribution(rot, pos, twist, q, qd, acc, demand, prev, read_limits(c, lim), p);
}

using SenseTuple = std::tuple<int, int, int, int, int, int, int, int>;

// The size of fit_state_into's out: R (9), p (3), twist (d), q_e, qd_e (N), each grasp's
// arm's q, then its qd, then the heading.
Eigen::Index fit_size(const Chain& c) {
  Eigen::Index size = 13 + c.dim() + 2 * c.n_elastic();
  for (int k = 0; k < c.n_grasps(); ++k)
    size += c.arm_nq(c.grasp_arm(k)) + c.arm_nv(c.grasp_arm(k));
  return size;
}

// A fit written as fit_state_into's out lays it out, from out(w) on; returns the end.
Eigen::Index put_fit(const Chain& c, const Fit& f, Eigen::Ref<VectorXd> out, Eigen::Index w) {
  const int d = c.dim(), nm = c.n_elastic();
  auto put = [&](const auto& v) {
    out.segment(w, v.size()) = v;
    w += v.size();
  };
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out(w++) = f.rotation(i, j);
  put(f.position);
  put(f.nu.head(d));
  put(f.q_e);
  put(f.nu.tail(nm));
  for (const VectorXd& v : f.arms.q) put(v);
  for (const VectorXd& v : f.arms.qd) put(v);
  out(w++) = f.heading;
  return w;
}

// distribute_into's out after its QP's solves: tau (a), the internal wrench (k), the
// flags of C's first a + c rows, |E tau - b|, wall and CPU time; returns the end.
Eigen::Index put_solve(const SolveOut& r, Eigen::Ref<VectorXd> out, Eigen::Index w) {
  const Eigen::Index a = r.tau.size(), k = r.internal.size(), n = r.at_bound.size();
  out.segment(w, a) = r.tau;
  out.segment(w + a, k) = r.internal;
  out.segment(w + a + k, n) = r.at_bound.cast<double>();
  w += a + k + n;
  out(w++) = r.motion_residual;
  out(w++) = r.solve_time;
  out(w++) = r.solve_cpu;
  return w;
}

}  // namespace

// rigid_sense_into's work (the binding reads its arrays by the buffer protocol).
SenseTuple rigid_sense_call(Chain& c, const nb::DRef<const VectorXd>& in,
                            const nb::DRef<const VectorXd>& guess,
                            const nb::DRef<const VectorXd>& stat,
                            const nb::DRef<const VectorXd>& lim, DistributionSolver& solver,
                            double time_limit, double tol, int max_iterations,
                            Eigen::Ref<VectorXd> filt, Eigen::Ref<VectorXd> integ,
                            Eigen::Ref<VectorXd> out) {
  // RigidController.sense in one call (rigid_tick.hpp).  in: each arm's q,
  // each grasp's wrist reading (d, sensor axes), the reference pose (planar
  // (x, y, theta); spatial 4 x 4, row-major), twist (d) and acceleration (d), the
  // demand (k), the last safe torque (a), then t, the encoders' sample time
  // and k_i.  guess: the fit's warm start as the state's first parts (the last
  // tick's out, or a state packed so): R (9, row-major), p (3), twist (d), q_e
  // (N), qd_e (N), anything after them unread; a planar heading is
  // atan2(R_10, R_00), as Python's.  stat: kp (d), kd (d), each joint's
  // support flag (arms stacked), the rate filter's cut-off.  filt: the
  // filter's [q_prev; rates; t_prev],
  // integ: [integral (k); t_last; 1 if t_last holds a tick else 0], both
  // updated in place on success.  out: fit_state_into's out, the measured
  // internal wrench (k), the QP's demand (k), then put_solve's.  Returns
  // (fit status, iterations, measured status, build status, QP status, the
  // two failures, the mask of non-finite parts); a step not kOk leaves the
  // next ones unrun and the state unchanged.
  const int n_arm = c.n_arms(), d = c.dim(), nm = c.n_elastic(),
            a = c.n_actuated(), nc = c.n_components(), k = nc - d;
  const Eigen::Index fs = fit_size(c);
  if (out.size() != fs + k + k + 2 * a + k + nc + 3)
    throw std::invalid_argument("out of the wrong size");
  if (c.n_grasps() != n_arm) throw std::invalid_argument("one grasp per arm");
  Packed p{in};
  SenseIn s;
  Eigen::Index nq = 0;
  for (int i = 0; i < n_arm; ++i) {
    s.q.push_back(p.take(c.arm_nq(i)));
    nq += c.arm_nq(i);
  }
  // The guess: a packed state, or a whole out of this call's size.
  if (guess.size() != 12 + d + 2 * nm && guess.size() != out.size())
    throw std::invalid_argument("guess of the wrong size");
  Packed g{guess};
  s.rotation = g.rotation();
  s.position = g.take(3);
  s.nu.resize(d + nm);
  s.nu.head(d) = g.take(d);
  s.q_e = g.take(nm);
  s.nu.tail(nm) = g.take(nm);
  s.heading = d == 3 ? std::atan2(s.rotation(1, 0), s.rotation(0, 0)) : 0.0;
  for (int i = 0; i < n_arm; ++i) s.wrists.push_back(p.take(d));
  if (d == 3) {
    const VectorXd r = p.take(3);
    s.ref_position = Vec3(r(0), r(1), 0.0);
    s.ref_angle = r(2);
    s.ref_rotation.setIdentity();
  } else {
    const VectorXd r = p.take(16);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) s.ref_rotation(i, j) = r(4 * i + j);
      s.ref_position(i) = r(4 * i + 3);
    }
  }
  s.ref_twist = p.take(d);
  s.ref_acc = p.take(d);
  s.demand = p.take(k);
  s.last_safe = p.take(a);
  const VectorXd scalars = p.take(3);
  p.done();
  s.t = scalars(0);
  s.t_sample = scalars(1);
  s.ki = scalars(2);
  Packed st{stat};
  s.kp = st.take(d);
  s.kd = st.take(d);
  for (int i = 0; i < n_arm; ++i)
    s.supports.push_back(st.take(c.arm_nq(i)).cast<int>());
  s.cutoff = st.take(1)(0);
  st.done();
  s.tolerance = tol;
  s.max_iterations = max_iterations;
  if (filt.size() != 2 * nq + 1 || integ.size() != k + 2)
    throw std::invalid_argument("state of the wrong size");
  SenseState state{filt.segment(0, nq), filt.segment(nq, nq), filt(2 * nq),
                   integ.head(k), integ(k), integ(k + 1)};
  SenseOut r;
  rigid_sense(c, solver, s, read_limits(c, lim), time_limit, state, r);
  if (r.fit_status != kOk)
    return std::make_tuple(r.fit_status, 0, int{kUnsupported}, int{kUnsupported}, 0,
                           -1, -1, 0);
  const Eigen::Index w = put_fit(c, r.fit, out, 0);
  if (r.measured_status != kOk || r.build_status != kOk)
    return std::make_tuple(int{kOk}, r.fit.iterations, r.measured_status,
                           r.build_status, 0, -1, -1, 0);
  out.segment(w, k) = r.measured;
  out.segment(w + k, k) = r.commanded;
  put_solve(r.solve, out, w + 2 * k);
  const SolveOut& q = r.solve;
  return std::make_tuple(int{kOk}, r.fit.iterations, int{kOk}, int{kOk}, q.status,
                         q.failure[0], q.failure[1], q.bad);
}

NB_MODULE(_core, m) {
  m.doc() = "coopctl's compiled closed-chain core (see coopctl.model.compiled)";
  m.attr("pinocchio_version") = COOPCTL_PINOCCHIO_VERSION;
  // The statuses of close(), step() and direct_into() (chain.hpp: Status).
  m.attr("NOT_FINITE") = static_cast<int>(kNotFinite);
  m.attr("SINGULAR") = static_cast<int>(kSingular);
  m.attr("UNSUPPORTED") = static_cast<int>(kUnsupported);

  static nb::object singular = nb::exception<SingularJacobian>(m, "SingularJacobian");
  static nb::object not_pd = nb::exception<NotPositiveDefinite>(m, "NotPositiveDefinite");
  nb::register_exception_translator([](const std::exception_ptr& p, void*) {
    try {
      std::rethrow_exception(p);
    } catch (const SingularJacobian& e) {
      nb::object args = nb::make_tuple(e.grasp, e.cond);
      PyErr_SetObject(singular.ptr(), args.ptr());
    } catch (const NotPositiveDefinite& e) {
      PyErr_SetString(not_pd.ptr(), e.what());
    }
  });

  nb::class_<LinearObserver>(m, "LinearObserver")
      .def(nb::init<MatrixXd, MatrixXd, MatrixXd, MatrixXd, MatrixXd, VectorXd>(),
           nb::arg("A"), nb::arg("B"), nb::arg("C"), nb::arg("D"), nb::arg("M"), nb::arg("y0"))
      .def("step", &LinearObserver::step, nb::arg("z"), nb::arg("inputs"), nb::arg("pre"),
           nb::arg("u_corr"), nb::arg("y"), nb::arg("z_s").noconvert(),
           nb::arg("z_n").noconvert());

  nb::class_<DistributionSolver>(m, "DistributionSolver")
      .def(nb::init<int, int, int, double, int, double>(), nb::arg("a"), nb::arg("d"),
           nb::arg("n_in"), nb::arg("tolerance"), nb::arg("max_iter"),
           nb::arg("w_motion_slack"))
      .def_prop_ro("setup_calls", &DistributionSolver::setup_calls)
      .def_prop_ro("chunk_cost", &DistributionSolver::chunk_cost);

  nb::class_<Chain>(m, "Chain")
      .def(nb::init<const std::vector<std::string>&, const std::vector<int>&,
                    const std::vector<VectorXi>&, const std::vector<int>&,
                    const std::vector<VectorXi>&, const VectorXi&, int, int, double>(),
           nb::arg("models"), nb::arg("frames"), nb::arg("actuated"), nb::arg("grasp_arm"),
           nb::arg("grasp_rows"), nb::arg("nu_rows"), nb::arg("dim"), nb::arg("n_elastic"),
           nb::arg("max_condition"))
      .def("set_rigid", &Chain::set_rigid, nb::arg("mass"), nb::arg("com"),
           nb::arg("inertia"), nb::arg("gravity"), nb::arg("positions"))
      .def("set_flexible",
           [](Chain& c, double mass, const Vec3& s0, const MatrixXd& mve, const Mat3& a0,
              const Mat3& m_oo0, const MatrixXd& a1_r, const MatrixXd& sym_r,
              const MatrixXd& h1s_r, const MatrixXd& g1_r, const MatrixXd& b0,
              const MatrixXd& b1_r, const MatrixXd& m_template, const MatrixXd& h1s_m_sym,
              const MatrixXd& g1s_t, const MatrixXd& d_template, const MatrixXd& w_template,
              const MatrixXd& k, const MatrixXd& d, const Vec3& gravity,
              const std::vector<Vec3>& x, const std::vector<MatrixXd>& pd,
              const std::vector<MatrixXd>& pr) {
             FlexibleObject o;
             o.n = static_cast<int>(mve.cols());
             o.mass = mass;
             o.s0 = s0;
             o.Mve = mve;
             o.A0 = a0;
             o.M_oo0 = m_oo0;
             o.A1_r = a1_r;
             o.sym_r = sym_r;
             o.h1s_r = h1s_r;
             o.G1_r = g1_r;
             o.B0 = b0;
             o.B1_r = b1_r;
             o.M_template = m_template;
             o.h1s_m_sym = h1s_m_sym;
             o.g1s_t = g1s_t;
             o.D_template = d_template;
             o.W_template = w_template;
             o.K = k;
             o.D = d;
             o.gravity = gravity;
             o.X = x;
             o.Pd = pd;
             o.Pr = pr;
             c.set_flexible(std::move(o));
           })
      .def_prop_ro("has_own", &Chain::has_own)
      .def("terms_own",
           [](Chain& c, nb::DRef<const RowMat3> rot, const VectorXd& twist, const VectorXd& q_e,
              const VectorXd& qd_e, const std::vector<VectorXd>& q,
              const std::vector<VectorXd>& qd) {
             // Rotations are taken as numpy's row-major 3 x 3: a column-major Mat3 would
             // make nanobind fail its first match and convert (3 us a call).
             return as_tuple(c.terms(c.own_object(Mat3(rot), twist, q_e, qd_e), q, qd));
           })
      .def("direct_size", &Chain::direct_size)
      .def("direct_into",
           [](Chain& c, nb::handle rot, nb::handle twist, nb::handle q_e, nb::handle qd_e,
              nb::handle q, nb::handle qd, nb::handle tau, nb::handle ext, nb::handle out) {
             // The direct model into `out` (Chain::direct_into), the state's arrays read
             // by the buffer protocol (Buffer).  kUnsupported when an input is not a
             // native float64 array of its shape's rank (read_state) or tau not of size
             // a: the caller converts and checks, and calls again.
             Chain::Inputs& in = c.inputs();
             // tau not float64 of the size a, or not finite: left to the caller's check.
             if (!read_state(in, rot, twist, q_e, qd_e, q, qd, tau) ||
                 in.tau.size() != c.n_actuated())
               return int(kUnsupported);
             const bool has_ext = !ext.is_none();
             if (has_ext && !read_vector(ext, in.external)) return int(kUnsupported);
             Buffer o(out, true);
             Eigen::Map<VectorXd> dst = o.contiguous();
             if (dst.data() == nullptr)
               throw std::invalid_argument("out must be a writable contiguous float64 array");
             return c.direct_into(in.rotation, in.twist, in.q_e, in.qd_e, in.q, in.qd, in.tau,
                                  has_ext ? &in.external : nullptr, dst);
           },
           nb::arg("rotation"), nb::arg("twist"), nb::arg("q_e"), nb::arg("qd_e"),
           nb::arg("arm_q"), nb::arg("arm_qd"), nb::arg("tau"), nb::arg("external").none(),
           nb::arg("out"))
      .def("terms_object",
           [](Chain& c, const MatrixXd& m6, const VectorXd& b6,
              const std::vector<MatrixXd>& w6, const std::vector<VectorXd>& h6,
              const std::vector<Vec3>& r, const std::vector<VectorXd>& q,
              const std::vector<VectorXd>& qd) {
             return as_tuple(c.terms(given(m6, b6, w6, h6, r), q, qd));
           })
      .def("direct_object",
           [](Chain& c, const MatrixXd& m6, const VectorXd& b6,
              const std::vector<MatrixXd>& w6, const std::vector<VectorXd>& h6,
              const std::vector<Vec3>& r, const std::vector<VectorXd>& q,
              const std::vector<VectorXd>& qd, const VectorXd& tau,
              std::optional<VectorXd> ext) {
             Terms t = c.terms(given(m6, b6, w6, h6, r), q, qd);
             return as_tuple(c.direct(t, tau, ext ? &*ext : nullptr));
           })
      .def("direct_terms",
           [](Chain& c, const MatrixXd& m_sys, const MatrixXd& w_s, const VectorXd& b_sys,
              const MatrixXd& w_l, const VectorXd& h_l, const MatrixXd& ja,
              const MatrixXd& a_x, const VectorXd& c_x, const std::vector<MatrixXd>& js,
              const std::vector<VectorXd>& jdots, const VectorXd& tau,
              std::optional<VectorXd> ext) {
             // The direct model from given terms (ClosedChainTerms' arrays): the same
             // solve as direct_into / direct_object.
             Terms t;
             t.M_sys = m_sys;
             t.W_s = w_s;
             t.b_sys = b_sys;
             t.W_L = w_l;
             t.h_L = h_l;
             t.Ja_invT = ja;
             t.A_x = a_x;
             t.c_x = c_x;
             t.J = js;
             t.Jdot_qd = jdots;
             if (static_cast<int>(js.size()) != c.n_grasps() ||
                 static_cast<int>(jdots.size()) != c.n_grasps())
               throw std::invalid_argument("one Jacobian and Jdot qd per grasp");
             return as_tuple(c.direct(t, tau, ext ? &*ext : nullptr));
           })
      .def("set_closure",
           [](Chain& c,
              const std::vector<std::tuple<bool, int, int, int, double, Eigen::Vector4d,
                                           Mat3, Vec3>>& ik,
              const std::vector<Mat3>& grasp_rotation, double rotation_tolerance) {
             // Per arm: (planar, elbow, elbow_joint, max_iterations, tolerance,
             // (l0, l1, l2, l3), base R^T, base p); per grasp its rotation in R_p.
             std::vector<IkSpec> specs;
             for (const auto& [planar, elbow, joint, max_it, tol, len, base_rt, base_p] : ik) {
               IkSpec s;
               s.planar = planar;
               s.elbow = elbow;
               s.elbow_joint = joint;
               s.max_iterations = max_it;
               s.tolerance = tol;
               s.l0 = len(0);
               s.l1 = len(1);
               s.l2 = len(2);
               s.l3 = len(3);
               s.base_rt = base_rt;
               s.base_p = base_p;
               specs.push_back(s);
             }
             c.set_closure(std::move(specs), grasp_rotation, rotation_tolerance);
           })
      .def_prop_ro("has_closure", &Chain::has_closure)
      .def("close",
           [](Chain& c, nb::DRef<const RowMat3> rot, const Vec3& pos, const VectorXd& twist,
              const VectorXd& q_e, const VectorXd& qd_e, const std::vector<VectorXd>& warm) {
             Closure out;
             const int st = c.close(Mat3(rot), pos, twist, q_e, qd_e, warm, out);
             return std::make_tuple(st, std::move(out.q), std::move(out.qd));
           })
      .def("energy",
           [](Chain& c, nb::DRef<const RowMat3> rot, const Vec3& pos, const VectorXd& twist,
              const VectorXd& q_e, const VectorXd& qd_e, const std::vector<VectorXd>& q,
              const std::vector<VectorXd>& qd) {
             return c.energy(Mat3(rot), pos, twist, q_e, qd_e, q, qd);
           })
      .def("step",
           [](Chain& c, nb::handle rot_h, nb::handle pos_h, nb::handle twist_h,
              nb::handle q_e_h, nb::handle qd_e_h, nb::handle arm_q_h, nb::handle tau_h,
              nb::handle f_ext_h, double h, double tol, int max_newton, nb::handle out_h) {
             // The step's end written into `out` (no copy back): R (9, row-major), p (3),
             // twist (d), q_e (N), qd_e (N), each grasp's q then each grasp's qd, the
             // power, the damping power and the energy.  Returns (status, iterations).
             // The arrays are read by the buffer protocol where they are float64 (a
             // step's nine through nanobind's casters cost about 2.5 us), else converted.
             Mat3 r;
             if (!read_rotation(rot_h, r)) r = cast_or_type_error<RowMat3>(rot_h);
             const VectorXd pos = vector_of(pos_h), twist = vector_of(twist_h),
                            q_e = vector_of(q_e_h), qd_e = vector_of(qd_e_h),
                            tau = vector_of(tau_h), f_ext = vector_of(f_ext_h);
             if (pos.size() != 3) throw std::invalid_argument("position of the wrong size");
             std::vector<VectorXd> arm_q;
             if (!read_vectors(arm_q_h, arm_q))
               arm_q = cast_or_type_error<std::vector<VectorXd>>(arm_q_h);
             Buffer bo(out_h, true);
             Eigen::Map<VectorXd> out = bo.contiguous();
             if (out.data() == nullptr)
               throw nb::type_error("out must be a writable float64 contiguous 1-D array");
             StepOut s;
             const int st = c.step(r, Vec3(pos), twist, q_e, qd_e, arm_q, tau, f_ext, h, tol,
                                   max_newton, s);
             if (st != kOk) return std::make_tuple(st, 0);
             Eigen::Index size = 9 + 3 + s.twist.size() + 2 * s.q_e.size() + 3;
             for (const VectorXd& q : s.arms.q) size += 2 * q.size();
             if (out.size() != size) throw std::invalid_argument("out of the wrong size");
             Eigen::Index o = 0;
             for (int i = 0; i < 3; ++i)
               for (int j = 0; j < 3; ++j) out(o++) = s.rotation(i, j);
             auto put = [&](const auto& v) {
               out.segment(o, v.size()) = v;
               o += v.size();
             };
             put(s.position);
             put(s.twist);
             put(s.q_e);
             put(s.qd_e);
             for (const VectorXd& q : s.arms.q) put(q);
             for (const VectorXd& qd : s.arms.qd) put(qd);
             out(o++) = s.power;
             out(o++) = s.damping_power;
             out(o++) = s.energy;
             return std::make_tuple(st, s.iterations);
           })
      // The tick's calls (estimate.cpp, distribution.cpp) take one packed input array
      // and write one output array, so that a call converts two arrays, not twenty.
      .def("fit_state_into",
           [](Chain& c, nb::DRef<const VectorXd> in, int pose_mask, int rate_mask, double tol,
              int max_iterations, Eigen::Ref<VectorXd> out) {
             // in: each arm's q, each arm's qd, R (9, row-major), p (3), heading, q_e (N),
             // nu (d + N); the masks' bit k: grasp k.  out: as step's (R (9, row-major),
             // p (3), twist (d), q_e, qd_e (N), each grasp's arm's q, then its qd), then
             // the heading.  Returns (status, iterations).
             const int n_arm = c.n_arms(), d = c.dim(), nm = c.n_elastic();
             Packed p{in};
             std::vector<VectorXd> q, qd;
             for (int k = 0; k < n_arm; ++k) q.push_back(p.take(c.arm_nq(k)));
             for (int k = 0; k < n_arm; ++k) qd.push_back(p.take(c.arm_nv(k)));
             const Mat3 rot = p.rotation();
             const Vec3 pos = p.take(3);
             const double heading = p.take(1)(0);
             const VectorXd q_e = p.take(nm), nu = p.take(d + nm);
             p.done();
             std::vector<int> pose_grasps, rate_grasps;
             for (int k = 0; k < n_arm; ++k) {
               if (pose_mask & (1 << k)) pose_grasps.push_back(k);
               if (rate_mask & (1 << k)) rate_grasps.push_back(k);
             }
             Fit f;
             const int st = c.fit_state(q, qd, pose_grasps, rate_grasps, rot, pos, heading, q_e,
                                        nu, tol, max_iterations, f);
             if (st != kOk) return std::make_tuple(st, 0);
             if (out.size() != fit_size(c)) throw std::invalid_argument("out of the wrong size");
             put_fit(c, f, out, 0);
             return std::make_tuple(st, f.iterations);
           })
      .def("set_internal", &Chain::set_internal)
      .def_prop_ro("has_internal", &Chain::has_internal)
      .def("internal_projector",
           [](const Chain& c, nb::DRef<const RowMat3> rot, const Vec3& pos,
              const std::vector<Vec3>& points) {
             MatrixXd y;
             const Mat3 r = rot;
             const int st = c.internal_projector(r, pos, points, y);
             return std::make_tuple(st, std::move(y));
           })
      .def("distribution_into",
           [](Chain& c, nb::DRef<const VectorXd> in, nb::DRef<const VectorXd> lim,
              Eigen::Ref<VectorXd> out) {
             // in: R (9, row-major), p (3), twist (d), each arm's q, each arm's qd,
             // acc (d), demand (k), prev (a).  lim: read_limits's.  out: P (a, a),
             // q (a), E (d, a), b (d), C (a + c, a), lower, upper (a + c), Y_tau (k, a),
             // y0 (k), f0 (c), matrices row-major.
             const int d = c.dim(), a = c.n_actuated(), nc = c.n_components(), k = nc - d;
             const Eigen::Index size = a * a + a + d * a + d + (a + nc) * a + 2 * (a + nc) +
                                       k * a + k + nc;
             if (out.size() != size) throw std::invalid_argument("out of the wrong size");
             QpPieces p;
             const int st = build_qp(c, in, lim, p);
             if (st != kOk) return st;
             Eigen::Index w = 0;
             auto put = [&](const MatrixXd& m) {  // row-major, as numpy reads it
               for (Eigen::Index i = 0; i < m.rows(); ++i)
                 for (Eigen::Index j = 0; j < m.cols(); ++j) out(w++) = m(i, j);
             };
             put(p.P);
             put(p.q);
             put(p.E);
             put(p.b);
             put(p.C);
             put(p.lower);
             put(p.upper);
             put(p.Y_tau);
             put(p.y0);
             put(p.f0);
             return st;
           })
      .def("distribute_into",
           [](Chain& c, nb::DRef<const VectorXd> in, nb::DRef<const VectorXd> lim,
              DistributionSolver& solver, double time_limit, Eigen::Ref<VectorXd> out) {
             // distribution_into's in and lim, then TorqueDistributor.solve's solves
             // (qp.hpp), prev the last safe torque.  out: put_solve's.  Returns (build
             // status, QP status (0 optimal, 1 relaxed, 2 fallback), the two failures
             // (-1: none), the mask of non-finite parts).
             const int d = c.dim(), a = c.n_actuated(), nc = c.n_components(), k = nc - d;
             if (out.size() != 2 * a + k + nc + 3)
               throw std::invalid_argument("out of the wrong size");
             QpPieces& p = solver.pieces;
             const int st = build_qp(c, in, lim, p);
             if (st != kOk) return std::make_tuple(st, 0, -1, -1, 0);
             SolveOut& r = solver.result;
             solver.solve(p, in.tail(a), time_limit, r);
             put_solve(r, out, 0);
             return std::make_tuple(st, r.status, r.failure[0], r.failure[1], r.bad);
           })
      .def("rigid_sense_into",
           [](Chain& c, nb::handle in, nb::handle guess, nb::handle stat, nb::handle lim,
              DistributionSolver& solver, double time_limit, double tol, int max_iterations,
              nb::handle filt, nb::handle integ, nb::handle out) {
             // rigid_sense_call's arrays by the buffer protocol (a tick's seven arrays
             // through nanobind's casters cost about 2 us): float64, 1-D, contiguous
             // and aligned, as numpy makes them, else a TypeError (the Python tick runs).
             const Buffer bi(in, false), bg(guess, false), bs(stat, false), bl(lim, false);
             Buffer bf(filt, true), bn(integ, true), bo(out, true);
             const auto vi = bi.view(), vg = bg.view(), vs = bs.view(), vl = bl.view();
             auto mf = bf.contiguous(), mn = bn.contiguous(), mo = bo.contiguous();
             if (!vi.data() || !vg.data() || !vs.data() || !vl.data() || !mf.data() ||
                 !mn.data() || !mo.data())
               throw nb::type_error("rigid_sense_into takes float64 contiguous 1-D arrays");
             return rigid_sense_call(c, vi, vg, vs, vl, solver, time_limit, tol,
                                     max_iterations, mf, mn, mo);
           })
      .def("measured_internal_into",
           [](Chain& c, nb::DRef<const VectorXd> in, Eigen::Ref<VectorXd> out) {
             // in: R (9, row-major), p (3), each grasp's arm's joints, each grasp's wrist
             // reading (d, sensor axes).  out: the internal wrench (k).  Returns the status.
             const int n = c.n_grasps(), d = c.dim();
             Packed p{in};
             const Mat3 rot = p.rotation();
             const Vec3 pos = p.take(3);
             std::vector<VectorXd> joints, wrists;
             for (int i = 0; i < n; ++i) joints.push_back(p.take(c.arm_nq(c.grasp_arm(i))));
             for (int i = 0; i < n; ++i) wrists.push_back(p.take(d));
             p.done();
             if (out.size() != c.n_components() - d)
               throw std::invalid_argument("out of the wrong size");
             VectorXd y;
             const int st = c.measured_internal(rot, pos, joints, wrists, y);
             if (st == kOk) out = y;
             return st;
           })
      .def("arm_terms", [](Chain& c, int arm, const VectorXd& q, const VectorXd& qd) {
        const ArmCore& a = c.arm_terms(arm, q, qd);
        return std::make_tuple(a.A, a.c, a.J6, VectorXd(a.jdot6));
      });
}
