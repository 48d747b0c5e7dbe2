"""``coopctl sweep``: grids of overrides run locally and on a Dask cluster."""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import pytest

import coopctl
from coopctl.cli import main
from coopctl.sweep import combinations, flatten, parse_grid, sweep
from tests.conftest import CONFIGS

RIGID = str(CONFIGS / "paper_rigid.yaml")
GRID = ["controller.gains.kp=200.0,400.0", "controller.gains.kd=20.0,40.0"]
FIXED = ["run.duration=0.02"]
# Timing metrics differ between any two runs.
TIMING = re.compile(r"wall_time|real_time_factor|solve_time|tick_time")
# The closed loop itself is not bit-reproducible: the same run repeated in one
# process with one BLAS thread differs now and then at ~1e-12 relative in the
# torque and internal-wrench metrics (not in this module: the QP solve), i.e.
# ~1e-14 N on wrench errors of a few uN.  Floats are therefore compared to 1e-9
# relative or 1e-12 absolute (SI units: far below any physical meaning),
# everything else exactly.
RTOL, ATOL = 1e-9, 1e-12


def test_parse_grid_and_combinations() -> None:
    grid = parse_grid(["a.b=1,2", "c=[0.1, 0.2],[0, 1]"])
    assert grid == {"a.b": ("1", "2"), "c": ("[0.1, 0.2]", "[0, 1]")}
    pts = combinations(grid)
    assert len(pts) == 4 and pts[1] == {"a.b": "1", "c": "[0, 1]"}
    with pytest.raises(coopctl.ConfigError, match="key.path=v1,v2"):
        parse_grid(["nonsense"])


def test_flatten_nested_metrics() -> None:
    assert flatten({"pose_rms": [1.0, 2.0], "a": {"b": 3, "c": (4, 5)}}, "metrics") == {
        "metrics.pose_rms.0": 1.0, "metrics.pose_rms.1": 2.0, "metrics.a.b": 3,
        "metrics.a.c.0": 4, "metrics.a.c.1": 5}


def test_bad_grid_key_fails_before_any_run(tmp_path: Path) -> None:
    with pytest.raises(coopctl.ConfigError, match="controller.gains.kpp"):
        sweep(RIGID, ["controller.gains.kpp=1,2"], out_dir=tmp_path / "s", record=False)
    assert not (tmp_path / "s").exists()
    with pytest.raises(coopctl.ConfigError, match="run.duration"):
        sweep(RIGID, ["run.duration=-1,1"], out_dir=tmp_path / "s", record=False)
    assert main(["sweep", RIGID, "--grid", "object.mas=1,2", "--out",
                 str(tmp_path / "c")]) == 2
    assert not (tmp_path / "c").exists()


def _read(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def _deterministic(row: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in row.items() if k.startswith("metrics.") and not TIMING.search(k)}


def _same(a: str, b: str) -> bool:
    try:
        x, y = float(a), float(b)
    except ValueError:
        return a == b
    if math.isnan(x) and math.isnan(y):
        return True
    return x == y or abs(x - y) <= RTOL * max(abs(x), abs(y)) + ATOL


def test_sweep_local_and_dask_give_the_same_metrics(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """2 x 2 grid on paper_rigid (0.02 s runs, no recording): 2 local processes from
    the command line, then a Dask LocalCluster of 2 worker processes; the same
    deterministic metrics (see RTOL), row by row."""
    distributed = pytest.importorskip("dask.distributed")
    assert main(["sweep", RIGID, *[a for g in GRID for a in ("--grid", g)],
                 *[a for f in FIXED for a in ("--set", f)], "--workers", "2",
                 "--no-record", "--out", str(tmp_path / "local")]) == 0
    assert "4 runs, 0 failed" in capsys.readouterr().out
    local = _read(tmp_path / "local" / "sweep.csv")
    assert len(local) == 4
    assert [(r["controller.gains.kp"], r["controller.gains.kd"]) for r in local] == [
        ("200.0", "20.0"), ("200.0", "40.0"), ("400.0", "20.0"), ("400.0", "40.0")]
    assert all(r["complete"] == "True" and not r["error"] for r in local)
    assert {"metrics.pose_rms.0", "metrics.qp_status.optimal"} <= set(local[0])
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        res = sweep(RIGID, GRID, fixed=FIXED, dask_address=cluster.scheduler_address,
                    out_dir=tmp_path / "dask", record=False)
    assert not res.failed
    remote = _read(res.csv)
    assert len(remote) == 4
    for a, b in zip(local, remote, strict=True):
        assert a["controller.gains.kp"] == b["controller.gains.kp"]
        da, db = _deterministic(a), _deterministic(b)
        assert da and da.keys() == db.keys()
        bad = {k: (da[k], db[k]) for k in da if not _same(da[k], db[k])}
        assert not bad, bad
    # Different gains give different motions.
    assert _deterministic(local[0]) != _deterministic(local[3])


def test_failing_run_is_a_row(tmp_path: Path) -> None:
    """A run that raises (here: a config that parses but cannot be built, an
    unreachable nominal pose) is a row with its error; the sweep completes."""
    res = sweep(RIGID, ["nominal.pose=[0.6, 0.6, 0.0],[5.0, 5.0, 0.0]"], fixed=FIXED,
                workers=1, out_dir=tmp_path / "f", record=False)
    assert len(res.rows) == 2
    assert not res.rows[0]["error"]
    assert res.rows[1]["error"]
    assert "1 failed" in res.summary()
    # The command line says so by its exit code (3), and never reuses a folder.
    from coopctl.cli import main

    argv = ["sweep", str(RIGID), "--grid", "nominal.pose=[0.6, 0.6, 0.0],[5.0, 5.0, 0.0]",
            "--workers", "1", "--no-record"]
    for f in FIXED:
        argv += ["--set", f]
    assert main([*argv, "--out", str(tmp_path / "g")]) == 3
    before = (tmp_path / "g" / "sweep.csv").read_bytes()
    assert main([*argv, "--out", str(tmp_path / "g")]) == 2
    assert (tmp_path / "g" / "sweep.csv").read_bytes() == before
