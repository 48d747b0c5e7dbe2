"""``pose_error.png`` and ``internal_wrench.png``: errors drawn so that round-off reads as such.

Each panel is one error of a run (:func:`~coopctl.app.figures_axes.error_axis`): signed
on a linear axis about zero (never the quantity itself on an axis that magnifies the
error), or, when it is at most a millionth of its quantity, as |error| on a log axis
with the round-off band.  The pose error is drawn in mm and mrad; the internal wrench
per named direction (the plant's, and the controller's prediction on its model, minus
the demand), the
unnamed directions of a many-grasp basis grouped in one panel of their norm.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from coopctl.app.figures_axes import (
    ErrorSeries,
    error_axis,
    label_time_axes,
    new_figure,
    time_grid,
)
from coopctl.app.names import internal_directions, pose_components
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem

#: [m]: the smallest size of a cell's positions, the scale of a translation error.
CELL_SIZE = 1.0
#: The unnamed completion of an internal basis (:func:`coopctl.model.internal.internal_basis`).
_UNNAMED = re.compile(r"internal_\d+")
_ESTIMATE = (("linestyle", ":"), ("color", "tab:orange"))
#: The legend of ``internal_wrench_estimate - internal_demand``: what the controller's QP
#: predicted on its model, not a measurement or an observer's estimate.
PREDICTION_LABEL = "controller's prediction - demand"


def pose_names(d: int) -> list[tuple[str, str, bool]]:
    """Return (name, unit, is a translation) of the d = 3 or 6 task components, in mm/mrad."""
    translations = 2 if d == 3 else 3
    return [(name, "mm" if j < translations else "mrad", j < translations)
            for j, name in enumerate(pose_components(d))]


def pose_error_figure(arrays: Mapping[str, Array], system: CooperativeSystem,
                      t: Array) -> Any:
    """Draw ``pose_error.png``: one axis per task component [mm, mrad], world axes.

    The error is the reference minus the plant's pose.  A component's scale is the
    cell's size (the largest object position, at least :data:`CELL_SIZE`) for a
    translation, 1 rad for a rotation: at most
    :data:`~coopctl.app.figures_axes.SMALL_ERROR` of it the error is drawn as |error|
    on a log axis with the round-off band (:func:`~coopctl.app.figures_axes.error_axis`).
    """
    e = 1e3 * np.asarray(arrays["pose_error"], dtype=float)
    d = e.shape[1] if e.ndim == 2 and e.shape[1] else system.dim
    position = np.asarray(arrays.get("position", np.zeros((0, 3))), dtype=float)
    size = max(CELL_SIZE, float(np.linalg.norm(position, axis=1).max()) if position.size
               else 0.0)
    fig = new_figure(8, 1.6 * d + 0.8)
    grid = time_grid(fig, d)
    for j, (name, unit, translation) in enumerate(pose_names(d)):
        values = e[:, j] if e.shape[0] else np.zeros(0)
        error_axis(grid[j, 0], t, [ErrorSeries(values, "reference - plant")],
                   1e3 * (size if translation else 1.0), f"{name} error", unit)
    grid[0, 0].legend(loc="best", fontsize=7)
    grid[0, 0].set_title("pose error (reference - plant, world axes)")
    label_time_axes(grid)
    return fig


def internal_names(system: CooperativeSystem, k: int) -> list[str]:
    """Return the k names of the system's internal basis (``direction j`` if unknown)."""
    return internal_directions(system, k, "direction {j}")


def internal_unit(name: str) -> str:
    """Return the unit of the internal direction ``name``: N m for moments, else N."""
    if _UNNAMED.fullmatch(name):
        return "N, N m"
    return "N m" if name.startswith(("bending", "torsion")) else "N"


def _direction_axis(ax: Any, t: Array, name: str, columns: tuple[Array, Array, Array | None],
                    scale: float) -> None:
    """Draw one named direction's errors to the demand (the plant's, the prediction's)."""
    actual, demand, estimate = columns
    unit = internal_unit(name)
    errors = [ErrorSeries(actual - demand, "plant - demand")]
    if estimate is not None:
        errors.append(ErrorSeries(estimate - demand, PREDICTION_LABEL, _ESTIMATE))
    error_axis(ax, t, errors, scale, f"{name} error", unit)
    level = float(np.median(demand)) if demand.size else 0.0
    ax.set_title(f"{name} (demand {level:.4g} {unit})", fontsize=9)


def _group_axis(ax: Any, t: Array, names: list[str],
                columns: tuple[Array, Array, Array | None], scale: float) -> None:
    """Draw the norm over the unnamed directions ``names`` of the errors to the demand."""
    actual, demand, estimate = columns
    errors = [ErrorSeries(np.linalg.norm(actual - demand, axis=1), "plant - demand")]
    if estimate is not None:
        errors.append(ErrorSeries(np.linalg.norm(estimate - demand, axis=1),
                                  PREDICTION_LABEL, _ESTIMATE))
    error_axis(ax, t, errors, scale, "error", "N, N m")
    ax.set_ylabel("||error|| [N, N m]")
    span = f"{names[0]} .. {names[-1]}" if len(names) > 1 else names[0]
    ax.set_title(f"{span}: the {len(names)} unnamed directions (orthonormal, mixed "
                 "units), norm of their errors", fontsize=9)


def internal_wrench_figure(arrays: Mapping[str, Array], system: CooperativeSystem,
                           t: Array) -> Any:
    """Draw ``internal_wrench.png``: per named direction, the errors to the demand.

    The plant's internal wrench (its grasp wrenches projected on its basis) minus the
    demand, and the controller's prediction (its QP's internal wrench on its model,
    ``internal_wrench_estimate``, when the arrays have it) minus the demand [N, N m],
    the demand in the panel's title.  Errors at most
    :data:`~coopctl.app.figures_axes.SMALL_ERROR` of the internal wrench's size (the
    largest |demand| or |plant's|) are drawn as |error| on a log axis with the
    round-off band; the unnamed directions (``internal_j``) share one panel of the
    norm of their errors.
    """
    iw = np.asarray(arrays["internal_wrench"], dtype=float)
    k = iw.shape[1]
    demand = np.asarray(arrays["internal_demand"], dtype=float)
    est = np.asarray(arrays.get("internal_wrench_estimate", np.zeros((0, k))), dtype=float)
    estimate = est if est.shape == iw.shape else None
    names = internal_names(system, k)
    named = [j for j, n in enumerate(names) if not _UNNAMED.fullmatch(n)]
    unnamed = [j for j in range(k) if j not in named]
    scale = max(float(np.abs(demand).max()) if demand.size else 0.0,
                float(np.abs(iw).max()) if iw.size else 0.0)
    panels = len(named) + bool(unnamed)
    fig = new_figure(8, 2.0 * panels + 0.8)
    grid = time_grid(fig, panels)

    for row, j in enumerate(named):
        _direction_axis(grid[row, 0], t, names[j], (iw[:, j], demand[:, j], None
                        if estimate is None else estimate[:, j]), scale)
    if unnamed:
        _group_axis(grid[-1, 0], t, [names[j] for j in unnamed],
                    (iw[:, unnamed], demand[:, unnamed],
                     None if estimate is None else estimate[:, unnamed]), scale)
    for ax in grid[:, 0]:
        ax.legend(loc="best", fontsize=7)
    fig.suptitle("internal wrench: the plant's against the demand"
                 + (" and the controller's estimate" if estimate is not None else ""))
    label_time_axes(grid)
    return fig
