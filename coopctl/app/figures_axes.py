"""The axes every run-folder plot shares: time axes, and errors that read as round-off.

:func:`new_figure` makes an empty figure, :func:`time_grid` a grid of axes on one time
axis whose every visible bottom axis is labelled ``time [s]`` with tick labels
(:func:`label_time_axes`), and :func:`error_axis` draws an error either signed on a
linear axis or, when it is tiny next to the quantity it is the error of, as |error| on
a log axis with the round-off band, so that round-off reads as round-off.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from coopctl.model.spatial import Array

#: An error at most this fraction of its quantity's scale is drawn as |error| on a log
#: axis (:func:`error_axis`); a larger one signed, on a linear axis.  (A millionth: the
#: QP's 3.6e-5 N squeeze error on paper_rigid's 50 N, 1e-14 m pose errors on 1 m, are
#: drawn on a log axis; a 0.03 N error of a mismatched plant, or a 2 um pose error,
#: signed.)
SMALL_ERROR = 1e-6
#: The round-off band of a log error axis: errors below this fraction of the quantity's
#: scale (about 5e6 double-precision epsilons: a chain of solves with condition
#: numbers up to 1e6) are round-off.
ROUND_OFF = 1e-9
#: Axis label of the time axis.
TIME_LABEL = "time [s]"


def new_figure(width: float, height: float) -> Any:
    """Return an empty matplotlib figure of ``width`` x ``height`` inches (constrained)."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def label_time_axes(grid: Any) -> None:
    """Label the lowest visible axis of each column of ``grid`` (rows x cols) in time.

    Its x label is :data:`TIME_LABEL` and its tick labels are shown (a shared x axis
    hides them on every row but the last, which may be a hidden axis).
    """
    rows, cols = grid.shape
    for c in range(cols):
        visible = [r for r in range(rows) if grid[r, c].get_visible()]
        if visible:
            ax = grid[visible[-1], c]
            ax.set_xlabel(TIME_LABEL)
            ax.tick_params(axis="x", labelbottom=True)


def time_grid(fig: Any, rows: int, cols: int = 1) -> Any:
    """Return a (rows, cols) array of axes of ``fig`` sharing one time axis, gridded."""
    grid = fig.subplots(rows, cols, sharex=True, squeeze=False)
    for ax in grid.flat:
        ax.grid(True, alpha=0.3)
    return grid


@dataclass(frozen=True)
class ErrorSeries:
    """One error time series of an :func:`error_axis`.

    Attributes
    ----------
    values
        The signed error (T,) in the axis' unit.
    label
        Its legend entry (e.g. ``"plant - demand"``).
    style
        Line keywords (``linestyle``, ``color``, ...).
    """

    values: Array
    label: str
    style: tuple[tuple[str, Any], ...] = ()


def is_small(errors: Sequence[Array], scale: float) -> bool:
    """Return whether every error is at most :data:`SMALL_ERROR` times ``scale`` (> 0)."""
    peak = max((float(np.abs(e).max()) for e in errors if e.size), default=0.0)
    return scale > 0 and peak <= SMALL_ERROR * scale


def error_axis(ax: Any, t: Array, series: Sequence[ErrorSeries], scale: float,
               name: str, unit: str) -> bool:
    """Draw ``series`` on ``ax``, as |error| on a log axis when small; return whether so.

    Small (:func:`is_small` against ``scale``, the size of the quantity the errors are
    of, in ``unit``): |error| on a log y axis, labelled ``|name| [unit]``, with the
    round-off band (below :data:`ROUND_OFF` x ``scale``) shaded; exact zeros are drawn
    at the axis' floor, a tenth of the smallest positive value shown but at least 1e-6
    of the band's top (values below it are drawn there too: deep round-off).
    Otherwise the signed errors on a linear axis, labelled ``name [unit]``.
    """
    small = is_small([s.values for s in series], scale)
    if not small:
        for s in series:
            if s.values.size:
                ax.plot(t, s.values, label=s.label, **dict(s.style))
        ax.axhline(0.0, color="0.5", linewidth=0.6)
        ax.set_ylabel(f"{name} [{unit}]")
        return False
    band = ROUND_OFF * scale
    drawn = [np.abs(s.values) for s in series]
    positive = [float(v[v > 0].min()) for v in drawn if np.any(v > 0)]
    # Exact zeros, and values deep in the round-off band, are drawn at the floor.
    floor = max(0.1 * min([band, *positive]), 1e-6 * band)
    ax.axhspan(floor, band, color="0.85", zorder=0,
               label=f"round-off band (< {ROUND_OFF:g} of {scale:.4g} {unit})")
    for s, values in zip(series, drawn, strict=True):
        if values.size:
            zero = " (0 throughout)" if not np.any(values) else ""
            ax.plot(t, np.maximum(values, floor), label=s.label + zero, **dict(s.style))
    ax.set_yscale("log")
    ax.grid(True, which="minor", axis="y", alpha=0.1)
    ax.set_ylabel(f"|{name}| [{unit}]")
    return True
