"""The rerun recording of a closed-loop run: entity paths, values read back with rerun's
own readers, the deformed shape, and the atomic write."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

import coopctl
from coopctl.app.recording import STATUS_CODES, write_recording
from coopctl.app.recording_options import RecordingOptions
from coopctl.app.recording_rate import lowpass
from coopctl.config.loop_builder import run_closed_loop
from coopctl.config.mismatch import apply_mismatch
from coopctl.config.parsing import parse_config
from coopctl.config.system_builder import build_system
from coopctl.errors import DimensionError
from coopctl.sim.result import ClosedLoopResult
from tests.app.recording_reader import (
    closed_loop,
    flexible_result,
    read_entities,
    read_frames,
    read_series,
    read_static,
    scalar,
    text,
)
from tests.conftest import CONFIGS, config_dict, shipped

SCENE = {"/scene/object/shape", "/scene/object/nodes", "/scene/object/frame", "/scene/scales",
         "/scene/scales/deformation", "/scene/scales/force"}


def _scene_entities(system: coopctl.CooperativeSystem) -> set[str]:
    out = set(SCENE)
    for arm in system.arms:
        out |= {f"/scene/arms/{arm.name}/links", f"/scene/arms/{arm.name}/joints",
                f"/scene/grasps/{arm.name}/frame", f"/scene/grasps/{arm.name}/force"}
    return out


def test_rigid_recording_holds_the_documented_series(tmp_path: Path) -> None:
    """paper_rigid, 30 ticks: every documented entity exists, and the internal wrenches,
    demands, torques, limits, pose errors, solve times and status codes read back equal
    to the result's arrays (float64 series; times to the nanosecond)."""
    result, system = closed_loop("paper_rigid")
    lo, hi = -300.0 * np.ones(system.n_actuated), 300.0 * np.ones(system.n_actuated)
    path = write_recording(result, system, tmp_path / "run.rrd", tau_limits=(lo, hi))
    assert path == tmp_path / "run.rrd" and path.stat().st_size > 0
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]  # no temporary left
    series = read_series(path)
    t = np.asarray(result.t)
    names = system.internal_basis(system.nominal_state).names
    assert names == ("squeeze", "shear", "bending")
    y, y_d = np.asarray(result.internal_wrench), np.asarray(result.internal_demand)
    for j, name in enumerate(names):
        for kind, ref in (("actual", y[:, j]), ("demand", y_d[:, j])):
            times, values = series[f"/internal/{name}/{kind}"]
            np.testing.assert_allclose(times, t, rtol=0, atol=1e-9)
            np.testing.assert_array_equal(values.astype(np.float32), ref.astype(np.float32))
            np.testing.assert_allclose(values, ref, rtol=1e-12, atol=0)
    tau = np.asarray(result.tau)
    col = 0
    for arm in system.arms:
        for joint in arm.joint_names:
            base = f"/torque/{arm.name}/{joint}"
            np.testing.assert_allclose(series[base][1], tau[:, col], rtol=1e-12)
            np.testing.assert_array_equal(series[f"{base}/min"][1], lo[col])
            np.testing.assert_array_equal(series[f"{base}/max"][1], hi[col])
            col += 1
    err = np.asarray(result.pose_error)
    for j, name in enumerate(("x", "y", "theta")):
        np.testing.assert_allclose(series[f"/pose_error/{name}"][1], err[:, j], rtol=1e-12)
    np.testing.assert_allclose(series["/qp/solve_time"][1], result.solve_time, rtol=1e-12)
    np.testing.assert_array_equal(series["/qp/status"][1],
                                  [STATUS_CODES[s] for s in result.status])
    np.testing.assert_allclose(series["/energy/total"][1], result.energy, rtol=1e-12)
    assert not any(e.startswith("/modes/") for e in series)  # a rigid object has no modes
    entities = read_entities(path)
    assert _scene_entities(system) <= entities
    assert {"/info", "/qp/status_codes", "/qp/events", "/scene"} <= entities


