"""Read a rerun recording back, and the runs and hand-made results the recording tests use.

Shared by tests/app/test_recording*.py and test_cli_recording.py: rerun's own RRD
reader, chunk by chunk (no viewer).
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

import coopctl
from coopctl.config.loop_builder import run_closed_loop
from coopctl.config.mismatch import apply_mismatch
from coopctl.config.parsing import parse_config
from coopctl.config.system_builder import build_system
from coopctl.control.tick import TickStatus
from coopctl.model.equilibrium import static_equilibrium
from coopctl.sim.result import ClosedLoopResult, TickRecord
from tests.conftest import CONFIGS, config_dict, shipped, system_from

DURATION = 0.03  # 30 ticks at the configs' 1 kHz


@cache
def closed_loop(name: str) -> tuple[ClosedLoopResult, coopctl.CooperativeSystem]:
    """A short closed-loop run of a shipped config and its plant's model."""
    data = config_dict(name)
    data["run"] = {"duration": DURATION}
    cfg = parse_config(data)
    result = run_closed_loop(cfg, base_dir=CONFIGS)
    plant = build_system(apply_mismatch(cfg, cfg.plant.mismatch), CONFIGS)
    return result, plant


def flexible_result(ticks: int = 25, dt: float = 1e-3, deflection: float = 0.005,
                     static: bool = True, pose_error: tuple[float, float, float] = (0, 0, 0)
                     ) -> tuple[ClosedLoopResult, coopctl.CooperativeSystem]:
    """A result filled by hand from closed states (so the deformation is known exactly):
    the static deflection (or none) plus mode 1 vibrating at its frequency (peak node
    ``deflection`` [m]), the static deflection recorded as the rest shape.  With
    ``static``, paper_flexible in the benchmark's first, vertical plane (gravity [0,
    -9.81, 0]: the strip sags 37 mm; on its table it is straight at rest)."""
    if static:
        data = config_dict("paper_flexible")
        data["gravity"] = [0.0, -9.81, 0.0]
        system = system_from(data)
    else:
        system = shipped("paper_flexible")
    tau_g, st0 = static_equilibrium(system, system.nominal_pose)
    if not static:
        st0 = system.nominal_state
    pd0 = system.obj.node_translation_shapes[:, :, 0]  # type: ignore[attr-defined]
    amp = deflection / np.linalg.norm(pd0, axis=1).max()
    omega = float(system.obj.basis.omega[0])  # type: ignore[attr-defined]
    out = ClosedLoopResult()
    for i in range(ticks):
        t = i * dt
        q = st0.q_e.copy()
        qd = np.zeros_like(q)
        q[0] += amp * np.cos(omega * t)
        qd[0] = -amp * omega * np.sin(omega * t)
        st = system.state_at(system.nominal_pose, None, q, qd)
        k_ee = system.obj.stiffness  # type: ignore[attr-defined]
        out.append(TickRecord(
            t=t, pose_error=np.array(pose_error, float), tau=tau_g.copy(),
            internal_wrench=np.zeros(0),
            internal_demand=np.zeros(0), internal_wrench_estimate=np.zeros(0),
            status=TickStatus.OPTIMAL if i < ticks // 2 else TickStatus.RELAXED,
            qp_failure="", solve_time=1e-4, solve_cpu_time=1e-4, tick_time=1e-4,
            active_torque_limits=(), active_wrench_bounds=(), q_e=st.q_e.copy(),
            qd_e=st.qd_e.copy(), rotation=st.rotation.copy(), position=st.position.copy(),
            twist=st.twist.copy(), arm_q=st.arm_q,
            grasp_wrenches=system.direct_dynamics(st, tau_g).grasp_wrenches,
            elastic_energy=0.5 * float((q - st0.q_e) @ k_ee @ (q - st0.q_e) + qd @ qd),
            energy=system.energy(st), q_e_static=st0.q_e.copy()))
    out.dt = dt
    return out, system


def read_series(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every scalar series of a recording, read chunk by chunk with rerun's RRD reader:
    entity path -> (times [s], values), sorted by time."""
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        if chunk.is_static or "Scalars:scalars" not in batch.schema.names:
            continue
        times = batch.column("time").cast(pa.int64()).to_numpy() * 1e-9
        values = batch.column("Scalars:scalars").flatten().to_numpy()
        parts.setdefault(chunk.entity_path, []).append((times, values))
    out = {}
    for entity, pieces in parts.items():
        t = np.concatenate([p[0] for p in pieces])
        v = np.concatenate([p[1] for p in pieces])
        order = np.argsort(t, kind="stable")
        out[entity] = (t[order], v[order])
    return out


def read_entities(path: Path) -> set[str]:
    return set(RrdReader(path).store().schema().entity_paths())


def read_static(path: Path) -> dict[str, pa.RecordBatch]:
    """The static chunks of a recording, by entity path."""
    return {c.entity_path: c.to_record_batch() for c in RrdReader(path).stream() if c.is_static}


def scalar(static: dict[str, pa.RecordBatch], entity: str) -> float:
    return float(static[entity].column("Scalars:scalars").to_pylist()[0][0])


def text(static: dict[str, pa.RecordBatch], entity: str) -> str:
    return str(static[entity].column("TextDocument:text").to_pylist()[0][0])


def read_frames(path: Path, entity: str, column: str) -> tuple[np.ndarray, list[np.ndarray]]:
    """The time [s] and the (first) batch value of every frame of a scene entity."""
    chunks = [c.to_record_batch() for c in RrdReader(path).stream()
              if c.entity_path == entity and not c.is_static]
    times = np.concatenate([b.column("time").cast(pa.int64()).to_numpy() for b in chunks])
    values = [np.asarray(v[0], dtype=float) for b in chunks for v in b.column(column).to_pylist()]
    order = np.argsort(times, kind="stable")
    return times[order] * 1e-9, [values[i] for i in order]


def read_views(path: Path) -> dict[str, tuple[str, str]]:
    """The views of a recording's blueprint store: display name -> (view class, origin)."""
    reader = RrdReader(path)
    out: dict[str, tuple[str, str]] = {}
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            if "ViewBlueprint:display_name" not in batch.schema.names:
                continue
            for name, kind, origin in zip(batch.column("ViewBlueprint:display_name").to_pylist(),
                                          batch.column("ViewBlueprint:class_identifier").to_pylist(),
                                          batch.column("ViewBlueprint:space_origin").to_pylist(),
                                          strict=True):
                out[name[0]] = (kind[0], origin[0])
    return out
