"""``coopctl tune`` on paper_flexible: resume, determinism, local against Dask, the folder.

Small studies (tests/app/tune_spaces.py: 2 LQR weights, the nominal plant, a 0.3 s
linear screen, batches of 4) so that each tune takes seconds.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import optuna
import pytest
import yaml

from coopctl.app.overrides import resolve_config
from coopctl.app.tune import tune
from coopctl.app.tune_plot import front_figure
from coopctl.app.tune_report import confirmed_front
from coopctl.app.tune_space import load_space
from tests.app.tune_spaces import CONFIG, ROOT, small_space


def _trials(folder: Path, name: str = "space") -> list[tuple[Any, ...]]:
    study = optuna.load_study(study_name=name, storage=f"sqlite:///{folder / 'study.db'}")
    return [(t.number, t.state.name, tuple(sorted(t.params.items())),
             None if t.values is None else tuple(t.values))
            for t in study.get_trials(deepcopy=False)]


@pytest.mark.slow  # three tunes of 8 trials, one of them interrupted: about 15 s
def test_ctrl_c_then_resume_loses_and_repeats_no_trial(tmp_path: Path) -> None:
    """Ctrl-C while the second batch is screened, then the same command again: the
    study has every trial once, and the same trials (numbers, parameters, states,
    objective values, bit for bit) as an uninterrupted tune of the same seed on one
    worker; the interrupted session says so (exit 130, summary.json)."""
    space = small_space(tmp_path)
    out = tmp_path / "interrupted"
    cmd = [sys.executable, "-m", "coopctl", "tune", str(CONFIG), "--space", str(space),
           "--budget", "8", "--workers", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("tune: 4/8 trials screened"):
            break
    time.sleep(0.3)   # inside the second batch (4 screens of about 0.4 s each)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "run the same command again to resume" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["state"] == "interrupted" and summary["interrupted_by"] == "SIGINT"
    left = [t for t in _trials(out) if t[1] == "RUNNING"]
    assert left, "the interruption should leave the running batch's trials to resume"
    assert 4 <= summary["screened"] < 8
    res = tune(CONFIG, space, budget=8, workers=1, out_dir=out)
    assert res.exit_code == 0 and res.screened == 8
    ref = tune(CONFIG, space, budget=8, workers=1, out_dir=tmp_path / "straight")
    assert ref.exit_code == 0
    resumed, straight = _trials(out), _trials(tmp_path / "straight")
    assert [t[0] for t in resumed] == list(range(8))   # nothing lost, nothing repeated
    assert resumed == straight


@pytest.mark.slow  # a Dask LocalCluster, two tunes of 4 trials and 2 runs each: about 18 s
def test_local_and_dask_give_the_same_trials(tmp_path: Path) -> None:
    """The same seed and budget on 2 local workers and on a Dask LocalCluster of 2
    single-threaded workers: the same trials (parameters, states and objective values,
    exactly: one BLAS thread a worker on both), the same confirmed front and best, the
    same confirmed figures of the config's own design."""
    distributed = pytest.importorskip("dask.distributed")
    # Pose excursion against peak torque (finite over any horizon): short runs.
    space = small_space(tmp_path, objectives=["pose_excursion", "tau_peak"],
                        screen={"duration": 0.2}, confirm={"duration": 0.2, "max_trials": 1})
    local = tune(CONFIG, space, budget=4, workers=2, out_dir=tmp_path / "local")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = tune(CONFIG, space, budget=4, dask_address=cluster.scheduler_address,
                      out_dir=tmp_path / "dask")
    a, b = _trials(tmp_path / "local"), _trials(tmp_path / "dask")
    assert len(a) == 4 and sorted(a) == sorted(b)
    assert sum(1 for t in a if t[1] == "COMPLETE") >= 2
    sa = json.loads((local.folder / "summary.json").read_text())
    sb = json.loads((remote.folder / "summary.json").read_text())
    assert sa["front"] and sa["front"] == sb["front"] and sa["best"] == sb["best"]
    assert sa["baseline"] == sb["baseline"]   # the confirmed runs agree exactly too
    assert (remote.folder / "confirm" / "baseline" / "nominal" / "metrics.json").is_file()


