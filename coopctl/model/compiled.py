"""The compiled backend: the closed chain's terms and direct dynamics in C++.

``coopctl.model._core`` (``src/core/``, built at install by scikit-build-core against
the Pinocchio C++ library of the ``pin`` wheel) evaluates, in one call,

* each arm's terms by Pinocchio's algorithms (``crba``, ``nonLinearEffects``, the grasp
  frame's Jacobian and classical acceleration, ``LOCAL_WORLD_ALIGNED``), on a copy of
  the arm's ``pinocchio.Model`` (``Model.saveToString``);
* for a rigid object (:mod:`.objects.rigid`) and a modal flexible body evaluated
  ``fast`` (:mod:`.objects.flexible`, from its precomputed inertia invariants), its
  mass matrix, bias and grasp maps; for the other objects (articulated, a flexible
  body evaluated by ``projection``) these come from the Python object model, once per
  state;
* the closed-chain assembly of :func:`coopctl.model.terms.evaluate_terms`:
  ``A_x = J^-T A J^-1``, ``c_x = J^-T c - A_x Jdot qd``, ``M_sys = M_o + W_L A_x W_L^T``,
  ``b_sys = b_o + W_L (A_x h_L + c_x)``, ``W_s = W_L J_a^-T``, the grasp Jacobians'
  condition check;
* the direct model of :func:`coopctl.model.direct_dynamics.direct_dynamics`:
  ``M_sys nudot = W_s tau - b_sys`` by Cholesky, the grasp wrenches
  ``f = J_a^-T tau - A_x vdot - c_x`` and the joint accelerations;
* for the rigid and modal flexible objects, with grasp k held by arm k, the closure of
  :func:`coopctl.model.closure.close_chain` (:func:`compiled_close`: each arm's IK and
  joint rates), and the plant's whole implicit-midpoint step with its Newton
  iterations and the energy (:func:`compiled_step`, the algorithm of
  :meth:`coopctl.sim.plant.Plant.step`).  Where these fail in C++ they return None,
  and the Python algorithm, run again, names the failure.

The same algorithm as the Python backend, in another order of floating-point
operations: the two agree to round-off (tests/model/test_compiled.py states the
tolerances).  A system chooses with ``backend`` (:data:`BACKENDS`).
"""

from __future__ import annotations

import importlib
import importlib.util
import warnings
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from coopctl.errors import ConfigError, DimensionError, SingularConfigurationError
from coopctl.model import linalg
from coopctl.model.checks import ROTATION_TOLERANCE, mass_matrix_error
from coopctl.model.objects.flexible import FlexibleBody
from coopctl.model.objects.rigid import RigidObject
from coopctl.model.spatial import Array
from coopctl.model.state import ClosedChainTerms, DirectDynamicsResult, SystemState

if TYPE_CHECKING:
    from coopctl.model.system import CooperativeSystem
    from coopctl.model.workspace import SystemData

#: ``auto``: the compiled core where it is built, else Python; ``compiled``: the core or
#: an error naming why it is missing; ``python``: the readable reference implementation.
BACKENDS = ("auto", "compiled", "python")


def core_disabled() -> bool:
    """Return True when coopctl was installed without the core (``COOPCTL_CORE=OFF``)."""
    return importlib.util.find_spec("coopctl.model._core_disabled") is not None


@cache
def core_status() -> tuple[Any, str]:
    """Return ``(module, "")`` for the built core, or ``(None, why it is not usable)``.

    Returns
    -------
    (module or None, str)
        ``coopctl.model._core``, or None with a sentence that names what is missing
        and how to get it.
    """
    reinstall = "reinstall coopctl (`pip install -c constraints.txt -e .`) to rebuild it"
    try:
        core = importlib.import_module("coopctl.model._core")
    except ModuleNotFoundError as exc:
        if core_disabled():
            return None, ("coopctl was installed without its compiled core "
                          "(-C cmake.define.COOPCTL_CORE=OFF); " + reinstall)
        return None, (
            f"the compiled core coopctl.model._core is not built ({exc}); it is built at "
            "install when a C++17 compiler is present (Debian: apt install g++): "
            + reinstall)
    except (ImportError, OSError) as exc:
        return None, (
            f"the compiled core is built but does not load ({exc}): the Pinocchio or "
            f"Boost libraries installed now are not those it was built against; {reinstall}")
    built, running = str(core.pinocchio_version), str(pin.__version__)
    if built != running:
        return None, (
            f"the compiled core was built against Pinocchio {built} but Pinocchio "
            f"{running} is installed; {reinstall} against this one")
    return core, ""


