"""The experiment runner: ``coopctl run`` and its run folder."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import matplotlib.image as mpimg
import numpy as np
import pytest
import yaml

import coopctl
from coopctl.app.cli import main
from coopctl.app.experiment import RunSummary, run_experiment
from coopctl.app.overrides import resolve_config
from coopctl.app.progress import Progress
from coopctl.config.parsing import load_config
from coopctl.errors import SimulationDivergedError
from coopctl.sim.metrics import metrics_from_arrays
from coopctl.sim.plant import Plant
from tests.conftest import CONFIGS

SHORT = "run.duration=0.02"
CAN_RECORD = (importlib.util.find_spec("rerun") is not None
              and importlib.util.find_spec("coopctl.app.recording") is not None)


def _controller_configs() -> list[str]:
    """Every shipped config whose YAML has a controller section."""
    out = []
    for path in sorted(CONFIGS.glob("*.yaml")):
        with path.open() as fh:
            if "controller" in (yaml.safe_load(fh) or {}):
                out.append(path.stem)
    return out


def _expected_plots(cfg: coopctl.SystemConfig) -> set[str]:
    system = coopctl.build_system(cfg, CONFIGS)
    out = {"pose_error.png", "torques.png", "solve_time.png"}
    if system.object_class == "rigid" and not system.n_elastic:
        out.add("internal_wrench.png")
    if system.n_elastic:
        out.add("elastic.png")
    return out


@pytest.fixture(scope="module", params=_controller_configs())
def shipped_run(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
                ) -> dict[str, Any]:
    """``coopctl run`` of one shipped config, shortened to 20 ticks (recorded when the
    recording module is available)."""
    name = request.param
    folder = tmp_path_factory.mktemp(name) / "run"
    argv = ["run", str(CONFIGS / f"{name}.yaml"), "--set", SHORT, "--out", str(folder)]
    if not CAN_RECORD:
        argv.append("--no-record")
    capture = io.StringIO()
    with contextlib.redirect_stdout(capture), contextlib.redirect_stderr(io.StringIO()):
        code = main(argv)
    return {"name": name, "folder": folder, "code": code, "stdout": capture.getvalue()}


def test_run_shipped_config_writes_complete_folder(shipped_run: dict[str, Any]) -> None:
    """Exit 0; config.yaml, timeseries.npz, metrics.json, the plots (and the recording)
    are there and load; config.yaml is the resolved config; the table is printed."""
    assert shipped_run["code"] == 0
    folder: Path = shipped_run["folder"]
    cfg_path = CONFIGS / f"{shipped_run['name']}.yaml"
    resolved = resolve_config(cfg_path, [SHORT])
    files = {p.name for p in folder.iterdir()}
    expected = {"config.yaml", "metrics.json", "timeseries.npz"} | _expected_plots(resolved)
    if CAN_RECORD:
        expected.add("recording.rrd")
        assert (folder / "recording.rrd").stat().st_size > 1000
    assert files == expected  # no temporary file left, no plot missing
    back = load_config(folder / "config.yaml")
    assert back == resolved and back.run.duration == 0.02
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["complete"] is True and metrics["stop_reason"] is None
    assert metrics["ticks"] == 20
    out = shipped_run["stdout"]
    assert f"run folder  {folder}" in out
    assert "pose_rms" in out and "tick_time_p95" in out and "qp_status" in out


def test_metrics_json_agrees_with_the_time_series_it_came_from(
        shipped_run: dict[str, Any]) -> None:
    """metrics.json is metrics_from_arrays of the saved npz (plus ``missing_files``,
    empty, and ``model_range``: coopctl.model.model_range over the npz's q_e, every tick, on
    the plant's system: the config's with its mismatch), and a few metrics recomputed
    here by hand from the npz agree."""
    from coopctl.config.mismatch import apply_mismatch
    from coopctl.model.model_range import model_range

    folder: Path = shipped_run["folder"]
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics.pop("missing_files") == []
    with np.load(folder / "timeseries.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    rng = metrics.pop("model_range")
    # The range is the plant's (its q_e, on its model: the config's with the mismatch).
    cfg = load_config(folder / "config.yaml")
    system = coopctl.build_system(apply_mismatch(cfg, cfg.plant.mismatch), CONFIGS)
    assert rng == json.loads(json.dumps(model_range(system, arrays["q_e"]).as_dict()))
    assert json.loads(json.dumps(metrics_from_arrays(arrays).to_dict())) == metrics
    t, e, tau = arrays["t"], arrays["pose_error"], arrays["tau"]
    assert metrics["ticks"] == t.size == e.shape[0] == tau.shape[0]
    np.testing.assert_allclose(metrics["pose_rms"], np.sqrt((e**2).mean(axis=0)), rtol=1e-12)
    np.testing.assert_allclose(metrics["pose_max"], np.abs(e).max(axis=0), rtol=1e-12)
    np.testing.assert_allclose(metrics["tau_max"], np.abs(tau).max(axis=0), rtol=1e-12)
    assert metrics["tick_time_median"] == pytest.approx(np.median(arrays["tick_time"]))
    statuses, counts = np.unique(arrays["status"], return_counts=True)
    assert metrics["qp_status"] == dict(zip(statuses.tolist(), counts.tolist(), strict=True))
    if "tau_max" in arrays:
        np.testing.assert_allclose(metrics["tau_limit_ratio"],
                                   np.abs(tau).max(axis=0) / arrays["tau_max"], rtol=1e-12)
    if arrays["internal_wrench"].shape[1]:
        err = arrays["internal_wrench"] - arrays["internal_demand"]
        np.testing.assert_allclose(metrics["internal_error_final"], err[-1], rtol=1e-12)
    # documented per-arm keys
    arms = coopctl.load_system(CONFIGS / f"{shipped_run['name']}.yaml").arms
    for i, arm in enumerate(arms):
        assert arrays[f"arm_q_{i}"].shape == (t.size, arm.n_joints)
        assert arrays[f"grasp_wrench_{i}"].shape[0] == t.size


@pytest.mark.slow
def test_png_plots_are_real_plots(shipped_run: dict[str, Any]) -> None:
    for png in sorted(shipped_run["folder"].glob("*.png")):
        img = mpimg.imread(png)
        assert img.shape[0] >= 250 and img.shape[1] >= 500, png.name
        rgb = img[..., :3].reshape(-1, 3)
        assert rgb.std() > 0.05, png.name  # not a blank canvas
        assert len(np.unique((rgb * 255).astype(np.uint8), axis=0)) > 20, png.name


@pytest.mark.parametrize(("override", "names"), [
    ("run.durration=1", ["run.durration", "unknown field", "valid keys under 'run': duration"]),
    ("controller.gains.kpp=1",
     ["controller.gains.kpp", "valid keys under 'controller.gains': kp, kd"]),
    ("controler.rate=1", ["controler", "valid keys at the top level", "controller"]),
    ("object.massx=1", ["object.massx", "under 'object': type, mass, com, inertia"]),
    ("arms.5.base.position=[0, 0, 0]", ["arms.5.base.position", "index 5 out of range",
                                        "(0..1)"]),
    ("arms.first.name=a", ["arms.first.name", "is a list", "0..1"]),
    ("run.duration.x=1", ["run.duration.x", "not a section"]),
    ("run.duration=abc", ["run.duration", "valid number", "'abc'"]),
    ("controller.gains.kp=abc", ["controller.gains.kp", "float or list[float]"]),
    ("run.duration=-1", ["run.duration", "greater than 0", "got -1"]),
    ("reference.type=spline", ["reference.type", "'hold', 'minimum_jerk' or 'periodic'"]),
    ("arms[0].ik.elbow=up", ["arms[0].ik.elbow", "'positive', 'negative' or 'any'"]),
    ("object.type=plastic", ["object.type", "'rigid', 'beam', 'fe_file', 'articulated'"]),
    ("run.duration", ["expected key.path=value"]),
    ("controller.gains.kp=[1, 2]", ["controller.gains.kp", "2 values, expected 3"]),
    ("run.duration=0.0001", ["run.duration", "not a whole number of control periods"]),
    ("run.duration=0.0125", ["run.duration", "not a whole number of control periods"]),
])
def test_bad_override_fails_before_any_folder(override: str, names: list[str], tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """Unknown key, wrong type, out of range, bad choice: exit 2 naming the key and what
    is allowed; no run folder (neither --out nor the default runs/)."""
    monkeypatch.chdir(tmp_path)
    ran = []
    monkeypatch.setattr(Plant, "step", lambda *a: ran.append(1))
    out = tmp_path / "run"
    assert main(["run", str(CONFIGS / "paper_rigid.yaml"), "--set", override,
                 "--out", str(out), "--no-record"]) == 2
    assert main(["run", str(CONFIGS / "paper_rigid.yaml"), "--set", override,
                 "--no-record"]) == 2
    err = capsys.readouterr().err
    for text in names:
        assert text in err
    assert not out.exists() and not (tmp_path / "runs").exists() and not ran


def test_config_with_unknown_field_fails_the_same_way(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    with (CONFIGS / "paper_rigid.yaml").open() as fh:
        data = yaml.safe_load(fh)
    data["controller"]["gain"] = {"kp": 3.0}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-record"]) == 2
    err = capsys.readouterr().err
    assert "controller.gain: unknown field 'gain'" in err
    assert "valid keys under 'controller': rate, gains, distribution" in err
    assert not out.exists()


def test_unreadable_config_files_are_config_errors(tmp_path: Path) -> None:
    """resolve_config (coopctl run, sweep) reads the raw mapping with load_config_dict: a
    Latin-1 file used to leak UnicodeDecodeError, and yaml errors gave no fix."""
    latin = tmp_path / "latin.yaml"
    latin.write_bytes("name: caf\xe9\n".encode("latin-1"))
    with pytest.raises(coopctl.ConfigError, match=r"latin\.yaml: not UTF-8 text"):
        resolve_config(latin, [])
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\ntask: [planar\n")
    with pytest.raises(coopctl.ConfigError,
                       match=r"bad\.yaml: not valid YAML at line 3, column 1: .*fix the syntax"):
        resolve_config(bad, ["run.duration=0.1"])
    with pytest.raises(coopctl.ConfigError, match=r"is a folder, not a config file"):
        resolve_config(tmp_path, [])


def _assert_partial(folder: Path, reason: str) -> dict[str, Any]:
    files = {p.name for p in folder.iterdir()}
    assert {"config.yaml", "metrics.json", "timeseries.npz", "pose_error.png", "torques.png",
            "solve_time.png"} <= files
    assert not [f for f in files if f.endswith(".tmp")]
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["complete"] is False and metrics["stop_reason"].startswith(reason)
    with np.load(folder / "timeseries.npz") as npz:
        assert npz["t"].size == metrics["ticks"] == npz["tau"].shape[0]
        assert npz["q_e"].shape[0] == npz["arm_q_1"].shape[0] == metrics["ticks"]
        assert not bool(npz["complete"]) and str(npz["stop_reason"]).startswith(reason)
    load_config(folder / "config.yaml")
    return metrics


def test_diverging_run_leaves_a_partial_folder(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """Absurd gains drive paper_articulated's plant out (Newton fails at 5 ms): exit 3,
    every file written for the ticks so far, marked incomplete."""
    out = tmp_path / "run"
    code = main(["run", str(CONFIGS / "paper_articulated.yaml"), "--set", "run.duration=0.05",
                 "--set", "controller.gains.kp=1.0e8", "--set", "controller.gains.kd=0",
                 "--out", str(out), "--no-record"])
    assert code == 3
    err = capsys.readouterr().err
    assert "run stopped early (diverged" in err and str(out) in err
    metrics = _assert_partial(out, "diverged")
    assert 0 < metrics["ticks"] < 50
    assert "elastic.png" in {p.name for p in out.iterdir()}


def test_divergence_raised_by_plant_step_is_caught(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    real, calls = Plant.step, []

    def step(self: Plant, tau: np.ndarray, dt: float) -> Any:
        calls.append(1)
        if len(calls) == 7:
            raise SimulationDivergedError("energy grew beyond the bound (test)", self.t)
        return real(self, tau, dt)

    monkeypatch.setattr(Plant, "step", step)
    res = run_experiment(CONFIGS / "paper_rigid.yaml", [SHORT], out_dir=tmp_path / "run",
                         record=False, progress=False)
    assert isinstance(res, RunSummary) and not res.complete
    assert res.stop_reason == "diverged: energy grew beyond the bound (test)"
    metrics = _assert_partial(res.folder, "diverged")
    assert metrics["ticks"] == 7 and res.metrics == metrics


def _ctrl_c_at_step(monkeypatch: pytest.MonkeyPatch, n: int) -> None:
    """Make the plant's ``n``-th step raise KeyboardInterrupt (Ctrl-C in the loop)."""
    real, calls = Plant.step, []

    def step(self: Plant, tau: np.ndarray, dt: float) -> Any:
        calls.append(1)
        if len(calls) == n:
            raise KeyboardInterrupt
        return real(self, tau, dt)

    monkeypatch.setattr(Plant, "step", step)


