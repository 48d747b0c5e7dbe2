"""Real-time factor of the plant at dt = 1 ms.

Run: ``.venv/bin/python benchmarks/bench_plant.py`` (repository root).
Each case starts at its static equilibrium and is driven by a smooth torque
around the holding torque for ``--duration`` simulated seconds; the figure is
the median over ``--repeats`` runs of simulated seconds per wall second, with
the mean number of Newton iterations (model evaluations) a step.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import coopctl  # noqa: E402
from coopctl.plant import Plant, run, static_equilibrium  # noqa: E402


def plant_rtf(system: coopctl.CooperativeSystem, duration: float, dt: float,
              repeats: int) -> tuple[float, float]:
    """Median real-time factor and Newton iterations a step of the plant.

    From the static equilibrium, driven by a smooth torque around the holding
    torque (``amp sin(6 pi t)``, amp from +2 to -2 N m over the actuated joints).
    Also used by bench_mujoco.py, so both peers are measured the same way.
    """
    tau_g, state = static_equilibrium(system, system.nominal_pose)
    amp = np.linspace(1.0, -1.0, system.n_actuated) * 2.0
    rtf, iters = [], []
    for _ in range(repeats):
        plant = Plant(system, state)
        t0 = time.perf_counter()
        traj = run(plant, lambda t, st, a=amp, g=tau_g: g + a * np.sin(6 * np.pi * t),
                   duration, dt)
        rtf.append(duration / (time.perf_counter() - t0))
        iters.append(float(np.mean(traj.newton_iterations[1:])))
    return statistics.median(rtf), statistics.median(iters)


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=0.5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--dt", type=float, default=1e-3)
    args = parser.parse_args()
    print("| config | N | real-time factor | wall time per step [us] | Newton iterations a step |")
    print("|---|---|---|---|---|")
    for name in ("paper_rigid", "paper_flexible", "paper_articulated", "ur5_pair_beam"):
        system = coopctl.load_system(ROOT / "configs" / f"{name}.yaml")
        r, it = plant_rtf(system, args.duration, args.dt, args.repeats)
        print(f"| {name} | {system.n_elastic} | {r:.2f} | {args.dt / r * 1e6:.0f} | "
              f"{it:.1f} |")


if __name__ == "__main__":
    main()
