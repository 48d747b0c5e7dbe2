"""Shared fixtures: the shipped configs as systems, and random closed states."""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import settings

import coopctl

# CI runs the property tests on a fixed, derandomised sequence of examples, so a
# landing run cannot fail on a draw no developer has seen; locally they explore.
settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"


def config_dict(name: str) -> dict[str, Any]:
    """The raw YAML mapping of a shipped config (a fresh copy)."""
    with (CONFIGS / f"{name}.yaml").open() as fh:
        return copy.deepcopy(yaml.safe_load(fh))


def system_from(data: dict[str, Any]) -> coopctl.CooperativeSystem:
    """Build a system from a (possibly edited) config mapping."""
    return coopctl.build_system(coopctl.parse_config(data), CONFIGS)


_CACHE: dict[str, coopctl.CooperativeSystem] = {}


def shipped(name: str) -> coopctl.CooperativeSystem:
    """A shipped config's system, built once per session."""
    if name not in _CACHE:
        _CACHE[name] = coopctl.load_system(CONFIGS / f"{name}.yaml")
    return _CACHE[name]


def backend_pair(name: str) -> tuple[coopctl.CooperativeSystem, coopctl.CooperativeSystem]:
    """A shipped config's system on the compiled backend and on the Python one."""
    import dataclasses

    system = shipped(name)
    fast = dataclasses.replace(system, backend="compiled")
    ref = dataclasses.replace(system, backend="python")
    assert fast.uses_compiled and not ref.uses_compiled
    return fast, ref


def skip_without_the_core() -> None:
    """Skip, saying why, after an install with COOPCTL_CORE=OFF; any other missing core
    fails the caller's test (the README's install builds it)."""
    from coopctl.model import compiled

    if compiled.core_status()[0] is None and compiled.core_disabled():
        pytest.skip("installed with -C cmake.define.COOPCTL_CORE=OFF: no compiled core")


def random_pose(system: coopctl.CooperativeSystem, rng: np.random.Generator,
                scale: float = 1.0) -> np.ndarray:
    """A pose near the nominal one: +-3 cm and +-0.15 rad (times ``scale``)."""
    if system.dim == 3:
        return np.asarray(system.nominal_pose + scale * rng.uniform(
            [-0.03, -0.03, -0.15], [0.03, 0.03, 0.15]))
    import pinocchio as pin

    out = np.array(system.nominal_pose, dtype=float)
    out[:3, 3] += scale * rng.uniform(-0.03, 0.03, 3)
    out[:3, :3] = out[:3, :3] @ pin.exp3(scale * rng.uniform(-0.15, 0.15, 3))
    return out


def random_state(system: coopctl.CooperativeSystem, rng: np.random.Generator,
                 speed: float = 0.5) -> coopctl.SystemState:
    """A random closed state: pose near nominal, random twist, and for deformable
    objects an elastic state with equal energy in every mode (about 1e-3 of the
    lowest mass-normalised coordinate, i.e. ~1 mm on the strip, and a rate of
    ~1e-3 omega_1 per mode), as a vibrating body has, rather than the same
    amplitude on 8 kHz modes as on 44 Hz ones."""
    twist = speed * rng.normal(size=system.dim)
    n = system.n_elastic
    q_e = qd_e = None
    if n:
        omega = system.obj.basis.omega  # type: ignore[attr-defined]
        q_e = 1e-3 * omega[0] / omega * rng.normal(size=n)
        qd_e = 1e-3 * omega[0] * rng.normal(size=n)
    return system.state_at(random_pose(system, rng), twist, q_e, qd_e)


def arm_powers(system: coopctl.CooperativeSystem, state: coopctl.SystemState,
               joint_accelerations: tuple[np.ndarray, ...]) -> list[float]:
    """d/dt (kinetic + potential energy) of each arm: qd . rnea(q, qd, qdd), an identity
    of Pinocchio's own terms (skew symmetry of Mdot - 2C), independent of coopctl."""
    import pinocchio as pin

    out = []
    for k, arm in enumerate(system.arms):
        data = arm.model.createData()
        tq = pin.rnea(arm.model, data, state.arm_q[k], state.arm_qd[k], joint_accelerations[k])
        out.append(float(state.arm_qd[k] @ tq))
    return out


@pytest.fixture(params=["paper_rigid", "ur5_pair_rigid"])
def rigid_system(request: pytest.FixtureRequest) -> coopctl.CooperativeSystem:
    """Both rigid-object configs of the core issue."""
    return shipped(request.param)
