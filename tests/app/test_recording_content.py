"""What a recording says about itself (issue 20): its blueprint, the scene's rate, the
magnification, the force arrows' scale, the reference ghost, the modal energies, a
partial run's status and the UR5 arms' meshes, each read back from the ``.rrd``."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from coopctl.app.modal_energy import modal_energies
from coopctl.app.recording import write_recording
from coopctl.app.recording_blueprint import VIEW_NAMES
from coopctl.app.recording_options import RecordingOptions, urdf_files
from coopctl.app.recording_series import actuated_joints
from coopctl.config.parsing import parse_config
from coopctl.errors import ConfigError
from tests.app.recording_reader import (
    closed_loop,
    flexible_result,
    read_entities,
    read_frames,
    read_series,
    read_static,
    read_views,
    scalar,
    text,
)
from tests.conftest import CONFIGS, config_dict

POSE_ERROR = (0.01, -0.02, 0.05)  # reference minus pose: 10 mm, -20 mm, 50 mrad


def test_a_flexible_recording_opens_with_its_layout_and_says_how_it_draws(
        tmp_path: Path) -> None:
    """paper_flexible, a hand-made 0.3 s result (its first mode, 44.3 Hz, vibrating 5 mm
    about the straight rest shape; the pose 10 mm, -20 mm, 50 mrad off the reference):

    - the blueprint store holds the 3-D scene and the pose error, energy (log10) and
      arm 1's torque views (arm 2 is passive: no torque view; no internal wrench);
    - the automatic scene rate is 500 Hz (>= 8 x 44.3 Hz in whole ticks), its frames
      2 ms apart (the last tick added), the low-pass at 125 Hz, all stated in /info
      and /scene/scales;
    - the force arrows' scale is 25 % of the strip's 0.6 m over the 95th percentile of
      the drawn grasp-force norms, and /info says so;
    - the ghost is the rest shape at the reference pose (p + e_p, exp(e_w) R)."""
    result, system = flexible_result(ticks=300, static=False, pose_error=POSE_ERROR)
    path = write_recording(result, system, tmp_path / "flex.rrd")
    views = read_views(path)
    assert views[VIEW_NAMES["scene"]] == ("3D", "/scene")
    assert views[VIEW_NAMES["energy"]] == ("TimeSeries", "/modes/log10_energy")
    assert views[VIEW_NAMES["position"]] == ("TimeSeries", "/pose_error")
    assert views["Torques arm1 [N m]"] == ("TimeSeries", "/torque/arm1")
    assert not any(name.startswith("Torques arm2") for name in views)
    assert VIEW_NAMES["internal"] not in views
    static = read_static(path)
    info = text(static, "/info")
    assert scalar(static, "/scene/scales/rate") == 500.0
    assert scalar(static, "/scene/scales/cutoff") == 125.0
    assert "scene at 500 Hz (one frame every 2 ticks of the 1000 Hz loop; automatic" in info
    assert "low-pass filtered at 125 Hz" in info
    times, _ = read_frames(path, "/scene/object/shape", "LineStrips3D:strips")
    np.testing.assert_allclose(np.diff(times[:-1]), 2e-3, atol=1e-9)
    assert times[-1] == pytest.approx(0.299, abs=1e-9)  # the last tick is always drawn
    # Forces: the drawn frames' grasp forces (planar: fx, fy), both grasps.
    forces = np.array([[w[:2] for w in result.grasp_wrenches[int(round(t / 1e-3))]]
                       for t in times])
    p95 = float(np.percentile(np.linalg.norm(forces, axis=-1), 95.0))
    assert scalar(static, "/scene/scales/force") == pytest.approx(0.25 * 0.6 / p95, rel=1e-9)
    assert f"95th percentile of the drawn grasp-force norms, {p95:.4g} N" in info
    _, ghosts = read_frames(path, "/scene/reference/ghost", "LineStrips3D:strips")
    x = system.obj.rest_nodes  # type: ignore[attr-defined]
    r_ref = pin.exp3(np.array([0.0, 0.0, POSE_ERROR[2]])) @ result.rotation[0]
    p_ref = result.position[0] + np.array([POSE_ERROR[0], POSE_ERROR[1], 0.0])
    np.testing.assert_allclose(ghosts[0], p_ref + x @ r_ref.T, atol=1e-6)  # float32 storage
    assert {"/scene/reference/ghost", "/scene/reference/frame"} <= read_entities(path)


def test_the_modal_energies_sum_to_the_vibration_energy(tmp_path: Path) -> None:
    """paper_flexible hand-made (mode q_0 alone vibrating): the per-mode energies about the
    rest shape sum to the result's vibration energy (1e-9: the eigen-split's
    round-off); mode q_0 holds it all; /modes/log10_energy/total is its log10, the 1 %
    line log10 of 1 % of the first tick's, and the mode series are named with the
    mode's own frequency (44.3 Hz)."""
    result, system = flexible_result(ticks=40, static=True)
    q, qd, rest = (np.asarray(getattr(result, n)) for n in ("q_e", "qd_e", "q_e_static"))
    modes = modal_energies(system, q, qd, rest)
    energy = np.asarray(result.elastic_energy)
    np.testing.assert_allclose(modes.energy.sum(axis=1), energy, rtol=1e-9)
    np.testing.assert_allclose(modes.energy[:, 0], energy, rtol=1e-9)
    assert modes.frequency[0] == pytest.approx(44.305, abs=1e-3)
    path = write_recording(result, system, tmp_path / "e.rrd")
    series = read_series(path)
    np.testing.assert_allclose(series["/modes/log10_energy/total"][1], np.log10(energy),
                               rtol=1e-12)
    np.testing.assert_allclose(series["/modes/log10_energy/one_percent"][1],
                               np.log10(0.01 * energy[0]), rtol=1e-12)
    np.testing.assert_allclose(series["/modes/log10_energy/q_0"][1], np.log10(energy),
                               rtol=1e-9)
    name = read_static(path)["/modes/log10_energy/q_0"].column(
        "SeriesLines:names").to_pylist()[0][0]
    assert name == "q_0 (44.31 Hz)"


