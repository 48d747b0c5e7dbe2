"""The tune's front plot: the objectives' plane, screened and confirmed, with the LP bound.

With ``pose_excursion`` and ``decay_time`` among the objectives the plane is pose
excursion (band units) against decay time [s]; otherwise the first objective against
the second (or against the trial number for one objective).  Each trial is drawn at
its worst case over the variants:

- every feasible screened trial, a small grey dot (infeasible ones a faint cross);
- every confirmed trial, a dot coloured by its confirmed peak torque [N m], joined by
  a thin line to its screened point (where the linear screen and the plant disagree);
- the confirmed front, a line through its trials; the chosen design ringed;
- the config's own design, a red star (confirmed) and a hollow one (screened);
- the LP pose bound (:func:`coopctl.control.pose_bound.pose_lower_bound`), where the
  plane is pose against decay: the least pose excursion any torque sequence within the
  drives' limits reaches with the vibration energy at 1 % by a decay time (triangles),
  and without the energy condition (dashed): no controller, even with the full state
  and no delay, lies below it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import optuna

from coopctl.app.tune_metrics import METRICS
from coopctl.app.tune_space import TuneSpace
from coopctl.app.tune_study import bound_of, confirmations, feasible, screens


def plane(space: TuneSpace) -> tuple[str | None, str]:
    """Return the plot's (x, y) metrics; x None: the trial number."""
    objs = space.objectives
    if "pose_excursion" in objs and "decay_time" in objs:
        return "decay_time", "pose_excursion"
    return (objs[1] if len(objs) > 1 else None), objs[0]


def _label(metric: str | None) -> str:
    if metric is None:
        return "trial"
    unit = METRICS[metric]
    return f"{metric.replace('_', ' ')} [{unit}] (worst variant)"


def _xy(worst: Mapping[str, float] | None, x: str | None, y: str, n: int
        ) -> tuple[float, float] | None:
    if not worst:
        return None
    px = float(n) if x is None else float(worst[x])
    py = float(worst[y])
    return (px, py) if math.isfinite(px) and math.isfinite(py) else None


def _screened(ax: Any, study: optuna.Study, space: TuneSpace, x: str | None, y: str) -> None:
    for n, r in screens(study).items():
        p = _xy(r.get("worst"), x, y, n)
        if p is None:
            continue
        ok = feasible(space, r["worst"])
        ax.scatter(*p, s=10 if ok else 8, color="0.55" if ok else "0.8",
                   marker="o" if ok else "x", zorder=1, linewidths=0.6)
    ax.scatter([], [], s=10, color="0.55", label="screened (linear loop)")


def _confirmed(ax: Any, study: optuna.Study, space: TuneSpace, x: str | None, y: str,
               on: Sequence[int], best: int | None) -> Any:
    scr, con = screens(study), confirmations(study, space)
    pts, torques = [], []
    for key, c in con.items():
        if not key.isdigit():
            continue
        n = int(key)
        p, s = _xy(c.get("worst"), x, y, n), _xy(scr.get(n, {}).get("worst"), x, y, n)
        if p is None:
            continue
        if s is not None:
            ax.plot([s[0], p[0]], [s[1], p[1]], color="0.7", lw=0.6, zorder=2)
        pts.append(p)
        torques.append(c["worst"]["tau_peak"])
    sc = None
    if pts:
        sc = ax.scatter([p[0] for p in pts], [p[1] for p in pts], c=torques, cmap="viridis",
                        s=36, zorder=4, edgecolors="k", linewidths=0.4,
                        label="confirmed (nonlinear plant)")
    line = [p for n in on if (p := _xy(con[str(n)]["worst"], x, y, n)) is not None]
    if line:
        ax.plot([p[0] for p in line], [p[1] for p in line], color="C0", lw=1.2, zorder=3,
                label="confirmed front")
    if best is not None and (p := _xy(con[str(best)]["worst"], x, y, best)) is not None:
        ax.scatter(*p, s=140, facecolors="none", edgecolors="C3", linewidths=1.5, zorder=5,
                   label=f"best.yaml (trial {best})")
    return sc


def _baseline(ax: Any, study: optuna.Study, space: TuneSpace, x: str | None, y: str
              ) -> None:
    s = (study.user_attrs.get("screen.baseline") or {}).get("worst")
    c = confirmations(study, space).get("baseline", {}).get("worst")
    if (p := _xy(s, x, y, -1)) is not None:
        ax.scatter(*p, marker="*", s=160, facecolors="none", edgecolors="C3", zorder=5,
                   label="config's design, screened")
    if (p := _xy(c, x, y, -1)) is not None:
        ax.scatter(*p, marker="*", s=160, color="C3", zorder=5,
                   label="config's design, confirmed")


def _bound(ax: Any, study: optuna.Study, space: TuneSpace) -> None:
    points = bound_of(study, space)
    with_energy = [(p["decay_time"], p["scale"]) for p in points
                   if p.get("decay_time") is not None and p.get("scale") is not None]
    if with_energy:
        ax.scatter(*zip(*with_energy, strict=True), marker="^", color="k", s=40, zorder=5,
                   label="LP bound: energy at 1 % by then, within the limits")
    for p in points:
        if p.get("decay_time") is None and p.get("scale") is not None:
            ax.axhline(p["scale"], color="k", ls="--", lw=0.8,
                       label="LP bound without the energy condition")


def plot_front(path: Path, study: optuna.Study, space: TuneSpace, on: Sequence[int],
               best: int | None) -> None:
    """Draw the front plot (module docstring) into ``path`` (PNG)."""
    import matplotlib.pyplot as plt

    fig = front_figure(study, space, on, best)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def front_figure(study: optuna.Study, space: TuneSpace, on: Sequence[int], best: int | None
                 ) -> Any:
    """Return the front plot (module docstring) as a matplotlib Figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x, y = plane(space)
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    _screened(ax, study, space, x, y)
    sc = _confirmed(ax, study, space, x, y, on, best)
    _baseline(ax, study, space, x, y)
    if (x, y) == ("decay_time", "pose_excursion"):
        _bound(ax, study, space)
    if sc is not None:
        fig.colorbar(sc, ax=ax, label="peak torque [N m] (confirmed, worst variant)")
    ax.set_xlabel(_label(x))
    ax.set_ylabel(_label(y))
    names = ", ".join(v.name for v in space.variants)
    ax.set_title(f"coopctl tune '{study.study_name}': worst case over {names}", fontsize=9)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig
