"""The PNG plots of a run folder, drawn from a run's arrays.

``pose_error.png`` and ``internal_wrench.png`` (when the class has internal wrenches;
:mod:`coopctl.app.figures_errors`), ``torques.png``
(:mod:`coopctl.app.figures_torques`), ``elastic.png`` (when N > 0;
:mod:`coopctl.app.figures_elastic`) and ``solve_time.png`` (here), drawn from
:meth:`~coopctl.sim.result.ClosedLoopResult.arrays` one figure at a time
(:func:`figures`) and saved atomically (:func:`save_figure`).  Every panel's axes are
labelled with their units, every visible bottom axis ``time [s]``
(:mod:`coopctl.app.figures_axes`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from coopctl.app.figures_axes import TIME_LABEL, new_figure
from coopctl.app.figures_elastic import elastic_figure
from coopctl.app.figures_errors import internal_wrench_figure, pose_error_figure
from coopctl.app.figures_torques import torques_figure
from coopctl.app.files import atomic_write
from coopctl.errors import ModelError
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem


def save_figure(fig: Any, path: Path) -> None:
    """Save a matplotlib figure as a PNG (100 dpi) at ``path``, atomically.

    Linear y axes are labelled without an offset.
    """
    for ax in fig.axes:
        if ax.get_yscale() == "linear":
            ax.ticklabel_format(axis="y", useOffset=False)
    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=100))


def _timing_figure(arrays: Mapping[str, Array], system: CooperativeSystem,
                   t: Array) -> Any:
    """Draw ``solve_time.png``: the wall time [us] of the solve and of the whole tick."""
    fig = new_figure(8, 3.5)
    ax = fig.subplots()
    for name, label in (("solve_time", "QP / distribution solve"), ("tick_time", "whole tick")):
        v = 1e6 * np.asarray(arrays[name], dtype=float)
        if v.size:
            line, = ax.plot(t, v, linewidth=0.8, label=f"{label} (median {np.median(v):.0f} us)")
            ax.axhline(float(np.median(v)), color=line.get_color(), linestyle="--",
                       linewidth=0.8)
    ax.set_ylabel("wall time [us]")
    ax.set_xlabel(TIME_LABEL)
    ax.set_title("controller timing per tick")
    ax.grid(True, alpha=0.3)
    if t.size:
        ax.legend(loc="best", fontsize=8)
    return fig


def _always(arrays: Mapping[str, Array]) -> bool:
    return True


def _has_columns(key: str) -> Callable[[Mapping[str, Array]], bool]:
    """Return whether a run's array ``key`` is 2-D with at least one column."""
    def applies(arrays: Mapping[str, Array]) -> bool:
        a = np.asarray(arrays[key])
        return a.ndim == 2 and bool(a.shape[1])

    return applies


#: The plots in file order: (file name, whether the run has it, how to draw it).
_PLOTS: tuple[tuple[str, Callable[[Mapping[str, Array]], bool],
                    Callable[[Mapping[str, Array], CooperativeSystem, Array], Any]], ...] = (
    ("pose_error.png", _always, pose_error_figure),
    ("torques.png", _always, torques_figure),
    ("internal_wrench.png", _has_columns("internal_wrench"), internal_wrench_figure),
    ("elastic.png", _has_columns("q_e"), elastic_figure),
    ("solve_time.png", _always, _timing_figure),
)


def plot_files(arrays: Mapping[str, Array]) -> list[str]:
    """Return the names of the plots :func:`write_plots` writes for a run's arrays."""
    return [name for name, applies, _ in _PLOTS if applies(arrays)]


def figures(arrays: Mapping[str, Array], system: CooperativeSystem
            ) -> Iterator[tuple[str, Any]]:
    """(file name, matplotlib figure) of each plot of :func:`write_plots`, one at a time."""
    t = np.asarray(arrays["t"], dtype=float)
    sensors = str(arrays["sensors"]) if "sensors" in arrays else "oracle"
    for name, applies, draw in _PLOTS:
        if applies(arrays):
            fig = draw(arrays, system, t)
            if sensors == "oracle":   # every plot says what the controller read
                fig.text(0.995, 0.005, "oracle: the controller read the plant's own state",
                         ha="right", va="bottom", fontsize=7, color="0.3")
            yield name, fig


def write_plots(arrays: Mapping[str, Array], system: CooperativeSystem, folder: Path
                ) -> list[Path]:
    """Write the PNG plots of a run's arrays (:meth:`ClosedLoopResult.arrays`) into ``folder``.

    Returns
    -------
    list of Path
        ``pose_error.png`` (mm, mrad; |error| on a log axis when it is round-off),
        ``torques.png`` (a row per arm with actuated joints, limits dashed where there
        are limits), ``internal_wrench.png`` (the plant's, the estimate and the demand
        per named direction; when k > 0), ``elastic.png`` (vibration energy on a log
        axis and modal coordinates, about the rest shape; when N > 0) and
        ``solve_time.png`` (:func:`plot_files`).
    """
    written = []
    for name, fig in figures(arrays, system):
        save_figure(fig, folder / name)
        written.append(folder / name)
    return written


def save_next(drawn: Iterator[tuple[str, Any]], name: str, folder: Path) -> None:
    """Draw the next figure of ``drawn`` (:func:`figures`; it must be ``name``) and save it.

    Raises
    ------
    ModelError
        If the next figure is another plot than ``name``.
    """
    got, fig = next(drawn)
    if got != name:
        raise ModelError(f"plot {got} came where {name} was expected")
    save_figure(fig, folder / name)