def resolve_backend(backend: str) -> str:
    """Return ``"compiled"`` or ``"python"`` for a system's ``backend`` setting.

    ``auto`` takes the core where it is usable.  Where it was built but cannot be used
    (another Pinocchio installed since), ``auto`` warns once and runs on Python.

    Raises
    ------
    ConfigError
        (``backend``) for a name not in :data:`BACKENDS`, or ``compiled`` where the
        core is not usable (the message says why and how to build it).
    """
    if backend not in BACKENDS:
        raise ConfigError("backend", f"unknown backend {backend!r}; use one of {BACKENDS}")
    if backend == "python":
        return "python"
    core, why = core_status()
    if core is not None:
        return "compiled"
    if backend == "compiled":
        raise ConfigError("backend", f"{why}; or set backend: python")
    if not core_disabled():
        _warn_once(why)
    return "python"


@cache
def _warn_once(why: str) -> None:
    warnings.warn(f"coopctl runs on its Python backend: {why}", RuntimeWarning,
                  stacklevel=4)


def chain_of(system: CooperativeSystem, ws: SystemData) -> Any:
    """Return the workspace's C++ chain, made on first use (the core's one handle)."""
    chain = ws.core
    if chain is None:
        core = core_status()[0]
        chain = core.Chain(
            [arm.model.saveToString() for arm in system.arms],
            [int(arm._fid) for arm in system.arms],
            [np.asarray(arm.actuated_indices, dtype=np.int32) for arm in system.arms],
            [int(g.arm) for g in system.grasps],
            [np.asarray(r, dtype=np.int32) for r in system.grasp_rows],
            np.asarray(system.layout.nu_rows, dtype=np.int32),
            system.dim, system.n_elastic, float(system.max_jacobian_condition))
        obj = system.obj
        if isinstance(obj, RigidObject):
            mass, com, inertia = obj.rigid_inertia()
            chain.set_rigid(float(mass), com, inertia, np.asarray(system.gravity, float),
                            [np.asarray(g.position, float) for g in system.grasps])
        elif type(obj) is FlexibleBody and obj.evaluation == "fast":
            # Exactly a FlexibleBody: a subclass (ArticulatedBody) has its own terms.
            _set_flexible(chain, system, obj)
        if chain.has_own and _closure_supported(system):
            chain.set_closure([_ik_spec(arm) for arm in system.arms],
                              [np.asarray(g.rotation, float) for g in system.grasps],
                              ROTATION_TOLERANCE)
        # The internal-wrench split (coopctl.model.compiled_tick.compiled_projector).
        chain.set_internal([np.asarray(s, float) for s in system.selections],
                           [float(g.load_share) for g in system.grasps])
        ws.core = chain
        ws.direct = _DirectOwn(system, chain) if chain.has_own else None
    return chain


def _closure_supported(system: CooperativeSystem) -> bool:
    """Return whether the core can close the chain: grasp k held by arm k, known IK."""
    if len(system.grasps) != len(system.arms):
        return False
    for k, g in enumerate(system.grasps):
        arm = system.arms[g.arm]
        nq = int(arm.model.nq)
        if g.arm != k or nq != arm.model.nv:
            return False
        if arm.ik.method == "planar_3r" and (arm.planar_lengths is None
                                             or arm._ik_base is None or nq != 3):
            return False   # the Python IK names the missing planar description
        if arm.ik.method != "planar_3r" and arm.ik.elbow != 0 and not (
                -nq <= arm.ik.elbow_joint < nq):
            return False   # the Python IK's index error names it
    return True


def _ik_spec(arm: Any) -> tuple[Any, ...]:
    """Return an arm's IK settings as the core's ``set_closure`` takes them."""
    ik = arm.ik
    planar = ik.method == "planar_3r"
    lengths = np.asarray(arm.planar_lengths if planar else (0.0,) * 4, dtype=float)
    base_rt, base_p = arm._ik_base if planar else (np.eye(3), np.zeros(3))
    joint = int(ik.elbow_joint) % int(arm.model.nq)   # numpy's negative index
    return (planar, int(ik.elbow), joint, int(ik.max_iterations),
            float(ik.tolerance), lengths, np.asarray(base_rt, float),
            np.asarray(base_p, float))


