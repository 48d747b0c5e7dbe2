"""The vibration energy about the rest shape the controller holds (``q_e_static``).

ur5_pair_beam_lift moves its beam 0.1 m and 0.2 rad in 2 s; its controller re-designs
its held shape (the static deflection at the reference pose) whenever the reference
is more than 0.02 m or rad from its design pose.  The loop re-solves the plant's static
deflection at the reference pose on the ticks the controller's design point moves.
Measured about the t = 0 deflection (the figure before issue 20) the vibration energy
stepped up at every re-design; about the re-solved deflection it shows the plant's
transient into the new held shape, then returns to its level.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from coopctl.model.equilibrium import static_equilibrium
from coopctl.sim.loop import close_loop

#: Ticks (1 ms each) of the windows compared around a re-design: the 15 ticks before
#: it, and ticks 5 to 19 after it.  Ticks 0 to 4 are the plant's transient into the new
#: held shape, asserted on its own (:func:`test_the_redesign_tick_is_the_jump_of_the_held_shape`).
BEFORE, AFTER = (-15, 0), (5, 20)
#: The transient's ticks (from the re-design's).
TRANSIENT = 5


def _run(duration: float, hold: bool = False, model_plant: bool = False
         ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """ur5_pair_beam_lift for ``duration`` [s] (its reference held if ``hold``; with
    ``model_plant``, the plant equal to the model and at rest at t = 0: no mismatch,
    no initial kick, so that only the re-designs change the vibration).

    Returns the run's arrays, the plant's static deflection at the t = 0 reference
    (the rest shape of every tick before issue 20) and the plant's K_ee.
    """
    from coopctl.config.loop_builder import build_closed_loop
    from coopctl.config.parsing import parse_config
    from tests.conftest import CONFIGS, config_dict

    data = config_dict("ur5_pair_beam_lift")
    data["run"]["duration"] = duration
    if hold:
        data["reference"] = {"type": "hold"}
    if model_plant:
        data["plant"] = {"sensors": {"set": "oracle"}}
    setup = build_closed_loop(parse_config(data), CONFIGS)
    system = setup.plant.system
    q0 = static_equilibrium(system, setup.reference.at(0.0).pose)[1].q_e
    res = close_loop(setup.plant, setup.controller, setup.reference, setup.duration,
                     setup.period, substeps=setup.substeps)
    assert res.complete, res.stop_reason
    _REDESIGNS[(duration, hold, model_plant)] = len(setup.controller.design_times) - 1
    return res.arrays(), q0, np.asarray(system.obj.stiffness)  # type: ignore[attr-defined]


#: The controller's re-design count of each :func:`_run` (its design points less the
#: one at construction).
_REDESIGNS: dict[tuple[float, bool, bool], int] = {}


@cache
def _lift() -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    # 0.7 s: the first two re-designs (t = 0.494 and 0.654 s).
    return _run(0.7, model_plant=True)


def _changes(rest: np.ndarray) -> np.ndarray:
    """The ticks at which the rest shape (T, N) changes."""
    return np.flatnonzero(np.any(rest[1:] != rest[:-1], axis=1)) + 1


def _energy(arrays: dict[str, np.ndarray], rest: np.ndarray, k_ee: np.ndarray) -> np.ndarray:
    """The vibration energy [J] of every tick about ``rest`` (T, N), as the loop computes it."""
    return np.array([0.5 * float((q - s) @ k_ee @ (q - s) + v @ v) for q, v, s in
                     zip(arrays["q_e"], arrays["qd_e"], rest, strict=True)])


def _window(values: np.ndarray, i: int, span: tuple[int, int]) -> float:
    return float(values[i + span[0]:i + span[1]].mean())


@pytest.mark.slow
def test_the_energy_does_not_step_up_at_the_redesigns() -> None:
    """The rest shape changes exactly at the controller's re-designs; the energy about it
    is level across each, the energy about the t = 0 shape steps up.  (The plant is the
    model, from rest: the config's mismatch and initial kick would add a decaying
    vibration of their own; with them, measured x1.11 and x1.24 about the re-solved
    shape, x6.05 and x5.51 about the t = 0 one.)

    Measured (means over the windows :data:`BEFORE` / :data:`AFTER` each re-design):
    about the re-solved shape 2.631e-7 -> 2.571e-7 J at t = 0.494 s and 1.690e-7 ->
    1.637e-7 J at 0.654 s (ratios 0.977, 0.969); about the t = 0 shape 2.631e-7 ->
    7.343e-7 J and 7.605e-7 -> 4.973e-6 J (ratios 2.79, 6.54).  Asserted: the new
    ratio within 0.8-1.25 (its 3 % drift here is the vibration's own decay, the bound
    leaves a margin of 8), the old above 2.
    """
    a, q0, k_ee = _lift()
    t, rest, new = a["t"], a["q_e_static"], a["elastic_energy"]
    assert rest.shape == a["q_e"].shape
    changed = _changes(rest)
    np.testing.assert_allclose(t[changed], [0.494, 0.654], atol=1e-9)
    # Exactly the controller's re-designs (its design point moved on those ticks).
    assert len(changed) == _REDESIGNS[(0.7, False, True)] == 2
    np.testing.assert_array_equal(rest[0], q0)
    # The recorded energy is the figure about the recorded shape, bit for bit.
    np.testing.assert_array_equal(new, _energy(a, rest, k_ee))
    old = _energy(a, np.tile(q0, (len(t), 1)), k_ee)
    for i in changed:
        ratio_new = _window(new, i, AFTER) / _window(new, i, BEFORE)
        ratio_old = _window(old, i, AFTER) / _window(old, i, BEFORE)
        print(f"t = {t[i]:.3f} s: before {_window(new, i, BEFORE):.4g} J; about the "
              f"re-solved shape x{ratio_new:.3f}, about the t = 0 shape x{ratio_old:.3f}")
        assert 0.8 < ratio_new < 1.25
        assert ratio_old > 2.0
    # Before the first re-design the rest shape is the t = 0 one: the same figure.
    np.testing.assert_array_equal(new[:changed[0]], old[:changed[0]])


@pytest.mark.slow
def test_at_a_hold_the_energy_is_the_old_figure_exactly() -> None:
    """The reference held: the rest shape is solved once, at t = 0, and every tick's
    energy equals the figure about the t = 0 deflection bit for bit (the config's plant,
    mismatched and kicked if it is: the deflection is the plant's)."""
    a, q0, k_ee = _run(0.05, hold=True)
    assert len(a["t"]) == 50
    np.testing.assert_array_equal(a["q_e_static"], np.tile(q0, (50, 1)))
    np.testing.assert_array_equal(a["elastic_energy"], _energy(a, a["q_e_static"], k_ee))


@pytest.mark.slow
def test_the_redesign_tick_is_the_jump_of_the_held_shape() -> None:
    """At a re-design the controller's held shape jumps to the deflection at the new
    design pose; the plant, held at the old one, settles into it over a few ticks.  The
    re-design tick's energy (its state is from before the new torque acts) is the
    vibration about the old shape plus the jump, within the triangle inequality of the
    energy norm (the rates are the same): sqrt(E) within |sqrt(J) -+ sqrt(P)|, J the
    jump's strain energy ``dq^T K_ee dq / 2``, P the energy about the previous shape.

    Measured: J = 1.567e-6 and 1.664e-6 J, P = 2.597e-7 and 1.626e-7 J, E = 3.037e-6 and
    2.820e-6 J (11.5 and 16.7 times the level before; sqrt(E) is 98 % and 99 % of the
    upper bound: the plant lags along the jump); the energy falls every tick and is
    below the level before at the 6th tick after the re-design (ticks 0 to 5: 3.04e-6,
    2.74e-6, 2.08e-6, 1.40e-6, 8.6e-7, 4.5e-7 J at t = 0.494 s).  Asserted: the
    bounds (to 1e-12 relative, round-off), E above 5 times the level before, falling
    over the :data:`TRANSIENT` ticks, back below the level before within 8 ticks."""
    a, _, k_ee = _lift()
    rest, e = a["q_e_static"], a["elastic_energy"]
    for i in _changes(rest):
        jump = rest[i] - rest[i - 1]
        j_energy = 0.5 * float(jump @ k_ee @ jump)
        p_energy = float(_energy({k: a[k][i:i + 1] for k in ("q_e", "qd_e")},
                                 rest[i - 1:i], k_ee)[0])
        lo, hi = abs(j_energy**0.5 - p_energy**0.5), j_energy**0.5 + p_energy**0.5
        assert lo * (1 - 1e-12) <= e[i]**0.5 <= hi * (1 + 1e-12), (lo, e[i]**0.5, hi)
        level = _window(e, i, BEFORE)
        assert e[i] > 5.0 * level
        assert np.all(np.diff(e[i:i + TRANSIENT + 1]) < 0)
        assert int(np.argmax(e[i:] < level)) <= 8


def _rigid_run() -> dict[str, np.ndarray]:
    """paper_rigid holding its nominal pose for 5 ticks of 1 ms: the run's arrays."""
    from coopctl.control.controller import Controller, Gains
    from coopctl.control.distribution_types import DistributionSettings
    from coopctl.control.trajectory import Hold
    from coopctl.sim.plant import Plant
    from tests.conftest import shipped

    system = shipped("paper_rigid")
    _, start = static_equilibrium(system, system.nominal_pose)
    ctrl = Controller(system, Gains(kp=400.0, kd=40.0), DistributionSettings(),
                      np.array([50.0, 0.0, 0.0]))
    res = close_loop(Plant(system, start), ctrl, Hold(system.nominal_pose), 5e-3, 1e-3)
    assert res.complete, res.stop_reason
    return res.arrays()


def test_a_rigid_run_records_an_empty_rest_shape() -> None:
    """No elastic coordinate: ``q_e_static`` is (T, 0), as ``q_e``."""
    a = _rigid_run()
    assert a["q_e_static"].shape == (len(a["t"]), 0) == a["q_e"].shape
