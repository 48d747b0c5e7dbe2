"""Time of one control tick (model update, tasks, QP or square inverse) in closed loop.

Run: ``.venv/bin/python benchmarks/bench_control.py`` (repository root).
Each config's own controller, reference and run sections, run for ``--duration``
simulated seconds at 1 kHz (paper_flexible: 22-mode plant, 4-coordinate controller,
with and without its LQR); per solver the median and 99th percentile of
``Controller.update`` as measured by ``close_loop``.  The QP alone, persistent
against one-shot qpsolvers, is in ``bench_distribution.py``.
"""

from __future__ import annotations

import argparse
import copy
import sys
import warnings
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import coopctl  # noqa: E402


def main() -> None:
    """Print the table."""
    warnings.simplefilter("ignore")
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=0.5)
    args = parser.parse_args()
    print("| config | solver | tick median [us] | tick p99 [us] | QP median [us] |")
    print("|---|---|---|---|---|")
    for name, solvers in (("paper_rigid", ("proxqp", "osqp")),
                          ("paper_articulated", ("square inverse",)),
                          ("paper_flexible", ("joint PD + LQR", "joint PD")),
                          ("ur5_pair_rigid", ("proxqp",)),
                          ("ur5_pair_beam", ("joint PD",))):
        base = yaml.safe_load((ROOT / "configs" / f"{name}.yaml").read_text())
        for solver in solvers:
            cfg = copy.deepcopy(base)
            cfg["run"]["duration"] = args.duration
            if solver in ("proxqp", "osqp"):
                cfg["controller"]["distribution"]["solver"] = solver
            if solver == "joint PD":
                cfg["controller"].pop("lqr", None)
            res = coopctl.run_closed_loop(coopctl.parse_config(cfg), ROOT / "configs")
            tick = np.asarray(res.tick_time[10:]) * 1e6
            qp = np.asarray(res.solve_time[10:]) * 1e6
            print(f"| {name} | {solver} | {np.median(tick):.0f} | {np.percentile(tick, 99):.0f} "
                  f"| {np.median(qp):.0f} |")


if __name__ == "__main__":
    main()
