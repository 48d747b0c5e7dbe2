"""The scripts of experiments/: each runs with --quick and writes readable PNGs and JSON."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import matplotlib.image as mpimg
import numpy as np
import pytest

from tests.conftest import ROOT

EXPERIMENTS = ROOT / "experiments"


def _load(name: str) -> ModuleType:
    """Import experiments/<name>.py as a module (the folder is not a package)."""
    spec = importlib.util.spec_from_file_location(f"experiments_{name}", EXPERIMENTS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _check_png(path: Path) -> None:
    """The PNG exists, is a sensible size and is not blank."""
    assert path.is_file(), path
    assert path.stat().st_size > 10_000, path
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] >= 300 and img.shape[1] >= 500, (path, img.shape)
    rgb = img[..., :3]
    assert float(rgb.std()) > 0.02, path           # varying pixels
    assert np.unique(rgb.reshape(-1, 3), axis=0).shape[0] > 20, path


def _run(name: str, out: Path, capsys: pytest.CaptureFixture[str],
         *extra: str) -> dict[str, Any]:
    code = _load(name).main(["--quick", "--out", str(out), *extra])
    assert code == 0
    assert f"written to {out}" in capsys.readouterr().out
    return {p.name: p for p in out.iterdir()}


@pytest.mark.slow
def test_paper_figures_quick(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Three validation folders, the overview and error figures, and the summary with
    round-off agreement on every quantity of every case."""
    files = _run("paper_figures", tmp_path, capsys)
    assert {"overview.png", "errors.png", "internal_force.png", "summary.json", "summary.md",
            "paper_rigid",
            "paper_flexible", "paper_articulated"} <= set(files)
    _check_png(files["overview.png"])
    _check_png(files["errors.png"])
    summary = json.loads(files["summary.json"].read_text())
    assert set(summary["cases"]) == {"paper_rigid", "paper_flexible", "paper_articulated"}
    for case, entry in summary["cases"].items():
        assert entry["complete"] is True
        expected = {"object_acceleration", "grasp_wrenches"}
        if case != "paper_rigid":
            expected.add("elastic_acceleration")
        assert set(entry["errors"]) == expected
        for err in entry["errors"].values():
            assert set(err) == {"max_abs", "max_rel", "rms", "scale"}
            assert err["max_rel"] < 1e-6
        for plot in entry["plots"]:
            _check_png(tmp_path / plot)
    assert "| paper_flexible | elastic_acceleration | Fig. 6 |" in files["summary.md"].read_text()
    # Fig. 5: the paper's internal-force demand (0, 100, 0) in the named basis; the
    # reference's internal forces against it to the other panels' bound (1e-6 relative;
    # measured 1.4e-15 against the demand, 5.7e-16 against coopctl's).
    internal = summary["internal_force"]
    assert internal["demand"] == [0.0, 100.0, 0.0]
    assert internal["names"] == ["squeeze", "shear", "bending"] and internal["samples"] >= 10
    assert internal["max_rel_to_demand"] < 1e-6 and internal["max_rel_to_coopctl"] < 1e-6
    _check_png(files["internal_force.png"])