@pytest.mark.slow  # a tune of 8 trials, 2 plants, confirmations of 0.6 s runs: about 25 s
def test_the_tune_folder_holds_the_trials_the_front_and_a_ready_config(tmp_path: Path) -> None:
    """A two-stage tune: trials.csv (every trial, both stages' figures), front.csv, the
    front plot (axes, units, the baseline, the LP bound), best.yaml (a config that
    loads, with the chosen trial's parameters and a comment naming the weighting),
    summary.json; the confirming run folders exist."""
    space = small_space(
        tmp_path, variants=[{"name": "nominal"},
                            {"name": "heavy", "set": ["plant.mismatch.mass_scale=1.05"]}],
        screen={"duration": 0.6}, confirm={"duration": 0.6, "max_trials": 1},
        bound={"decay_times": [0.2]},
        constraints={"torque_ratio": 3.0})
    res = tune(CONFIG, space, budget=8, workers=2, out_dir=tmp_path / "t")
    assert res.exit_code == 0 and res.screened == 8
    rows = list(csv.DictReader((res.folder / "trials.csv").open()))
    assert [r["trial"] for r in rows] == ["baseline", *map(str, range(8))]
    for key in ("controller.lqr.pose_weight", "screen.pose_excursion",
                "screen.heavy.decay_time", "confirm.nominal.pose_excursion", "pruned"):
        assert key in rows[0]
    confirmed = [r for r in rows if r["confirm.pose_excursion"]]
    assert len(confirmed) == 2   # the baseline and max_trials of the front
    for r in confirmed:   # the worst case is the larger of the two plants'
        worst = float(r["confirm.pose_excursion"])
        assert worst == max(float(r["confirm.nominal.pose_excursion"]),
                            float(r["confirm.heavy.pose_excursion"]))
        # The plant's peak against the linear screen's, both over 0.6 s: within 15 %
        # (the plant's limits and nonlinearity; measured 1 to 8 % on these trials).
        assert worst == pytest.approx(float(r["screen.pose_excursion"]), rel=0.15)
    front = list(csv.DictReader((res.folder / "front.csv").open()))
    assert [int(r["trial"]) for r in front] == list(res.front)
    assert res.best in res.front
    best = (res.folder / "best.yaml").read_text()
    assert f"# coopctl tune: trial {res.best} of study 'space'" in best
    assert "x pose_excursion /" in best and "x decay_time /" in best
    cfg = resolve_config(res.folder / "best.yaml")
    study = optuna.load_study(study_name="space", storage=res.storage)
    params = study.trials[res.best].params
    assert cfg.controller.lqr is not None
    assert cfg.controller.lqr.pose_weight == params["controller.lqr.pose_weight"]
    assert (res.folder / "confirm" / f"trial-{res.best:04d}" / "heavy" / "metrics.json").is_file()
    summary = json.loads((res.folder / "summary.json").read_text())
    assert summary["state"] == "finished" and summary["best"] == res.best
    # The LP bound at 0.2 s (energy at 1 % by then) and without the energy condition
    # over the same 0.2 s: 1.791898 and 0.6672874 band units (tests/control/test_pose_bound.py
    # measures both), to 1e-5 (HiGHS's optimality tolerance on two BLAS kernels).
    assert [b["decay_time"] for b in summary["bound"]] == [0.2, None]
    assert summary["bound"][0]["scale"] == pytest.approx(1.791898, rel=1e-5)
    assert summary["bound"][1]["scale"] == pytest.approx(0.6672874, rel=1e-5)
    sp = load_space(res.folder / "space.yaml", CONFIG)
    assert confirmed_front(study, sp) == list(res.front)
    fig = front_figure(study, sp, list(res.front), res.best)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "decay time [s] (worst variant)"
    assert ax.get_ylabel() == "pose excursion [band units] (worst variant)"
    labels = ax.get_legend_handles_labels()[1]
    for text in ("screened (linear loop)", "confirmed (nonlinear plant)", "confirmed front",
                 "config's design, confirmed", f"best.yaml (trial {res.best})",
                 "LP bound: energy at 1 % by then, within the limits",
                 "LP bound without the energy condition"):
        assert text in labels
    assert fig.axes[1].get_ylabel().startswith("peak torque [N m]")
    assert (res.folder / "front.png").stat().st_size > 10_000
    # Every confirmed run completed: finite figures, limits held.
    for r in confirmed:
        assert math.isfinite(float(r["confirm.pose_excursion"]))
        assert float(r["confirm.torque_ratio"]) <= 1.0 + 1e-9
    assert yaml.safe_load((res.folder / "space.yaml").read_text())["confirm"]["max_trials"] == 1


