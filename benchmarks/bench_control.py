"""Time of one control tick (estimation or observer, tasks, QP or square inverse).

Run: ``.venv/bin/python benchmarks/bench_control.py`` (repository root).
Each config's own controller, reference and run sections, run for ``--duration``
simulated seconds at 1 kHz (paper_flexible: 22-mode plant, 4-coordinate controller);
per case the median and 99th percentile of the controller's tick
(``Controller.sense`` on a cell's sensors, ``Controller.update`` on the oracle's
state) as ``close_loop`` measures it: the simulated sensors' own work is not in it.
Beside each case on the cell's sensors, the same controller on the plant's state.
The QP alone, persistent against one-shot qpsolvers, is in ``bench_distribution.py``.

Two figures a case: "in the loop", each tick timed between plant steps in one process
(the simulation's work evicts the controller's code and data from the caches), and
"alone", a fresh controller of the same config fed the run's own readings and
references back to back, as a controller running on its own core would see them: the
same ticks, bit for bit the same torques (checked; a QP capped at one period's CPU
time may differ, and the table says so), warm caches.  The oracle cases have no
"alone" figure: their states belong to the run's own model.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import coopctl  # noqa: E402

#: (config, label, changes): each config as shipped (the paper cases on the cell's
#: sensors) and beside it the same controller on the plant's own state (the oracle set:
#: no observer, no estimation, the fastest law a user could pick instead).
CASES: tuple[tuple[str, str, dict[str, object]], ...] = (
    ("paper_rigid", "cell, ProxQP", {}),
    ("paper_rigid", "oracle, ProxQP", {"sensors": "oracle"}),
    ("paper_rigid", "cell, OSQP", {"solver": "osqp"}),
    ("paper_articulated", "cell, square inverse", {}),
    ("paper_articulated", "oracle, square inverse", {"sensors": "oracle"}),
    ("paper_flexible", "cell, joint loop + observer + LQR", {}),
    ("paper_flexible", "oracle, joint PD + LQR", {"sensors": "oracle"}),
    ("paper_flexible", "cell, joint loop (observer running)", {"lqr": None}),
    ("ur5_pair_rigid", "cell, ProxQP", {"sensors": "cell"}),
    ("ur5_pair_beam", "cell, joint loop + observer", {"sensors": "cell"}),
    ("ur5_pair_beam", "oracle, joint PD", {}),
)


def _config(name: str, changes: dict[str, object], duration: float,
            backend: str) -> dict[str, object]:
    cfg = yaml.safe_load((ROOT / "configs" / f"{name}.yaml").read_text())
    cfg["run"]["duration"] = duration
    cfg["backend"] = backend
    if "solver" in changes:
        cfg["controller"]["distribution"]["solver"] = changes["solver"]
    if "lqr" in changes:
        cfg["controller"].pop("lqr", None)
    if "sensors" in changes:
        cfg.setdefault("plant", {})["sensors"] = {"set": changes["sensors"]}
    return cfg


def _alone(cfg: dict[str, object]) -> tuple[np.ndarray, bool]:
    """Return a run's ticks timed alone [s] and whether they gave the run's torques.

    The run is closed once, keeping every tick's input; a fresh controller of the same
    config then takes those inputs back to back, each tick timed.
    """
    from coopctl.config.loop_builder import build_closed_loop
    from coopctl.sim import loop

    inputs: list[tuple[str, float, object, object]] = []
    torques: list[np.ndarray] = []
    tick = loop._tick

    def keep(plant, controller, project, t, ref):  # type: ignore[no-untyped-def]
        if plant.sensors.kind != "oracle":
            readings = plant.read()
            inputs.append(("sense", t, readings, ref))
            t0 = time.perf_counter()
            res = controller.sense(t, readings, ref)
        else:   # as loop._tick does, the projection on the controller's modes timed too
            seen = plant.observed_state(controller.reads_joints and project is None)
            t0 = time.perf_counter()
            if project is not None:
                seen = project(seen, controller.reads_joints)
            res = controller.update(t, seen, ref)
            inputs.append(("update", t, seen, ref))
        torques.append(res.tau.copy())
        return res, time.perf_counter() - t0

    parsed = coopctl.parse_config(cfg)
    # The loop's own tick function, wrapped to keep its inputs (a benchmark's liberty).
    loop._tick = keep  # type: ignore[assignment]
    try:
        coopctl.run_closed_loop(parsed, ROOT / "configs")
    finally:
        loop._tick = tick  # type: ignore[assignment]
    controller = build_closed_loop(parsed, ROOT / "configs").controller
    times = np.zeros(len(inputs))
    same = True
    for k, (how, t, seen, ref) in enumerate(inputs):
        t0 = time.perf_counter()
        res = getattr(controller, how)(t, seen, ref)
        times[k] = time.perf_counter() - t0
        same = same and bool(np.array_equal(res.tau, torques[k]))
    return times, same


def main() -> None:
    """Print the table."""
    warnings.simplefilter("ignore")
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=0.5)
    parser.add_argument("--backend", default="compiled", choices=("compiled", "python"),
                        help="the model's backend (docs/compiled-core.md)")
    args = parser.parse_args()
    print(f"backend: {args.backend}\n")
    print("| config | sensors, law | in the loop: median [us] | p99 [us] "
          "| alone: median [us] | p99 [us] | ticks |")
    print("|---|---|---|---|---|---|---|")
    for name, label, changes in CASES:
        cfg = _config(name, changes, args.duration, args.backend)
        res = coopctl.run_closed_loop(coopctl.parse_config(cfg), ROOT / "configs")
        tick = np.asarray(res.tick_time[10:]) * 1e6
        stopped = "" if res.complete else f" (stopped: {str(res.stop_reason)[:40]})"
        if res.sensors == "oracle":   # its states are the run's own model's: not replayed
            print(f"| {name} | {label} | {np.median(tick):.0f} | "
                  f"{np.percentile(tick, 99):.0f} | n/a | n/a | {len(res.t)}{stopped} |")
            continue
        alone, same = _alone(cfg)
        alone = alone[10:] * 1e6
        # A QP capped at one period's CPU time gives other torques on another timing.
        differs = "" if same else " (alone: other torques, the QP's time cap)"
        print(f"| {name} | {label} | {np.median(tick):.0f} | {np.percentile(tick, 99):.0f} "
              f"| {np.median(alone):.0f} | {np.percentile(alone, 99):.0f} "
              f"| {len(res.t)}{stopped}{differs} |")


if __name__ == "__main__":
    main()
