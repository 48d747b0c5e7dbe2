"""A short closed-loop run from Python: paper_rigid's move, 0.4 s.

Shows `coopctl.load_config` / `coopctl.parse_config` (the config as a mapping, two
keys changed: the minimum-jerk move shortened to 0.3 s, the run to 0.4 s) and
`coopctl.run_closed_loop` (plant, controller with the QP distribution, reference),
then the metrics of the run (`coopctl.run_experiment` writes the same into a run
folder, as `coopctl run` does).  Takes about 4 s (up to 8 s on a loaded 2-core machine:
importing python-control, for the LQR design, is much of it).
Run: .venv/bin/python examples/closed_loop_run.py
"""

from pathlib import Path

import numpy as np

import coopctl

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

data = coopctl.load_config(CONFIGS / "paper_rigid.yaml").model_dump()
data["reference"]["duration"] = 0.3               # 0.1 m / 0.1 rad in 0.3 s
data["run"]["duration"] = 0.4
result = coopctl.run_closed_loop(coopctl.parse_config(data), CONFIGS)
m = result.metrics()
print("ticks", m["ticks"])
print("pose_rms [m, m, rad]", np.array2string(np.asarray(m["pose_rms"]), precision=3))
print("pose_max [m, m, rad]", np.array2string(np.asarray(m["pose_max"]), precision=3))
print("internal_error_final [N, N, N m]",
      np.array2string(np.asarray(m["internal_error_final"]), precision=3))
print("qp_status", m["qp_status"])