@pytest.mark.slow
def test_vibration_suppression_quick(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                     ) -> None:
    """The joint PD alone and N_c = 1..6; a basis too small is recorded as a design
    error."""
    files = _run("vibration_suppression", tmp_path, capsys)
    _check_png(files["energy.png"])
    _check_png(files["decay_times.png"])
    result = json.loads(files["results.json"].read_text())
    assert result["plant_modes"] == 22 and result["controller_basis"] == "craig_bampton"
    runs = result["runs"]
    assert [r["mode_count"] for r in runs] == [None, 1, 2, 3, 4, 5, 6]
    assert runs[0]["lqr"] is False and all(r["lqr"] for r in runs[1:])
    assert runs[0]["label"] == "joint PD alone (feedback)"   # a feedback loop, not "open"
    for r in runs:
        assert {"label", "status", "message", "decay_time", "decay_reached", "energy_initial",
                "energy_final", "pose_max", "sim_time", "wall_time"} <= set(r)
        assert r["status"] in ("stable", "rebounding", "growing", "diverged", "design error")
    # Craig-Bampton on two planar grasps needs at least 3 coordinates.
    assert runs[1]["status"] == runs[2]["status"] == "design error"
    assert runs[4]["status"] == "stable" and runs[4]["energy_initial"] > 0
    # From the same start, over the quick run's 30 ms, the 4-coordinate LQR (the
    # config's) and the joint PD alone leave about the same vibration energy: on the
    # table the LQR leaves 1.9 % more (measured 1.0193 of the PD's; 0.8697 in the
    # vertical plane, where gravity loaded the strip), its damping shows over the full
    # run (energy at 1 % from 0.45 s, test_controller_flexible); asserted within 6 %
    # (3x the difference).
    assert runs[4]["energy_initial"] == pytest.approx(runs[0]["energy_initial"], rel=1e-12)
    assert runs[4]["energy_final"] < 1.06 * runs[0]["energy_final"]


