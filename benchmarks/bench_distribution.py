"""Solve time of the torque-distribution QP: persistent warm-started solvers vs one-shot.

Run: ``.venv/bin/python benchmarks/bench_distribution.py`` (repository root).
paper_rigid and ur5_pair_rigid, a slow trajectory of states (consecutive QPs close,
as in a control loop), squeeze demand, torque limits active at times.  Per
solver: the median and 99th percentile of the solver call alone
(``DistributionResult.solve_time``) and of ``qpsolvers.solve_problem`` on the
same problems (one-shot: the problem is rebuilt every call).  ProxQP twice: in the
compiled core (ProxSuite's C++ solver built into ``coopctl.model._core``, the default on
the compiled backend) and through ProxSuite's Python binding (the Python backend's
persistent solver object, the same chunks and warm starts).
"""

from __future__ import annotations

import dataclasses
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import qpsolvers

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import coopctl  # noqa: E402
from coopctl.control.distribution import TorqueDistributor  # noqa: E402
from coopctl.control.distribution_qp import build_distribution  # noqa: E402
from coopctl.control.distribution_types import DistributionSettings  # noqa: E402


def main() -> None:
    """Print the table."""
    warnings.simplefilter("ignore")
    print("| config | solver | persistent median [us] | p99 [us] | one-shot qpsolvers median "
          "[us] | p99 [us] |")
    print("|---|---|---|---|---|---|")
    for name in ("paper_rigid", "ur5_pair_rigid"):
        system = coopctl.load_system(ROOT / "configs" / f"{name}.yaml")
        pose0 = system.nominal_pose
        states = []
        for k in range(300):
            s = 0.02 * np.sin(2 * np.pi * k / 300)
            if system.dim == 3:
                pose = pose0 + np.array([s, s, 2 * s])
            else:
                pose = np.array(pose0)
                pose[:3, 3] += s
            states.append(system.state_at(pose))
        hold = system.inverse_dynamics(states[0], np.zeros(system.dim))
        lim = np.abs(hold) + 40.0
        k_int = len(system.internal_basis(states[0]).names)
        demand = np.zeros(k_int)
        demand[0] = 100.0
        for solver, label, backend in (("proxqp", "proxqp, in the core", "compiled"),
                                       ("proxqp", "proxqp, Python binding", "python"),
                                       ("osqp", "osqp", "compiled")):
            settings = DistributionSettings(solver=solver, w_effort=1e-4, tau_min=-lim,
                                            tau_max=lim)
            model = system if backend == "compiled" else dataclasses.replace(system,
                                                                             backend=backend)
            dist = TorqueDistributor(model, settings)
            times, shots = [], []
            for st in states:
                seen = st if model is system else model.state_at(st.pose, warm_start=st.arm_q)
                res = dist.solve(seen, np.zeros(system.dim), demand)
                times.append(res.solve_time)
                prob = build_distribution(system, st, np.zeros(system.dim), demand, settings)
                t0 = time.perf_counter()
                qpsolvers.solve_problem(prob.to_qpsolvers(), solver=solver)
                shots.append(time.perf_counter() - t0)
            t, o = np.array(times[10:]) * 1e6, np.array(shots[10:]) * 1e6
            print(f"| {name} | {label} | {np.median(t):.1f} | {np.percentile(t, 99):.1f} | "
                  f"{np.median(o):.1f} | {np.percentile(o, 99):.1f} |")


if __name__ == "__main__":
    main()
