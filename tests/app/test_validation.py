"""``coopctl validate``: the paper's validation study against independent references.

Error bounds.  Along the trajectory both sides solve linear systems in double
precision with backward-stable factorisations (coopctl: Cholesky of M_sys; the
references: LU of a KKT matrix), at the same states and torques.  Their
relative forward errors are then about ``eps cond``, with the condition number
of coopctl's system matrix M_sys (reported as ``condition_number``) the one that
matters (the KKT matrix embeds the same closed-chain inertia).  A modelling
error (a missing term, a wrong inertia, sign or frame) shows at O(1) relative,
or at the relative size of the term, 1e-6 or more at these speeds.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from matplotlib.image import imread

import coopctl
from coopctl.app.cli import main
from coopctl.app.validation import ValidationReport, validate
from coopctl.testing.floating import FloatingReference
from tests.conftest import CONFIGS, config_dict, shipped

EPS = float(np.finfo(float).eps)


def _cli(name: str, out: Path, duration: float) -> dict:
    assert main(["validate", str(CONFIGS / f"{name}.yaml"), "--out", str(out),
                 "--duration", str(duration)]) == 0
    return json.loads((out / "validation.json").read_text())


def _check_png(path: Path) -> None:
    assert path.is_file() and path.stat().st_size > 20_000
    img = imread(path)
    assert img.shape[0] >= 400 and img.shape[1] >= 600
    assert float(np.std(img[..., :3])) > 0.05  # a drawn plot, not a blank canvas
    assert len(np.unique(img[..., :3].reshape(-1, 3), axis=0)) > 50


@pytest.mark.slow
def test_validate_rigid_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """paper_rigid: acceleration relative error norm below 1e-8 (the brief's bound;
    cond(M_sys) ~ 4 here, so round-off is ~1e-15)."""
    rep = _cli("paper_rigid", tmp_path / "rigid", 0.3)
    assert "object_acceleration" in capsys.readouterr().out
    assert rep["samples"] == 31 and rep["complete"]
    acc = rep["errors"]["object_acceleration"]
    assert acc["max_rel"] < 1e-8
    assert rep["errors"]["grasp_wrenches"]["max_rel"] < 1e-8
    assert acc["scale"] > 0.1  # the motion is excited, not at rest
    assert rep["closure_residual"] < 1e-10
    assert set(rep["plots"]) == {"object_acceleration.png", "grasp_wrenches.png"}
    for name in rep["plots"]:
        _check_png(tmp_path / "rigid" / name)
    # A second validation into the same folder is refused; the first one stays.
    before = (tmp_path / "rigid" / "validation.json").read_bytes()
    assert main(["validate", str(CONFIGS / "paper_rigid.yaml"), "--out",
                 str(tmp_path / "rigid"), "--duration", "0.05"]) == 2
    assert "exists and is not empty" in capsys.readouterr().err
    assert (tmp_path / "rigid" / "validation.json").read_bytes() == before


@pytest.mark.slow
def test_validate_articulated(tmp_path: Path) -> None:
    """paper_articulated: every quantity's relative error <= 1e-10, and <= 100 eps cond.

    cond(M_sys) <= ~7e2 along this motion (eps cond ~ 2e-13, measured errors
    ~1e-12: the per-sample relative error of the smaller components); 1e-10
    leaves two orders of magnitude for round-off and still catches any
    modelling error, which the O(1e-5) relative error of a missing q_e-dependent
    gravity term, say, would show.  The 100 covers the dimension-dependent
    constant of the solves' error bounds (9 unknowns here).
    """
    out = tmp_path / "art"
    rep = validate(CONFIGS / "paper_articulated.yaml", out, duration=0.3)
    assert isinstance(rep, ValidationReport) and rep.complete and rep.samples == 31
    assert set(rep.errors) == {"object_acceleration", "elastic_acceleration", "grasp_wrenches"}
    bound = 100 * EPS * rep.condition_number
    for name, err in rep.errors.items():
        assert err.max_rel < 1e-10, name
        assert err.max_rel < bound, name
    assert rep.errors["elastic_acceleration"].scale > 0.1  # modes excited
    assert rep.closure_residual < 1e-12 and rep.basis_mismatch < 1e-12
    _check_png(out / "elastic_acceleration.png")


@pytest.mark.slow
def test_validate_flexible_cli(tmp_path: Path) -> None:
    """paper_flexible (22 modes, arm 2 passive): relative errors <= 100 eps cond(M_sys).

    Here M_sys is ill-conditioned by physics (cond ~1e8: the mass-normalised
    modes of a 0.7 kg strip next to 5-20 kg links), so eps cond ~ 2e-8 and the
    measured errors are ~1e-9 (object acceleration) and ~1e-10 (modes): 8.6e-10
    and 1.6e-10 at most on the default and the Prescott OpenBLAS kernels.  The bound
    is eps cond itself (~2e-8, 24x above the measured errors), well under the 1e-6 or
    more a modelling error shows.  The reference's modes match coopctl's up to
    round-off of two eigensolvers: the basis mismatch (largest entry of
    Phi_ref T - Phi) measured 3.2e-11, 2.6e-11 and 5.1e-11 on the default, Prescott
    and SandyBridge kernels, 2e-13 of the largest entry of Phi (258, a rotation DOF
    of the 0.7 kg strip); asserted below 1e-12 of it (2.6e-10, 5x), as the closure
    residual (measured 2.8e-12) below 1e-10.  Short run (0.15 s), since the 22-mode
    plant steps slowly.
    """
    rep = _cli("paper_flexible", tmp_path / "flex", 0.15)
    assert rep["samples"] == 16 and rep["complete"]
    bound = EPS * rep["condition_number"]
    assert 1e-10 < bound < 1e-6
    for name in ("object_acceleration", "elastic_acceleration", "grasp_wrenches"):
        assert rep["errors"][name]["max_rel"] < bound, name
    assert rep["errors"]["elastic_acceleration"]["scale"] > 1.0  # the plant vibrates
    phi = shipped("paper_flexible").obj.basis.phi  # type: ignore[attr-defined]
    assert rep["closure_residual"] < 1e-10
    assert rep["basis_mismatch"] < 1e-12 * np.abs(phi).max()
    assert rep["eps_cond"] == pytest.approx(EPS * rep["condition_number"])
    _check_png(tmp_path / "flex" / "elastic_acceleration.png")


@pytest.mark.parametrize("name", ["paper_flexible", "paper_articulated"])
def test_floating_reference_builds_the_same_object(name: str) -> None:
    """The reference's own FE matrices and frequencies equal coopctl's (1e-12 relative)."""
    system = shipped(name)
    ref = FloatingReference(config_dict(name))
    fe = system.obj.fe  # type: ignore[attr-defined]
    np.testing.assert_allclose(ref.mass, fe.mass, atol=1e-12 * np.abs(fe.mass).max())
    np.testing.assert_allclose(ref.stiffness, fe.stiffness,
                               atol=1e-12 * np.abs(fe.stiffness).max())
    omega = system.obj.basis.omega  # type: ignore[attr-defined]
    np.testing.assert_allclose(ref.omega, omega, rtol=1e-9)


def test_validate_refuses_spatial_deformable(tmp_path: Path) -> None:
    with pytest.raises(coopctl.ModelError, match="planar"):
        validate(CONFIGS / "ur5_pair_beam.yaml", tmp_path)


def test_validate_bad_duration(tmp_path: Path) -> None:
    with pytest.raises(coopctl.ConfigError, match="duration"):
        validate(CONFIGS / "paper_rigid.yaml", tmp_path, duration=0.0)


def test_validate_urdf_arm_without_package(tmp_path: Path) -> None:
    """The closed-chain reference loads URDF arms from a package only: a URDF given by
    path used to leak the reference's KeyError('package')."""
    from importlib import metadata

    cfg = config_dict("ur5_pair_rigid")
    for arm in cfg["arms"]:
        pkg, rel = arm["urdf"]["package"], arm["urdf"]["path"]
        arm["urdf"] = {"path": str(metadata.distribution(pkg).locate_file(
            f"cmeel.prefix/share/{pkg}/{rel}"))}
    path = tmp_path / "local_urdf.yaml"
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(coopctl.ConfigError,
                       match=r"arms\[0\]\.urdf\.package: the independent reference loads URDF "
                             r"arms from an installed package only"):
        validate(path, tmp_path / "out", duration=0.01)


def test_validate_invalid_yaml(tmp_path: Path) -> None:
    """validate read the raw config with an unguarded yaml.safe_load."""
    path = tmp_path / "bad.yaml"
    path.write_text("name: [x\n")
    with pytest.raises(coopctl.ConfigError, match=r"bad\.yaml: not valid YAML at line 2"):
        validate(path, tmp_path / "out")
