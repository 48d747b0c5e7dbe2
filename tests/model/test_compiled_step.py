"""The compiled core's closure, energy and plant step against the Python backend's.

The core's ``close`` is coopctl/model/closure.py's ``close_chain`` (the arms' IK,
closed form or damped Newton, and their rates), its ``energy`` is
``CooperativeSystem.energy``, and its ``step`` is ``Plant.step`` (the implicit
midpoint rule by simplified Newton): the same algorithms in another order of
floating-point operations, compared here at seeded random moving states.  The 1 s
trajectories are in tests/sim/test_plant_backends.py.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

import coopctl
from coopctl.errors import SimulationDivergedError
from coopctl.model import compiled
from coopctl.model import system as system_module
from coopctl.model.state import SystemState
from coopctl.sim.plant import Plant
from tests.conftest import backend_pair, random_pose, random_state, shipped, skip_without_the_core

#: The configs whose object (rigid, modal flexible) and closure the core holds; the
#: articulated one keeps its Python terms and step (test_the_articulated_plant_...).
CLOSED = ["paper_rigid", "paper_flexible", "three_arm_spatial", "ur5_pair_rigid",
          "ur5_pair_beam"]
#: Joint positions and rates from the two closures [rad, rad/s]: the issue's 1e-12,
#: plus, for a Newton IK, the distance at which it stops (checked per state).
#: Measured, default kernel / Prescott: paper_rigid 2.2e-16 / 2.2e-16 and
#: paper_flexible 1.6e-13 / 8.5e-14 (closed form; acos near a straight elbow),
#: three_arm_spatial 1.3e-15 / 1.8e-15, ur5_pair_rigid 1.8e-15 / 1.3e-15, ur5_pair_beam
#: 1.9e-12 / 1.8e-12, 2.7e-12 with OpenBLAS's threads (Newton from the nominal warm
#: start, in its stopping distance 2 tol |J^-1|, about 4e-12 there).
CLOSURE_TOL = 1e-12
#: One step from a moving state: the largest deviation of the end state, normwise
#: relative per part.  Rigid objects: measured at most 3.1e-16 (both kernels), bound 1e-12.  The
#: deformable ones take 6 (paper_flexible) and 15 (ur5_pair_beam) Newton iterations
#: from this state, and each backend stops once its remaining error is below the
#: plant's newton_tolerance (1e-11) relative to 1 + |nu| + h |nudot|: the two may stop
#: an iteration apart, so 2e-11 bounds them (measured 4.9e-12 and 2.3e-14 on one
#: thread; on Prescott 9.1e-12 and 3.8e-14).
STEP_TOL = {"paper_flexible": 2e-11, "ur5_pair_beam": 2e-11}
#: The damping loss h qd_e^T D qd_e of that step is a quadratic form of the step's mean
#: qd_e, which the backends agree on only to STEP_TOL: it is held to STEP_TOL
#: (measured 7.2e-13 for paper_flexible on one thread, 1.0e-12 on Prescott, after the
#: core's per-grasp kernels went fixed-size; the beam 8.3e-15), rigid objects (no
#: elastic damping) to 1e-12.


@pytest.fixture(autouse=True)
def _needs_the_core() -> None:
    """These tests need the core (tests/conftest.py: skip_without_the_core)."""
    skip_without_the_core()


_pair = backend_pair


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.ravel(a), np.ravel(b)
    return float(np.linalg.norm(a - b)) / max(float(np.linalg.norm(b)), 1e-300)


def _ik_stop(system: coopctl.CooperativeSystem, k: int, q: np.ndarray) -> float:
    """How far apart two Newton IKs of grasp ``k`` may stop [rad]: each stops once its
    residual is below the arm's tolerance, so they may stop an iteration apart, up to
    ``2 tol |J^-1|``; 0 for the closed form."""
    arm = system.arms[system.grasps[k].arm]
    if arm.ik.method == "planar_3r":
        return 0.0
    jac = arm.grasp_jacobian(q)[system.grasp_rows[k]]
    return 2.0 * arm.ik.tolerance / float(np.linalg.svd(jac, compute_uv=False)[-1])


def _chain(system: coopctl.CooperativeSystem) -> Any:
    return compiled.chain_of(system, system.data)


@pytest.mark.numeric
@pytest.mark.parametrize("name", CLOSED)
def test_the_cores_closure_is_the_python_closure(name: str) -> None:
    """At five seeded moving states, the IK warm-started from the nominal state on both
    sides: the same joints and rates."""
    fast, ref = _pair(name)
    chain = _chain(fast)
    assert chain.has_closure
    rng = np.random.default_rng(7)
    warm = ref.nominal_state.arm_q
    worst = 0.0
    for _ in range(5):
        probe = random_state(ref, rng)
        st = ref.state_at(probe.pose if ref.dim == 3 else probe.placement.se3(),
                          probe.twist, probe.q_e, probe.qd_e, warm_start=warm)
        status, q, qd = chain.close(st.rotation, st.position, st.twist, st.q_e, st.qd_e,
                                    list(warm))
        assert status == 0
        for k in range(len(ref.grasps)):
            stop = _ik_stop(ref, k, st.arm_q[k])
            dq = float(np.abs(q[k] - st.arm_q[k]).max())
            dqd = float(np.abs(qd[k] - st.arm_qd[k]).max())
            worst = max(worst, dq, dqd)
            assert dq <= CLOSURE_TOL + stop and dqd <= CLOSURE_TOL + stop * (
                1.0 + float(np.abs(st.arm_qd[k]).max())), (k, dq, dqd, stop)
    print(f"\n{name}: closure {worst:.2g}")


@pytest.mark.numeric
@pytest.mark.parametrize("name", CLOSED)
def test_the_cores_energy_is_the_systems(name: str) -> None:
    """Kinetic, gravity and elastic energy at five moving states: measured at most
    1.9e-16 of 1 + |E| [J] (both kernels); bound 1e-13 of it."""
    fast, ref = _pair(name)
    chain = _chain(fast)
    rng = np.random.default_rng(11)
    for _ in range(5):
        st = random_state(ref, rng)
        e_c = chain.energy(st.rotation, st.position, st.twist, st.q_e, st.qd_e,
                           list(st.arm_q), list(st.arm_qd))
        e_p = ref.energy(st)
        scale = 1.0 + abs(e_p)
        assert abs(e_c - e_p) <= 1e-13 * scale, (e_c, e_p)


@pytest.mark.numeric
@pytest.mark.parametrize("name", CLOSED)
def test_one_step_from_a_moving_state_is_the_python_step(
        name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """One 1 ms step from a seeded moving state under a torque and a push on the object:
    the end state, the work, the damping loss and the Newton iterations of both plants;
    the compiled plant's step was the core's."""
    taken: list[bool] = []
    core_step = system_module.compiled_step

    def spy(*args: Any) -> Any:
        out = core_step(*args)
        taken.append(out is not None)
        return out

    monkeypatch.setattr(system_module, "compiled_step", spy)
    fast, ref = _pair(name)
    rng = np.random.default_rng(3)
    probe = random_state(ref, rng, speed=0.2)
    # A hundredth of random_state's elastic energy: its stiff modes at full amplitude
    # leave a 1 ms midpoint step's Newton iteration (of either backend) unconverged.
    q_e, qd_e = 0.1 * probe.q_e, 0.1 * probe.qd_e
    tau = rng.normal(scale=2.0, size=ref.n_actuated)
    push = coopctl.Push(start=0.0, duration=1.0,
                        wrench=rng.normal(scale=1.0, size=ref.dim))
    plants = {}
    for system in (fast, ref):
        st = system.state_at(probe.pose if system.dim == 3 else probe.placement.se3(),
                             probe.twist, q_e, qd_e)
        plant = Plant(system, st, pushes=[push])
        plant.step(tau, 1e-3)
        plants[system.backend] = plant
    a, b = plants["compiled"], plants["python"]
    assert taken == [True]   # the compiled plant's one step, in C++; none on Python
    assert a.last_iterations == b.last_iterations
    sa, sb = a.state, b.state
    parts = [(sa.position, sb.position), (sa.rotation, sb.rotation), (sa.twist, sb.twist),
             (np.concatenate(sa.arm_q), np.concatenate(sb.arm_q)),
             (np.concatenate(sa.arm_qd), np.concatenate(sb.arm_qd))]
    if ref.n_elastic:
        parts += [(sa.q_e, sb.q_e), (sa.qd_e, sb.qd_e)]
    dev = max(_rel(x, y) for x, y in parts)
    print(f"\n{name}: step {dev:.2g}, work {a.work:.6g}, iterations {a.last_iterations}")
    assert dev <= STEP_TOL.get(name, 1e-12)
    assert a.work == pytest.approx(b.work, rel=1e-12, abs=1e-15)
    assert a.dissipated == pytest.approx(b.dissipated, rel=STEP_TOL.get(name, 1e-12),
                                         abs=1e-18)
    assert a.energy == pytest.approx(ref.energy(sb), rel=1e-12, abs=1e-12)


def test_a_step_the_core_cannot_take_is_the_python_steps_error() -> None:
    """No convergence in one Newton iteration, and a midpoint out of the arms' reach: the
    core returns nothing, and the plant's Python step names the failure, its state and
    time unchanged."""
    fast, _ = _pair("paper_flexible")
    st = fast.nominal_state
    tau = np.full(fast.n_actuated, 50.0)
    f0 = np.zeros(fast.dim + fast.n_elastic)
    assert fast.compiled_step(st, tau, f0, 1e-3, 0.0, 1) is None
    plant = Plant(fast, st, newton_tolerance=0.0, max_newton=1, torque_noise=0.1, seed=4)
    twin = Plant(fast, st, torque_noise=0.1, seed=4)
    with pytest.raises(SimulationDivergedError, match="Newton did not converge"):
        plant.step(tau, 1e-3)
    assert plant.state is st and plant.t == 0.0
    assert plant.work == 0.0 and plant.dissipated == 0.0
    # One noise draw, the failed step's: the core's attempt drew none of its own.
    twin._applied_torque(tau)
    assert np.array_equal(plant._applied_torque(tau), twin._applied_torque(tau))
    # A twist that carries the object 0.5 m in the first half step.
    far = SystemState(st.rotation, st.position, np.array([100.0, 0.0, 0.0]), st.q_e,
                      st.qd_e, st.arm_q, st.arm_qd)
    assert fast.compiled_step(far, tau, f0, 1e-2, 1e-11, 20) is None
    plant = Plant(fast, far)
    with pytest.raises(SimulationDivergedError, match="cannot follow the object"):
        plant.step(tau, 1e-2)
    assert plant.state is far


def test_a_hand_built_state_the_core_cannot_take_is_left_to_python() -> None:
    """Arm joints of another shape (a column, a list) or another length, a rotation
    nanobind cannot take, and a twist, q_e, qd_e, position, torque, push or arm count
    of another size: the core returns nothing (no raw binding error), and the same
    state's Python step is what the plant takes."""
    fast, _ = _pair("paper_rigid")
    st = fast.nominal_state
    tau = np.zeros(fast.n_actuated)
    f0 = np.zeros(fast.dim + fast.n_elastic)
    assert fast.compiled_step(st, tau, f0, 1e-3, 1e-11, 20) is not None
    q0 = np.asarray(st.arm_q[0])
    for arm_q in ((q0[:, None], *st.arm_q[1:]), (list(q0), *st.arm_q[1:]),
                  (q0[:2], *st.arm_q[1:]), st.arm_q[:1]):
        bad = dataclasses.replace(st, arm_q=tuple(arm_q))
        assert fast.compiled_step(bad, tau, f0, 1e-3, 1e-11, 20) is None
    turned = dataclasses.replace(st, rotation=np.asarray(st.rotation).ravel())
    assert fast.compiled_step(turned, tau, f0, 1e-3, 1e-11, 20) is None
    # Parts of other sizes, each checked by the core before it steps.
    extra = dataclasses.replace(st, arm_q=(*st.arm_q, st.arm_q[0]))
    for bad in (dataclasses.replace(st, twist=np.zeros(fast.dim + 1)),
                dataclasses.replace(st, q_e=np.zeros(fast.n_elastic + 1)),
                dataclasses.replace(st, qd_e=np.zeros(fast.n_elastic + 1)),
                dataclasses.replace(st, position=np.zeros(2)), extra):
        assert fast.compiled_step(bad, tau, f0, 1e-3, 1e-11, 20) is None
    assert fast.compiled_step(st, np.zeros(fast.n_actuated + 1), f0, 1e-3, 1e-11, 20) is None
    assert fast.compiled_step(st, tau, np.zeros(fast.dim + 1), 1e-3, 1e-11, 20) is None


