// coopctl.model._core: the compiled closed-chain core (issue 17), bound by nanobind.
// The Python side is coopctl/model/compiled.py; chain.hpp gives the maths.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <chrono>
#include <optional>

#include "chain.hpp"

namespace nb = nanobind;
using namespace coopctl;

namespace {

using TermsTuple =
    std::tuple<MatrixXd, MatrixXd, VectorXd, VectorXd, MatrixXd, MatrixXd, MatrixXd, VectorXd,
               MatrixXd, VectorXd, std::vector<MatrixXd>, std::vector<VectorXd>,
               std::vector<Vec3>, std::vector<MatrixXd>, std::vector<MatrixXd>>;
using DirectTuple = std::tuple<VectorXd, VectorXd, std::vector<VectorXd>>;

TermsTuple as_tuple(Terms&& t) {
  return {std::move(t.W_L), std::move(t.A_x), std::move(t.c_x), std::move(t.h_L),
          std::move(t.Ja_invT), std::move(t.W_s), std::move(t.M_o), std::move(t.b_o),
          std::move(t.M_sys), std::move(t.b_sys), std::move(t.J), std::move(t.Jdot_qd),
          std::move(t.points), std::move(t.transports), std::move(t.J_inv)};
}

DirectTuple as_tuple(Chain::Direct&& d) {
  return {std::move(d.nudot), std::move(d.f), std::move(d.qdd)};
}

ObjectTerms given(const MatrixXd& m6, const VectorXd& b6, const std::vector<MatrixXd>& w6,
                  const std::vector<VectorXd>& h6, const std::vector<Vec3>& r) {
  return ObjectTerms{m6, b6, w6, h6, r};
}

}  // namespace

NB_MODULE(_core, m) {
  m.doc() = "coopctl's compiled closed-chain core (see coopctl.model.compiled)";
  m.attr("pinocchio_version") = COOPCTL_PINOCCHIO_VERSION;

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

  nb::class_<Chain>(m, "Chain")
      .def(nb::init<const std::vector<std::string>&, const std::vector<int>&,
                    const std::vector<VectorXi>&, const std::vector<int>&,
                    const std::vector<VectorXi>&, const VectorXi&, int, int, double>(),
           nb::arg("models"), nb::arg("frames"), nb::arg("actuated"), nb::arg("grasp_arm"),
           nb::arg("grasp_rows"), nb::arg("nu_rows"), nb::arg("dim"), nb::arg("n_elastic"),
           nb::arg("max_condition"))
      .def("set_rigid", &Chain::set_rigid, nb::arg("mass"), nb::arg("com"),
           nb::arg("inertia"), nb::arg("gravity"), nb::arg("positions"))
      .def_prop_ro("has_rigid", &Chain::has_rigid)
      .def("rigid_object",
           [](const Chain& c, const Mat3& rot, const Vec6& tw6) {
             ObjectTerms o = c.rigid_object(rot, tw6);
             return std::make_tuple(o.M6, o.b6, o.W6, o.h6, o.r);
           })
      .def("terms_rigid",
           [](Chain& c, const Mat3& rot, const VectorXd& twist, const std::vector<VectorXd>& q,
              const std::vector<VectorXd>& qd) {
             return as_tuple(c.terms(c.rigid_object(rot, c.twist_6d(twist)), q, qd));
           })
      .def("terms_object",
           [](Chain& c, const MatrixXd& m6, const VectorXd& b6,
              const std::vector<MatrixXd>& w6, const std::vector<VectorXd>& h6,
              const std::vector<Vec3>& r, const std::vector<VectorXd>& q,
              const std::vector<VectorXd>& qd) {
             return as_tuple(c.terms(given(m6, b6, w6, h6, r), q, qd));
           })
      .def("direct_rigid",
           [](Chain& c, const Mat3& rot, const VectorXd& twist, const std::vector<VectorXd>& q,
              const std::vector<VectorXd>& qd, const VectorXd& tau,
              std::optional<VectorXd> ext) {
             Terms t = c.terms(c.rigid_object(rot, c.twist_6d(twist)), q, qd);
             return as_tuple(c.direct(t, tau, ext ? &*ext : nullptr));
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
           [](const Chain& c, const MatrixXd& m_sys, const MatrixXd& w_s, const VectorXd& b_sys,
              const MatrixXd& w_l, const VectorXd& h_l, const MatrixXd& ja,
              const MatrixXd& a_x, const VectorXd& c_x, const std::vector<MatrixXd>& js,
              const std::vector<VectorXd>& jdots, const VectorXd& tau,
              std::optional<VectorXd> ext) {
             // The direct model from given terms (ClosedChainTerms' arrays): the same
             // solve as direct_rigid / direct_object.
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
      .def("time_direct_rigid",
           [](Chain& c, const Mat3& rot, const Vec6& tw6, const std::vector<VectorXd>& q,
              const std::vector<VectorXd>& qd, const VectorXd& tau, int n) {
             // Median-free mean over n calls inside C++ [us]: the binding's share of a
             // call is the Python-side time minus this (benchmarks/bench_dynamics.py).
             auto t0 = std::chrono::steady_clock::now();
             double sink = 0.0;
             for (int i = 0; i < n; ++i) {
               Terms t = c.terms(c.rigid_object(rot, tw6), q, qd);
               sink += c.direct(t, tau, nullptr).nudot(0);
             }
             auto t1 = std::chrono::steady_clock::now();
             (void)sink;
             return std::chrono::duration<double, std::micro>(t1 - t0).count() / n;
           })
      .def("time_parts",
           [](Chain& c, const Mat3& rot, const Vec6& tw6, const std::vector<VectorXd>& q,
              const std::vector<VectorXd>& qd, const VectorXd& tau, int n) {
             using clk = std::chrono::steady_clock;
             auto us = [n](clk::time_point a, clk::time_point b) {
               return std::chrono::duration<double, std::micro>(b - a).count() / n;
             };
             auto t0 = clk::now();
             for (int i = 0; i < n; ++i) c.arm_terms(0, q[0], qd[0]);
             auto t1 = clk::now();
             ObjectTerms o;
             for (int i = 0; i < n; ++i) o = c.rigid_object(rot, tw6);
             auto t2 = clk::now();
             Terms t;
             for (int i = 0; i < n; ++i) t = c.terms(o, q, qd);
             auto t3 = clk::now();
             double sink = 0;
             for (int i = 0; i < n; ++i) sink += c.direct(t, tau, nullptr).nudot(0);
             auto t4 = clk::now();
             (void)sink;
             return std::make_tuple(us(t0, t1), us(t1, t2), us(t2, t3), us(t3, t4));
           })
      .def("arm_terms", [](Chain& c, int arm, const VectorXd& q, const VectorXd& qd) {
        const ArmCore& a = c.arm_terms(arm, q, qd);
        return std::make_tuple(a.A, a.c, a.J6, VectorXd(a.jdot6));
      });
}
