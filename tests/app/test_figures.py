"""The run folder's plots: their panels, labels, units, scales and legends.

Each figure is drawn from synthetic arrays of a rigid (paper_rigid, three_arm_spatial),
a flexible (paper_flexible, arm 2 passive) and an articulated (paper_articulated) cell,
shaped as :meth:`coopctl.sim.result.ClosedLoopResult.arrays` gives them, and read back
through matplotlib's objects (no PNG is compared).
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.lines import Line2D

from coopctl.app.figures import figures, plot_files, write_plots
from coopctl.app.figures_axes import ROUND_OFF, TIME_LABEL
from coopctl.app.figures_torques import moving_average
from tests.conftest import shipped

T, DT = 200, 1e-3


def _arrays(system: Any, **values: Any) -> dict[str, np.ndarray]:
    """Arrays of a T-tick run of ``system``: quiet (zero errors, constant torques) but
    for ``values``."""
    d, a, n = system.dim, system.n_actuated, system.n_elastic
    k = len(system.internal_basis(system.nominal_state).names) \
        if system.object_class == "rigid" else 0
    t = DT * np.arange(T)
    out: dict[str, Any] = {
        "t": t, "dt": np.asarray(DT), "pose_error": np.zeros((T, d)),
        "tau": np.tile(np.linspace(1.0, 2.0, a), (T, 1)),
        "internal_wrench": np.zeros((T, k)), "internal_demand": np.zeros((T, k)),
        "internal_wrench_estimate": np.zeros((T, k)), "q_e": np.zeros((T, n)),
        "qd_e": np.zeros((T, n)), "q_e_static": np.zeros((T, n)),
        "q_e_estimate": np.zeros((T, 0)), "qd_e_estimate": np.zeros((T, 0)),
        "elastic_energy": 0.17 * np.exp(-10 * t) if n else np.zeros(T),
        "position": np.tile([0.5, 0.0, 0.3], (T, 1)),
        "solve_time": np.full(T, 2e-5), "tick_time": np.full(T, 4e-5),
        "sensors": np.asarray("cell"),
    }
    out.update(values)
    return out


def _figure(arrays: dict[str, np.ndarray], system: Any, name: str) -> Any:
    """Return the figure ``name`` of ``arrays`` (drawn on matplotlib's objects only)."""
    return dict(figures(arrays, system))[name]


def _visible(fig: Any) -> list[Any]:
    return [ax for ax in fig.axes if ax.get_visible()]


def _legend(ax: Any) -> list[str]:
    leg = ax.get_legend()
    return [] if leg is None else [t.get_text() for t in leg.get_texts()]


def _dashed(ax: Any) -> list[Line2D]:
    return [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]


def _bottom_labelled(fig: Any) -> None:
    """Every visible axis has a y label with a unit; each column's lowest visible axis
    says ``time [s]`` and shows its tick labels."""
    axes = _visible(fig)
    for ax in axes:
        assert "[" in ax.get_ylabel() and ax.get_ylabel().endswith("]"), ax.get_ylabel()
    columns: dict[int, list[Any]] = {}
    for ax in axes:
        columns.setdefault(ax.get_subplotspec().colspan.start, []).append(ax)
    for col in columns.values():
        low = max(col, key=lambda ax: ax.get_subplotspec().rowspan.start)
        assert low.get_xlabel() == TIME_LABEL
        assert low.xaxis.get_tick_params()["labelbottom"]


# ----------------------------------------------------------------------- torques


def test_a_passive_arm_has_no_row_and_no_limits_are_drawn_without_limits() -> None:
    """paper_flexible (arm 2 passive): one row of arm 1's three joints, each labelled
    in N m with its own time axis; no limits, so no dashed line and no word of them."""
    system = shipped("paper_flexible")
    fig = _figure(_arrays(system), system, "torques.png")
    axes = _visible(fig)
    assert [ax.get_title() for ax in axes] == ["arm1_joint1", "arm1_joint2", "arm1_joint3"]
    assert all(ax.get_ylabel() == "torque [N m]" for ax in axes)
    assert all(not _dashed(ax) for ax in axes)
    assert fig.get_suptitle() == "joint torques"
    _bottom_labelled(fig)


def test_limits_are_drawn_where_they_exist() -> None:
    """paper_rigid with limits on arm 2 only (arm 1's infinite): two dashed lines at
    -+300 N m on arm 2's axes, none on arm 1's, and the title says so."""
    system = shipped("paper_rigid")
    lim = np.array([np.inf] * 3 + [300.0] * 3)
    fig = _figure(_arrays(system, tau_min=-lim, tau_max=lim), system, "torques.png")
    axes = _visible(fig)
    assert len(axes) == 6
    for ax in axes:
        levels = sorted(float(ln.get_ydata()[0]) for ln in _dashed(ax))
        assert levels == ([-300.0, 300.0] if ax.get_title().startswith("arm2") else [])
        assert ("limit" in _legend(ax)) == ax.get_title().startswith("arm2")
    assert fig.get_suptitle() == "joint torques (dashed: limits)"
    _bottom_labelled(fig)


def test_the_time_axis_is_labelled_above_a_hidden_axis() -> None:
    """Arms of 3 and 2 actuated joints: the second row's third axis is hidden, so the
    first row's third axis carries the time label and its tick labels."""
    arms = [SimpleNamespace(name="a", joint_names=["a1", "a2", "a3"], actuated=[True] * 3),
            SimpleNamespace(name="b", joint_names=["b1", "b2", "b3"],
                            actuated=[True, True, False])]
    system = SimpleNamespace(arms=arms, dim=3)
    arrays = _arrays(shipped("paper_rigid"), tau=np.zeros((T, 5)))
    fig = _figure(arrays, system, "torques.png")
    assert len(fig.axes) == 6 and len(_visible(fig)) == 5
    third = next(ax for ax in _visible(fig) if ax.get_title() == "a3")
    assert third.get_xlabel() == TIME_LABEL
    _bottom_labelled(fig)


def test_a_chattering_torque_is_drawn_thin_with_its_moving_average() -> None:
    """Joint 2 chatters +-400 N m about a 50 N m sine (a solid band before): drawn
    0.4 pt thin with its 20 ms moving average, which is the sine to within the
    chatter's residue of an odd window, 400 / 21 = 19 N m inside (asserted 25: the
    sine's curvature adds 0.1 N m) and 400 / 11 = 36 N m at the ends, where the window
    is cut to 11 ticks (asserted 45); joint 1's smooth torque is one line, no legend."""
    system = shipped("paper_flexible")
    t = DT * np.arange(T)
    sine = 50.0 * np.sin(2 * np.pi * 2.0 * t)
    tau = np.column_stack([sine, sine + 400.0 * (-1.0) ** np.arange(T), sine])
    fig = _figure(_arrays(system, tau=tau), system, "torques.png")
    smooth_ax, band_ax = _visible(fig)[:2]
    assert len(smooth_ax.get_lines()) == 1 and smooth_ax.get_legend() is None
    assert _legend(band_ax) == ["tau, each tick", "moving average (20 ms)"]
    raw, average = band_ax.get_lines()
    assert raw.get_linewidth() < 0.5
    residue = np.abs(average.get_ydata() - sine)
    assert residue[10:-10].max() < 25.0 and residue.max() < 45.0


@settings(max_examples=30, deadline=None)
@given(st.floats(-1e3, 1e3), st.integers(1, 60), st.integers(1, 80))
def test_the_moving_average_of_a_constant_is_the_constant(level: float, window: int,
                                                           n: int) -> None:
    """Whatever the window (even larger than the series), a constant stays itself (to
    1e-12 relative: a cumulative sum's round-off)."""
    out = moving_average(np.full(n, level), window)
    np.testing.assert_allclose(out, level, rtol=1e-12, atol=1e-9)


# ----------------------------------------------------------------------- elastic


def _vibrating(system: Any, static: float) -> dict[str, np.ndarray]:
    """paper_flexible's 22 coordinates vibrating at 48.5 Hz about a static offset
    ``static``: coordinate j of :data:`TOP` with 1e-4 / (1 + its rank) J, the others
    with 1e-9 J (amplitudes from the diagonal of K_ee); also ``amplitude`` (N,)."""
    n = system.n_elastic
    t = DT * np.arange(T)
    w = 2 * np.pi * 48.5
    energy = np.full(n, 1e-9)
    for rank, j in enumerate(TOP):
        energy[j] = 1e-4 / (1 + rank)
    amp = np.sqrt(2 * energy / (np.diag(np.asarray(system.obj.stiffness)) + w**2))
    q_s = np.full((T, n), static)
    q = q_s + amp * np.cos(w * t)[:, None]
    qd = -w * amp * np.sin(w * t)[:, None]
    return {"q_e": q, "qd_e": qd, "q_e_static": q_s, "amplitude": amp}


#: The most energetic coordinates of :func:`_vibrating`, largest first.
TOP = (7, 3, 12, 0, 20)


def test_elastic_energy_on_a_log_axis_and_the_modes_about_the_rest_shape() -> None:
    """Two panels: the energy [J] on a log axis with the 1 % line at 1.7e-3 J; the 22
    coordinates about the rest shape (-0.014 static offset removed), the five with the
    most energy named by index, the other 17 light and unnamed."""
    system = shipped("paper_flexible")
    vib = _vibrating(system, -0.014)
    fig = _figure(_arrays(system, **vib), system, "elastic.png")
    energy_ax, modal_ax = _visible(fig)
    assert energy_ax.get_yscale() == "log" and energy_ax.get_ylabel() == "vibration energy [J]"
    one = [ln for ln in energy_ax.get_lines() if ln.get_linestyle() == ":"]
    assert len(one) == 1 and float(one[0].get_ydata()[0]) == pytest.approx(0.0017, rel=1e-12)
    assert modal_ax.get_yscale() == "linear"
    assert modal_ax.get_ylabel() == "q_e - q_static [sqrt(kg) m]"
    named = _legend(modal_ax)
    assert named == [f"q_{j}" for j in TOP] + ["the other 17"]
    title = modal_ax.get_legend().get_title().get_text()
    assert title == "the plant's: 5 of 22 with the most energy"
    drawn = [ln for ln in modal_ax.get_lines() if len(ln.get_xdata()) == T]
    assert len(drawn) == 22
    # About the rest shape: each named coordinate swings +-its amplitude (1.2e-7 to
    # 1.7e-5 here), no -0.014 offset.
    for ln in drawn:
        if not ln.get_label().startswith("_"):
            j = int(ln.get_label()[2:])
            assert np.abs(ln.get_ydata()).max() == pytest.approx(vib["amplitude"][j],
                                                                 rel=1e-9)
    light = [ln for ln in drawn if ln.get_label().startswith("_")]
    assert len(light) == 17 and all(ln.get_linewidth() < 1.0 for ln in light)
    _bottom_labelled(fig)


def test_the_modes_are_ranked_by_their_energy_not_by_their_amplitude() -> None:
    """Same amplitude on two coordinates: the stiffer one (higher index on
    paper_flexible, K_ee diagonal growing) has the more energy and is named first."""
    system = shipped("paper_flexible")
    k = np.diag(np.asarray(system.obj.stiffness))
    assert k[15] > k[2]
    n, t = system.n_elastic, DT * np.arange(T)
    amp = np.zeros(n)
    amp[[2, 15]] = 1e-3
    q = amp * np.cos(2 * np.pi * 5.0 * t)[:, None]
    fig = _figure(_arrays(system, q_e=q, qd_e=np.zeros_like(q)), system, "elastic.png")
    assert _legend(_visible(fig)[1])[:2] == ["q_15", "q_2"]


def test_the_observer_estimate_is_drawn_in_its_own_panel() -> None:
    """The estimate is on the controller's model's coordinates, which the arrays cannot
    tell from the plant's (a mismatched model has the same count): a third panel
    whatever its width, never dashed over the plant's coordinates; with the plant's 22
    and with the controller's 4, its own coordinates named."""
    system = shipped("paper_flexible")
    vib = _vibrating(system, 0.0)
    del vib["amplitude"]
    same = _figure(_arrays(system, **vib, q_e_estimate=vib["q_e"]), system, "elastic.png")
    axes = _visible(same)
    assert len(axes) == 3 and "controller's 22 coordinates" in axes[2].get_title()
    assert not _dashed(axes[1]) and "estimate (observer)" not in _legend(axes[1])
    est = vib["q_e"][:, [0, 3, 7, 12]]
    other = _figure(_arrays(system, **vib, q_e_estimate=est), system, "elastic.png")
    axes = _visible(other)
    assert len(axes) == 3 and "controller's 4 coordinates" in axes[2].get_title()
    assert axes[2].get_ylabel() == "estimate - its median [sqrt(kg) m]"
    # Ranked on the estimate's own deviations (no K_ee of the controller's here): its
    # columns, the plant's 0, 3, 7, 12, swing 1.7e-5, 4.0e-6, 1.6e-6 and 3.6e-7.
    assert _legend(axes[2]) == ["q_0", "q_1", "q_2", "q_3"]
    _bottom_labelled(other)


def test_the_redesign_ticks_are_marked() -> None:
    """A rest shape that changes at ticks 40 and 90 (the controller's re-designs): a thin
    dotted vertical line at t = 0.040 and 0.090 s on the energy and the modal panels,
    named once ("re-design") in the energy panel's legend; none for a constant shape."""
    system = shipped("paper_flexible")
    vib = _vibrating(system, -0.014)
    del vib["amplitude"]
    rest = vib["q_e_static"].copy()
    rest[40:] += 1e-4
    rest[90:] += 1e-4
    fig = _figure(_arrays(system, **{**vib, "q_e_static": rest}), system, "elastic.png")
    for ax in _visible(fig)[:2]:
        marks = [ln for ln in ax.get_lines() if ln.get_linestyle() == ":"
                 and len(ln.get_xdata()) == 2 and ln.get_xdata()[0] == ln.get_xdata()[1]]
        np.testing.assert_allclose(sorted(float(m.get_xdata()[0]) for m in marks),
                                   [40 * DT, 90 * DT], atol=1e-12)
        assert all(m.get_linewidth() < 1.0 for m in marks)
    assert _legend(_visible(fig)[0]).count("re-design") == 1
    assert "re-design" not in _legend(_visible(fig)[1])
    still = _figure(_arrays(system, **vib), system, "elastic.png")
    assert "re-design" not in _legend(_visible(still)[0])


def test_a_start_from_rest_has_no_one_percent_line() -> None:
    """paper_articulated from rest (energy 0 at t = 0): log axis, the legend says there
    is no 1 % line, and the zero is drawn at the axis' floor, not dropped."""
    system = shipped("paper_articulated")
    t = DT * np.arange(T)
    energy = 1e-6 * t
    fig = _figure(_arrays(system, elastic_energy=energy), system, "elastic.png")
    ax = _visible(fig)[0]
    assert ax.get_yscale() == "log"
    assert "initial energy 0: no 1 % line" in _legend(ax)
    line = ax.get_lines()[0]
    assert np.all(np.asarray(line.get_ydata()) > 0) and len(line.get_ydata()) == T
    _bottom_labelled(fig)


# ----------------------------------------------------------------- errors


def _band_top(ax: Any) -> float:
    """The top of the round-off band shaded on ``ax`` (an axhspan rectangle)."""
    (patch,) = [p for p in ax.patches if "round-off" in p.get_label()]
    return float(patch.get_y() + patch.get_height())


def test_the_internal_wrench_error_of_the_qp_reads_as_small_on_a_log_axis() -> None:
    """paper_rigid, a 50 N squeeze held to 3.6e-5 N (the QP's error, which a linear axis
    from 49.99997 to 50.00000 magnified): |plant - demand| on a log axis with the
    estimate and the round-off band at 1e-9 x 50 N; bending and shear alike."""
    system = shipped("paper_rigid")
    rng = np.random.default_rng(0)
    demand = np.tile([50.0, 0.0, 0.0], (T, 1))
    actual = demand + 3.6e-5 * rng.uniform(-1, 1, (T, 3))
    fig = _figure(_arrays(system, internal_wrench=actual, internal_demand=demand,
                          internal_wrench_estimate=demand + 1e-7), system,
                  "internal_wrench.png")
    axes = _visible(fig)
    assert [ax.get_ylabel() for ax in axes] == [
        "|squeeze error| [N]", "|shear error| [N]", "|bending error| [N m]"]
    assert all(ax.get_yscale() == "log" for ax in axes)
    assert axes[0].get_title() == "squeeze (demand 50 N)"
    assert {"plant - demand", "controller's prediction - demand",
            "round-off band (< 1e-09 of 50 N)"} == set(_legend(axes[0]))
    assert _band_top(axes[0]) == pytest.approx(ROUND_OFF * 50.0, rel=1e-12)
    plant = axes[0].get_lines()[0]
    np.testing.assert_allclose(plant.get_ydata(), np.abs(actual[:, 0] - 50.0), rtol=1e-12)
    _bottom_labelled(fig)


def test_a_mismatched_plants_internal_wrench_error_is_drawn_signed() -> None:
    """A 0.3 N error (a mismatched plant's) is 6e-3 of the 50 N: signed, linear axis."""
    system = shipped("paper_rigid")
    demand = np.tile([50.0, 0.0, 0.0], (T, 1))
    actual = demand + np.array([0.3, -0.3, -0.4])
    fig = _figure(_arrays(system, internal_wrench=actual, internal_demand=demand),
                  system, "internal_wrench.png")
    axes = _visible(fig)
    assert [ax.get_yscale() for ax in axes] == ["linear"] * 3
    assert axes[2].get_ylabel() == "bending error [N m]"
    np.testing.assert_allclose(axes[0].get_lines()[0].get_ydata(), 0.3, rtol=1e-12)


def test_the_unnamed_internal_directions_share_one_panel() -> None:
    """three_arm_spatial: 3 named squeezes and 9 unnamed directions -> 4 panels (12
    before), the last the norm of the 9 errors."""
    system = shipped("three_arm_spatial")
    names = system.internal_basis(system.nominal_state).names
    assert len(names) == 12
    demand = np.tile(np.r_[20.0, 20.0, 20.0, np.zeros(9)], (T, 1))
    actual = demand + 1e-3
    fig = _figure(_arrays(system, internal_wrench=actual, internal_demand=demand,
                          internal_wrench_estimate=demand), system, "internal_wrench.png")
    axes = _visible(fig)
    assert len(axes) == 4
    assert [ax.get_title() for ax in axes[:3]] == [
        "squeeze_1_2 (demand 20 N)", "squeeze_1_3 (demand 20 N)", "squeeze_2_3 (demand 20 N)"]
    assert axes[3].get_ylabel() == "||error|| [N, N m]"
    assert "internal_1 .. internal_9" in axes[3].get_title()
    np.testing.assert_allclose(axes[3].get_lines()[0].get_ydata(), 3e-3, rtol=1e-12)
    _bottom_labelled(fig)


def test_round_off_pose_errors_are_drawn_on_a_log_axis_in_mm_and_mrad() -> None:
    """A spatial cell held to 1e-14 m and 1e-14 rad (round-off) and one exactly: six
    log panels in mm and mrad, inside the round-off band (1e-9 of 1 m = 1e-6 mm)."""
    system = shipped("three_arm_spatial")
    e = np.tile([1e-14, -2e-14, 0.0, 3e-14, 1e-14, -1e-14], (T, 1))
    fig = _figure(_arrays(system, pose_error=e), system, "pose_error.png")
    axes = _visible(fig)
    assert [ax.get_ylabel() for ax in axes] == [
        "|x error| [mm]", "|y error| [mm]", "|z error| [mm]",
        "|rx error| [mrad]", "|ry error| [mrad]", "|rz error| [mrad]"]
    assert all(ax.get_yscale() == "log" for ax in axes)
    assert _band_top(axes[0]) == pytest.approx(1e-6, rel=1e-12)
    np.testing.assert_allclose(axes[0].get_lines()[0].get_ydata(), 1e-11, rtol=1e-12)
    assert axes[2].get_lines()[0].get_label() == "reference - plant (0 throughout)"
    _bottom_labelled(fig)


def test_a_visible_pose_error_is_drawn_signed_in_mm() -> None:
    """paper_flexible's excited strip moves the pose by millimetres: signed, linear."""
    system = shipped("paper_flexible")
    t = DT * np.arange(T)
    e = np.column_stack([3.4e-3 * np.sin(5 * t), -8.7e-3 * t, 0.027 * np.sin(3 * t)])
    fig = _figure(_arrays(system, pose_error=e), system, "pose_error.png")
    axes = _visible(fig)
    assert [ax.get_ylabel() for ax in axes] == ["x error [mm]", "y error [mm]",
                                                "theta error [mrad]"]
    assert all(ax.get_yscale() == "linear" for ax in axes)
    np.testing.assert_allclose(axes[2].get_lines()[0].get_ydata(), 1e3 * e[:, 2],
                               rtol=1e-12)


# ----------------------------------------------------------------- every plot


@pytest.mark.parametrize("name", ["paper_rigid", "paper_flexible", "paper_articulated"])
def test_every_plot_of_each_class_has_units_and_time_axes(name: str, tmp_path: Path) -> None:
    """Rigid, flexible and articulated: the plots of their class, each panel with a
    unit, each column's bottom axis in time; the oracle footnote on an oracle run only;
    the flexible cell's written as PNGs."""
    system = shipped(name)
    expected = {"rigid": ["pose_error.png", "torques.png", "internal_wrench.png",
                          "solve_time.png"]}.get(
        system.object_class, ["pose_error.png", "torques.png", "elastic.png",
                              "solve_time.png"])
    for sensors in ("cell", "oracle"):
        arrays = _arrays(system, sensors=np.asarray(sensors))
        drawn = dict(figures(arrays, system))
        assert list(drawn) == plot_files(arrays) == expected
        for fig in drawn.values():
            _bottom_labelled(fig)
            notes = [txt.get_text() for txt in fig.texts if "oracle" in txt.get_text()]
            assert notes == (["oracle: the controller read the plant's own state"]
                             if sensors == "oracle" else [])
    if name == "paper_flexible":   # rendered once here (the shipped runs' folders render
        # every class: tests/app/test_experiment.py)
        written = write_plots(_arrays(system, tau_max=np.full(system.n_actuated, 3.0)),
                              system, tmp_path)
        assert [p.name for p in written] == expected
        assert all(p.stat().st_size > 0 for p in written)