def test_the_articulated_plant_steps_in_python() -> None:
    """The articulated object's terms are Python's: the core holds no closure for it, and
    its plant takes the Python step (on the core's terms)."""
    fast, _ = _pair("paper_articulated")
    assert fast.uses_compiled and not _chain(fast).has_closure
    st = fast.nominal_state
    assert fast.compiled_step(st, np.zeros(fast.n_actuated),
                              np.zeros(fast.dim + fast.n_elastic), 1e-3, 1e-11, 20) is None
    plant = Plant(fast, st)
    plant.step(np.zeros(fast.n_actuated), 1e-3)
    assert plant.t == pytest.approx(1e-3)


def test_the_planar_heading_passes_through_its_angle() -> None:
    """A planar step turning at 3 rad/s: its end rotation is Rz(theta), as the Python
    pose round trip (x, y, theta) gives (the Python plant's to round-off), exactly a
    rotation about z, and z stays 0."""
    fast, ref = _pair("paper_rigid")
    rng = np.random.default_rng(5)
    pose, twist = random_pose(ref, rng), np.array([0.1, -0.2, 3.0])
    new = Plant(fast, fast.state_at(pose, twist)).step(np.zeros(fast.n_actuated), 1e-3)
    old = Plant(ref, ref.state_at(pose, twist)).step(np.zeros(ref.n_actuated), 1e-3)
    r = new.rotation
    assert np.abs(r - old.rotation).max() <= 1e-15
    assert r[0, 0] == r[1, 1] and r[0, 1] == -r[1, 0]
    assert np.array_equal(r[2], [0.0, 0.0, 1.0]) and np.array_equal(r[:2, 2], [0.0, 0.0])
    assert new.position[2] == 0.0


