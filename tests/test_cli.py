"""The coopctl command line."""

from __future__ import annotations

from pathlib import Path

import pytest

from coopctl.cli import main
from tests.conftest import CONFIGS


def test_describe_paper_rigid(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["describe", str(CONFIGS / "paper_rigid.yaml")]) == 0
    out = capsys.readouterr().out
    assert "W_s         3 x 6, rank 3" in out
    assert "class       rigid" in out
    assert "nominal q = [2.3226, -1.8338, -0.4887]" in out
    assert "grasp planar (c = 3)" in out


def test_describe_bad_config_exits_2(tmp_path: object, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["describe", str(CONFIGS / "missing.yaml")]) == 2
    assert "config file not found" in capsys.readouterr().err


# --- coopctl run (issue 6) ---

def test_run_help_lists_its_options(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["run", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--set KEY=VALUE", "--out OUT", "--no-record"):
        assert opt in out


def test_run_prints_the_summary_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                      ) -> None:
    out = tmp_path / "run"
    assert main(["run", str(CONFIGS / "paper_rigid.yaml"), "--set", "run.duration=0.01",
                 "--set", "controller.internal_demand=[20.0, 0.0, 0.0]", "--out", str(out),
                 "--no-record"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"run folder  {out}"
    table = dict(line.split(None, 1) for line in lines[3:])
    assert table["ticks"] == "10" and table["complete"] == "true"
    assert table["qp_status"] == "optimal 10"
    assert (out / "config.yaml").read_text().count("internal_demand:\n  - 20.0") == 1


def test_run_missing_config_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(CONFIGS / "missing.yaml"), "--no-record"]) == 2
    assert "config file not found" in capsys.readouterr().err
# --- end coopctl run ---


def test_describe_loop_of_the_flexible_case(capsys: pytest.CaptureFixture[str]) -> None:
    """``describe --loop``: paper_flexible's linearised loop is stable with the LQR
    (spectral radius 0.99973, the spillover test's; slowest pole 3.7 s, real: the
    integral) and unstable with the joint PD alone (its 48.5 Hz mode grows by e in
    1.37 s, damping ratio -0.0024); the response from the excited strip over
    run.duration = 2 s gives the pose peak of lqr_tradeoff (6.67 mm in x)."""
    assert main(["describe", "--loop", str(CONFIGS / "paper_flexible.yaml")]) == 0
    out = capsys.readouterr().out
    assert "plant 22 modes, controller 4 coordinates, period 1 ms" in out
    assert "with the LQR     spectral radius 0.99973" in out and ": stable, slowest" in out
    assert "joint PD alone   spectral radius 1.00072" in out
    assert "unstable; growing by e in 1.37 s at 48.54 Hz" in out
    assert "slowest poles (time constant, frequency as sampled at 1000 Hz): 3.7 s real" in out
    assert "over 2 s: pose peak 6.67 mm" in out and "at 1 % from 0.316 s" in out


def test_describe_loop_says_why_it_does_not_apply(capsys: pytest.CaptureFixture[str]) -> None:
    """A rigid object (no elastic loop) and a moving reference: the system is still
    described, the loop line names the reason; exit code 0."""
    assert main(["describe", "--loop", str(CONFIGS / "paper_rigid.yaml")]) == 0
    out = capsys.readouterr().out
    assert "class       rigid" in out
    assert "closed loop not linearised: the linear closed loop is for the flexible class" in out
    assert main(["describe", "--loop", str(CONFIGS / "ur5_pair_beam_lift.yaml")]) == 0
    assert "closed loop not linearised: reference.type" in capsys.readouterr().out


def test_describe_loop_with_overrides(capsys: pytest.CaptureFixture[str]) -> None:
    """``--set`` as for run: with pose weight 1e7 and elastic weight 100 the nominal
    loop holds the pose within 2 mm (1.96 mm in y over 2 s) but its slowest time
    constant is about 32 s (lqr_tradeoff's figures); a bad key exits 2 naming it."""
    assert main(["describe", "--loop", str(CONFIGS / "paper_flexible.yaml"), "--set",
                 "controller.lqr.pose_weight=1e7", "--set",
                 "controller.lqr.elastic_weight=100"]) == 0
    out = capsys.readouterr().out
    assert "slowest time constant 31.8 s" in out and "pose peak 0.338 mm, 1.96 mm" in out
    assert main(["describe", str(CONFIGS / "paper_flexible.yaml"), "--set",
                 "controller.lqr.bogus=1"]) == 2
    assert "controller.lqr.bogus: unknown field" in capsys.readouterr().err