@pytest.mark.slow
def test_internal_force_quick(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """2 x 2 grid: with the tight limit the squeeze falls short, the motion does not."""
    files = _run("internal_force", tmp_path, capsys)
    _check_png(files["internal_force.png"])
    _check_png(files["squeeze_shortfall.png"])
    result = json.loads(files["results.json"].read_text())
    assert {"config", "duration", "squeezes", "tau_limits", "runs"} <= set(result)
    runs = {(r["tau_limit"], r["squeeze_demand"]): r for r in result["runs"]}
    assert len(runs) == len(result["squeezes"]) * len(result["tau_limits"]) == 4
    for r in runs.values():
        assert r["error"] is None and r["complete"] is True
        assert {"internal_final", "squeeze_final", "squeeze_shortfall", "position_error_max",
                "angle_error_max", "tau_limit_ratio_max", "qp_status"} <= set(r)
    tight, loose = min(result["tau_limits"]), max(result["tau_limits"])
    top = max(result["squeezes"])
    assert runs[(loose, top)]["squeeze_shortfall"] == pytest.approx(0.0, abs=1e-3)
    assert runs[(tight, top)]["squeeze_shortfall"] > 1.0
    assert runs[(tight, top)]["position_error_max"] < 1e-4


@pytest.mark.slow
def test_pose_bound_quick(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The LP lower bound on the pose excursion of paper_flexible's excited strip: the
    optimal torques, re-simulated on the linear model, keep the pose inside the scaled
    band (to 1e-6 relative: HiGHS' feasibility tolerance); the holding torque alone
    leaves the 2 mm band (so the bound is not trivial); with |tau| <= 200 N m the scale
    is 0.710 (K = 60) and 0.862 (K = 300, energy condition) on the cell on its table
    (measured on the default OpenBLAS kernel; 0.660 in the vertical plane; asserted
    0.6-0.95) and the energy condition is met (E_K <= 1 %)."""
    files = _run("pose_bound", tmp_path, capsys)
    _check_png(files["pose_bound.png"])
    cases = json.loads(files["results.json"].read_text())["cases"]
    band = np.array([2e-3, 2e-3, 1e-2])
    for case in cases:
        assert case["scale"] is not None
        assert np.all(np.asarray(case["peak"]) <= case["scale"] * band * (1 + 1e-6))
        assert 0.6 < case["scale"] < 0.95
    assert cases[0]["free_peak"][1] > 2e-3
    assert cases[1]["energy_condition"] and cases[1]["energy_final_ratio"] <= 0.01


@pytest.mark.slow
def test_pose_bound_on_the_controller_model(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """The same bound on the controller's own model (4 Craig-Bampton coordinates, from
    the plant's initial state as the controller reads it): on the cell on its table the
    band is just not admitted (s = 1.0041 measured for K = 60 and 300 on the default
    OpenBLAS kernel, asserted 1.0-1.1, against 0.71-0.86 on the 22-mode plant; it was
    0.923 in the vertical plane), and with every torque increment at most 20 N m,
    s = 1.182 (asserted > 1.05) on the controller's model and 0.864 (asserted < 1) on
    the plant, the increments of the optimum at the bound (to 1e-6 relative: HiGHS'
    feasibility tolerance)."""
    files = _run("pose_bound", tmp_path, capsys, "--model", "controller")
    _check_png(files["pose_bound.png"])
    result = json.loads(files["results.json"].read_text())
    assert result["model"] == "controller"
    for case in result["cases"]:
        assert 1.0 < case["scale"] < 1.1
    module = _load("pose_bound")
    for name, low, high in (("controller", 1.05, 2.0), ("plant", 0.6, 1.0)):
        model = module.linear_model(model=name)
        bound = module.pose_lower_bound(model, 60, 200.0, False, rate=20.0)
        assert low < bound["scale"] < high, (name, bound["scale"])
        steps = np.diff(np.vstack([model["tau0"], bound["tau"]]), axis=0)
        assert np.abs(steps).max() <= 20.0 * (1 + 1e-6)
    with pytest.raises(ValueError, match="'plant' or 'controller'"):
        module.linear_model(model="both")


def test_lqr_tradeoff_quick(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """3 x 2 grid over 3 s on the linearised loop, three plants: every entry is a
    design error, an unstable loop or a full result; the config's design (the cell on
    its table) gives a nominal peak of 3.27 mm / 8.64 mm / 27.2 mrad over 3 s (the same
    to 8 digits on the default and Prescott OpenBLAS kernels; asserted within a factor
    2 either way) and misses the band on its worst plant (score 4.37; asserted above
    1.5, a band held is a score below 1).  No design holds the band on all three
    plants while damping the strip: the pose-heavy ones (pose weight 1e7) hold the
    pose (scores 0.98 and 1.88) but their slowest time constant is 31.7 s, so the
    vibration is not at 1 % within the horizon (asserted: above 10 s)."""
    files = _run("lqr_tradeoff", tmp_path, capsys)
    _check_png(files["lqr_tradeoff.png"])
    result = json.loads(files["results.json"].read_text())
    assert result["horizon"] == 3.0 and len(result["plants"]) == 3
    assert len(result["designs"]) == 6
    for d in result["designs"] + [result["config_design"]]:
        assert len(d["plants"]) == 3
        for case in d["plants"]:
            assert "error" in case or case["stable"] is False or \
                {"peak", "score", "settle", "time_constant", "tau_peak"} <= set(case)
    mine = result["config_design"]
    nominal = mine["plants"][0]
    measured = np.array([3.27e-3, 8.64e-3, 27.2e-3])
    assert np.all(measured / 2 < nominal["peak"]) and np.all(nominal["peak"] < 2 * measured)
    assert mine["worst"]["score"] > 1.5
    assert result["meeting_the_band"] == []
    heavy = [d for d in result["designs"] if d["pose_weight"] == 1e7]
    assert heavy and all(case["time_constant"] > 10.0 for d in heavy for case in d["plants"])


def test_lqr_tradeoff_joint_gains_argument(capsys: pytest.CaptureFixture[str]) -> None:
    """``--joint-gains KP:KD``: two positive numbers, else a usage error (exit code 2)
    that shows what was given."""
    module = _load("lqr_tradeoff")
    assert module._gain_pair("2000:100") == (2000.0, 100.0)
    for bad in ("2000", "2000:-1", "a:b"):
        with pytest.raises(SystemExit) as exc:
            module.main(["--joint-gains", bad])
        assert exc.value.code == 2
        assert bad in capsys.readouterr().err


def test_lqr_tradeoff_with_three_controller_modes(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 5 allows 4 controller coordinates or fewer; Craig-Bampton on two grasps needs
    3 at least.  With 3, every design of the quick grid (and the config's weights) is
    refused or leaves the nominal 22-mode loop unstable (spillover; measured spectral
    radius >= 1.0018 over the full grid); 0 is a usage error."""
    files = _run("lqr_tradeoff", tmp_path, capsys, "--controller-modes", "3")
    result = json.loads(files["results.json"].read_text())
    assert result["controller_modes"] == 3
    for d in result["designs"] + [result["config_design"]]:
        nominal = d["plants"][0]
        assert "error" in nominal or nominal["spectral_radius"] > 1.0
    assert _load("lqr_tradeoff").main(["--controller-modes", "0",
                                       "--out", str(tmp_path / "x")]) == 2


def test_lqr_tradeoff_on_another_config(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    """``--config``: the map of a user's config (here paper_flexible with pose weight
    100): its own weights are "the config's design", its path is recorded."""
    text = (ROOT / "configs" / "paper_flexible.yaml").read_text()
    assert "pose_weight: 10.0," in text
    mine = tmp_path / "mine.yaml"
    mine.write_text(text.replace("pose_weight: 10.0,", "pose_weight: 100.0,"))
    files = _run("lqr_tradeoff", tmp_path / "out", capsys, "--config", str(mine))
    result = json.loads(files["results.json"].read_text())
    assert result["config"] == str(mine)
    assert result["config_design"]["pose_weight"] == 100.0
    assert result["config_design"]["plants"][0]["stable"] is True


@pytest.mark.slow
def test_lqr_tradeoff_on_a_spatial_config(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """A spatial config (ur5_pair_beam_lift's controller holding the beam, first mode
    excited by 1 mm): six band components (2 mm, 10 mrad), the printout in mm and
    mrad per component; a config starting without vibration has its energy condition
    met at once (settle 0, initial energy 0)."""
    import yaml

    data = yaml.safe_load((ROOT / "configs" / "ur5_pair_beam_lift.yaml").read_text())
    data["reference"] = {"type": "hold"}
    data["plant"] = {"initial": {"equilibrium": True,
                                 "excite": {"mode": 1, "deflection": 1e-3}}}
    excited = tmp_path / "excited.yaml"
    excited.write_text(yaml.safe_dump(data))
    files = _run("lqr_tradeoff", tmp_path / "a", capsys, "--config", str(excited),
                 "--duration", "0.2")
    result = json.loads(files["results.json"].read_text())
    assert result["band"] == [2e-3] * 3 + [1e-2] * 3
    nominal = result["config_design"]["plants"][0]
    assert len(nominal["peak"]) == 6 and nominal["energy_initial"] > 0
    data["plant"] = {"initial": {"equilibrium": True}}
    rest = tmp_path / "rest.yaml"
    rest.write_text(yaml.safe_dump(data))
    code = _load("lqr_tradeoff").main(["--quick", "--out", str(tmp_path / "b"),
                                       "--config", str(rest), "--duration", "0.05"])
    assert code == 0
    out = capsys.readouterr().out
    assert "mrad, " in out and " mm, " in out
    result = json.loads((tmp_path / "b" / "results.json").read_text())
    nominal = result["config_design"]["plants"][0]
    assert nominal["energy_initial"] == 0.0 and nominal["settle"] == 0.0


@pytest.mark.slow
def test_sensed_robustness_quick(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two of the six cases (1 ms nominal, 1 ms with +5 % mass and -5 % stiffness) on the
    cell's sensors, 0.1 s each: the linear loop on the exact plant step is stable
    (radius 0.99957 measured in both; bound 0.9999), the runs complete."""
    files = _run("sensed_robustness", tmp_path, capsys)
    _check_png(files["energy.png"])
    result = json.loads(files["results.json"].read_text())
    assert len(result) == 2
    for case in result.values():
        assert case["complete"] is True and case["radius_exact"] < 0.9999
