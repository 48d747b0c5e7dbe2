"""coopctl's deformable objects against independent Pinocchio references.

The references (:mod:`tests.reference.deformable`) read the raw YAML configs
only: an articulated object is two rigid bodies joined by three spring joints,
a flexible strip is a chain of K rigid segments with rotational springs, both
in one Pinocchio tree with the arms, closed by loop constraints at the grasps.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

import coopctl
from tests.conftest import config_dict, random_pose, shipped, system_from
from tests.reference.deformable import DeformableReference

# Eigen-solves, Riccati and closed-loop figures asserted to round-off-based bounds:
# .ci/run runs these again under another BLAS kernel.
pytestmark = pytest.mark.numeric

SEGMENTS = (10, 20, 40, 80, 160)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b)) / max(float(np.linalg.norm(b)), 1e-12)


def _reference_q(ref: DeformableReference, state: coopctl.SystemState) -> np.ndarray:
    """The reference's q at a coopctl state at zero deflection (spring joints at 0)."""
    return ref.configuration(list(state.arm_q), state.pose)


# ------------------------------------------------------------ articulated object
def test_articulated_direct_dynamics_matches_reference() -> None:
    """Grasp wrenches, total-COM acceleration and joint accelerations at rest.

    Tolerance 1e-8 relative: both sides are direct linear solves (KKT system
    here, Cholesky of M_sys in coopctl) of well-conditioned systems in double
    precision, which leaves orders of magnitude for round-off while any
    modelling error (inertia, spring, grasp geometry, sign) shows at O(1).
    Only physically defined quantities are compared: coopctl's object
    coordinates are R_p's rigid motion plus modal coordinates, the reference's
    are the left half's pose plus relative joints.
    """
    system = shipped("paper_articulated")
    ref = DeformableReference(config_dict("paper_articulated"))
    m_total, com_rest, _ = system.obj.rigid_inertia()
    rng = np.random.default_rng(20240611)
    worst = {"com": 0.0, "wrench": 0.0, "qdd": 0.0}
    for _ in range(20):
        state = system.state_at(random_pose(system, rng), np.zeros(3))
        q = _reference_q(ref, state)
        v = np.zeros(ref.model.nv)
        tau = 20.0 * rng.normal(size=system.n_actuated)
        res = system.direct_dynamics(state, tau)
        out = ref.solve(q, v, tau)
        # coopctl's grasp state closes the reference's loops to round-off.
        assert out.position_residual < 1e-10
        # Total COM of the object in coopctl: m c = m p + R s(q_e); at rest with
        # q_e = 0 its acceleration is a_p + (alpha x R s0 + R Mve qdd_e) / m.  Here
        # s0 = 0 (COM at R_p) and Mve = 0 (the free-free modes leave the COM in
        # place: the translation-elastic block of M_o), so it is R_p's origin's.
        assert np.linalg.norm(com_rest) < 1e-12
        m_o = system.obj.mass_matrix(state.rotation, np.zeros(system.n_elastic))
        assert np.abs(m_o[:3, 6:]).max() < 1e-12 * m_total
        com_acc = res.object_acceleration[:2]
        worst["com"] = max(worst["com"], _rel(com_acc, out.com_acceleration))
        worst["wrench"] = max(worst["wrench"], _rel(np.concatenate(res.grasp_wrenches),
                                                    np.concatenate(out.grasp_wrenches)))
        worst["qdd"] = max(worst["qdd"], _rel(np.concatenate(res.joint_accelerations),
                                              np.concatenate(out.joint_accelerations)))
    print(f"\narticulated direct dynamics, worst relative errors: {worst}")
    assert max(worst.values()) < 1e-8


def test_articulated_natural_frequencies_match_reference() -> None:
    """Closed-chain elastic frequencies at the nominal state, every joint free.

    Tolerance 1e-6 relative: two symmetric generalised eigenproblems of size
    <= 9 in double precision (round-off ~1e-12 relative); both models are the
    same linear physics, so anything above round-off is a modelling error.
    """
    system = shipped("paper_articulated")
    ref = DeformableReference(config_dict("paper_articulated"))
    f_co = system.natural_frequencies()
    f_ref = ref.natural_frequencies(_reference_q(ref, system.nominal_state))
    print(f"\narticulated natural frequencies [Hz]: coopctl {f_co}, reference {f_ref}")
    assert f_ref.shape == f_co.shape == (3,)
    assert np.max(np.abs(f_ref - f_co) / f_co) < 1e-6


# ---------------------------------------------------------- lumped flexible strip
@cache
def _lumped(segments: int) -> tuple[np.ndarray, np.ndarray]:
    """Lowest 3 closed-chain and free-free frequencies of the K-segment strip [Hz]."""
    ref = DeformableReference(config_dict("paper_flexible"), segments=segments)
    q = _reference_q(ref, shipped("paper_flexible").nominal_state)
    return ref.natural_frequencies(q)[:3], ref.free_frequencies(q)[:3]


def _table(target: np.ndarray, label: str) -> np.ndarray:
    """Print K, the 3 lumped frequencies and their relative differences to ``target``."""
    print(f"\nlumped strip vs {label}: {np.array2string(target, precision=6)} Hz")
    print(f"{'K':>4} {'f1':>9} {'f2':>9} {'f3':>10} {'rel1':>10} {'rel2':>10} {'rel3':>10}")
    rel = []
    for k in SEGMENTS:
        f = _lumped(k)[0]
        r = (f - target) / target
        rel.append(r)
        print(f"{k:4d} {f[0]:9.6f} {f[1]:9.6f} {f[2]:10.5f} "
              f"{r[0]:+10.2e} {r[1]:+10.2e} {r[2]:+10.2e}")
    return np.abs(np.array(rel))