def _set_flexible(chain: Any, system: CooperativeSystem, obj: FlexibleBody) -> None:
    """Give the core a modal body's invariants (its ``fast`` evaluation) and grasp nodes."""
    nodes = [g.node for g in system.grasps]
    if any(k is None for k in nodes):
        return  # the Python grasp map names the grasp that is not at a node
    inv = obj.invariants
    n = obj.n_elastic
    chain.set_flexible(
        float(inv.mass), inv.s0, inv.Mve, inv.A0, inv.M_oo0, inv.A1_r, inv.sym_r,
        inv.h1s_r, inv.G1_r, inv.B0, inv.B1_r, inv.M_template,
        np.ascontiguousarray(inv.h1s_m_sym).reshape(3 * n, 3), inv.g1s_t,
        np.ascontiguousarray(inv.D_template).reshape(3 * n, 6 + n), inv.W_template,
        np.asarray(obj.stiffness, float), np.asarray(obj.damping, float),
        np.asarray(system.gravity, float), [inv.X[k] for k in nodes],
        [inv.Pd[k] for k in nodes], [inv.Pr[k] for k in nodes])


def _object_args(system: CooperativeSystem, ws: SystemData,
                 state: SystemState) -> tuple[Array, Array, list[Array], list[Array],
                                              list[Array]]:
    """Return the Python object model's pieces at ``state``: M_o, b_o (6-D), grasp maps."""
    tw6 = system.twist_6d(state.twist)
    m6, b6 = system.obj.mass_and_bias(state.rotation, tw6, state.q_e, state.qd_e,
                                      system.gravity)
    cache = ws.recall(state)
    if cache is not None:
        w6s = [c[0] for c in cache]
        h6s = [c[1] for c in cache]
        rs = [c[2] for c in cache]
    else:
        w6s, h6s, rs = [], [], []
        for g in system.grasps:
            w6, h6, r = system.obj.grasp_map(state.rotation, tw6, state.q_e, state.qd_e,
                                             g.position, g.node)
            w6s.append(w6)
            h6s.append(h6)
            rs.append(r)
    return m6, b6, w6s, h6s, rs


def _singular(system: CooperativeSystem, exc: Exception) -> SingularConfigurationError:
    """Return the coopctl error for the core's SingularJacobian (grasp, condition)."""
    k, cond = exc.args
    return SingularConfigurationError(system.arms[system.grasps[k].arm].name, float(cond),
                                      system.max_jacobian_condition)


def _call(system: CooperativeSystem, fn: Any, *args: Any) -> Any:
    """Call the core, turning its errors into coopctl's."""
    core = core_status()[0]
    try:
        return fn(*args)
    except core.SingularJacobian as exc:
        raise _singular(system, exc) from None


def compiled_terms(system: CooperativeSystem, state: SystemState,
                   ws: SystemData) -> ClosedChainTerms:
    """:func:`coopctl.model.terms.evaluate_terms` by the compiled core (one call)."""
    chain = chain_of(system, ws)
    if chain.has_own:
        out = _call(system, chain.terms_own, state.rotation, state.twist, state.q_e,
                    state.qd_e, state.arm_q, state.arm_qd)
    else:
        out = _call(system, chain.terms_object, *_object_args(system, ws, state),
                    state.arm_q, state.arm_qd)
    (w_l, a_x, c_x, h_l, ja, w_s, m_o, b_o, m_sys, b_sys, js, jdots, rs, trs) = out
    points = tuple(state.position + r for r in rs)
    return ClosedChainTerms(
        W_L=w_l, A_x=a_x, c_x=c_x, h_L=h_l, Ja_invT=ja, W_s=w_s, M_o=m_o, b_o=b_o,
        M_sys=m_sys, b_sys=b_sys, J=tuple(js), Jdot_qd=tuple(jdots), grasp_points=points,
        transports=tuple(trs))


