"""``elastic.png``: the vibration energy on a log axis and the modal coordinates.

Both about the rest shape ``q_e_static``: the plant's static deflection at the
reference pose, re-solved at the reference pose on the ticks the controller re-designs
(:func:`coopctl.sim.loop.close_loop`), which are marked on both panels as thin dotted
vertical lines.  The energy is drawn with the 1 % line of its initial value; of the
modal coordinates the :data:`NAMED_MODES` with the most energy over the run
(:func:`coopctl.app.modal_energy.modal_energies`, the recording's definition and names)
are named, the others drawn light.  The observer's estimate, on the controller's
model's coordinates, is drawn in a panel of its own: the arrays do not say whether that
model is the plant's (with a mismatch the two have the same count and differ), so it is
never drawn over the plant's.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from coopctl.app.figures_axes import label_time_axes, new_figure, time_grid
from coopctl.app.modal_energy import modal_energies, mode_name
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem

#: How many modal coordinates are named in the legend (those with the most energy).
NAMED_MODES = 5
#: The energy axis spans at most this fraction of the peak energy (lower values, and the
#: zero energy of a start from rest, are drawn at its floor).
ENERGY_DECADES = 1e-9
#: The unit of a mass-normalised modal coordinate.
MODAL_UNIT = "sqrt(kg) m"


def redesign_ticks(rest: Array) -> NDArray[np.intp]:
    """Return the indices of the ticks at which the rest shape (T, N) changes."""
    if rest.ndim != 2 or rest.shape[0] < 2 or rest.shape[1] == 0:
        return np.zeros(0, dtype=int)
    return np.flatnonzero(np.any(rest[1:] != rest[:-1], axis=1)) + 1


def _mark_redesigns(axes: list[Any], times: Array) -> None:
    """Draw a thin dotted vertical line at each re-design time [s] on ``axes``.

    The first axis' legend names them ``re-design``.
    """
    for i, ax in enumerate(axes):
        for k, x in enumerate(times):
            ax.axvline(float(x), color="0.4", linestyle=":", linewidth=0.6,
                       label="re-design" if i == k == 0 else None)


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


def _modal_axis(ax: Any, t: Array, dq: Array, energies: Array, whose: str) -> list[int]:
    """Draw the coordinates ``dq`` (T, N), the most energetic named; return those.

    ``whose`` names them in the legend's title (``"the plant's"``).
    """
    top = ranked(energies)
    for j in range(dq.shape[1]):
        if j not in top:
            ax.plot(t, dq[:, j], color="0.75", linewidth=0.5)
    for k, j in enumerate(top):
        ax.plot(t, dq[:, j], color=f"C{k}", linewidth=1.0, label=mode_name(j))
    rest = dq.shape[1] - len(top)
    if rest > 0:
        ax.plot([], [], color="0.75", linewidth=0.5, label=f"the other {rest}")
    ax.legend(loc="best", fontsize=7, ncol=2,
              title=f"{whose}: {len(top)} of {dq.shape[1]} with the most energy",
              title_fontsize=7)
    return top


def _energies(system: CooperativeSystem, dq: Array, qd: Array) -> Array:
    """Return each mode's energy over the run (N,) [J], to rank them.

    :func:`modal_energies` about the rest shape already taken off ``dq``; without the
    system's stiffness for these coordinates, each coordinate's sum of ``dq_j^2``.
    """
    if qd.shape == dq.shape:
        split = modal_energies(system, dq, qd, np.zeros_like(dq)).energy
        if split.shape == dq.shape:
            return np.asarray(split.sum(axis=0))
    return np.asarray((dq**2).sum(axis=0))


def elastic_figure(arrays: Mapping[str, Array], system: CooperativeSystem,
                   t: Array) -> Any:
    """Draw ``elastic.png``: vibration energy [J] and modal coordinates [sqrt(kg) m].

    Both about the rest shape ``q_e_static`` (the raw ``q_e`` when the arrays have no
    rest shape, and the axis says so), the ticks it changes on (re-designs) marked.  An
    observer's estimate ``q_e_estimate`` (the controller's coordinates) is drawn in a
    third panel, about its median, ranked by its own deviations.
    """
    q = np.asarray(arrays["q_e"], dtype=float)
    qd = np.asarray(arrays.get("qd_e", np.zeros_like(q)), dtype=float)
    rest = np.asarray(arrays.get("q_e_static", np.zeros((0, 0))), dtype=float)
    about = rest.shape == q.shape
    dq = q - rest if about else q
    est = np.asarray(arrays.get("q_e_estimate", np.zeros((0, 0))), dtype=float)
    other = est.ndim == 2 and est.shape[0] == q.shape[0] and est.shape[1] > 0
    fig = new_figure(8, 8.5 if other else 6)
    grid = time_grid(fig, 3 if other else 2)
    _energy_axis(grid[0, 0], t, np.asarray(arrays["elastic_energy"], dtype=float))
    grid[0, 0].set_title("vibration about the plant's static deflection at the reference"
                         if about else "vibration (no rest shape recorded)")
    if q.shape[0]:
        _modal_axis(grid[1, 0], t, dq, _energies(system, dq, qd), "the plant's")
    grid[1, 0].set_ylabel(("q_e - q_static" if about else "q_e") + f" [{MODAL_UNIT}]")
    if other:
        dev = est - np.median(est, axis=0)
        _modal_axis(grid[2, 0], t, dev, np.asarray((dev**2).sum(axis=0)), "estimate")
        grid[2, 0].set_ylabel(f"estimate - its median [{MODAL_UNIT}]")
        grid[2, 0].set_title(f"the observer's estimate, on the controller's {est.shape[1]} "
                             "coordinates", fontsize=9)
    changes = redesign_ticks(rest) if about else np.zeros(0, dtype=int)
    if changes.size:
        _mark_redesigns([grid[0, 0], grid[1, 0]], t[changes])
        grid[0, 0].legend(loc="best", fontsize=7)
    label_time_axes(grid)
    return fig
