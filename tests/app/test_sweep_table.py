"""The sweep's printed summary: the metrics of the runs' class, chosen by name."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest

from coopctl.app.sweep_table import (
    SUMMARY_METRICS,
    flatten,
    summary_class,
    summary_columns,
    write_table,
)
from coopctl.errors import ConfigError
from coopctl.sim.metrics import RunMetrics

_EMPTY = {f.name: None for f in dataclasses.fields(RunMetrics) if f.name != "extra"}


def _row(**metrics: Any) -> dict[str, Any]:
    """A done run's row with the metrics (every other RunMetrics field None)."""
    values = {**_EMPTY, "complete": True, "qp_failures": 0, **metrics}
    return {"folder": "f", "complete": True, "stop_reason": None, "error": None,
            **flatten(values, "metrics")}


RIGID = _row(pose_max=[2e-6, -3e-6, 4e-7], internal_error_rms=[3.6e-5, 1e-6, -2e-5],
             tau_max=[10.0, 20.0, 5.0, 11.0, 19.0, 4.0], qp_failures=2)
FLEXIBLE = _row(pose_max=[3.4e-3, 8.7e-3, 0.027], elastic_decay_time=0.45,
                elastic_energy_initial=0.17, elastic_energy_peak=0.171,
                tau_max=[250.0, 180.0, 100.0])


def _summary(tmp_path: Path, *rows: dict[str, Any]) -> list[str]:
    grid = {"controller.gains.kp": tuple(str(i) for i in range(len(rows)))}
    points = [{"controller.gains.kp": str(i)} for i in range(len(rows))]
    res = write_table(tmp_path, grid, points, list(rows), None)
    return res.summary().splitlines()


def test_the_names_are_run_metrics() -> None:
    """Every summary metric is a field of RunMetrics (a rename would drop a column)."""
    fields = {f.name for f in dataclasses.fields(RunMetrics)}
    assert {n for names in SUMMARY_METRICS.values() for n in names} <= fields


def test_a_rigid_sweep_shows_pose_internal_wrench_and_torques(tmp_path: Path) -> None:
    """Rigid: pose error split into m and rad, the internal wrench error, the torque
    peak and, as the run has no limits (the ratio None), the QP failures; before, the
    first four columns alphabetically (``active_torque_limits`` ...)."""
    header, *lines = _summary(tmp_path, RIGID)
    assert summary_class([RIGID]) == "rigid"
    cols = [c.header for c in summary_columns(list(RIGID), [RIGID])]
    assert cols == ["pose_max [m]", "pose_max [rad]", "max |internal_error_rms| [N, N m]",
                    "max |tau_max| [N m]", "qp_failures"]
    for c in cols:
        assert c in header
    assert "elastic" not in header and "active" not in header
    # The largest |component| of each unit: 3e-6 m, 4e-7 rad, 3.6e-5, 20 N m, 2.
    assert lines[0].split()[-5:] == ["3e-06", "4e-07", "3.6e-05", "20", "2"]


def test_a_flexible_sweep_shows_decay_energy_pose_and_torques(tmp_path: Path) -> None:
    """Deformable: decay time, peak energy, pose error (m, rad) and torque peak; no
    internal wrench column (none applies)."""
    header, *lines = _summary(tmp_path, FLEXIBLE)
    cols = [c.header for c in summary_columns(list(FLEXIBLE), [FLEXIBLE])]
    assert cols == ["elastic_decay_time [s]", "elastic_energy_peak [J]", "pose_max [m]",
                    "pose_max [rad]", "max |tau_max| [N m]"]
    assert all(c in header for c in cols) and "internal" not in header
    assert lines[0].split()[-5:] == ["0.45", "0.171", "0.0087", "0.027", "250"]


def test_limits_when_a_run_has_them_and_none_when_no_run_got_metrics(tmp_path: Path
                                                                     ) -> None:
    """A limit ratio in any row brings its column in (4 metrics: it replaces the QP
    failures); a sweep whose every run failed has no metric column."""
    limited = _row(pose_max=[1e-6, 1e-6, 1e-6], internal_error_rms=[0.1, 0.0, 0.0],
                   tau_max=[1.0] * 6, tau_limit_ratio_max=0.8)
    cols = [c.header for c in summary_columns(list(limited), [RIGID, limited])]
    assert cols[-1] == "tau_limit_ratio_max" and "qp_failures" not in cols
    failed = {"folder": "", "complete": False, "stop_reason": None, "error": "boom"}
    assert summary_class([failed]) is None and summary_columns(list(failed), [failed]) == []
    header, line, _ = _summary(tmp_path, failed)
    assert header.split() == ["run", "controller.gains.kp", "status"]
    assert "failed: boom" in line


def test_the_class_comes_from_the_system_when_given(tmp_path: Path) -> None:
    """A rigid cell with no internal freedom (one grasp: no internal wrench, so no
    internal_error_rms and no vibration energy): the guess finds no class and shows no
    column; told the object class, the summary shows the rigid metrics that apply
    (pose in m and rad, torques, QP failures).  A deformable class from the system wins
    over the metrics too; an unknown one is a named ConfigError."""
    single = _row(pose_max=[1e-3, 2e-3, 5e-4], tau_max=[3.0, 4.0, 1.0], qp_failures=0)
    assert summary_class([single]) is None and summary_columns(list(single), [single]) == []
    assert summary_class([single], "rigid") == "rigid"
    cols = [c.header for c in summary_columns(list(single), [single], 4, "rigid")]
    assert cols == ["pose_max [m]", "pose_max [rad]", "max |tau_max| [N m]", "qp_failures"]
    grid = {"controller.gains.kp": ("1",)}
    res = write_table(tmp_path, grid, [{"controller.gains.kp": "1"}], [single], None,
                      object_class="rigid")
    header, line, _ = res.summary().splitlines()
    assert all(c in header for c in cols)
    assert line.split()[-4:] == ["0.002", "0.0005", "4", "0"]
    assert summary_class([RIGID], "articulated") == "deformable"
    with pytest.raises(ConfigError) as err:
        summary_class([RIGID], "soft")
    assert err.value.field == "object_class"