def compiled_direct(system: CooperativeSystem, state: SystemState, tau: Array,
                    external: Array | None, terms: ClosedChainTerms | None,
                    ws: SystemData) -> DirectDynamicsResult | None:
    """:func:`coopctl.model.direct_dynamics.direct_dynamics` by the compiled core.

    ``tau`` (a,) is a float array; None when an entry is not finite (the caller's
    check names it).  Without ``terms``, the terms are evaluated and solved
    in one call; with them, the same solve runs on the given terms, so that both give
    the same numbers from the same terms.
    """
    chain = chain_of(system, ws)
    ext = None
    if external is not None:
        ext = np.asarray(external, dtype=float)
        n_nu = system.dim + system.n_elastic
        if ext.shape != (n_nu,):
            raise DimensionError("external", (n_nu,), ext.shape)
    if terms is None and ws.direct is not None:
        return ws.direct.converted(state, tau, ext)
    if not linalg.all_finite(tau):
        return None
    core = core_status()[0]
    try:
        if terms is not None:
            tm = terms
            nudot, f, qdds = chain.direct_terms(
                tm.M_sys, tm.W_s, tm.b_sys, tm.W_L, tm.h_L, tm.Ja_invT, tm.A_x, tm.c_x,
                tm.J, tm.Jdot_qd, tau, ext)
        else:
            nudot, f, qdds = chain.direct_object(*_object_args(system, ws, state),
                                                 state.arm_q, state.arm_qd, tau, ext)
    except core.NotPositiveDefinite:
        m_sys = (terms if terms is not None else system.terms(state)).M_sys
        raise mass_matrix_error(m_sys) from None
    except core.SingularJacobian as exc:
        raise _singular(system, exc) from None
    wrenches = tuple(f[cs] for cs in system.layout.component_slices)
    return DirectDynamicsResult(
        object_acceleration=nudot[: system.dim], elastic_acceleration=nudot[system.dim:],
        grasp_wrenches=wrenches, joint_accelerations=tuple(qdds))


class _DirectOwn:
    """The direct model of an object the core holds, in one call (its constants bound).

    The core writes ``[nudot; f; each grasp's arm's qdd]`` (:attr:`SystemLayout.
    direct_slices <coopctl.model.layout.SystemLayout.direct_slices>`) into a new array;
    the result's arrays are views of it, so results never share memory.
    """

    __slots__ = ("_into", "_size", "_slices", "_system", "_core", "_result")

    def __init__(self, system: CooperativeSystem, chain: Any) -> None:
        self._system = system
        self._core = core_status()[0]
        self._into = chain.direct_into
        self._size = int(chain.direct_size())
        self._slices = system.layout.direct_slices
        self._result = DirectDynamicsResult.of_values

    def __call__(self, state: SystemState, tau: Any,
                 external: Array | None) -> DirectDynamicsResult | None:
        """Return the result, or None where the caller's checked path must run.

        None when ``tau`` is not a finite float64 array of shape (a,), or an array of
        the state is of another dtype or rank (a state built by hand): the caller
        checks ``tau`` (naming what is wrong) and calls :meth:`converted`, which names
        a state of the wrong shapes.  ``external``: checked already.
        """
        out = np.empty(self._size)
        status = self._status(out, state.rotation, state.twist, state.q_e, state.qd_e,
                              state.arm_q, state.arm_qd, tau, external)
        if status == 0:
            return self._result(out, self._slices)
        self._failed(state, status)
        return None

    def converted(self, state: SystemState, tau: Array,
                  external: Array | None) -> DirectDynamicsResult | None:
        """:meth:`__call__` on float64 copies of the state's arrays; ``tau`` checked.

        None only when ``tau`` is not finite.

        Raises
        ------
        ConfigError
            (``state``) when an array of the state is not 1-D or the rotation not
            (3, 3).
        """
        f = _floats
        out = np.empty(self._size)
        status = self._status(out, f(state.rotation), f(state.twist), f(state.q_e),
                              f(state.qd_e), tuple(map(f, state.arm_q)),
                              tuple(map(f, state.arm_qd)), tau, external)
        if status == 0:
            return self._result(out, self._slices)
        if status == self._core.UNSUPPORTED:
            raise ConfigError("state", "its twist, q_e, qd_e and joint arrays must be 1-D "
                              "and its rotation (3, 3): build it with the system's "
                              "state_at")   # tau is checked (a,) already
        self._failed(state, status)
        return None

    def _status(self, out: Array, *args: Any) -> int:
        """Run the core's ``direct_into(*args, out)``; its status, coopctl's errors."""
        try:
            return int(self._into(*args, out))
        except self._core.SingularJacobian as exc:
            raise _singular(self._system, exc) from None

    def _failed(self, state: SystemState, status: int) -> None:
        """Raise for M_sys not positive definite; return for what the caller names.

        The caller's checks name ``tau`` not finite, or an input of another dtype or
        shape.
        """
        if status not in (self._core.NOT_FINITE, self._core.UNSUPPORTED):
            raise mass_matrix_error(self._system.terms(state).M_sys)