def test_articulated_recording_holds_the_modes(tmp_path: Path) -> None:
    """paper_articulated, 30 ticks: /modes/q_0..q_2 and the elastic energy equal the
    result's (as float32 and to 1e-12), no internal-wrench series, the scene exists."""
    result, system = closed_loop("paper_articulated")
    path = write_recording(result, system, tmp_path / "art.rrd")
    series = read_series(path)
    q = np.asarray(result.q_e)
    assert q.shape == (len(result.t), 3)
    for j in range(3):
        values = series[f"/modes/q_{j}"][1]
        np.testing.assert_array_equal(values.astype(np.float32), q[:, j].astype(np.float32))
        np.testing.assert_allclose(values, q[:, j], rtol=1e-12, atol=0)
    np.testing.assert_allclose(series["/modes/elastic_energy"][1], result.elastic_energy,
                               rtol=1e-12)
    assert "/modes/q_3" not in series
    assert not any(e.startswith("/internal/") for e in series)
    assert _scene_entities(system) | {"/scene/object/rest"} <= read_entities(path)


def test_spatial_recording_names_six_pose_errors(tmp_path: Path) -> None:
    """ur5_pair_rigid (spatial): pose errors x, y, z, rx, ry, rz and the six internal
    directions by name."""
    result, system = closed_loop("ur5_pair_rigid")
    path = write_recording(result, system, tmp_path / "ur5.rrd")
    series = read_series(path)
    err = np.asarray(result.pose_error)
    for j, name in enumerate(("x", "y", "z", "rx", "ry", "rz")):
        np.testing.assert_allclose(series[f"/pose_error/{name}"][1], err[:, j], rtol=1e-12)
    y = np.asarray(result.internal_wrench)
    for j, name in enumerate(system.internal_basis(system.nominal_state).names):
        np.testing.assert_allclose(series[f"/internal/{name}/actual"][1], y[:, j], rtol=1e-12)
    assert _scene_entities(system) <= read_entities(path)


