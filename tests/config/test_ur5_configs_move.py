"""The UR5 configs show what they are for (issue 20): each moves its object against a
plant that differs from the model, so its pose error and torques have content far
above round-off (before: 1e-14 m pose errors and torques flat to 1e-10 N m)."""

from __future__ import annotations

import numpy as np
import pytest

from coopctl.config.loop_builder import run_closed_loop
from coopctl.config.parsing import parse_config
from tests.conftest import CONFIGS, config_dict


@pytest.mark.parametrize("name", ["ur5_pair_rigid", "ur5_pair_beam", "ur5_pair_beam_lift"])
def test_every_pose_component_and_joint_torque_moves(name: str) -> None:
    """The first 0.1 s: every pose error component peaks above 1e-6 m or rad and every
    joint's torque spans more than 1e-3 N m.

    Measured (smallest component / joint): ur5_pair_rigid 2.2e-6 rad (rx) and
    6.8e-3 N m (its 10 % heavier box moved with a 30 N squeeze), ur5_pair_beam 3.1e-5
    rad and 0.46 N m, ur5_pair_beam_lift 1.4e-5 rad and 0.28 N m (both beams kicked at
    the start and 5 % / 2 % off the model); before issue 20, 2.4e-15 m and 9e-11 N m.
    The bounds sit below the smallest measured figure by 2.2x and 6.8x, and 1e8 above
    round-off."""
    data = config_dict(name)
    data["run"] = {"duration": 0.1}
    result = run_closed_loop(parse_config(data), base_dir=CONFIGS)
    assert result.complete, result.stop_reason
    peak = np.abs(np.asarray(result.pose_error)).max(axis=0)
    tau = np.asarray(result.tau)
    assert peak.shape == (6,) and peak.min() > 1e-6, peak
    assert (tau.max(axis=0) - tau.min(axis=0)).min() > 1e-3