def test_ctrl_c_leaves_a_partial_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    _ctrl_c_at_step(monkeypatch, 5)
    out = tmp_path / "run"
    assert main(["run", str(CONFIGS / "paper_rigid.yaml"), "--set", SHORT, "--out", str(out),
                 "--no-record"]) == 130
    assert "interrupted" in capsys.readouterr().err
    metrics = _assert_partial(out, "interrupted")
    assert metrics["ticks"] == 5
    assert "internal_wrench.png" in {p.name for p in out.iterdir()}


def test_out_folder_is_never_overwritten(tmp_path: Path) -> None:
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("x")
    with pytest.raises(coopctl.ConfigError, match=r"--out: .*exists and is not empty"):
        run_experiment(CONFIGS / "paper_rigid.yaml", [SHORT], out_dir=full, record=False,
                       progress=False)
    assert [p.name for p in full.iterdir()] == ["keep.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    res = run_experiment(CONFIGS / "paper_rigid.yaml", [SHORT], out_dir=empty, record=False,
                         progress=False)
    assert res.complete and res.folder == empty and (empty / "metrics.json").is_file()


def test_default_folder_under_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    """Default runs/<config>-<stamp>; progress on stderr every 10 % when not a TTY."""
    monkeypatch.chdir(tmp_path)
    res = run_experiment(CONFIGS / "paper_rigid.yaml", [SHORT], record=False)
    assert res.folder.parent == tmp_path / "runs"
    assert res.folder.name.startswith("paper_rigid-") and len(res.folder.name) == 27
    lines = capsys.readouterr().err.strip().splitlines()
    assert 5 <= len(lines) <= 11 and "real-time factor" in lines[-1]
    assert "t = 0.020 / 0.020 s (100 %)" in lines[-1]