def test_a_drifted_spatial_rotation_is_refused_on_both_backends() -> None:
    """A spatial state whose rotation is off orthonormal by 1e-6: its step's poses are
    no rotations, which state_at refuses (ConfigError naming the pose) on either
    backend; the core does not step past it."""
    fast, ref = _pair("ur5_pair_rigid")
    for system in (fast, ref):
        st = system.nominal_state
        bent = SystemState(st.rotation * (1.0 + 1e-6), st.position, st.twist, st.q_e,
                           st.qd_e, st.arm_q, st.arm_qd)
        plant = Plant(system, bent)
        with pytest.raises(coopctl.ConfigError, match="^pose: its rotation is not orthonormal"):
            plant.step(np.zeros(system.n_actuated), 1e-3)


def test_ik_settings_the_python_ik_accepts_keep_the_compiled_backend() -> None:
    """The elbow joint (index 2) given by a negative index, -4, and one out of range
    where no elbow branch is required (Python never reads it): the core holds the
    closure, and its states are the Python backend's."""
    system = shipped("ur5_pair_rigid")
    for joint, elbow in ((-4, None), (6, 0)):
        arms = tuple(dataclasses.replace(a, ik=dataclasses.replace(
            a.ik, elbow_joint=joint, elbow=a.ik.elbow if elbow is None else elbow))
            for a in system.arms)
        fast = dataclasses.replace(system, arms=arms, backend="compiled")
        ref = dataclasses.replace(system, arms=arms, backend="python")
        a, b = fast.state_at(fast.nominal_pose), ref.state_at(ref.nominal_pose)
        assert _chain(fast).has_closure
        for x, y in zip(a.arm_q, b.arm_q, strict=True):
            assert np.abs(x - y).max() <= 1e-11


