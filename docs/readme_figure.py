"""Draw the README's figure, docs/readme_figure.png, from the default run.

``configs/paper_flexible.yaml`` as shipped (the cell's sensors, the observer, the
joint loop and the elastic LQR, within the drives' limits) beside the same config
with the joint loop alone (``controller.lqr`` removed: the collocated PD on the
encoders), each for the config's own 2 s.  Two panels over time [s]: the plant's
vibration energy [J] on a log axis with the 1 % line of its start, and the LQG
run's applied torques [N m] with the drives' limits.  Regenerate it from the
repository root with

    .venv/bin/python docs/readme_figure.py

(about 30 s); ``--duration`` shortens both runs and ``--out`` writes elsewhere
(``tests/test_readme_figure.py`` runs it so).
"""

from __future__ import annotations

import argparse
import copy
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import coopctl
from coopctl.app.figures import save_figure

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "paper_flexible.yaml"
OUT = Path(__file__).resolve().parent / "readme_figure.png"
COMMAND = ".venv/bin/python docs/readme_figure.py"


def _runs(duration: float | None) -> tuple[coopctl.ClosedLoopResult, coopctl.ClosedLoopResult]:
    """Return the shipped run and the joint-loop-alone run of paper_flexible."""
    data: dict[str, Any] = yaml.safe_load(CONFIG.read_text())
    if duration is not None:
        data["run"]["duration"] = duration
    alone = copy.deepcopy(data)
    alone["controller"].pop("lqr", None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = tuple(coopctl.run_closed_loop(coopctl.parse_config(d), CONFIG.parent)
                    for d in (data, alone))
    return out[0], out[1]


def draw(lqg: coopctl.ClosedLoopResult, alone: coopctl.ClosedLoopResult) -> Any:
    """Return the figure (matplotlib) of the two runs."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 5.5), layout="constrained")
    ax_e, ax_t = fig.subplots(2, 1, sharex=True)
    for res, label in ((lqg, "observer + elastic LQR (as shipped)"),
                       (alone, "joint loop alone")):
        e = np.asarray(res.elastic_energy)
        ax_e.semilogy(res.t, np.maximum(e, 1e-12), label=label)
    e0 = float(np.asarray(lqg.elastic_energy)[0])
    ax_e.axhline(0.01 * e0, color="k", linestyle=":", label="1 % of the start")
    ax_e.set_ylabel("vibration energy [J]")
    ax_e.set_title("paper_flexible on the cell's sensors: encoders and wrist F/T, 1 ms late")
    ax_e.legend(loc="lower left", fontsize=8)
    tau = np.asarray(lqg.tau)
    hi = None if lqg.tau_max is None else np.broadcast_to(lqg.tau_max, (tau.shape[1],))
    for j in range(tau.shape[1]):
        line, = ax_t.plot(lqg.t, tau[:, j], linewidth=0.8, label=f"arm 1 joint {j + 1}")
        if hi is not None and np.isfinite(hi[j]):
            ax_t.axhline(hi[j], color=line.get_color(), linestyle="--", linewidth=0.6)
            ax_t.axhline(-hi[j], color=line.get_color(), linestyle="--", linewidth=0.6)
    ax_t.set_ylabel("applied torque [N m]\n(dashed: drive limits)")
    ax_t.set_xlabel("time [s]")
    ax_t.legend(loc="upper right", fontsize=8, ncol=3)
    for ax in (ax_e, ax_t):
        ax.grid(True, alpha=0.3)
    return fig


def main(argv: list[str] | None = None) -> int:
    """Run both, draw, save; print the file written."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds of each run (default: the config's, 2 s)")
    parser.add_argument("--out", type=Path, default=OUT, help=f"the PNG (default {OUT})")
    args = parser.parse_args(argv)
    lqg, alone = _runs(args.duration)
    if not (lqg.complete and alone.complete):
        print(f"a run stopped: {lqg.stop_reason or alone.stop_reason}", file=sys.stderr)
        return 1
    save_figure(draw(lqg, alone), args.out)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