#: Trial 156 of `coopctl tune configs/paper_flexible.yaml --space
#: configs/tune/paper_flexible.yaml` (200 screened trials, seed 0, 2 local workers,
#: 2 min 57 s): the confirmed design that dominates the config's own.
TUNED = {"controller.lqr.pose_weight": 953.0926339418561,
         "controller.lqr.velocity_weight": 0.34699603383310923,
         "controller.lqr.elastic_weight": 252.01466974160184,
         "controller.lqr.rate_weight": 0.044586513714863885,
         "controller.lqr.integral_weight": 5084.937294090945,
         "controller.gains.joint_kp": 1470.441685571038,
         "controller.gains.joint_kd": 28.086291612213202,
         "controller.observer.acceleration_noise": 0.0109815779632501}


@pytest.mark.slow  # six nonlinear 1 s runs of paper_flexible: about 30 s on one core
@pytest.mark.numeric
def test_the_tuned_design_dominates_the_shipped_one_on_all_three_plants(tmp_path: Path) -> None:
    """Issue 19, must-show 1: the tuned design, run on the nonlinear plant (cell sensors,
    observer, drive limits) of the nominal strip and both +-5 % mass and stiffness
    mismatches, against the shipped config's design on the same three: worst case pose
    excursion 4.372 band units (8.74 mm in y) against 4.433 (8.87 mm), the vibration at
    1 % from 0.444 s against 0.464 s, and a lower peak torque, 113.9 N m against 118.4.
    Tolerances: the pose and the torque to 1e-3 relative (4.37229 and 113.857 N m in
    the tune's one-thread workers, 4.37280 and 113.860 in a process with two BLAS
    threads, 4.37254 and 113.863 on OpenBLAS's Prescott kernel: 1.2e-4 and 5e-5 apart
    at most), the decay time to 6 ms: the
    energy crosses 1 % slowly, and round-off moves the crossing by whole ticks (the
    tune's one-thread workers measured 0.444 s, a process with two BLAS threads 0.447
    s); the dominance itself has a 17 ms margin.  The shipped design's peak torque
    moves more with round-off: 118.4 N m in the tune (Python backend), 118.250 and
    118.251 N m on the compiled core (one thread; default and Prescott kernels), where
    the tuned design's reads 113.910 and 113.867; it is held to 2e-3 relative of 118.3,
    which covers both backends."""
    from coopctl.app.tune_eval import confirm_trial
    from coopctl.app.tune_study import overrides

    sp = load_space(ROOT / "configs" / "tune" / "paper_flexible.yaml", CONFIG)
    space = sp.model_dump(mode="json")
    tuned = confirm_trial(str(CONFIG), overrides(TUNED), space, str(tmp_path / "tuned"))
    shipped = confirm_trial(str(CONFIG), [], space, str(tmp_path / "shipped"))
    t, s = tuned["worst"], shipped["worst"]
    assert t["pose_excursion"] == pytest.approx(4.372, rel=1e-3)
    assert s["pose_excursion"] == pytest.approx(4.433, rel=1e-3)
    assert t["decay_time"] == pytest.approx(0.444, abs=6e-3)
    assert s["decay_time"] == pytest.approx(0.464, abs=6e-3)
    assert t["tau_peak"] == pytest.approx(113.9, rel=1e-3)
    assert s["tau_peak"] == pytest.approx(118.3, rel=2e-3)
    assert t["pose_excursion"] < s["pose_excursion"] and t["decay_time"] < s["decay_time"]
    for res in (tuned, shipped):   # every run completed
        assert list(res["stop_reasons"].values()) == [None, None, None]
    assert t["torque_ratio"] <= 1.0 + 1e-9   # the drives' limits held


