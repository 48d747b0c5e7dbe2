"""The table of a sweep: its grid of overrides, its rows and ``sweep.csv``.

:func:`parse_grid` reads the grid specs (``key.path=v1,v2,...``), :func:`combinations`
lists its points; each point's run is a row (:data:`BASE_COLUMNS`, the grid values and
its metrics flattened to ``metrics.*`` columns, :func:`flatten`) and
:func:`write_table` saves them as ``sweep.csv`` and returns the :class:`SweepResult`,
whose printed summary shows the metrics of the runs' class (:data:`SUMMARY_METRICS`).
"""

from __future__ import annotations

import csv
import io
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coopctl.app.files import atomic_write
from coopctl.errors import ConfigError

#: Columns every row has, before the grid values and metrics.
BASE_COLUMNS = ("run", "folder", "state", "complete", "stop_reason", "error")


#: The state of a point (the ``state`` column): ``done`` (completed), ``failed`` (raised,
#: or its worker was lost), ``diverged`` (the plant diverged: a partial folder),
#: ``timeout`` (over ``point_timeout``: stopped, a partial folder when it could write
#: one), ``cancelled`` (the sweep was interrupted: not started, or stopped with a
#: partial folder).
STATES = ("done", "failed", "diverged", "timeout", "cancelled")


