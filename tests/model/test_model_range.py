"""The object model's range (coopctl.model.model_range): grasp rotations and bending stress
against their limits, in ``describe``, a run's metrics and ``validate``."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from coopctl.app.cli import basis_convergence, main
from coopctl.app.experiment import run_experiment
from coopctl.app.validation import validate
from coopctl.config.parsing import parse_config
from coopctl.model.equilibrium import static_equilibrium
from coopctl.model.model_range import GRASP_ROTATION_LIMIT, bending_stress, model_range
from coopctl.model.objects.fem import BeamSection, beam
from tests.app.test_cli import numbers_after
from tests.conftest import CONFIGS, config_dict, system_from

VERTICAL = [0.0, -9.81, 0.0]


def _paper_flexible(gravity: list[float] | None = None) -> dict[str, Any]:
    data: dict[str, Any] = copy.deepcopy(config_dict("paper_flexible"))
    if gravity is not None:
        data["gravity"] = gravity
    return data


def test_bending_stress_of_a_uniform_curvature() -> None:
    """A planar beam bent to the constant curvature kappa (v = kappa x^2 / 2,
    rz = kappa x, which the cubic elements hold exactly): sigma = E kappa h / 2 in every
    element, to round-off (1e-9 relative); a spatial beam bent about y as well adds
    E kappa_y w / 2 at the corner."""
    e, h, w, kappa = 210e9, 0.003, 0.05, 0.02
    fe = beam(0.6, BeamSection.rectangle(h, w), e, 7850.0, 10, True, height=h, width=w)
    x = fe.nodes[:, 0]
    u = np.zeros((x.size, 3))
    u[:, 1], u[:, 2] = 0.5 * kappa * x**2, kappa * x
    sigma = bending_stress(fe, np.eye(fe.n_dof), u.reshape(1, -1))
    assert sigma is not None
    assert sigma[0] == pytest.approx(e * kappa * h / 2, rel=1e-9)
    fe6 = beam(0.6, BeamSection.rectangle(h, w), e, 7850.0, 10, False, poisson=0.3,
               height=h, width=w)
    u6 = np.zeros((x.size, 6))
    u6[:, 1], u6[:, 5] = 0.5 * kappa * x**2, kappa * x
    u6[:, 2], u6[:, 4] = 0.25 * kappa * x**2, -0.5 * kappa * x     # dw/dx = -ry
    sigma6 = bending_stress(fe6, np.eye(fe6.n_dof), u6.reshape(1, -1))
    assert sigma6 is not None
    assert sigma6[0] == pytest.approx(e * kappa * (h / 2 + 0.5 * w / 2), rel=1e-9)
    unknown = beam(0.6, BeamSection.rectangle(h, w), e, 7850.0, 10, True)
    assert bending_stress(unknown, np.eye(unknown.n_dof), u.reshape(1, -1)) is None


def test_the_table_cell_is_straight_at_rest() -> None:
    """The corrected paper_flexible (gravity normal to the plane): at rest every joint
    torque is zero and the grasp frames stay on the object frame (below 1e-6 rad; both
    are exactly 0 measured: no in-plane gravity, no torque about +z), so the range is
    kept."""
    system = system_from(_paper_flexible())
    tau, rest = static_equilibrium(system, system.nominal_pose)
    assert np.abs(tau).max() < 1e-9
    rng = model_range(system, rest.q_e, "at rest")
    assert rng.grasp_rotation_max is not None and rng.grasp_rotation_max < 1e-6
    assert rng.stress_max is not None and rng.stress_max < 1.0
    assert rng.within and not rng.warnings


def test_the_vertical_plane_is_flagged() -> None:
    """The benchmark's first definition (gravity in the plane: arm 2 hangs on the strip)
    leaves the modal model's range at rest: grasp rotation 0.455 rad on the 22 free-free
    modes (0.478 converged; the limit is 0.1 rad, 4.5x below), bending stress 777 MPa
    (667 MPa converged) against the config's 250 MPa yield strength; both warned of."""
    system = system_from(_paper_flexible(VERTICAL))
    rest = static_equilibrium(system, system.nominal_pose)[1]
    rng = model_range(system, rest.q_e, "at rest")
    assert rng.grasp_rotation_max is not None and rng.grasp_rotation_max > 0.3
    assert rng.grasp_rotation_limit == GRASP_ROTATION_LIMIT
    assert rng.stress_max is not None and rng.stress_max > 500e6
    assert rng.stress_limit == pytest.approx(250e6)
    assert not rng.within and len(rng.warnings) == 2
    assert "small-rotation" in rng.warnings[0] and "yield" in rng.warnings[1]


