"""configs/three_arm_spatial.yaml: three UR5s holding one rigid disc."""

from __future__ import annotations

import numpy as np
import pytest

from coopctl.app.cli import main
from tests.conftest import CONFIGS, shipped


def test_describe_three_arm_spatial(capsys: pytest.CaptureFixture[str]) -> None:
    """Rigid class, W_s 6 x 18, and the 12 internal directions (3 pairwise squeezes)."""
    assert main(["describe", str(CONFIGS / "three_arm_spatial.yaml")]) == 0
    out = capsys.readouterr().out
    assert "W_s         6 x 18, rank 6" in out
    assert "class       rigid" in out
    assert out.count("grasp weld (c = 6)") == 3
    names = ["squeeze_1_2", "squeeze_1_3", "squeeze_2_3"] + [f"internal_{k}" for k in range(1, 10)]
    assert f"internal    {', '.join(names)}" in out


def test_three_arm_internal_basis_matches_the_demand() -> None:
    """k = c - d = 12 directions, in null(W_s) through Lambda; the config's demand has 12
    values and the three arms share the IK seed's solution (symmetric cell)."""
    system = shipped("three_arm_spatial")
    st = system.nominal_state
    basis = system.internal_basis(st)
    assert len(basis.names) == 12 and basis.grasp_wrenches.shape == (18, 12)
    np.testing.assert_allclose(system.terms(st).W_s @ basis.torques, 0.0, atol=1e-9)
    for q in st.arm_q[1:]:
        np.testing.assert_allclose(q, st.arm_q[0], atol=1e-8)
