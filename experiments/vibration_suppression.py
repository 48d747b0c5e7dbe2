"""Vibration suppression on paper_flexible: joint PD hold alone vs the elastic LQR.

The plant of configs/paper_flexible.yaml (steel strip, 22 free-free modes, arm 2
passive) starts at its static deflection with the strip's first mode excited
(5 mm at the tips) and is held at the nominal pose.  Runs:

* ``joint PD alone (feedback)``: the collocated joint PD hold only, a feedback loop
  on the joints with no elastic loop (the config without its ``controller.lqr``
  section);
* ``LQR, N_c = 1 .. 6``: the config's controller (joint PD + elastic LQR on the
  torque increments) with ``controller.modes.count`` = N_c Craig-Bampton
  coordinates, as in the config, against the same 22-mode plant.

Per run: the vibration energy about the static deflection over time, the first
time it is at most 1 % of its initial value (or "not reached"), and whether the
run stayed stable.  A design that cannot be built (a basis too small, an LQR
that is unstable on its own model) or a plant that diverges is a result, with
its message.  Output folder (``--out``, default
``experiments/out/vibration_suppression/``): ``energy.png`` (energy vs time, log
scale), ``decay_times.png`` (time to 1 % per controller), ``results.json``.

Run (repository root): ``.venv/bin/python experiments/vibration_suppression.py
[--quick] [--duration S] [--workers N]``.  Default 1 s per run (about 6 s of wall
time each, on 2 processes): in 0.5 s runs N_c = 5 and 6 still look damped, their
growth shows after 0.4 s.  ``--quick`` runs 0.03 s in one process.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from coopctl.app.files import write_json
from coopctl.app.overrides import load_config_dict
from coopctl.app.scripts import script_main, script_parser
from coopctl.config.loop_builder import run_closed_loop
from coopctl.config.parsing import parse_config
from coopctl.errors import CoopctlError

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
CONFIG = CONFIGS / "paper_flexible.yaml"
DEFAULT_OUT = ROOT / "experiments" / "out" / Path(__file__).stem

#: Controller mode counts swept (Craig-Bampton coordinates of the controller's model).
MODE_COUNTS = (1, 2, 3, 4, 5, 6)

#: The label of the run without the elastic LQR: the collocated joint PD alone, a
#: feedback loop on the joints (it was mislabelled "open loop").
PD_LABEL = "joint PD alone (feedback)"

#: Window [s] of the energy means that decide the status, and the rebound factor.
WINDOW, REBOUND = 0.05, 5.0


@dataclass
class Outcome:
    """One run: its label, settings and what happened.

    ``status`` is ``"stable"`` (complete, the energy of the last window at most its
    initial value and at most :data:`REBOUND` times the lowest window's),
    ``"rebounding"`` (complete, below the initial energy at the end but grown
    more than :data:`REBOUND` times since its lowest window: a slow instability
    or spillover, a longer run tells), ``"growing"`` (complete, energy above the
    initial value at the end), ``"diverged"`` (the plant stopped:
    ``SimulationDivergedError``) or ``"design error"`` (the controller could not be
    built).  Windows are :data:`WINDOW` long (means of the energy).  Times in s,
    energies in J.
    """

    label: str
    lqr: bool
    mode_count: int | None
    status: str = "stable"
    message: str | None = None
    decay_time: float | None = None
    energy_initial: float | None = None
    energy_final: float | None = None
    energy_min_window: float | None = None
    energy_last_window: float | None = None
    pose_max: list[float] | None = None
    sim_time: float = 0.0
    wall_time: float = 0.0
    t: list[float] = field(default_factory=list, repr=False)
    energy: list[float] = field(default_factory=list, repr=False)

    def summary(self) -> dict[str, Any]:
        """The JSON entry (no time series)."""
        out = {k: v for k, v in self.__dict__.items() if k not in ("t", "energy")}
        out["decay_reached"] = self.decay_time is not None
        return out


def run_case(base: dict[str, Any], lqr: bool, mode_count: int | None, duration: float
             ) -> Outcome:
    """Run paper_flexible with or without its LQR, the controller on ``mode_count``
    Craig-Bampton coordinates (None: the config's), for ``duration`` [s]."""
    label = PD_LABEL if not lqr else f"LQR, N_c = {mode_count}"
    out = Outcome(label=label, lqr=lqr, mode_count=mode_count)
    data = copy.deepcopy(base)
    data["run"] = {"duration": duration}
    if not lqr:
        data["controller"].pop("lqr", None)
    if mode_count is not None:
        data["controller"]["modes"]["count"] = mode_count
    start = time.perf_counter()
    try:
        res = run_closed_loop(parse_config(data), base_dir=CONFIGS)
    except CoopctlError as exc:  # a design that cannot be built is a result
        out.status, out.message = "design error", f"{type(exc).__name__}: {exc}"
        out.wall_time = time.perf_counter() - start
        return out
    out.wall_time = time.perf_counter() - start
    arrays = res.arrays()
    metrics = res.metrics()
    out.t = [float(v) for v in arrays["t"]]
    out.energy = [float(v) for v in arrays["elastic_energy"]]
    out.decay_time = metrics["elastic_decay_time"]  # type: ignore[assignment]
    out.energy_initial = metrics["elastic_energy_initial"]  # type: ignore[assignment]
    out.energy_final = out.energy[-1] if out.energy else None
    out.pose_max = metrics["pose_max"]  # type: ignore[assignment]
    out.sim_time = float(metrics["sim_time"])  # type: ignore[arg-type]
    energy = np.asarray(out.energy)
    per = max(int(round(WINDOW / float(arrays["dt"]))), 1)
    means = [float(energy[k:k + per].mean()) for k in range(0, energy.size, per)]
    if means:
        out.energy_min_window, out.energy_last_window = min(means), means[-1]
    if not res.complete:
        out.status, out.message = "diverged", res.stop_reason
    elif out.energy_initial is not None and means and means[-1] > out.energy_initial:
        out.status = "growing"
    elif means and means[-1] > REBOUND * min(means):
        out.status = "rebounding"
    return out


def energy_figure(outcomes: list[Outcome], path: Path, duration: float) -> Path:
    """Vibration energy vs time (log scale), one line per run that produced data."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 5.5), dpi=100, layout="constrained")
    ax = fig.subplots()
    e0 = None
    for k, o in enumerate(outcomes):
        if not o.t:
            continue
        e0 = o.energy_initial if e0 is None else e0
        style = {"color": "k", "lw": 2.2} if not o.lqr else \
            {"color": f"C{k}", "lw": 2.2 if o.mode_count == 4 else 1.2}
        tail = {"stable": "", "growing": " (energy growing)", "diverged": " (diverged)",
                "rebounding": " (grows again)"}.get(o.status, "")
        decay = f", 1 % at {o.decay_time:.3f} s" if o.decay_time is not None else \
            ", 1 % not reached"
        ax.semilogy(o.t, np.maximum(o.energy, 1e-12), label=f"{o.label}{decay}{tail}", **style)
        if o.status == "diverged":
            ax.plot(o.t[-1], max(o.energy[-1], 1e-12), "x", color=style["color"], ms=10, mew=2)
    if e0:
        ax.axhline(0.01 * e0, color="0.3", ls=":", lw=1.2, label="1 % of the initial energy")
    for o in outcomes:
        if not o.t:
            ax.plot([], [], " ", label=f"{o.label}: design error,\n  {_short(o.message, 48)}")
    ax.set_xlim(0, duration)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("vibration energy about the static deflection [J]")
    ax.set_title("paper_flexible (plant: 22 free-free modes), first mode excited 5 mm:\n"
                 "joint PD hold alone vs elastic LQR with N_c Craig-Bampton coordinates")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.savefig(path)
    return path


def _short(message: str | None, size: int = 70) -> str:
    text = (message or "").split(": ", 1)[-1]
    return text if len(text) <= size else text[: size - 3] + "..."


def decay_figure(outcomes: list[Outcome], path: Path, duration: float) -> Path:
    """Time to 1 % energy per run; runs that never got there are marked."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 4.8), dpi=100, layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(outcomes))
    for i, o in enumerate(outcomes):
        if o.decay_time is not None:
            ax.bar(i, o.decay_time, color="tab:green" if o.status == "stable" else "tab:orange")
            note = "" if o.status == "stable" else f"\n({o.status})"
            ax.text(i, o.decay_time, f"{o.decay_time:.3f} s{note}", ha="center", va="bottom",
                    fontsize=9)
            continue
        text = {"design error": "design\nerror", "diverged": f"diverged\nat {o.sim_time:.3g} s",
                "growing": f"not reached\nin {o.sim_time:.3g} s\n(growing)"}.get(
                    o.status, f"not reached\nin {o.sim_time:.3g} s")
        colour = "tab:red" if o.status in ("design error", "diverged") else "0.35"
        ax.bar(i, duration, color="none", edgecolor=colour, hatch="//", lw=1.0)
        ax.text(i, duration * 0.5, text, ha="center", va="center", fontsize=8, color=colour,
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.95})
    ax.axhline(duration, color="0.3", ls=":", lw=1.0)
    ax.set_xticks(x, [o.label.replace(", ", "\n").replace(" (", "\n(") for o in outcomes],
                  fontsize=8)
    ax.set_ylim(0, duration * 1.12)
    ax.set_ylabel("time to 1 % of the initial vibration energy [s]")
    ax.set_title(f"Decay time per controller ({duration:g} s runs; hatched: not reached)")
    ax.grid(True, axis="y", alpha=0.3)
    fig.savefig(path)
    return path




def main(argv: Sequence[str] | None = None) -> int:
    """Run the joint PD alone and the LQR mode-count sweep, write the plots; returns 0."""
    parser = script_parser(__doc__, DEFAULT_OUT, "0.03 s runs (for tests)",
                           "simulated time per run [s] (default 1, --quick 0.03)")
    parser.add_argument("--workers", type=int, default=None,
                        help="processes (default 2; --quick 1)")
    args = parser.parse_args(argv)
    duration = args.duration if args.duration is not None else (0.03 if args.quick else 1.0)
    workers = args.workers if args.workers is not None else (1 if args.quick else 2)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    base = load_config_dict(CONFIG)

    cases: list[tuple[bool, int | None]] = [(False, None)] + [(True, n) for n in MODE_COUNTS]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            futures = [pool.submit(run_case, base, lqr, n, duration) for lqr, n in cases]
            outcomes = [f.result() for f in futures]
    else:
        outcomes = [run_case(base, lqr, n, duration) for lqr, n in cases]
    for o in outcomes:
        decay = f"{o.decay_time:.3f} s" if o.decay_time is not None else "not reached"
        print(f"{o.label:<26} {o.status:<13} 1 % energy: {decay:<12} wall {o.wall_time:.1f} s"
              + (f"  {_short(o.message, 100)}" if o.message else ""), flush=True)

    energy_figure(outcomes, out / "energy.png", duration)
    decay_figure(outcomes, out / "decay_times.png", duration)
    result = {
        "config": str(CONFIG.relative_to(ROOT)),
        "plant_modes": int(base["object"]["modes"]["count"]),
        "controller_basis": base["controller"]["modes"]["basis"],
        "duration": duration,
        "decay_threshold": 0.01,
        "runs": [o.summary() for o in outcomes],
    }
    write_json(out / "results.json", result)
    print(f"written to {out}: energy.png, decay_times.png, results.json")
    return 0


if __name__ == "__main__":
    script_main(main, __file__)
