"""``coopctl run --scene-rate HZ --magnify X``: checked before the run, passed to the
recording, and a UR5 run's recording read back (issue 20, "Must show" 2)."""

from __future__ import annotations

from pathlib import Path

import pytest

from coopctl.app.cli import main
from coopctl.app.recording_blueprint import VIEW_NAMES
from tests.app.recording_reader import read_static, read_views, scalar, text
from tests.conftest import CONFIGS


@pytest.mark.parametrize(("option", "value"), [("--scene-rate", "0"), ("--scene-rate", "-5"),
                                               ("--magnify", "nan"), ("--magnify", "inf"),
                                               ("--magnify", "abc")])
def test_a_bad_rate_or_magnification_is_refused_before_the_run(
        option: str, value: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """argparse's error (exit 2) names the option and what it takes; no folder is made."""
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exc:
        main(["run", str(CONFIGS / "paper_rigid.yaml"), option, value, "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}: " in err
    assert ("not a number: 'abc'" if value == "abc" else "must be a finite number above 0") in err
    assert not out.exists()


def test_run_help_lists_the_recording_options(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = capsys.readouterr().out
    for opt in ("--no-record", "--scene-rate HZ", "--magnify X"):
        assert opt in out


def test_a_ur5_run_records_its_layout_rate_magnification_status_and_meshes(
        tmp_path: Path) -> None:
    """``coopctl run configs/ur5_pair_beam.yaml`` for 30 ticks at --scene-rate 250
    --magnify 50: its recording.rrd opens with the blueprint (scene, pose error, energy,
    one torque tab per arm), states the 250 Hz scene (every 4th tick) with
    its 62.5 Hz cutoff and the x50 magnification (given), says it is complete, and
    draws each UR5 with its 7 URDF meshes."""
    out = tmp_path / "run"
    code = main(["run", str(CONFIGS / "ur5_pair_beam.yaml"), "--set", "run.duration=0.03",
                 "--scene-rate", "250", "--magnify", "50", "--out", str(out)])
    assert code == 0
    path = out / "recording.rrd"
    views = read_views(path)
    assert views[VIEW_NAMES["scene"]] == ("3D", "/scene")
    assert views[VIEW_NAMES["energy"]] == ("TimeSeries", "/modes/log10_energy")
    for arm in ("left", "right"):
        # No torque limits in this config: none drawn, none named.
        assert views[f"Torques {arm} [N m]"] == ("TimeSeries", f"/torque/{arm}")
    static = read_static(path)
    assert (scalar(static, "/scene/scales/rate"), scalar(static, "/scene/scales/cutoff")) \
        == (250.0, 62.5)
    assert scalar(static, "/scene/scales/deformation") == 50.0
    assert scalar(static, "/run/complete") == 1.0
    info = text(static, "/info")
    assert "scene at 250 Hz (one frame every 4 ticks of the 1000 Hz loop; given" in info
    assert "magnified x50 (given)" in info and info.count("**complete: true**") == 1
    for arm in ("left", "right"):
        assert len([e for e in static if e.startswith(f"/scene/arms/{arm}/meshes/")]) == 7
