"""Cost growth: plant step and control tick against the number of modes and of arms.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_growth.py``
(repository root).

* Modes: paper_flexible with its plant's free-free basis at N = 4, 10, 22, 40 and 80
  modes (``object.modes.count``; the shipped controller keeps its own 4 Craig-Bampton
  coordinates).  The plant step is :func:`bench_plant.plant_rtf`'s (from the static
  equilibrium under a smooth torque, ``--duration`` simulated seconds, median of
  ``--repeats`` runs); the tick is the median of ``ClosedLoopResult.tick_time`` over a
  closed-loop run of ``--duration`` on the cell's sensors (the first 10 ticks left out).
* Arms: three_arm_spatial (3 arms, weld grasps) against the same config with arm 3 and
  its grasp removed (2 arms: the per-arm lists cut to two arms, the squeeze demand
  between arms 1 and 2 kept); the step as above; the tick on the plant's state (the
  rigid QP case, the ``oracle`` sensor set: the spatial cell's sensor pose estimate
  is not what this compares).

Each backend in the same run.  The fitted exponent ``p`` of ``cost ~ n^p`` is the
least-squares slope of log(cost) against log(n).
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
from benchmarks.bench_plant import plant_rtf  # noqa: E402

MODES = (4, 10, 22, 40, 80)


def _step_us(cfg: dict, backend: str, duration: float, repeats: int) -> float:
    system = coopctl.build_system(coopctl.parse_config({**cfg, "backend": backend}),
                                  ROOT / "configs")
    rtf, _ = plant_rtf(system, duration, 1e-3, repeats)
    return 1e-3 / rtf * 1e6


def _tick_us(cfg: dict, backend: str, duration: float, sensors: str | None) -> float:
    c = copy.deepcopy(cfg)
    c["backend"] = backend
    c["run"]["duration"] = duration
    if sensors is not None:
        c.setdefault("plant", {})["sensors"] = {"set": sensors}
    res = coopctl.run_closed_loop(coopctl.parse_config(c), ROOT / "configs")
    return float(np.median(np.asarray(res.tick_time[10:])) * 1e6)


def _slope(n: list[float], cost: list[float]) -> float:
    return float(np.polyfit(np.log(n), np.log(cost), 1)[0])


def main() -> None:
    """Print the two tables."""
    warnings.simplefilter("ignore")
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=0.2)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    base = yaml.safe_load((ROOT / "configs" / "paper_flexible.yaml").read_text())
    rows: dict[str, dict[str, list[float]]] = {}
    for backend in ("compiled", "python"):
        steps, ticks = [], []
        for n in MODES:
            cfg = copy.deepcopy(base)
            cfg["object"]["modes"]["count"] = n
            steps.append(_step_us(cfg, backend, args.duration, args.repeats))
            ticks.append(_tick_us(cfg, backend, args.duration, None))
        rows[backend] = {"step": steps, "tick": ticks}
    print("| paper_flexible, plant modes N | " + " | ".join(str(n) for n in MODES)
          + " | exponent |")
    print("|---|" + "---|" * (len(MODES) + 1))
    for backend, r in rows.items():
        for what in ("step", "tick"):
            print(f"| {what} [us], {backend} | " + " | ".join(f"{v:.0f}" for v in r[what])
                  + f" | {_slope(list(MODES), r[what]):.2f} |")

    three = yaml.safe_load((ROOT / "configs" / "three_arm_spatial.yaml").read_text())
    two = copy.deepcopy(three)
    two["arms"] = two["arms"][:2]
    two["grasps"] = [g for g in two["grasps"] if g["arm"] != three["arms"][2]["name"]]
    # The per-arm lists for two arms: 12 torque limits, 6 internal wrenches (the
    # squeeze between arms 1 and 2 first), two grasp offsets of the plant's mismatch.
    dist = two["controller"]["distribution"]
    dist["tau_limit"] = dist["tau_limit"][:12]
    two["controller"]["internal_demand"] = [20.0] + [0.0] * 5
    two["plant"]["mismatch"]["grasp_offsets"] = two["plant"]["mismatch"]["grasp_offsets"][:2]
    print("\n| three_arm_spatial, arms | 2 | 3 | exponent |")
    print("|---|---|---|---|")
    for backend in ("compiled", "python"):
        for what in ("step", "tick"):
            vals = [(_step_us(c, backend, args.duration, args.repeats) if what == "step"
                     else _tick_us(c, backend, args.duration, "oracle")) for c in (two, three)]
            print(f"| {what} [us], {backend} | {vals[0]:.0f} | {vals[1]:.0f} | "
                  f"{_slope([2, 3], vals):.2f} |")


if __name__ == "__main__":
    main()
