"""The flexible class's observer on strain gauges (issue 16's last sensor), paper_flexible.

A cell of encoders and three strain gauges on the strip's top fibre, at its interior
nodes 10, 20 and 30 (x = -0.15, 0, 0.15 m), and no wrist force/torque sensor: the
observer is designed on it, the loop closed.  Oracles: the strain map of
:mod:`coopctl.model.objects.strain` (tested against closed-form fields) for the
readings' rows, and the default F/T cell's figure for the decay.
"""

from __future__ import annotations

import copy
from functools import cache
from typing import Any

import numpy as np
import pytest

from coopctl.config.loop_builder import (
    ClosedLoopSetup,
    build_closed_loop,
    linearize_sensed_loop,
    run_closed_loop,
)
from coopctl.config.parsing import parse_config
from coopctl.control.flexible_controller import FlexibleController
from coopctl.control.readings import Readings
from coopctl.errors import ConfigError
from coopctl.model.objects.strain import object_strain_rows
from coopctl.sim.metrics import settling_time
from tests.conftest import CONFIGS, config_dict

pytestmark = pytest.mark.numeric

GAUGES = [10, 20, 30]


def _config(gauges: dict[str, Any], duration: float = 1.0) -> Any:
    """paper_flexible with the encoders, ``gauges`` and no wrist F/T, for ``duration``."""
    data = copy.deepcopy(config_dict("paper_flexible"))
    data["plant"]["sensors"] = {"set": "cell", "force_torque": None, "strain_gauges": gauges}
    data["run"]["duration"] = duration
    return parse_config(data)


@cache
def _setup() -> ClosedLoopSetup:
    return build_closed_loop(_config({"nodes": GAUGES}), CONFIGS)


def _controller() -> FlexibleController:
    ctrl = _setup().controller
    assert isinstance(ctrl, FlexibleController)
    return ctrl


def test_strain_rows_of_the_observer_and_of_the_plant() -> None:
    """The observer's readings are the 6 encoders then the 3 gauges; the gauges' rows of
    its measurement map are the controller's strain rows ``S_c`` (its own FE and its 4
    Craig-Bampton shapes) on the q_e columns and zero elsewhere; the sensed linear loop's
    plant readings are ``S_p`` on the plant's 22 modes.  Central differences of a map
    linear in q_e: 1e-6 relative (measured 0 and 1.2e-16)."""
    c = _controller()
    spec, dp = c.sensing, c.design_point
    assert spec is not None and dp.sensed is not None
    assert spec.strain_nodes == tuple(GAUGES) and not any(spec.ft_grasps)
    assert spec.strain_std == pytest.approx(1e-6, rel=1e-4)   # noise and the 6e-9 count
    k = dp.sensed.kalman
    d, n = c.system.dim, c.system.n_elastic
    rows = k.C[6:9, :k.n_state]
    s_c = object_strain_rows(c.system.obj, GAUGES)
    scale = np.abs(s_c).max()
    np.testing.assert_allclose(rows[:, d:d + n], s_c, rtol=0, atol=1e-6 * scale)
    assert np.abs(np.delete(rows, np.s_[d:d + n], axis=1)).max() <= 1e-6 * scale
    loop = linearize_sensed_loop(_setup())
    psys = _setup().plant.system
    s_p = object_strain_rows(psys.obj, GAUGES)
    assert s_p.shape == (3, 22)
    np.testing.assert_allclose(loop.plant.C_y[6:9, d:d + 22], s_p, rtol=0,
                               atol=1e-6 * np.abs(s_p).max())
    others = np.delete(loop.plant.C_y[6:9], np.s_[d:d + 22], axis=1)
    assert np.abs(others).max() <= 1e-6 * np.abs(s_p).max()
    # The linear loop with every plant mode is stable (measured 0.999802 on the exact
    # step, 0.999970 on the simulator's midpoint step, with the observer's default
    # strain model floor of 1e-5; 0.999572 without the floor, as the F/T cell's).
    assert loop.spectral_radius < 1.0


def test_gauges_alone_damp_the_strip_close_to_the_wrist_sensors() -> None:
    """Must-show 1's run on encoders and three gauges, no wrist F/T: the observer is
    accepted (estimation error map's largest pole below 0.99), the run completes, and
    the vibration energy is at 1 % of its start from 0.467 s (measured, with the
    observer's default strain model floor ``strain_model_std`` = 1e-5; 0.509 s without
    it), against 0.436 s on the default cell's wrist F/T sensors (the README's figure,
    same 1 s run, limits and gains).  Bounds: the decay below 0.6 s, within 1.3 x the
    F/T cell's (measured 1.07 x)."""
    kalman = _controller().design_point.sensed
    assert kalman is not None
    assert np.abs(kalman.kalman.error_poles).max() < 0.99
    res = run_closed_loop(_config({"nodes": GAUGES}), CONFIGS)
    assert res.complete and res.sensors == "cell"
    decay = settling_time(np.asarray(res.t), np.asarray(res.elastic_energy), 0.01)
    assert decay is not None and decay < 0.6 and decay < 1.3 * 0.436, decay


def test_gauges_must_share_the_encoders_delay_and_rate() -> None:
    """The observer fuses readings of one instant: gauges 2 ms late with the encoders 1 ms
    late are refused at build, naming the gauges' delay."""
    with pytest.raises(ConfigError) as info:
        build_closed_loop(_config({"nodes": GAUGES, "delay": 2e-3}), CONFIGS)
    assert info.value.field == "plant.sensors.strain_gauges.delay"
    with pytest.raises(ConfigError) as info:
        build_closed_loop(_config({"nodes": GAUGES, "rate": 500.0}), CONFIGS)
    assert info.value.field == "plant.sensors.strain_gauges.delay"


def test_observer_vector_reads_the_gauges_after_the_encoders() -> None:
    """SensedLoop.vector's fast path equals MeasurementSpec.vector: encoders, then the
    strains; readings without the gauges are refused naming them."""
    c = _controller()
    assert c.sensed is not None and c.sensing is not None
    plant = _setup().plant
    r = plant.read()
    assert r.strains is not None and r.strains.shape == (3,)
    fast, slow = c.sensed.vector(r), c.sensing.vector(r)
    np.testing.assert_array_equal(fast, slow)
    np.testing.assert_array_equal(fast[6:], r.strains)
    bare = Readings(r.t, r.joint_positions, r.joint_time, r.wrist_wrenches, r.wrench_time)
    with pytest.raises(ConfigError) as info:
        c.sensed.vector(bare)
    assert info.value.field == "plant.sensors.strain_gauges"