@pytest.mark.numeric
@pytest.mark.parametrize("name", CLOSED)
def test_state_at_on_the_core_is_the_python_state_at(name: str) -> None:
    """``state_at`` on the compiled backend closes the chain in C++: at five seeded moving
    states (default warm starts on both sides) the same joints and rates, to the bound
    of test_the_cores_closure_is_the_python_closure."""
    fast, ref = _pair(name)
    rng = np.random.default_rng(13)
    for _ in range(5):
        probe = random_state(ref, rng)
        pose = probe.pose if ref.dim == 3 else probe.placement.se3()
        a = fast.state_at(pose, probe.twist, probe.q_e, probe.qd_e)
        b = ref.state_at(pose, probe.twist, probe.q_e, probe.qd_e)
        assert a.owner == fast.owner_id
        for k in range(len(ref.grasps)):
            stop = _ik_stop(ref, k, b.arm_q[k])
            assert np.abs(a.arm_q[k] - b.arm_q[k]).max() <= CLOSURE_TOL + stop
            assert np.abs(a.arm_qd[k] - b.arm_qd[k]).max() <= CLOSURE_TOL + stop * (
                1.0 + float(np.abs(b.arm_qd[k]).max()))
        # The terms at the core's state are those at the Python state (the terms'
        # own agreement is tests/model/test_compiled.py's).
        assert _rel(fast.terms(a).M_sys, ref.terms(b).M_sys) <= 1e-11


@pytest.mark.parametrize("name", ["paper_rigid", "ur5_pair_rigid"])
def test_an_unreachable_pose_is_named_as_on_the_python_backend(name: str) -> None:
    """A pose 1 m off: the core's closure fails and the Python closure's error (its
    message naming the arm and the fix) is what ``state_at`` raises."""
    fast, ref = _pair(name)
    pose = np.array(ref.nominal_state.pose, dtype=float)
    if ref.dim == 3:
        pose[0] += 1.0
    else:
        pose[0, 3] += 1.0
    messages = []
    for system in (fast, ref):
        with pytest.raises(coopctl.UnreachableGraspError) as info:
            system.state_at(pose)
        messages.append(str(info.value))
    assert messages[0] == messages[1]
