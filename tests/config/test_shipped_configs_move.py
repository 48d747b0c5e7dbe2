"""Every shipped config shows what it is for (issue 20): in the first 0.1 s of its run
each pose error component and each actuated joint's torque has content far above
round-off.

Before issue 20 the UR5 configs and three_arm_spatial held a perfect model: pose errors
of 1e-14 to 1e-18 m or rad and torques flat to 1e-10 N m.  Today the UR5 configs move
their object with a squeeze against a plant that differs from the model (mismatch, or
an initial kick for the beams), three_arm_spatial lifts and turns its disc against a
plant 10 % heavier with 2-3 mm grasp offsets, and the paper configs (the paper's
benchmark, unchanged) move against their own models' dynamics.
"""

from __future__ import annotations

import numpy as np
import pytest

from coopctl.config.loop_builder import run_closed_loop
from coopctl.config.parsing import parse_config
from tests.conftest import CONFIGS, config_dict

#: [s]: long enough for every component to move, short for the suite (0.5-1.5 s each).
DURATION = 0.1

#: Pose error [m or rad] and torque span [N m] below which a component is round-off
#: (the perfect-model holds measured 1e-14 to 1e-18 m and 9e-11 N m): the floor every
#: config must clear, 1e5 and 1e7 above those figures.
POSE_FLOOR, TORQUE_FLOOR = 1e-9, 1e-3

#: Measured over the first 0.1 s: each config's smallest peak |pose error component|
#: [m or rad] (which one) and smallest joint torque span max - min [N m] (which joint),
#: then its largest of each.
#:
#: ======================  ==================  ==================  =========  ==========
#: config                  smallest |e|        smallest span       largest e  largest span
#: ======================  ==================  ==================  =========  ==========
#: paper_rigid             1.65e-6 m (y)       2.18 N m (arm1 q3)  2.62e-5    10.1
#: paper_articulated       2.36e-5 rad (th)    47.3 N m (arm2 q2)  2.52e-5    281
#: paper_flexible          2.52e-3 m (x)       81.2 N m (arm1 q1)  2.82e-2    214
#: three_arm_spatial       1.52e-5 m (y)       5.20e-3 (arm3 q6)   3.87e-4    1.73
#: ur5_pair_rigid          2.24e-6 rad (rx)    6.76e-3 (q6 each)   3.85e-4    2.77
#: ur5_pair_beam           3.08e-5 rad (rx)    0.460 (left q6)     3.37e-4    10.1
#: ur5_pair_beam_lift      1.37e-5 rad (rx)    0.279 (right q6)    4.23e-4    5.37
#: ======================  ==================  ==================  =========  ==========
#:
#: paper_flexible's passive arm 2 has no actuated joint (3 torques).  three_arm_spatial
#: before its mismatch: x, y, rx, ry errors of 3e-17 and its wrists' last joints
#: spanning 5e-7 N m.  Asserted per config: above half the smallest measured figure
#: (a margin for the solvers' tolerances across platforms; a lost mismatch or a model
#: plant falls by 1e5 or more) and above the floors.
SMALLEST: dict[str, tuple[float, float]] = {
    "paper_rigid": (1.65e-6, 2.18),
    "paper_articulated": (2.36e-5, 47.3),
    "paper_flexible": (2.52e-3, 81.2),
    "three_arm_spatial": (1.52e-5, 5.20e-3),
    "ur5_pair_rigid": (2.24e-6, 6.76e-3),
    "ur5_pair_beam": (3.08e-5, 0.460),
    "ur5_pair_beam_lift": (1.37e-5, 0.279),
}


def test_every_shipped_config_is_measured_here() -> None:
    """The table covers configs/*.yaml, no more, no less."""
    assert sorted(SMALLEST) == sorted(p.stem for p in CONFIGS.glob("*.yaml"))


@pytest.mark.parametrize("name", sorted(SMALLEST))
def test_every_pose_component_and_joint_torque_moves(name: str) -> None:
    """The first :data:`DURATION` s: every pose error component's peak |error| and every
    actuated joint's torque span above half its :data:`SMALLEST` figure and above the
    round-off floors."""
    data = config_dict(name)
    data["run"] = {"duration": DURATION}
    result = run_closed_loop(parse_config(data), base_dir=CONFIGS)
    assert result.complete, result.stop_reason
    peak = np.abs(np.asarray(result.pose_error)).max(axis=0)
    tau = np.asarray(result.tau)
    span = tau.max(axis=0) - tau.min(axis=0)
    pose_min, span_min = SMALLEST[name]
    print(name, "pose", peak, "span", span)
    assert peak.shape == (3 if name.startswith("paper_") else 6,)
    assert peak.min() > max(POSE_FLOOR, 0.5 * pose_min), peak
    assert span.min() > max(TORQUE_FLOOR, 0.5 * span_min), span
