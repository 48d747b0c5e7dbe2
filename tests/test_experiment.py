"""The experiment runner: ``coopctl run`` and its run folder."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
from pathlib import Path
from typing import Any

import matplotlib.image as mpimg
import numpy as np
import pytest
import yaml

import coopctl
from coopctl.cli import main
from coopctl.config import load_config
from coopctl.controller import metrics_from_arrays
from coopctl.errors import SimulationDivergedError
from coopctl.experiment import (
    RunSummary,
    _Progress,
    resolve_config,
    run_experiment,
)
from coopctl.plant import Plant
from tests.conftest import CONFIGS

SHORT = "run.duration=0.02"
CAN_RECORD = (importlib.util.find_spec("rerun") is not None
              and importlib.util.find_spec("coopctl.recording") is not None)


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
    """metrics.json is metrics_from_arrays of the saved npz, and a few metrics recomputed
    here by hand from the npz agree."""
    folder: Path = shipped_run["folder"]
    metrics = json.loads((folder / "metrics.json").read_text())
    with np.load(folder / "timeseries.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    assert json.loads(json.dumps(metrics_from_arrays(arrays))) == metrics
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


def test_ctrl_c_leaves_a_partial_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    real, calls = Plant.step, []

    def step(self: Plant, tau: np.ndarray, dt: float) -> Any:
        calls.append(1)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return real(self, tau, dt)

    monkeypatch.setattr(Plant, "step", step)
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


def test_progress_in_place_on_a_terminal() -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Tty()
    bar = _Progress(1.0, stream)
    for k in range(1, 1001):
        bar(k * 1e-3)
    bar.close()
    text = stream.getvalue()
    assert text.startswith("\r") and text.endswith("\n") and "\n" not in text[:-1]
    assert text.count("\r") <= 3 and "(100 %)" in text  # a fast loop: first and last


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