@pytest.mark.parametrize(("tick_wall", "lines"), [(1e-5, 2), (1 / 256, 21)])
def test_progress_in_place_on_a_terminal(monkeypatch: pytest.MonkeyPatch, tick_wall: float,
                                         lines: int) -> None:
    """On a terminal the line is rewritten in place at most 5 times a (wall) second, and
    always at the end.  The wall clock is a fake one advancing ``tick_wall`` per call
    (the test must not depend on how fast the machine runs the loop): 1000 ticks in
    10 ms of wall time give the first and the last line only; at 1/256 s a tick (3.9 s
    in all, too short for the run-time estimate), a line every 52 ticks (0.203 s) from
    the first, 20 of them, and the last."""
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    clock = iter(k * tick_wall for k in range(10_000))
    # Only the progress bar's module sees the fake clock (not the time module itself).
    monkeypatch.setattr("coopctl.app.progress.time",
                        SimpleNamespace(perf_counter=lambda: next(clock)))
    stream = Tty()
    bar = Progress(1.0, stream)
    for k in range(1, 1001):
        bar(k * 1e-3)
    bar.close()
    monkeypatch.undo()
    text = stream.getvalue()
    if tick_wall == 1.0:   # 1000 s of wall time for 1 s: the estimate comes first
        estimate, _, text = text.partition("\n")
        assert estimate.startswith("coopctl: at 0.001 s simulated per wall second, the 1 s "
                                   "run takes about 16.7 min of wall time")
    assert text.startswith("\r") and text.endswith("\n") and "\n" not in text[:-1]
    assert text.count("\r") == lines and "(100 %)" in text


