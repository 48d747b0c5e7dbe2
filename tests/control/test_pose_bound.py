"""The pose-bound LP (coopctl.control.pose_bound) against checks independent of it:
step-by-step re-simulation, monotonicity in the limits and the energy condition, the
closed-form braking distance of a double integrator, and the experiment script's
figure on paper_flexible."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopctl.config.loop_builder import build_closed_loop
from coopctl.config.parsing import load_config
from coopctl.control.linearization import zero_order_hold
from coopctl.control.pose_bound import (
    PoseBound,
    PoseBoundModel,
    default_band,
    pose_bound_model,
    pose_lower_bound,
)
from coopctl.errors import ConfigError, DimensionError

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
# HiGHS' primal/dual feasibility tolerances are 1e-7 on the scaled LP (band units);
# the optima below meet their own constraints to ~1e-13.
LP_TOL = 1e-6


def _small_model() -> PoseBoundModel:
    """d = 1, one elastic mode (3 Hz, 1 % damping) pulling on the body, two inputs with
    holding torques [1, -0.5] N m, from v0 = 0.2 m/s and q0 = 0.05 (cheap: K = 40
    solves in ~10 ms)."""
    m, w, zeta, kappa = 2.0, 2 * np.pi * 3, 0.01, 50.0
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    a[2, 1] = -kappa / m
    a[3, 1], a[3, 3] = -w * w, -2 * zeta * w
    b = np.zeros((4, 2))
    b[2] = 1 / m
    b[3] = [0.5, 0.45]
    a_d, b_d = zero_order_hold(a, b, 0.01)
    return PoseBoundModel(a_d, b_d, np.array([0.0, 0.05, 0.2, 0.0]), np.array([1.0, -0.5]),
                          np.array([[w * w]]), 0.01, 1, 1)


SMALL = _small_model()
SMALL_BAND = [1e-2]


def _resimulated_pose(model: PoseBoundModel, tau: np.ndarray) -> np.ndarray:
    """The pose (K, d) of the torques (K, a), one step at a time."""
    x = np.array(model.dx0, dtype=float)
    pose = []
    for t in tau:
        x = model.A @ x + model.B @ (t - model.tau0)
        pose.append(x[:model.dim].copy())
    return np.array(pose)


def _scale(bound: PoseBound) -> float:
    """The scale, +inf for an infeasible LP (no sequence holds any band)."""
    return np.inf if bound.scale is None else bound.scale


@pytest.fixture(scope="module")
def flexible() -> PoseBoundModel:
    setup = build_closed_loop(load_config(CONFIGS / "paper_flexible.yaml"), CONFIGS)
    return pose_bound_model(setup.plant.system, setup.reference.at(0.0).pose,
                            setup.plant.state, setup.period)


def test_optimum_resimulated_reaches_the_scale() -> None:
    """The optimal torques, re-simulated here on A, B, peak at exactly ``scale`` band
    units (measured difference 1e-14; asserted LP_TOL) and respect the box."""
    for energy in (False, True):
        bound = pose_lower_bound(SMALL, 40, [10.0, 8.0], energy, band=SMALL_BAND)
        assert bound.scale is not None and bound.scale > 0.1
        assert bound.pose is not None and bound.tau is not None and bound.peak is not None
        pose = _resimulated_pose(SMALL, bound.tau)
        assert np.abs(pose).max() / SMALL_BAND[0] == pytest.approx(bound.scale, abs=LP_TOL)
        np.testing.assert_allclose(bound.pose, pose, rtol=0, atol=1e-12)
        assert np.all(np.abs(bound.tau) <= np.array([10.0, 8.0]) * (1 + 1e-9))
        assert bound.tau.shape == (40, 2) and bound.peak.shape == (1,)
        if energy:
            # the energy box is sufficient: E_K / E_0 <= 1 % (1e-9: HiGHS' slack)
            assert bound.energy_final_ratio is not None
            assert bound.energy_final_ratio <= 0.01 + 1e-9


@settings(max_examples=15, deadline=None)
@given(st.floats(1.5, 40.0), st.floats(1.5, 40.0), st.floats(0.0, 20.0),
       st.floats(0.0, 20.0))
def test_monotone_in_the_limit_and_the_energy_condition(l1: float, l2: float, e1: float,
                                                        e2: float) -> None:
    """A larger box (per joint) never gives a larger scale, adding the energy condition
    never a smaller one (to LP_TOL: the optimum's tolerance)."""
    small, large = [l1, l2], [l1 + e1, l2 + e2]
    for energy in (False, True):
        tight = pose_lower_bound(SMALL, 40, small, energy, band=SMALL_BAND)
        loose = pose_lower_bound(SMALL, 40, large, energy, band=SMALL_BAND)
        assert _scale(loose) <= _scale(tight) + LP_TOL
    plain = pose_lower_bound(SMALL, 40, small, False, band=SMALL_BAND)
    damped = pose_lower_bound(SMALL, 40, small, True, band=SMALL_BAND)
    assert plain.scale is not None  # the pose-only LP is always feasible
    assert _scale(damped) >= plain.scale - LP_TOL


def test_energy_condition_binds_on_the_small_model() -> None:
    """Not a vacuous invariant: with |tau| <= 10 N m over 40 ticks the energy condition
    raises the scale (0.170 -> 0.685 measured; asserted: by a factor > 2)."""
    plain = pose_lower_bound(SMALL, 40, 10.0, False, band=SMALL_BAND)
    damped = pose_lower_bound(SMALL, 40, 10.0, True, band=SMALL_BAND)
    assert plain.scale is not None and damped.scale is not None
    assert damped.scale > 2 * plain.scale


def test_double_integrator_braking_distance() -> None:
    """x'' = u / m, |u| <= U, from v0: the least peak excursion is the full-braking
    distance E = m v0^2 / (2 U).  Sampled at period h (ZOH, exact A, B): any sequence's
    continuous path reaches E when its velocity first vanishes, and the nearest tick is
    within h / 2 of it, so the sampled peak is >= E - U h^2 / (8 m); braking fully, then
    a fractional tick to rest, gives <= E + U h^2 / (2 m).  Band 1 m: scale in metres."""
    m, u_max, v0, h = 1.5, 2.0, 1.0037, 0.01
    model = PoseBoundModel(np.array([[1.0, h], [0.0, 1.0]]),
                           np.array([[h * h / (2 * m)], [h / m]]), np.array([0.0, v0]),
                           np.zeros(1), np.zeros((0, 0)), h, 1, 0)
    bound = pose_lower_bound(model, 150, u_max, False, band=[1.0])
    e = m * v0 ** 2 / (2 * u_max)
    assert bound.scale is not None
    assert e - u_max * h * h / (8 * m) - LP_TOL <= bound.scale <= e + u_max * h * h / (2 * m)
    # no elastic coordinates: nothing for the energy condition to damp
    assert pose_lower_bound(model, 150, u_max, True, band=[1.0]).scale == \
        pytest.approx(bound.scale, abs=LP_TOL)
    assert bound.energy_final_ratio is None


def test_paper_flexible_matches_the_experiment(flexible: PoseBoundModel) -> None:
    """K = 60, per-joint limits [250, 250, 100] N m, no energy condition: s = 0.6672874
    as experiments/pose_bound.py gives for the same inputs (0.6672873975311803 measured
    on the default OpenBLAS kernel, before and after the move, bit for bit;
    0.6672873975294 under OPENBLAS_CORETYPE=Prescott; asserted to 1e-6, the LP's
    tolerance); the default band; the holding torque alone leaves the band (2.2 mm in
    y at K = 60)."""
    assert flexible.dim == 3 and flexible.n_elastic == 22 and flexible.A.shape == (50, 50)
    bound = pose_lower_bound(flexible, 60, [250.0, 250.0, 100.0], False)
    assert bound.scale == pytest.approx(0.6672874, abs=LP_TOL)
    np.testing.assert_array_equal(bound.band, [2e-3, 2e-3, 1e-2])
    assert bound.tau is not None and bound.free_peak is not None
    pose = _resimulated_pose(flexible, bound.tau)
    assert np.abs(pose / bound.band).max() == pytest.approx(bound.scale, abs=LP_TOL)
    assert bound.free_peak[1] > 2e-3
    assert flexible.vibration_energy(flexible.dx0) > 0


def test_default_band() -> None:
    np.testing.assert_array_equal(default_band(3), [2e-3, 2e-3, 1e-2])
    np.testing.assert_array_equal(default_band(6), [2e-3] * 3 + [1e-2] * 3)
    with pytest.raises(ConfigError, match="band"):
        default_band(1)


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"horizon": 0}, "horizon"),
    ({"horizon": 2.5}, "horizon"),
    ({"limit": -1.0}, "limit"),
    ({"limit": [5.0, 0.0]}, "limit"),
    ({"limit": [5.0, 5.0, 5.0]}, "limit"),
    ({"band": [0.0]}, "band"),
    ({"band": [1e-2, 1e-2]}, "band"),
    ({"band": None}, "band"),
    ({"rate": 0.0}, "rate"),
])
def test_bad_arguments_name_the_argument(kwargs: dict[str, object], field: str) -> None:
    args: dict[str, object] = {"horizon": 10, "limit": 5.0, "energy": False,
                               "band": SMALL_BAND} | kwargs
    with pytest.raises(ConfigError) as err:
        pose_lower_bound(SMALL, **args)  # type: ignore[arg-type]
    assert err.value.field == field


def test_model_shapes_checked() -> None:
    with pytest.raises(DimensionError, match="dx0"):
        PoseBoundModel(SMALL.A, SMALL.B, np.zeros(3), SMALL.tau0, SMALL.stiffness, 0.01, 1, 1)
    with pytest.raises(ConfigError, match="period"):
        PoseBoundModel(SMALL.A, SMALL.B, SMALL.dx0, SMALL.tau0, SMALL.stiffness, 0.0, 1, 1)


def test_infeasible_box_is_reported() -> None:
    """|tau| <= 2 N m cannot take 99 % of the vibration energy out in 30 ticks: the LP
    is infeasible, reported as such (the pose-only LP always has a solution, tau = 0)."""
    bound = pose_lower_bound(SMALL, 30, 2.0, True, band=SMALL_BAND)
    assert bound.scale is None and bound.pose is None and "infeasible" in bound.status
    assert bound.free_peak is not None and bound.free_peak[0] > 1e-2
