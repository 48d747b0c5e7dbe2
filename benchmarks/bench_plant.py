"""Real-time factor of the plant at dt = 1 ms.

Run: ``.venv/bin/python benchmarks/bench_plant.py`` (repository root).
Every case runs on both model backends in the same run (``backend: compiled``, the C++
core of docs/compiled-core.md, and ``backend: python``).  Each case starts at its
static equilibrium and is driven by a smooth torque around the holding torque for
``--duration`` simulated seconds; the figure is the median over ``--repeats`` runs of
simulated seconds per wall second, with the mean number of Newton iterations (model
evaluations) a step.

``--breakdown`` also prints what one step is made of, measured in the same run:
the Pinocchio calls of the arms alone (:func:`coopctl.arm_terms` on every arm:
what stays when coopctl's own assembly is gone), the closed-chain state (grasp IK of
the arms, ``state_at``), one model evaluation on it (``terms``) and the energy
check, each at the equilibrium, and the whole step under the smooth torque (median
over repeated calls).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import coopctl  # noqa: E402
from benchmarks._timing import median_us  # noqa: E402
from coopctl.model.equilibrium import static_equilibrium  # noqa: E402
from coopctl.sim.plant import Plant, run  # noqa: E402


def _smooth_torque(system: coopctl.CooperativeSystem, tau_g: np.ndarray
                   ) -> Callable[[float], np.ndarray]:
    """``tau_g + amp sin(6 pi t)`` [N m], amp from +2 to -2 N m over the actuated joints."""
    amp = np.linspace(1.0, -1.0, system.n_actuated) * 2.0
    return lambda t: tau_g + amp * np.sin(6 * np.pi * t)


def plant_rtf(system: coopctl.CooperativeSystem, duration: float, dt: float,
              repeats: int) -> tuple[float, float]:
    """Median real-time factor and Newton iterations a step of the plant.

    From the static equilibrium, driven by a smooth torque around the holding
    torque (``amp sin(6 pi t)``, amp from +2 to -2 N m over the actuated joints).
    Also used by bench_mujoco.py, so both peers are measured the same way.
    """
    tau_g, state = static_equilibrium(system, system.nominal_pose)
    torque = _smooth_torque(system, tau_g)
    rtf, iters = [], []
    for _ in range(repeats):
        plant = Plant(system, state)
        t0 = time.perf_counter()
        traj = run(plant, lambda t, st: torque(t), duration, dt)
        rtf.append(duration / (time.perf_counter() - t0))
        iters.append(float(np.mean(traj.newton_iterations[1:])))
    return statistics.median(rtf), statistics.median(iters)


def step_breakdown(system: coopctl.CooperativeSystem, number: int = 200,
                   repeats: int = 5) -> dict[str, float]:
    """Wall time [us] of the parts of one plant step (at the static equilibrium) and of
    the step under :func:`plant_rtf`'s torque (at rest a step needs only 1 iteration)."""
    tau_g, state = static_equilibrium(system, system.nominal_pose)
    torque = _smooth_torque(system, tau_g)

    def pinocchio_calls() -> None:
        for k, arm in enumerate(system.arms):
            coopctl.arm_terms(arm, state.arm_q[k], state.arm_qd[k])

    def closed_state() -> coopctl.SystemState:
        return system.state_at(state.pose, state.twist, state.q_e, state.qd_e,
                               warm_start=state.arm_q)

    plant = Plant(system, state)
    # As in a step: terms on a state from state_at, which reuses its grasp maps.
    closed = closed_state()
    return {
        "pinocchio": median_us(pinocchio_calls, number, repeats),
        "state_at": median_us(closed_state, number, repeats),
        "terms": median_us(lambda: system.terms(closed), number, repeats),
        "energy": median_us(lambda: system.energy(state), number, repeats),
        # 0.5 s in all, as plant_rtf (open loop, ur5_pair_beam nears a singularity by 1 s).
        "step": median_us(lambda: plant.step(torque(plant.t), 1e-3), 100, 5),
    }


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=0.5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--dt", type=float, default=1e-3)
    parser.add_argument("--breakdown", action="store_true",
                        help="also time the parts of one step")
    args = parser.parse_args()
    names = ("paper_rigid", "paper_flexible", "paper_articulated", "ur5_pair_beam")
    print("| config | N | backend | real-time factor | wall time per step [us] "
          "| Newton iterations a step |")
    print("|---|---|---|---|---|---|")
    loaded = {name: coopctl.load_system(ROOT / "configs" / f"{name}.yaml") for name in names}
    systems = {(name, backend): dataclasses.replace(system, backend=backend)
               for name, system in loaded.items() for backend in ("compiled", "python")}
    for (name, backend), system in systems.items():
        r, it = plant_rtf(system, args.duration, args.dt, args.repeats)
        print(f"| {name} | {system.n_elastic} | {backend} | {r:.2f} | "
              f"{args.dt / r * 1e6:.0f} | {it:.1f} |")
    if not args.breakdown:
        return
    print("\n| config | backend | Pinocchio calls of the arms [us] | state_at [us] "
          "| terms [us] | energy [us] | step [us] |")
    print("|---|---|---|---|---|---|---|")
    for (name, backend), system in systems.items():
        b = step_breakdown(system)
        print(f"| {name} | {backend} | {b['pinocchio']:.1f} | {b['state_at']:.0f} "
              f"| {b['terms']:.0f} | {b['energy']:.0f} | {b['step']:.0f} |")


if __name__ == "__main__":
    main()