@dataclass(frozen=True)
class SweepResult:
    """The table of a sweep.

    Attributes
    ----------
    folder
        The sweep folder (``sweep.csv`` and one sub-folder a run).
    grid
        The grid: key path -> its values (as given).
    rows
        One mapping per run: :data:`BASE_COLUMNS` (``state`` one of :data:`STATES`),
        the grid keys and ``metrics.*``.
    columns
        Column order of the CSV.
    csv
        Path of ``sweep.csv``.
    interrupted
        The signal that interrupted the sweep (``"SIGINT"``, ``"SIGTERM"``), or None.
    object_class
        The swept system's ``object_class`` (``rigid``, ``flexible``, ``articulated``),
        or None: the summary guesses it from the metrics (:func:`summary_class`).
    """

    folder: Path
    grid: Mapping[str, tuple[str, ...]]
    rows: tuple[Mapping[str, Any], ...]
    columns: tuple[str, ...]
    csv: Path
    interrupted: str | None = None
    object_class: str | None = None

    def _in(self, *states: str) -> tuple[Mapping[str, Any], ...]:
        return tuple(r for r in self.rows if r["state"] in states)

    @property
    def failed(self) -> tuple[Mapping[str, Any], ...]:
        """Rows of the runs that raised (or whose worker was lost)."""
        return self._in("failed")

    @property
    def stopped(self) -> tuple[Mapping[str, Any], ...]:
        """Rows of the runs that ran but stopped early: diverged or timed out."""
        return self._in("diverged", "timeout")

    @property
    def cancelled(self) -> tuple[Mapping[str, Any], ...]:
        """Rows of the points the interrupt cancelled (not started, or stopped)."""
        return self._in("cancelled")

    @property
    def ok(self) -> bool:
        """Whether every run completed."""
        return all(r["state"] == "done" for r in self.rows)

    @property
    def exit_code(self) -> int:
        """The command line's exit code for this sweep, as for a run.

        130 when Ctrl-C (SIGINT) interrupted it and 143 for SIGTERM, else 0 when every
        run completed and 3 when one failed, diverged or timed out
        (``raise SystemExit(result.exit_code)`` ends a script the same way).
        """
        if self.interrupted is not None:
            return 143 if self.interrupted == "SIGTERM" else 130
        return 0 if self.ok else 3

    def summary(self, max_metrics: int = 4) -> str:
        """Return a printable table: run, grid values, state and the class's metrics.

        The first ``max_metrics`` metrics of :data:`SUMMARY_METRICS` for the runs'
        class (:func:`summary_class`), each a column or, for a list, one column per
        unit of its largest |component| (:func:`summary_columns`).
        """
        metric_cols = summary_columns(self.columns, self.rows, max_metrics,
                                      self.object_class)
        cols = ["run", *self.grid, "status", *(c.header for c in metric_cols)]
        table = [[_fmt(r["run"]), *[_fmt(r[k]) for k in self.grid], status_text(r)[:60],
                  *[_fmt(c.value(r)) for c in metric_cols]] for r in self.rows]
        widths = [max(len(c), *(len(row[i]) for row in table)) if table else len(c)
                  for i, c in enumerate(cols)]
        lines = ["  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True))]
        lines += ["  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True))
                  for row in table]
        counts = {s: sum(r["state"] == s for r in self.rows) for s in STATES}
        extra = "".join(f", {counts[s]} {s}" for s in ("diverged", "timeout", "cancelled")
                        if counts[s])
        stop = f"; interrupted by {self.interrupted}" if self.interrupted else ""
        lines.append(f"{len(self.rows)} runs, {counts['failed']} failed{extra}{stop}; "
                     f"table: {self.csv}")
        return "\n".join(lines)


#: The metrics the summary shows, by class (:func:`summary_class`), in column order.
#: Rigid: the pose error, the internal wrench's error to its demand, the torques and
#: their use of the limits, the QP's failures; deformable (flexible and articulated,
#: whose runs have a vibration energy and no internal wrench): the vibration's decay
#: time and peak energy, the pose error, the torques and their use of the limits.
SUMMARY_METRICS: Mapping[str, tuple[str, ...]] = {
    "rigid": ("pose_max", "internal_error_rms", "tau_max", "tau_limit_ratio_max",
              "qp_failures"),
    "deformable": ("elastic_decay_time", "elastic_energy_peak", "pose_max", "tau_max",
                   "tau_limit_ratio_max"),
}
#: The unit of each summary metric (``None``: a ratio or a count); a pose metric's
#: components are split into their translations [m] and rotations [rad].
_UNITS: Mapping[str, str | None] = {
    "pose_max": "m, rad", "internal_error_rms": "N, N m", "tau_max": "N m",
    "tau_limit_ratio_max": None, "qp_failures": None, "elastic_decay_time": "s",
    "elastic_energy_peak": "J",
}


@dataclass(frozen=True)
class SummaryColumn:
    """One column of :meth:`SweepResult.summary`.

    A scalar metric, or the largest |component| of a list metric's components of one
    unit.

    Attributes
    ----------
    header
        The column's header, with its unit in brackets (e.g. ``pose_max [m]``).
    keys
        The row keys (``metrics.<name>`` or ``metrics.<name>.<i>``) it summarises.
    scalar
        Whether ``keys`` is one scalar metric, shown as it is.
    """

    header: str
    keys: tuple[str, ...]
    scalar: bool = False

    def value(self, row: Mapping[str, Any]) -> Any:
        """Return the row's value: the metric, the largest |component|, or None."""
        if self.scalar:
            return row.get(self.keys[0])
        numbers = [abs(float(v)) for v in (row.get(k) for k in self.keys)
                   if isinstance(v, int | float)]
        return max(numbers) if numbers else None


#: The summary class (:data:`SUMMARY_METRICS`) of each object class.
CLASS_OF_OBJECT = {"rigid": "rigid", "flexible": "deformable", "articulated": "deformable"}


def summary_class(rows: Sequence[Mapping[str, Any]], object_class: str | None = None
                  ) -> str | None:
    """Return the runs' class for the summary: ``rigid``, ``deformable`` or None.

    From the system's ``object_class`` when given (:data:`CLASS_OF_OBJECT`: a rigid
    cell shows its rigid columns even with no internal wrench).  Else guessed from the
    metrics: ``deformable`` when a row has a vibration energy
    (``metrics.elastic_energy_initial``), ``rigid`` when one has an internal-wrench
    error; None when no row has either (no run got as far as its metrics).

    Raises
    ------
    ConfigError
        For an ``object_class`` that is not one of :data:`CLASS_OF_OBJECT`.
    """
    if object_class is not None:
        if object_class not in CLASS_OF_OBJECT:
            raise ConfigError("object_class", f"must be one of {sorted(CLASS_OF_OBJECT)}, "
                              f"got {object_class!r}")
        return CLASS_OF_OBJECT[object_class]
    if any(r.get("metrics.elastic_energy_initial") is not None for r in rows):
        return "deformable"
    if any(k.startswith("metrics.internal_error_rms.") and v is not None
           for r in rows for k, v in r.items()):
        return "rigid"
    return None


def _split(name: str, keys: list[str]) -> list[SummaryColumn]:
    """Return the columns of a list metric ``name`` of the component ``keys``."""
    if name == "pose_max":   # (x, y, theta) or (x, y, z, rx, ry, rz)
        rot = 2 if len(keys) == 3 else 3
        out = [SummaryColumn(f"{name} [m]", tuple(keys[:rot])),
               SummaryColumn(f"{name} [rad]", tuple(keys[rot:]))]
        return [c for c in out if c.keys]
    unit = _UNITS.get(name)
    return [SummaryColumn(f"max |{name}|" + (f" [{unit}]" if unit else ""), tuple(keys))]


def summary_columns(columns: Sequence[str], rows: Sequence[Mapping[str, Any]],
                    max_metrics: int = 4, object_class: str | None = None
                    ) -> list[SummaryColumn]:
    """Return the summary's metric columns: the class's first ``max_metrics`` metrics.

    Of :data:`SUMMARY_METRICS` for :func:`summary_class` of ``rows``, in its order,
    those among ``columns`` (``metrics.<name>`` or its components
    ``metrics.<name>.<i>``) that some row has a value of (a metric that does not apply,
    e.g. the limit ratio of a run without limits, is passed over); none when the class
    is unknown.  ``object_class``: the system's, if known (:func:`summary_class`).
    """
    kind = summary_class(rows, object_class)
    out: list[SummaryColumn] = []
    used = 0
    for name in SUMMARY_METRICS[kind] if kind is not None else ():
        if used == max_metrics:
            break
        key = f"metrics.{name}"
        parts = sorted((c for c in columns if c.startswith(key + ".")),
                       key=lambda c: int(c.rsplit(".", 1)[1]))
        unit = _UNITS.get(name)
        cols = [SummaryColumn(name + (f" [{unit}]" if unit else ""), (key,), True)] \
            if key in columns else _split(name, parts) if parts else []
        if any(c.value(r) is not None for c in cols for r in rows):
            out.extend(cols)
            used += 1
    return out


def status_text(row: Mapping[str, Any]) -> str:
    """Return a row's state with its error or stop reason."""
    state = str(row["state"])
    detail = row["error"] or (row["stop_reason"] if state != "done" else None)
    if not detail:
        return state
    return str(detail) if str(detail).startswith(state) else f"{state}: {detail}"


def row_state(row: Mapping[str, Any]) -> str:
    """Return the state of a worker's row (a timeout or a cancellation is set by the sweep)."""
    if row.get("state") in STATES:
        return str(row["state"])
    if row.get("error"):
        return "failed"
    if row.get("complete"):
        return "done"
    reason = str(row.get("stop_reason") or "")
    return "diverged" if reason.startswith("diverged") else "cancelled"


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _split_values(text: str) -> list[str]:
    """Split ``v1,v2,...`` at top-level commas (``[0.1, 0.2],[0, 1]`` is two values)."""
    out, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    out.append(cur.strip())
    return out


def parse_grid(specs: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """``["a.b=1,2", "c=x,y"]`` -> ``{"a.b": ("1", "2"), "c": ("x", "y")}``.

    Raises
    ------
    ConfigError
        For a spec without ``=``, an empty key or value, or a key given twice.
    """
    grid: dict[str, tuple[str, ...]] = {}
    for spec in specs:
        key, sep, values = spec.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--grid {spec}", "expected key.path=v1,v2,...")
        vals = _split_values(values)
        if not vals or any(v == "" for v in vals):
            raise ConfigError(f"--grid {key}", f"empty value in '{values}'; give v1,v2,...")
        if key in grid:
            raise ConfigError(f"--grid {key}", "key given twice; list all its values once")
        grid[key] = tuple(vals)
    if not grid:
        raise ConfigError("--grid", "give at least one key.path=v1,v2,...")
    return grid


def combinations(grid: Mapping[str, Sequence[str]]) -> list[dict[str, str]]:
    """Every grid point, the last key varying fastest."""
    keys = list(grid)
    return [dict(zip(keys, vals, strict=True)) for vals in itertools.product(*grid.values())]


def flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    """Nested mappings and sequences as ``a.b.0`` columns (scalars kept)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for k, v in value.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(value, list | tuple):
        out = {}
        for i, v in enumerate(value):
            out.update(flatten(v, f"{prefix}.{i}" if prefix else str(i)))
        return out
    return {prefix: value}


def failed_row(out_dir: str, error: str) -> dict[str, Any]:
    """Return the row of a point that raised ``error`` (or whose worker was lost)."""
    return {"folder": out_dir, "complete": False, "stop_reason": None, "error": error}


def cancelled_row(out_dir: str, started: bool) -> dict[str, Any]:
    """Return the row of a point the interrupt cancelled.

    The point was never started (no folder), or its worker ended without answering.
    """
    why = ("cancelled: the sweep was interrupted during this run, whose worker ended "
           "without answering" if started else "cancelled: not started (the sweep was "
           "interrupted)")
    return {"folder": out_dir if started else "", "complete": False, "stop_reason": why,
            "error": None, "state": "cancelled"}


def write_table(folder: Path, grid: Mapping[str, tuple[str, ...]],
                points: Sequence[Mapping[str, str]], rows: Sequence[Mapping[str, Any]],
                interrupted: str | None, object_class: str | None = None) -> SweepResult:
    """Write ``sweep.csv`` of the points' rows into ``folder`` and return the table.

    Parameters
    ----------
    folder
        The sweep folder.
    grid
        The grid: key path -> its values.
    points
        The grid points (:func:`combinations`), in run order.
    rows
        The row of each point, as its worker returned it (``state`` set from it,
        :func:`row_state`).
    interrupted
        The signal that interrupted the sweep, or None.
    object_class
        The swept system's object class, or None (:attr:`SweepResult.object_class`).
    """
    table = []
    for i, (point, row) in enumerate(zip(points, rows, strict=True)):
        table.append({"run": i, **point, **row, "state": row_state(row)})
    metric_cols = sorted({k for r in table for k in r if k.startswith("metrics.")})
    columns = (*BASE_COLUMNS[:1], *grid, *BASE_COLUMNS[1:], *metric_cols)
    csv_path = folder / "sweep.csv"
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=list(columns), extrasaction="ignore")
    writer.writeheader()
    for r in table:
        writer.writerow({c: "" if r.get(c) is None else r.get(c) for c in columns})
    atomic_write(csv_path, lambda fh: fh.write(text.getvalue().encode()))
    return SweepResult(folder, grid, tuple(table), tuple(columns), csv_path, interrupted,
                       object_class)