def test_overrides_on_lists_and_new_sections() -> None:
    """List items by index change one arm only (the YAML anchor shares the DH table);
    missing sections are created; values are YAML."""
    cfg = resolve_config(CONFIGS / "paper_rigid.yaml", [
        "arms.0.mdh.1.M=6.5", "grasps.1.position=[0.25, 0.0, 0.0]",
        "plant.sensing.delay=0.002", "controller.distribution.solver=osqp",
        "arms[1].base.position=[1.25, 0, 0]"])
    assert cfg.arms[0].mdh is not None and cfg.arms[1].mdh is not None
    assert cfg.arms[0].mdh[1].M == 6.5 and cfg.arms[1].mdh[1].M == 5.0
    assert cfg.grasps[1].position == [0.25, 0.0, 0.0]
    assert cfg.plant.sensing.delay == 0.002
    assert cfg.controller.distribution.solver == "osqp"
    assert cfg.arms[1].base.position == [1.25, 0.0, 0.0]


def test_recording_matches_the_npz(shipped_run: dict[str, Any]) -> None:
    """The run folder's recording.rrd, read back with rerun's dataframe reader
    (ChunkStore.reader on the "time" index), holds the documented series and the same
    internal-wrench, demand and modal values as timeseries.npz, one row a tick, to
    float32 precision (rerun stores the float64 values; compared as float32)."""
    if not CAN_RECORD:
        pytest.skip("rerun-sdk is not installed")
    import pyarrow as pa
    from rerun.chunk import RrdReader

    folder = shipped_run["folder"]
    with np.load(folder / "timeseries.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    cfg = load_config(folder / "config.yaml")
    system = coopctl.build_system(cfg, CONFIGS)
    store = RrdReader(folder / "recording.rrd").stream().collect()
    checks: list[tuple[str, np.ndarray]] = []
    if arrays["internal_wrench"].size:
        names = system.internal_basis(system.nominal_state).names
        for j, name in enumerate(names):
            checks.append((f"/internal/{name}/actual", arrays["internal_wrench"][:, j]))
            checks.append((f"/internal/{name}/demand", arrays["internal_demand"][:, j]))
    for j in range(arrays["q_e"].shape[1]):
        checks.append((f"/modes/q_{j}", arrays["q_e"][:, j]))
    assert checks, "nothing to compare"
    for path, expected in checks:
        table = store.reader(index="time", contents=path).to_arrow_table()
        assert table.num_rows == arrays["t"].size, path
        order = np.argsort(table.column("time").cast(pa.int64()).to_numpy())
        got = np.array([v[0] for v in table.column(f"{path}:Scalars:scalars").to_pylist()])
        np.testing.assert_array_equal(got[order].astype(np.float32),
                                      expected.astype(np.float32), err_msg=path)


# --- reliability: no input hangs or crashes a run, every failure is named ---

def _nan_demand(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make the controller's internal-wrench demand NaN after every validation (the
    config refuses it): what a non-finite value reaching the QP at run time does."""
    import coopctl.app.experiment as experiment

    real = experiment.build_closed_loop

    def build(cfg: coopctl.SystemConfig, base: Any = ".") -> Any:
        setup = real(cfg, base)
        setup.controller.internal_demand = np.array([np.nan, 0.0, 0.0])
        return setup

    monkeypatch.setattr(experiment, "build_closed_loop", build)


@pytest.mark.parametrize("solver", ["proxqp", "osqp"])
def test_nan_reaching_the_qp_ends_the_run_named(solver: str, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """A NaN reaching the QP used to loop forever in ProxQP (only kill -9 ended it) and
    gave 50 silent fallbacks and ``complete: true`` with OSQP.  Now the first tick's
    QP is the named failure ``non_finite``, no solver sees it, and the run stops: exit
    3, the message names the QP's arrays and the demand, no traceback, a partial
    folder with the one tick (the loop took 2-3 ms; timing is not asserted here,
    tests hold no wall-clock bounds)."""
    _nan_demand(monkeypatch)
    out = tmp_path / "run"
    code = main(["run", str(CONFIGS / "paper_rigid.yaml"), "--set", "run.duration=0.05",
                 "--set", f"controller.distribution.solver={solver}", "--out", str(out),
                 "--no-record"])
    err = capsys.readouterr().err
    assert code == 3
    assert "run stopped early (failed: at t = 0 s the QP's q hold NaN or infinite" in err
    assert "internal-wrench demand is not finite" in err and str(out) in err
    assert "Traceback" not in err
    metrics = _assert_partial(out, "failed")
    assert metrics["ticks"] == 1
    assert metrics["qp_failure_reasons"] == {"non_finite": 1}
    assert metrics["qp_status"] == {"fallback": 1} and metrics["missing_files"] == []
    with np.load(out / "timeseries.npz") as npz:
        assert npz["qp_failure"].tolist() == ["non_finite"]
        assert np.all(np.isfinite(npz["tau"]))


@pytest.mark.slow
@pytest.mark.parametrize(("solver", "cap"), [
    ("proxqp", "controller.distribution.time_limit=3e-4"),
    ("osqp", "controller.distribution.time_limit=3e-4"),
    ("osqp", "controller.distribution.max_iter=60"),
])
def test_badly_scaled_qp_never_exceeds_the_cap_on_a_tick(solver: str, cap: str,
                                                         tmp_path: Path) -> None:
    """kp = 1e9 made single ProxQP solves take up to 139 s (10 000 outer iterations of
    1500 inner ones).  Each tick's solves now share a CPU-time cap, by default one
    control period (1 ms; 0.3 ms here, so that both solvers hit it on every run: at
    1 ms OSQP hits it on 1 to 250 of 300 ticks), and an iteration cap: a cap hit is
    the counted failure
    ``time_limit`` / ``iteration_limit`` that goes down the fallback chain, counted
    per tick in the time series as in the metrics.

    Every tick stopped by the time cap had spent at least the cap (the cap, not
    something else, stopped it), and no tick spends more than the cap plus one
    chunk of solver iterations, which runs to its end once started: for OSQP (100
    ADMM iterations, measured at most 0.25 ms; a tick at most 1.16 ms) the bound
    asserted is 2 ms over the cap, 8x the measured chunk so that a slower machine
    passes.  It is the thread's CPU time, which the load of other processes does not
    inflate.  ProxQP cannot be stopped inside a call of 10 outer iterations: its
    longest tick took 2 to 10.7 ms here (a chunk of up to 10 ms), so only the count is
    asserted for it."""
    sets = ["controller.gains.kp=[1e9, 1e9, 1e9]", "run.duration=0.15",
            f"controller.distribution.solver={solver}", cap]
    res = run_experiment(CONFIGS / "paper_rigid.yaml", sets, out_dir=tmp_path / "run",
                         record=False, progress=False)
    reasons = res.metrics["qp_failure_reasons"]
    assert isinstance(reasons, dict)
    name = "time_limit" if "time_limit" in cap else "iteration_limit"
    assert reasons.get(name, 0) >= 1, reasons
    with np.load(res.folder / "timeseries.npz") as npz:
        solve, cpu, failure = npz["solve_time"], npz["solve_cpu_time"], npz["qp_failure"].tolist()
    hits = reasons.get("time_limit", 0) + reasons.get("iteration_limit", 0)
    assert sum(f.count("limit") for f in failure) == hits
    assert np.all(np.isfinite(solve)) and np.all(np.isfinite(cpu))
    timed_out = np.array(["time_limit" in f for f in failure])
    cap_s = 3e-4 if "time_limit" in cap else 1e-3
    assert np.all(cpu[timed_out] >= cap_s), cpu[timed_out].min()
    if solver == "osqp":
        assert float(cpu.max()) <= cap_s + 2e-3, float(cpu.max())
    assert res.metrics["solve_cpu_time_max"] == pytest.approx(float(cpu.max()), rel=1e-12)


def test_progress_estimates_the_wall_time_of_a_long_run(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """run.duration = 1e9 s gave no idea of the wall time it implies: after the first
    second of wall time the progress prints, once, the whole run's estimate (fake
    clock: 1 ms of wall time per 1 ms tick, real-time factor 1, so 1e9 s is 31.7
    years)."""
    clock = iter(k * 1e-3 for k in range(10_000))
    monkeypatch.setattr("coopctl.app.progress.time",
                        SimpleNamespace(perf_counter=lambda: next(clock)))
    stream = io.StringIO()
    bar = Progress(1e9, stream)
    for k in range(1, 3000):
        bar(k * 1e-3)
    monkeypatch.undo()
    lines = [ln for ln in stream.getvalue().splitlines() if ln.startswith("coopctl: at")]
    assert lines == ["coopctl: at 1 s simulated per wall second, the 1e+09 s run takes "
                     "about 31.7 years of wall time; Ctrl-C or SIGTERM stops it and keeps "
                     "the ticks so far"]


def _no_space(*args: Any, **kwargs: Any) -> Any:
    import errno

    raise OSError(errno.ENOSPC, "No space left on device")


@pytest.mark.skipif(not CAN_RECORD, reason="rerun-sdk is not installed")
def test_enospc_on_the_recording_and_a_plot_is_named(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    """A full disk on the recording and on torques.png used to be a raw OSError
    traceback (and, on a small disk, ``complete: true`` with files missing): now
    every other file is written, metrics.json says ``complete: false`` and lists
    exactly the missing files, exit 3 with a message naming them and the folder."""
    import coopctl.app.figures as figures
    import coopctl.app.recording as recording

    real_save = figures.save_figure

    def save(fig: Any, path: Path) -> None:
        if path.name == "torques.png":
            _no_space()
        real_save(fig, path)

    monkeypatch.setattr(figures, "save_figure", save)
    monkeypatch.setattr(recording, "write_recording", _no_space)
    out = tmp_path / "run"
    code = main(["run", str(CONFIGS / "paper_rigid.yaml"), "--set", SHORT, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 3 and "Traceback" not in err
    assert (f"could not write torques.png, recording.rrd (metrics.json lists them as "
            f"missing_files); the rest of the run is in {out}") in err
    files = {p.name for p in out.iterdir()}
    assert files == {"config.yaml", "metrics.json", "timeseries.npz", "pose_error.png",
                     "internal_wrench.png", "solve_time.png"}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is False and metrics["ticks"] == 20
    assert metrics["missing_files"] == ["torques.png", "recording.rrd"]
    assert metrics["stop_reason"] == ("write failed: torques.png (No space left on device), "
                                      "recording.rrd (No space left on device)")


def test_unwritable_metrics_say_what_was_lost_on_stderr(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    """If even metrics.json cannot be written, stderr names it, what was lost, and what
    the folder holds; exit 3, no traceback."""
    import coopctl.app.run_folder as run_folder

    monkeypatch.setattr(run_folder, "write_json", _no_space)
    out = tmp_path / "run"
    code = main(["run", str(CONFIGS / "paper_rigid.yaml"), "--set", SHORT, "--out", str(out),
                 "--no-record"])
    err = capsys.readouterr().err
    assert code == 3 and "Traceback" not in err
    assert (f"could not write {out / 'metrics.json'} (No space left on device); lost: "
            f"metrics.json; the rest of the run is in {out}: config.yaml") in err
    assert "timeseries.npz" in err and not (out / "metrics.json").exists()


def test_unwritable_out_folder_exits_2_before_the_run(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    """config.yaml cannot be written: exit 2 naming --out and the file, nothing run, the
    folder it made removed."""
    import coopctl.app.experiment as experiment

    monkeypatch.setattr(experiment, "atomic_write", _no_space)
    ran: list[int] = []
    monkeypatch.setattr(Plant, "step", lambda *a: ran.append(1))
    out = tmp_path / "run"
    code = main(["run", str(CONFIGS / "paper_rigid.yaml"), "--set", SHORT, "--out", str(out),
                 "--no-record"])
    err = capsys.readouterr().err
    assert code == 2 and not ran and not out.exists() and "Traceback" not in err
    assert f"--out: cannot write {out / 'config.yaml'} (No space left on device)" in err


@pytest.mark.slow
def test_full_tmpfs_never_says_complete_with_a_file_missing(tmp_path: Path) -> None:
    """Runs into small tmpfs mounts (128 KiB: config, metrics and the npz (85 KB with the
    observer's columns and the cell's sensors) fit, the recording does not; 16 KiB: only
    config.yaml and metrics.json fit): metrics.json lists exactly the files absent from
    the folder and says ``complete: false``; exit 3, no traceback, no temporary file
    left.  Needs root to mount (skipped otherwise)."""
    import subprocess
    import sys

    for size, must_miss in (("128k", {"recording.rrd"}), ("16k", {"timeseries.npz"})):
        mnt = tmp_path / f"fs{size}"
        mnt.mkdir()
        mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs",
                                  str(mnt)], capture_output=True, text=True)
        if mounted.returncode:
            pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
        try:
            out = mnt / "run"
            proc = subprocess.run(
                [sys.executable, "-m", "coopctl.app.cli", "run", str(CONFIGS / "paper_rigid.yaml"),
                 "--set", "run.duration=0.3", "--out", str(out)],
                capture_output=True, text=True, timeout=300)
            assert proc.returncode == 3, proc.stderr
            assert "Traceback" not in proc.stderr and "could not write" in proc.stderr
            files = {p.name for p in out.iterdir()}
            assert not [f for f in files if f.endswith(".tmp")]
            metrics = json.loads((out / "metrics.json").read_text())
            planned = {"timeseries.npz", "pose_error.png", "torques.png",
                       "internal_wrench.png", "solve_time.png", "recording.rrd"}
            assert set(metrics["missing_files"]) == planned - files
            assert must_miss <= set(metrics["missing_files"])
            assert metrics["complete"] is False and metrics["ticks"] == 300
        finally:
            subprocess.run(["umount", str(mnt)], check=True)


def test_ctrl_c_during_the_final_writes_lets_them_finish(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch,
                                                         capfd: pytest.CaptureFixture[str]
                                                         ) -> None:
    """A Ctrl-C (a real SIGINT) stops the loop after the tick it came in; a second one
    while the plots are written used to leave metrics and npz only: now it is noted
    and the writes finish.  Exit 130, every file there, the run marked partial.  (The
    handler writes to file descriptor 2 directly, hence capfd.)"""
    import os
    import signal

    import coopctl.app.figures as figures

    real_step, real_save, calls = Plant.step, figures.save_figure, []

    def step(self: Plant, tau: np.ndarray, dt: float) -> Any:
        calls.append(1)
        if len(calls) == 5:
            os.kill(os.getpid(), signal.SIGINT)
        return real_step(self, tau, dt)

    def save(fig: Any, path: Path) -> None:
        if path.name == "pose_error.png":
            os.kill(os.getpid(), signal.SIGINT)
        real_save(fig, path)

    monkeypatch.setattr(Plant, "step", step)
    monkeypatch.setattr(figures, "save_figure", save)
    out = tmp_path / "run"
    code = main(["run", str(CONFIGS / "paper_rigid.yaml"), "--set", SHORT, "--out", str(out),
                 "--no-record"])
    err = capfd.readouterr().err
    assert code == 130 and "Traceback" not in err
    assert "Ctrl-C: stopping after this tick" in err
    assert f"Ctrl-C: finishing the run folder {out}" in err
    metrics = _assert_partial(out, "interrupted: Ctrl-C at t = 0.005 s")
    assert metrics["ticks"] == 5 and metrics["missing_files"] == []
    assert "internal_wrench.png" in {p.name for p in out.iterdir()}
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


@pytest.mark.skipif(not CAN_RECORD, reason="rerun-sdk is not installed")
def test_partial_recording_says_it_was_interrupted(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """The recording of a stopped run has ``/run/status``: ``complete: false`` and the
    stop reason (and /info says so too); a complete one says ``complete: true``."""
    from rerun.chunk import RrdReader

    _ctrl_c_at_step(monkeypatch, 4)
    res = run_experiment(CONFIGS / "paper_rigid.yaml", [SHORT], out_dir=tmp_path / "run",
                         progress=False)
    assert not res.complete and res.missing_files == ()
    status = _run_status(RrdReader(res.folder / "recording.rrd"))
    assert status == ("complete: false\n\nstop reason: interrupted: Ctrl-C at t = 0.003 s "
                      "(the recording holds the ticks so far)\n\nsensors: cell (encoders and "
                      "wrist force/torque sensors)")


def _run_status(reader: Any) -> str:
    table = reader.stream().collect().reader(index=None, contents="/run/status").to_arrow_table()
    return str(table.column("/run/status:TextDocument:text").to_pylist()[0][0])