@pytest.mark.slow  # two short tunes of 4 trials with 0.3 s confirmations: about 18 s
def test_a_stop_during_confirmation_loses_nothing_and_resumes(tmp_path: Path) -> None:
    """The ``stop`` hook fires once the first confirming run has started: the session
    ends interrupted (exit 130, its text in summary.json), no confirmation is kept
    half-done; the next session confirms the same designs (the partial run folder
    replaced) and ends with the figures a session that was never stopped has."""
    space = small_space(tmp_path, objectives=["pose_excursion", "tau_peak"],
                        screen={"duration": 0.2}, confirm={"duration": 0.3, "max_trials": 1})
    out = tmp_path / "stopped"

    def stop() -> str | None:
        started = out / "confirm"
        return "stopped by the test" if started.is_dir() and any(started.iterdir()) else None

    first = tune(CONFIG, space, budget=4, workers=1, out_dir=out, stop=stop)
    assert first.exit_code == 130 and first.interrupted == "stopped by the test"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["state"] == "interrupted" and summary["confirmed"] == 0
    assert summary["screened"] == 4
    screened = _trials(out)
    again = tune(CONFIG, space, budget=4, workers=1, out_dir=out)
    assert again.exit_code == 0 and again.confirmed == 1
    assert _trials(out) == screened   # no trial screened again, none added
    assert again.baseline["confirm"] is not None and again.best in again.front
    # The confirmation redone from scratch: one run folder a design and variant, and
    # its figures those of a confirming run never interrupted (the same function and
    # inputs in a worker of the same kind, one BLAS thread: exactly; a process with two
    # threads differs by up to 1.5e-3 in the peak torque of these 0.3 s runs, where the
    # wrist's limit clips).
    from coopctl.app.tune_pool import LocalPool

    study = optuna.load_study(study_name="space", storage=again.storage)
    assert sorted(p.name for p in (out / "confirm").iterdir()) == [
        "baseline", f"trial-{again.best:04d}"]
    pool = LocalPool(1)
    try:
        (direct,) = pool.map([("confirm", [str(CONFIG), [], load_space(space, CONFIG)
                                           .model_dump(mode="json"), str(tmp_path / "d")])],
                             lambda: False)
    finally:
        pool.close()
    assert direct is not None
    assert study.user_attrs["confirm.baseline"]["worst"] == direct["worst"]


def test_exit_codes_follow_the_signal() -> None:
    from coopctl.app.tune_report import TuneResult

    base = dict(folder=Path("."), storage="", study="s", screened=0, pruned=0, confirmed=0,
                front=(), best=None, dominating=(), baseline={})
    assert TuneResult(**base, interrupted=None).exit_code == 0  # type: ignore[arg-type]
    assert TuneResult(**base, interrupted="SIGINT").exit_code == 130  # type: ignore[arg-type]
    assert TuneResult(**base, interrupted="SIGTERM").exit_code == 143  # type: ignore[arg-type]


@pytest.mark.slow  # 4 trials of 0.05 s nonlinear runs of paper_rigid: about 8 s
def test_a_rigid_object_s_qp_weights_are_screened_on_the_plant(tmp_path: Path) -> None:
    """paper_rigid (the QP torque distribution, no linear screen): the QP's internal
    and effort weights screened on 0.05 s nonlinear runs (``screen.method: auto``), the
    internal wrench's tracking and the peak torque as objectives; every trial's screen
    has finite figures and a nonzero internal error (the 50 N squeeze is tracked, not
    exactly: measured 0.96 to 1.02 N RMS over the first 0.05 s), each trial's its own."""
    space = small_space(tmp_path, parameters={
        "controller.distribution.w_internal": {"low": 1.0, "high": 1.0e3, "log": True},
        "controller.distribution.w_effort": {"low": 1.0e-4, "high": 1.0e-1, "log": True}},
        objectives=["internal_error", "tau_peak"], constraints={},
        screen={"duration": 0.05})
    res = tune(ROOT / "configs" / "paper_rigid.yaml", space, budget=4, workers=2,
               out_dir=tmp_path / "t")
    assert res.exit_code == 0 and res.screened == 4 and res.pruned == 0
    rows = list(csv.DictReader((res.folder / "trials.csv").open()))
    for r in rows:
        assert 0.0 < float(r["screen.internal_error"]) < math.inf
        assert 0.0 < float(r["screen.tau_peak"]) < math.inf
        assert float(r["screen.decay_time"]) == 0.0   # a rigid object: nothing to damp
    assert len({r["screen.internal_error"] for r in rows}) == 5   # the weights matter