def test_lumped_strip_free_free_matches_textbook() -> None:
    """Self-check of the lumped model (no coopctl): free-free strip frequencies.

    omega_n = (beta_n L)^2 / L^2 sqrt(E I / (rho A)) with the benchmark's
    beta_n L.  Tolerance 1e-4 relative: beta_n L is given to 5 digits
    (<= 2e-5 relative in omega); the lumped model's free-free error is
    O(1/K^2), ~1e-6 at K = 80.
    """
    e, rho, h, w, length = 210e9, 7850.0, 0.003, 0.05, 0.6
    beta_l = np.array([4.7300, 7.8532, 10.9956])
    exact = beta_l**2 / length**2 * np.sqrt(e * w * h**3 / 12 / (rho * w * h)) / (2 * np.pi)
    f = _lumped(80)[1]
    print(f"\nfree-free strip [Hz]: lumped K=80 {f}, textbook {exact}")
    assert np.max(np.abs(f - exact) / exact) < 1e-4


def test_lumped_strip_converges_to_coopctl_with_grasp_carrying_basis() -> None:
    """The lumped closed chain converges to coopctl's strip on a Craig-Bampton basis.

    Same config as paper_flexible (40 elements, 22 elastic coordinates) with
    ``modes.basis: craig_bampton``, whose interface modes carry the moments
    the arms apply at the grasps (this matches coopctl's full modal basis to
    ~1e-8).  The lumped model's error is first order in 1/K (the rigid end
    segments take the grasp moments without compliance): the differences must
    halve with each doubling of K (ratio in [1.7, 2.4]; measured 2.02-2.09), be
    below 4% at K = 160 (measured 0.31%, 0.94%, 1.26%, about 2/K at most; 3x), and
    the Richardson extrapolation 2 f(160) - f(80), which removes the 1/K term, must
    agree to 1.5e-3 relative (remaining error O(1/K^2): measured 2e-5 to 3.7e-4; 4x).
    Measured on the default and the Prescott OpenBLAS kernels; the lowest lumped
    frequency at K = 160 (0.7 Hz, the lowest of a 160-segment chain) is the
    kernel-sensitive one: its Richardson error is 2.0e-5 on one, 4.5e-5 on the other.
    """
    cfg = config_dict("paper_flexible")
    cfg["object"]["modes"]["basis"] = "craig_bampton"
    target = system_from(cfg).natural_frequencies()[:3]
    rel = _table(target, "coopctl, craig_bampton basis, N = 22")
    assert np.all(np.diff(rel, axis=0) < 0)
    ratio = (_lumped(40)[0] - _lumped(80)[0]) / (_lumped(80)[0] - _lumped(160)[0])
    assert np.all((ratio > 1.7) & (ratio < 2.4)), ratio
    assert np.all(rel[-1] < 4e-2)
    extrapolated = 2 * _lumped(160)[0] - _lumped(80)[0]
    print(f"Richardson 2 f(160) - f(80): {extrapolated}, "
          f"rel {(extrapolated - target) / target}")
    assert np.max(np.abs(extrapolated - target) / target) < 1.5e-3


def test_lumped_strip_converges_to_paper_flexible() -> None:
    """The brief's check, against the converged chain: lumped closed-chain frequencies
    vs paper_flexible's strip on every mode of its mesh (120, the full FE model; a
    Craig-Bampton basis of 22 gives the same to 4e-8, measured).

    The shipped paper_flexible keeps the paper's 22 free-free modes, which cannot carry
    the grasp moments: its frequencies sit 2.0, 5.9 and 8.5 % above the converged
    chain's (measured, both OpenBLAS kernels; asserted above 0.5 %, 4x below the
    smallest), so the lumped model, which converges to the converged chain, is
    compared with that.  The relative difference decreases strictly with K (measured
    5.4-26 % at K = 10 to 0.31-1.26 % at K = 160); the lumped error is first order in
    1/K (0.63 % for the third frequency even at K = 320), so the brief's 1 % is asserted
    on the Richardson extrapolation 2 f(160) - f(80), which removes the 1/K term:
    measured 2.0e-5 / 4.5e-5 (default / Prescott kernel), 1.9e-4, 3.7e-4, 27x below
    1 %.  Measured on the default and the Prescott OpenBLAS kernels.
    """
    cfg = config_dict("paper_flexible")
    system = system_from(cfg)
    cfg["object"]["modes"]["count"] = system.obj.fe.n_dof - system.dim  # type: ignore[attr-defined]
    target = system_from(cfg).natural_frequencies()[:3]
    shipped_gap = shipped("paper_flexible").natural_frequencies()[:3] / target - 1.0
    assert np.all(shipped_gap > 5e-3), shipped_gap
    rel = _table(target, "coopctl paper_flexible, full FE basis (every mode of the mesh)")
    assert np.all(np.diff(rel, axis=0) < 0)
    extrapolated = 2 * _lumped(160)[0] - _lumped(80)[0]
    assert np.max(np.abs(extrapolated - target) / target) < 1e-2