@pytest.mark.parametrize(("sag", "deflection"), [(True, 0.005), (False, 1e-4)])
def test_flexible_scene_magnifies_the_vibration_about_the_rest_shape(
        tmp_path: Path, sag: bool, deflection: float) -> None:
    """paper_flexible, a hand-made result (mode 1 vibrating about the static deflection,
    with gravity in the plane or not): the 22 modal series equal q_e; the scene at the
    given 500 Hz draws every 2nd tick; the strip at each frame is p + R (X + Phi_d (q_s +
    s (q_f - q_s))) (float32), q_f the elastic coordinates low-passed at 125 Hz, q_s the
    rest shape; the default s shows the largest drawn vibration as 5 % of
    the strip's length, whatever the 37 mm sag (before issue 20 it was x1 with the sag:
    the 5 mm vibration drawn at its size); the rest shape is the sag, unmagnified; arm
    strips end at the grasp frames; the status log has a line at the first tick and at
    the change."""
    result, system = flexible_result(deflection=deflection, static=sag)
    path = write_recording(result, system, tmp_path / "flex.rrd",
                           options=RecordingOptions(scene_rate=500.0))
    series = read_series(path)
    q = np.asarray(result.q_e)
    for j in range(system.n_elastic):
        np.testing.assert_array_equal(series[f"/modes/q_{j}"][1].astype(np.float32),
                                      q[:, j].astype(np.float32))
    static = read_static(path)
    scale = scalar(static, "/scene/scales/deformation")
    assert scalar(static, "/scene/scales/rate") == 500.0
    assert scalar(static, "/scene/scales/cutoff") == 125.0
    times, strips = read_frames(path, "/scene/object/shape", "LineStrips3D:strips")
    np.testing.assert_allclose(times, np.arange(0, 25, 2) * 1e-3, atol=1e-9)
    _, rests = read_frames(path, "/scene/object/rest", "LineStrips3D:strips")
    obj = system.obj
    x = obj.rest_nodes  # type: ignore[attr-defined]
    pd = obj.node_translation_shapes  # type: ignore[attr-defined]
    q_s = np.asarray(result.q_e_static)
    q_f = lowpass(q, 1000.0, 125.0)
    size = float(np.linalg.norm(x.max(axis=0) - x.min(axis=0)))
    peak = 0.0
    for tt, strip, rest in zip(times, strips, rests, strict=True):
        i = int(round(tt / 1e-3))
        u = np.einsum("kaj,j->ka", pd, q_f[i] - q_s[i])
        peak = max(peak, float(np.linalg.norm(u, axis=1).max()))
        u_s = np.einsum("kaj,j->ka", pd, q_s[i])
        want = result.position[i] + (x + u_s + scale * u) @ result.rotation[i].T
        np.testing.assert_allclose(strip, want.astype(np.float32), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(rest, result.position[i] + (x + u_s) @ result.rotation[i].T,
                                   atol=1e-6)
    assert scale == pytest.approx(0.05 * size / peak, rel=1e-9)
    # Measured: x6.0002 for the 5 mm vibration, x300.01 for the 0.1 mm one: the 44.3 Hz
    # cosine passes the 125 Hz low-pass to 4e-5 of its peak (4.99982 mm drawn).  rel
    # 1e-4: the filter's effect on the peak is 4e-5; the figure is deterministic.
    assert scale == pytest.approx(6.0 if sag else 300.0, rel=1e-4)
    info = text(static, "/info")
    assert f"magnified x{scale:.4g}" in info and "`q_e_static`" in info
    label = static["/scene/object/shape"].column("LineStrips3D:labels").to_pylist()[0][0]
    assert label == f"vibration x{scale:.4g} about the rest shape"
    # Each arm's strip ends at its grasp frame, which sits on the (unscaled) node.
    _, arm_strips = read_frames(path, "/scene/arms/arm1/links", "LineStrips3D:strips")
    assert arm_strips[0].shape == (5, 3)  # base, 3 joints, grasp frame
    g = system.grasps[0]
    node = result.position[0] + result.rotation[0] @ (x[g.node] + pd[g.node] @ q[0])
    np.testing.assert_allclose(arm_strips[0][-1], node, atol=1e-6)
    events = [c.to_record_batch() for c in RrdReader(path).stream()
              if c.entity_path == "/qp/events"]
    texts = [s for b in events for s in b.column("TextLog:text").flatten().to_pylist()]
    assert len(texts) == 2 and "relaxed" in texts[1]
    assert _scene_entities(system) | {"/scene/object/rest"} <= read_entities(path)


def test_explicit_scales_are_used_and_logged(tmp_path: Path) -> None:
    """A given magnification and force scale are logged as given (and said so in the
    info), and the force arrows are the grasp forces times the force scale (world axes,
    at the grasp point)."""
    result, system = flexible_result(ticks=3)
    path = write_recording(result, system, tmp_path / "s.rrd",
                           options=RecordingOptions(magnify=7.0, force_scale=0.01))
    store = RrdReader(path).stream().collect()
    df = store.reader(index=None, contents="/scene/scales/**") if _has_datafusion() else None
    static = read_static(path)
    assert scalar(static, "/scene/scales/deformation") == 7.0
    assert scalar(static, "/scene/scales/force") == 0.01
    assert "magnified x7 (given)" in text(static, "/info")
    assert "force arrows: 0.01 m/N (given)" in text(static, "/info")
    if df is not None:
        row = df.to_arrow_table().to_pylist()[0]
        assert row["/scene/scales/deformation:Scalars:scalars"] == [7.0]
    _, arrows = read_frames(path, "/scene/grasps/arm1/force", "Arrows3D:vectors")
    f = result.grasp_wrenches[0][0]  # planar grasp: (fx, fy, mz), world axes
    np.testing.assert_allclose(arrows[0], 0.01 * np.array([f[0], f[1], 0.0]), rtol=1e-6,
                               atol=1e-9)


def _has_datafusion() -> bool:
    try:
        import datafusion  # noqa: F401
    except ImportError:
        return False
    return True


def test_dataframe_reader_reads_the_internal_wrenches(tmp_path: Path) -> None:
    """rerun's dataframe reader (ChunkStore.reader, needs datafusion: rerun-sdk[catalog])
    on the "time" index returns the same internal wrenches, one row per tick."""
    import datafusion  # noqa: F401  (a test dependency: the dataframe reader needs it)
    result, system = closed_loop("paper_rigid")
    path = write_recording(result, system, tmp_path / "run.rrd")
    store = RrdReader(path).stream().collect()
    table = store.reader(index="time", contents="/internal/**").to_arrow_table()
    assert table.num_rows == len(result.t)
    y = np.asarray(result.internal_wrench)
    order = np.argsort(table.column("time").cast(pa.int64()).to_numpy())
    for j, name in enumerate(("squeeze", "shear", "bending")):
        col = table.column(f"/internal/{name}/actual:Scalars:scalars").to_pylist()
        got = np.array([v[0] for v in col])[order]
        np.testing.assert_array_equal(got.astype(np.float32), y[:, j].astype(np.float32))


def test_an_empty_result_writes_the_static_entities(tmp_path: Path) -> None:
    """No tick: a valid file with the summary, the status table and the scales only."""
    system = shipped("paper_flexible")
    path = write_recording(ClosedLoopResult(), system, tmp_path / "empty.rrd")
    entities = read_entities(path)
    assert {"/info", "/qp/status_codes", "/scene/scales"} <= entities
    assert not read_series(path)


class _ShortStatus(ClosedLoopResult):
    """A result whose status list lacks the last tick."""

    @property
    def status(self) -> list[coopctl.TickStatus]:
        return super().status[:-1]


def test_a_failed_write_leaves_nothing(tmp_path: Path) -> None:
    """A result that does not match the system raises before anything is renamed: no
    target file, no temporary file, and an existing file is left as it was."""
    result, system = closed_loop("paper_rigid")
    target = tmp_path / "run.rrd"
    target.write_bytes(b"old")
    bad = dataclasses.replace(result, records=[dataclasses.replace(r, tau=np.zeros(2))
                                               for r in result.records])
    with pytest.raises(DimensionError):
        write_recording(bad, system, target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]
    # A ClosedLoopResult's series always have one length (a record a tick): a result
    # type whose lists differ stands in for "any result with the same per-tick lists".
    short = _ShortStatus(records=list(result.records))
    with pytest.raises(coopctl.ModelError, match="ticks"):
        write_recording(short, system, tmp_path / "short.rrd")
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]


def test_flexible_run_statuses_have_fixed_codes(tmp_path: Path) -> None:
    """A real paper_flexible closed loop (cell sensors: joint loop, observer and LQR, 20
    ticks): every tick's status is "lqg", recorded as code 6 whatever else the run
    holds; without the LQR, "pd", 4."""
    for with_lqr, code in ((True, 6.0), (False, 4.0)):
        data = config_dict("paper_flexible")
        data["run"] = {"duration": 0.02}
        if not with_lqr:
            del data["controller"]["lqr"]
        cfg = parse_config(data)
        result = run_closed_loop(cfg, base_dir=CONFIGS)
        plant = build_system(apply_mismatch(cfg, cfg.plant.mismatch), CONFIGS)
        path = write_recording(result, plant, tmp_path / f"flex-{with_lqr}.rrd")
        _, values = read_series(path)["/qp/status"]
        assert values.size == 20 and np.all(values == code)
    assert STATUS_CODES["pd"] == 4 and STATUS_CODES["lqr"] == 5 and STATUS_CODES["lqg"] == 6