def test_a_partial_recording_says_it_is_partial(tmp_path: Path) -> None:
    """A run stopped by SIGINT after 12 ticks: /run/complete is 0, /run/status says
    "complete: false" and the reason, /info that it is a partial recording, where its
    last tick is, and the reason."""
    result, system = flexible_result(ticks=12)
    stopped = dataclasses.replace(result, complete=False,
                                  stop_reason="interrupted: SIGINT at t = 0.011 s")
    path = write_recording(stopped, system, tmp_path / "partial.rrd")
    static = read_static(path)
    assert scalar(static, "/run/complete") == 0.0
    status = text(static, "/run/status")
    assert status.startswith("complete: false\n\nstop reason: interrupted: SIGINT at t = "
                             "0.011 s (the recording holds the ticks so far)")
    info = text(static, "/info")
    assert ("**complete: false** (a partial recording: the run stopped early, its last tick "
            "at t = 0.011 s); stop reason: interrupted: SIGINT at t = 0.011 s") in info
    complete = write_recording(result, system, tmp_path / "complete.rrd")
    assert scalar(read_static(complete), "/run/complete") == 1.0


def test_the_ur5_arms_are_drawn_with_their_urdf_meshes(tmp_path: Path) -> None:
    """ur5_pair_rigid, 30 ticks, its URDF files given: 7 meshes per arm (the links'
    collision .stl: the visual .dae is a format rerun does not read), each a static
    Asset3D placed at each frame where the arm's FK puts its link (to float32 storage,
    1e-6 m); without the files the arms are lines and /info says why."""
    result, system = closed_loop("ur5_pair_rigid")
    cfg = parse_config(config_dict("ur5_pair_rigid"))
    path = write_recording(result, system, tmp_path / "ur5.rrd",
                           options=RecordingOptions(arm_urdfs=urdf_files(cfg, CONFIGS)))
    static = read_static(path)
    for arm in ("left", "right"):
        meshes = sorted(e for e in static if e.startswith(f"/scene/arms/{arm}/meshes/"))
        assert len(meshes) == 7, meshes
        assert all("Asset3D:blob" in static[m].schema.names for m in meshes)
    info = text(static, "/info")
    assert "arm `left`: 7 links drawn with their URDF collision meshes (the visual meshes " \
           "are .dae" in info
    shoulder = next(e for e in static if e.startswith("/scene/arms/right/meshes/shoulder_link"))
    _, translations = read_frames(path, shoulder, "Transform3D:translation")
    arm = system.arms[1]
    data = arm.model.createData()
    pin.framesForwardKinematics(arm.model, data, np.asarray(result.arm_q[0][1]))
    link = data.oMf[arm.model.getFrameId("shoulder_link")].translation
    np.testing.assert_allclose(translations[0], link, atol=1e-6)
    lines = write_recording(result, system, tmp_path / "lines.rrd")
    assert "arm `left`: lines" in text(read_static(lines), "/info")
    assert not any("/meshes/" in e for e in read_entities(lines))


