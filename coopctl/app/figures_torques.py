"""``torques.png``: one row per arm that has actuated joints, one axis per joint.

A passive arm has no row.  The torque limits are drawn dashed where the controller has
them (and the title says so only then).  A torque that chatters (a band drawn solid
hides its course) is drawn thin and light with its centred moving average over
:data:`AVERAGE_WINDOW` on top, both in the legend.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from coopctl.app.figures_axes import label_time_axes, new_figure, time_grid
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem

#: [s]: the window of the moving average drawn over a chattering torque.
AVERAGE_WINDOW = 0.02
#: A torque chatters when the RMS of its deviation from its moving average exceeds this
#: fraction of its range.  Measured on 0.2-1 s of the shipped runs: 0.011-0.023 on
#: paper_articulated, 0.012-0.058 on ur5_pair_beam_lift, 0.035-0.077 on paper_rigid
#: (drawn plain); 0.109 and 0.119 on paper_flexible's joints 1 and 2 (their 48 Hz
#: ripple; 0.018 on joint 3), 0.159 on ur5_pair_rigid's encoder spikes; 0.075-0.136
#: on three_arm_spatial; a +-400 N m chatter about a 50 N m sine 0.42.
CHATTER = 0.1


def torque_rows(system: CooperativeSystem, a: int) -> list[tuple[str, list[tuple[int, str]]]]:
    """Return (arm name, [(tau column, joint label)]) of each arm with actuated joints.

    In arm order; an arm with no actuated joint has no entry.  If the arms' actuated
    joints do not add up to the ``a`` columns, one row ``joints`` of ``joint j``.
    """
    out, col = [], 0
    for arm in system.arms:
        names = [n for n, act in zip(arm.joint_names, arm.actuated, strict=True) if act]
        row = [(col + j, n if n.startswith(arm.name) else f"{arm.name} {n}")
               for j, n in enumerate(names)]
        col += len(row)
        if row:
            out.append((arm.name, row))
    if col != a:
        return [("joints", [(j, f"joint {j}") for j in range(a)])]
    return out


def moving_average(values: Array, window: int) -> Array:
    """Return the centred moving average of ``values`` (T,) over ``window`` samples.

    The window shrinks at the ends (the mean of the samples there is), so the result
    has the input's length.
    """
    v = np.asarray(values, dtype=float)
    n, half = v.size, max(int(window), 1) // 2
    csum = np.concatenate([[0.0], np.cumsum(v)])
    idx = np.arange(n)
    lo, hi = np.clip(idx - half, 0, n), np.clip(idx + half + 1, 0, n)
    return np.asarray((csum[hi] - csum[lo]) / (hi - lo))


def chatters(values: Array, smooth: Array) -> bool:
    """Return whether ``values`` (T,) chatter about their moving average ``smooth`` (T,).

    Whether the RMS of their deviation exceeds :data:`CHATTER` times their range.
    """
    span = float(np.ptp(values)) if values.size else 0.0
    return span > 0 and float(np.sqrt(np.mean((values - smooth) ** 2))) > CHATTER * span


def _limits(arrays: Mapping[str, Array], col: int) -> list[float]:
    """Return the finite torque limits [N m] of ``tau`` column ``col`` (none, one or two)."""
    out = []
    for key in ("tau_min", "tau_max"):
        if key in arrays:
            lim = np.asarray(arrays[key], dtype=float).reshape(-1)
            if col < lim.size and np.isfinite(lim[col]):
                out.append(float(lim[col]))
    return out


def _torque_axis(ax: Any, t: Array, tau: Array, window: int, limits: list[float]) -> None:
    """Draw one joint's torque ``tau`` (T,) [N m] on ``ax``, its ``limits`` dashed."""
    smooth = moving_average(tau, window) if tau.size else tau
    chatter = bool(tau.size) and chatters(tau, smooth)
    if chatter:
        ax.plot(t, tau, linewidth=0.4, alpha=0.5, color="tab:blue", label="tau, each tick")
        ax.plot(t, smooth, linewidth=1.1, color="k",
                label=f"moving average ({1e3 * AVERAGE_WINDOW:g} ms)")
    elif tau.size:
        ax.plot(t, tau, linewidth=1.0, color="tab:blue", label="tau")
    for k, lim in enumerate(limits):
        ax.axhline(lim, color="tab:red", linestyle="--", linewidth=1.0,
                   label="limit" if k == 0 else None)
    if chatter or limits:   # a lone smooth torque needs no legend
        ax.legend(loc="best", fontsize=6)
    ax.set_ylabel("torque [N m]")


def torques_figure(arrays: Mapping[str, Array], system: CooperativeSystem,
                   t: Array) -> Any:
    """Draw ``torques.png``: a row of axes per arm with actuated joints, one per joint."""
    tau = np.asarray(arrays["tau"], dtype=float)
    rows = torque_rows(system, tau.shape[1])
    cols = max([1, *(len(r) for _, r in rows)])
    fig = new_figure(3.2 * cols, 2.2 * max(len(rows), 1) + 0.6)
    grid = time_grid(fig, max(len(rows), 1), cols)
    dt = float(arrays["dt"]) if "dt" in arrays else (float(t[1] - t[0]) if t.size > 1 else 1.0)
    window = max(3, int(round(AVERAGE_WINDOW / dt))) if dt > 0 else 3
    limited = False
    for r, (_, row) in enumerate(rows):
        for c in range(cols):
            ax = grid[r, c]
            if c >= len(row):
                ax.set_visible(False)
                continue
            col, label = row[c]
            limits = _limits(arrays, col)
            limited = limited or bool(limits)
            _torque_axis(ax, t, tau[:, col] if tau.shape[0] else np.zeros(0), window, limits)
            ax.set_title(label, fontsize=9)
    fig.suptitle("joint torques" + (" (dashed: limits)" if limited else ""))
    label_time_axes(grid)
    return fig
