"""``elastic.png``: the vibration energy on a log axis and the modal coordinates.

Both about the rest shape the controller holds (``q_e_static``, the plant's static
deflection at the reference pose, re-solved when the reference moves;
:func:`coopctl.sim.loop.close_loop`).  The energy is drawn with the 1 % line of its
initial value; of the modal coordinates the :data:`NAMED_MODES` with the most energy
over the run are named by their index, the others drawn light.  The observer's
estimate is drawn beside them: on the same coordinates when it has the plant's count,
else in a panel of its own (the controller's coordinates).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from coopctl.app.figures_axes import label_time_axes, new_figure, time_grid
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem

#: How many modal coordinates are named in the legend (those with the most energy).
NAMED_MODES = 5
#: The energy axis spans at most this fraction of the peak energy (lower values, and the
#: zero energy of a start from rest, are drawn at its floor).
ENERGY_DECADES = 1e-9
#: The unit of a mass-normalised modal coordinate.
MODAL_UNIT = "sqrt(kg) m"


def mode_energies(dq: Array, qd: Array, stiffness: Array | None) -> Array:
    """Return each coordinate's own energy summed over the ticks, (N,) [J].

    ``0.5 (K_jj dq_j^2 + qd_j^2)`` summed over the ticks (the diagonal share of the
    vibration energy: mass-normalised coordinates), from the deviation ``dq`` and the
    rates ``qd`` (T, N); without a fitting ``stiffness`` (N, N) the sum of ``dq_j^2``.
    """
    if stiffness is not None and stiffness.shape == (dq.shape[1], dq.shape[1]) \
            and qd.shape == dq.shape:
        return np.asarray(0.5 * (np.diag(stiffness) * dq**2 + qd**2).sum(axis=0))
    return np.asarray((dq**2).sum(axis=0))


def ranked(energies: Array, count: int = NAMED_MODES) -> list[int]:
    """Return the indices of the ``count`` largest ``energies``, largest first."""
    order = np.argsort(-np.asarray(energies), kind="stable")
    return [int(j) for j in order[:count]]


def _energy_axis(ax: Any, t: Array, energy: Array) -> None:
    """Draw the vibration energy [J] on a log axis with the 1 % line of its initial value.

    Values below :data:`ENERGY_DECADES` of the peak (a start from rest: 0) are drawn
    at that floor.
    """
    positive = energy[energy > 0]
    if positive.size:   # zeros (a start from rest) at the floor, 9 decades at most
        floor = max(0.1 * float(positive.min()), ENERGY_DECADES * float(positive.max()))
        ax.plot(t, np.maximum(energy, floor), label="vibration energy")
        ax.set_yscale("log")
    if energy.size and energy[0] > 0:
        ax.axhline(0.01 * energy[0], color="k", linestyle=":",
                   label=f"1 % of the initial {energy[0]:.3g} J")
    elif energy.size:
        ax.plot([], [], " ", label="initial energy 0: no 1 % line")
    ax.set_ylabel("vibration energy [J]")
    ax.legend(loc="best", fontsize=7)


def _modal_axis(ax: Any, t: Array, dq: Array, energies: Array,
                estimate: Array | None, whose: str) -> list[int]:
    """Draw the coordinates ``dq`` (T, N), the most energetic named; return those.

    ``whose`` names them in the legend's title (``"the plant's"``).
    """
    top = ranked(energies)
    for j in range(dq.shape[1]):
        if j not in top:
            ax.plot(t, dq[:, j], color="0.75", linewidth=0.5)
    for k, j in enumerate(top):
        line, = ax.plot(t, dq[:, j], color=f"C{k}", linewidth=1.0, label=f"q_{j}")
        if estimate is not None:
            ax.plot(t, estimate[:, j], color=line.get_color(), linestyle="--",
                    linewidth=0.8)
    if estimate is not None:
        ax.plot([], [], color="0.3", linestyle="--", label="estimate (observer)")
    rest = dq.shape[1] - len(top)
    if rest > 0:
        ax.plot([], [], color="0.75", linewidth=0.5, label=f"the other {rest}")
    ax.legend(loc="best", fontsize=7, ncol=2,
              title=f"{whose}: {len(top)} of {dq.shape[1]} with the most energy",
              title_fontsize=7)
    return top


def elastic_figure(arrays: Mapping[str, Array], system: CooperativeSystem,
                   t: Array) -> Any:
    """Draw ``elastic.png``: vibration energy [J] and modal coordinates [sqrt(kg) m].

    Both about the rest shape ``q_e_static`` (the raw ``q_e`` when the arrays have no
    rest shape, and the axis says so).  An observer's estimate ``q_e_estimate`` on the
    plant's coordinates is drawn dashed beside them, about the same rest shape; on
    other coordinates (the controller's N_c) in a third panel, about its median.
    """
    q = np.asarray(arrays["q_e"], dtype=float)
    qd = np.asarray(arrays.get("qd_e", np.zeros_like(q)), dtype=float)
    rest = np.asarray(arrays.get("q_e_static", np.zeros((0, 0))), dtype=float)
    about = rest.shape == q.shape
    dq = q - rest if about else q
    est = np.asarray(arrays.get("q_e_estimate", np.zeros((0, 0))), dtype=float)
    same = est.shape == q.shape and est.size > 0
    other = not same and est.ndim == 2 and est.shape[0] == q.shape[0] and est.shape[1] > 0
    fig = new_figure(8, 8.5 if other else 6)
    grid = time_grid(fig, 3 if other else 2)
    _energy_axis(grid[0, 0], t, np.asarray(arrays["elastic_energy"], dtype=float))
    grid[0, 0].set_title("vibration about the rest shape the controller holds"
                         if about else "vibration (no rest shape recorded)")
    stiffness = getattr(system.obj, "stiffness", None)
    k_ee = None if stiffness is None else np.asarray(stiffness, dtype=float)
    if q.shape[0]:
        _modal_axis(grid[1, 0], t, dq, mode_energies(dq, qd, k_ee),
                    (est - rest if about else est) if same else None, "the plant's")
    grid[1, 0].set_ylabel(("q_e - q_static" if about else "q_e") + f" [{MODAL_UNIT}]")
    if other:
        dev = est - np.median(est, axis=0)
        qd_est = np.asarray(arrays.get("qd_e_estimate", np.zeros((0, 0))), dtype=float)
        _modal_axis(grid[2, 0], t, dev, mode_energies(dev, qd_est, None), None,
                    "estimate")
        grid[2, 0].set_ylabel(f"estimate - its median [{MODAL_UNIT}]")
        grid[2, 0].set_title(f"the observer's estimate, on the controller's {est.shape[1]} "
                             "coordinates", fontsize=9)
    label_time_axes(grid)
    return fig