@pytest.mark.numeric
def test_the_plane_change_leaves_the_frequencies() -> None:
    """The closed-chain frequencies are computed at the nominal state with gravity off,
    so moving gravity out of the plane leaves them (asserted to 1e-9 relative; the two
    builds run the same operations on the same matrices)."""
    table = system_from(_paper_flexible()).natural_frequencies()
    vertical = system_from(_paper_flexible(VERTICAL)).natural_frequencies()
    np.testing.assert_allclose(table, vertical, rtol=1e-9, atol=0)


@pytest.mark.slow
def test_describe_reports_the_range(capsys: pytest.CaptureFixture[str]) -> None:
    """``describe`` prints the range at rest and at the plant's initial state (the 5 mm
    excitation: grasp rotation 0.0387 rad, 77.8 MPa measured), and warns for the
    vertical plane given as an override."""
    assert main(["describe", str(CONFIGS / "paper_flexible.yaml")]) == 0
    out = capsys.readouterr().out
    # Printed numbers parsed and compared to their printed precision (3 digits).
    assert numbers_after(out, "range       at rest  grasp rotation max", 2) == [0.0, 0.1]
    rotation, stress = numbers_after(out, "range       initial  grasp rotation max", 3)[::2]
    assert rotation == pytest.approx(0.0387, rel=3e-3)
    assert stress == pytest.approx(77.8, rel=3e-3)
    assert "WARNING" not in out
    assert main(["describe", str(CONFIGS / "paper_flexible.yaml"), "--set",
                 "gravity=[0.0, -9.81, 0.0]"]) == 0
    out = capsys.readouterr().out
    assert "OUTSIDE the model's range" in out
    turn = numbers_after(out, "WARNING: a grasp frame turns")[0]
    assert turn == pytest.approx(0.455, rel=3e-3)
    assert "rad relative to the object frame" in out


@pytest.mark.slow
@pytest.mark.numeric
@pytest.mark.parametrize(("name", "converged"), [("paper_flexible", False),
                                                 ("ur5_pair_beam", True),
                                                 ("ur5_pair_beam_lift", True)])
def test_basis_convergence(name: str, converged: bool,
                           capsys: pytest.CaptureFixture[str]) -> None:
    """The first five closed-chain frequencies at N and 2N: the UR5 beams' Craig-Bampton
    8 move by 2.1e-5 relative at 16 (asserted below the 1e-3 criterion, 47x);
    paper_flexible's 22 free-free modes by 4.1 % at 44 (asserted above 1e-2, 4x), and
    ``describe`` adds how far they are from the full FE chain (+2.0 to +8.8 %)."""
    conv = basis_convergence(parse_config(config_dict(name)))
    assert conv is not None
    change = np.max(np.abs(conv[2] / conv[1] - 1.0))
    assert (change < 1e-3) if converged else (change > 1e-2)
    assert main(["describe", str(CONFIGS / f"{name}.yaml")]) == 0
    out = capsys.readouterr().out
    assert ("converged)" in out) and (("NOT converged" in out) != converged)
    assert ("full FE chain (120 modes)" in out) != converged


@pytest.mark.slow
def test_run_metrics_flag_the_vertical_plane(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """metrics.json has ``model_range`` over every tick: within for the table cell
    (peak grasp rotation 0.0387 rad, the excitation's), flagged with a console warning
    for the vertical plane."""
    good = run_experiment(CONFIGS / "paper_flexible.yaml", ["run.duration=0.02"],
                          out_dir=tmp_path / "table", record=False, progress=False)
    rng = json.loads((tmp_path / "table" / "metrics.json").read_text())["model_range"]
    assert rng["within"] and rng["warnings"] == [] and rng["evaluated"] == "every tick (20)"
    assert rng["grasp_rotation_max"] == pytest.approx(0.0387, rel=0.05)
    assert rng["stress_limit"] == pytest.approx(250e6) and good.complete
    assert main(["run", str(CONFIGS / "paper_flexible.yaml"), "--set", "run.duration=0.02",
                 "--set", "gravity=[0.0, -9.81, 0.0]", "--out", str(tmp_path / "vertical"),
                 "--no-record"]) == 0
    out = capsys.readouterr().out
    assert "WARNING: a grasp frame turns" in out and "WARNING: the bending stress" in out
    rng = json.loads((tmp_path / "vertical" / "metrics.json").read_text())["model_range"]
    assert not rng["within"] and len(rng["warnings"]) == 2
    assert rng["grasp_rotation_max"] > rng["grasp_rotation_limit"]


def test_validate_says_so(tmp_path: Path) -> None:
    """``validate`` reports the range over its compared states and warns for the
    vertical plane (a config file with that gravity)."""
    data = _paper_flexible(VERTICAL)
    path = tmp_path / "vertical.yaml"
    path.write_text(yaml.safe_dump(data))
    rep = validate(path, tmp_path / "out", duration=0.02)
    assert rep.model_range is not None and not rep.model_range.within
    assert "WARNING: a grasp frame turns" in rep.summary()
    saved = json.loads((tmp_path / "out" / "validation.json").read_text())
    assert saved["model_range"]["within"] is False