@pytest.mark.parametrize(("field", "value"), [("scene_rate", 0.0), ("magnify", -1.0),
                                              ("scene_rate", float("inf")),
                                              ("magnify", float("nan"))])
def test_bad_options_are_named_config_errors(field: str, value: float) -> None:
    """A rate or magnification not a finite number above 0 names its option."""
    with pytest.raises(ConfigError, match="must be a finite number above 0") as exc:
        RecordingOptions(**{field: value})  # type: ignore[arg-type]
    assert exc.value.field == {"scene_rate": "--scene-rate", "magnify": "--magnify"}[field]


def _poisoned(result: Any, first: int) -> Any:
    """``result`` with every tick from ``first`` on diverged: NaN elastic coordinates and
    infinite grasp forces."""
    out = dataclasses.replace(result, records=list(result.records))
    for i in range(first, len(out.records)):
        r = out.records[i]
        out.records[i] = dataclasses.replace(
            r, q_e=np.full_like(r.q_e, np.nan),
            grasp_wrenches=tuple(np.full_like(w, np.inf) for w in r.grasp_wrenches))
    return out


def test_non_finite_ticks_do_not_poison_the_scales(tmp_path: Path) -> None:
    """paper_flexible hand-made, 40 ticks, ticks 30 on diverged (NaN q_e, infinite grasp
    forces), every tick drawn (a 1 kHz scene): the magnification and the force scale
    are finite and equal to those of the 30 finite ticks alone (exactly: the filter
    runs on the finite prefix, the peak and the percentile take the finite values);
    /info says from when the scene is drawn unfiltered.  Infinite torque limits are no
    limits: no limit series (as torques.png), finite ones logged."""
    result, system = flexible_result(ticks=40, static=True)
    options = RecordingOptions(scene_rate=1000.0)
    bad = write_recording(_poisoned(result, 30), system, tmp_path / "bad.rrd",
                          options=options)
    head = dataclasses.replace(result, records=list(result.records[:30]))
    good = write_recording(head, system, tmp_path / "good.rrd", options=options)
    got, want = read_static(bad), read_static(good)
    for name in ("deformation", "force"):
        value = scalar(got, f"/scene/scales/{name}")
        assert np.isfinite(value) and value > 0.0
        assert value == scalar(want, f"/scene/scales/{name}")
    assert scalar(got, "/scene/scales/deformation") > 1.0
    info = text(got, "/info")
    assert "the ticks from t = 0.03 s on (the first with a non-finite elastic " \
           "coordinate) are drawn unfiltered" in info
    assert "drawn unfiltered" not in text(want, "/info")
    a = system.n_actuated
    lim = np.full(a, 200.0)
    lim[0] = np.inf
    path = write_recording(result, system, tmp_path / "lim.rrd", (-lim, lim))
    limits = {e for e in read_series(path) if e.startswith("/torque/")
              and e.rsplit("/", 1)[-1] in ("min", "max")}
    assert len(limits) == 2 * (a - 1)
    arm, joint = actuated_joints(system)[0]
    assert not {f"/torque/{arm}/{joint}/min", f"/torque/{arm}/{joint}/max"} & limits
    assert f"/torque/{arm}/{joint}" in read_series(path)
