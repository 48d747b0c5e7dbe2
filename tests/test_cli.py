"""The coopctl command line."""

from __future__ import annotations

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