def _floats(a: Any) -> Array:
    """Return ``a`` as an aligned native float64 array (a copy only where it is not)."""
    return np.require(a, dtype=float, requirements="A")


def compiled_close(system: CooperativeSystem, ws: SystemData, rotation: Array,
                   position: Array, twist: Array, q_e: Array, qd_e: Array,
                   warm_start: Any) -> SystemState | None:
    """:func:`coopctl.model.closure.close_chain`'s closure by the core, on checked input.

    The arms' IK (closed form or damped Newton, warm-started at ``warm_start`` per
    grasp, default each arm's ``ik.q_init`` or neutral configuration) and joint rates.

    Returns
    -------
    SystemState or None
        None where the core does not hold the closure, or where it fails (an
        unreachable grasp, a singular arm): the Python closure then names the failure.
    """
    chain = chain_of(system, ws)
    if not chain.has_closure:
        return None
    warm = []
    for k, g in enumerate(system.grasps):
        arm = system.arms[g.arm]
        guess = None if warm_start is None else warm_start[k]
        if guess is None:
            guess = arm.ik.q_init if arm.ik.q_init is not None else pin.neutral(arm.model)
        guess = np.asarray(guess, dtype=float)
        if guess.shape != (arm.model.nq,):
            return None   # the Python IK reports it
        warm.append(guess)
    status, q, qd = chain.close(rotation, position, twist, q_e, qd_e, warm)
    if status != 0:
        return None
    return SystemState(rotation, position, twist, q_e, qd_e, tuple(q), tuple(qd),
                       owner=system.owner_id)


@dataclass(frozen=True)
class CompiledStep:
    """One implicit-midpoint plant step taken by the core (:func:`compiled_step`).

    Attributes
    ----------
    state
        The closed-chain state at the step's end.
    iterations
        Newton iterations (model evaluations) the step took.
    power
        ``tau . qd_a + f_ext . nu`` at the last Newton midpoint [W] (the actuators' and
        the pushes' power).
    damping_power
        ``qd_e^T D_ee qd_e`` at the step's mean velocity [W].
    energy
        :meth:`CooperativeSystem.energy` of ``state`` [J], by the core.
    """

    state: SystemState
    iterations: int
    power: float
    damping_power: float
    energy: float


def compiled_step(system: CooperativeSystem, state: SystemState, tau: Array, f_ext: Array,
                  h: float, newton_tolerance: float, max_newton: int,
                  ws: SystemData) -> CompiledStep | None:
    """Take one plant step (:meth:`coopctl.sim.plant.Plant.step`'s algorithm) in C++.

    The implicit midpoint rule solved by simplified Newton, with the closure (the arms'
    IK), the terms and the energy inside one call.  ``tau`` (a,) is the applied torque
    [N m], ``f_ext`` (d + N,) the external generalised force over the step.

    Returns
    -------
    CompiledStep or None
        None where the core does not hold this system's object and closure (an
        articulated object, a grasp not at arm k, another IK), or where the step fails
        (an unreachable grasp, a singular arm, no convergence, NaN): the caller then
        takes its Python step, whose errors name the failure.
    """
    chain = chain_of(system, ws)
    if not chain.has_closure:
        return None
    slices = system.layout.step_slices
    o = slices[3]
    out = np.empty(o + 3)
    try:
        status, iterations = chain.step(state.rotation, state.position, state.twist,
                                        state.q_e, state.qd_e, state.arm_q, tau, f_ext,
                                        float(h), float(newton_tolerance), int(max_newton),
                                        out)
    except (TypeError, ValueError):
        # An array nanobind cannot take, or of another size than the system's (the
        # core checks every size before it steps): a hand-built state, which the Python
        # step reports.
        return None
    if status != 0:
        return None
    new = SystemState.of_buffer(out, slices, system.owner_id)
    return CompiledStep(new, iterations, float(out[o]), float(out[o + 1]),
                        float(out[o + 2]))
