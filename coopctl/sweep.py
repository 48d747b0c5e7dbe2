"""Parameter sweeps: every combination of a grid of config overrides, run in parallel.

Each run is :func:`coopctl.experiment.run_experiment` on the config with the
overrides ``key.path=value`` of one grid point (plus the fixed ones), in its own
sub-folder of the sweep folder.  Runs go to local processes
(:class:`concurrent.futures.ProcessPoolExecutor`) or to a Dask distributed
cluster (``dask.distributed.Client(address)``, the ``dask`` extra).  The result
is one table, a row per run: its grid values, folder, completion, stop reason
or error, and its metrics flattened to columns (``pose_rms.0``, ``a.b``), saved
as ``sweep.csv``.  A failing run is a row with its error, never a crash of the
sweep; bad grid keys fail before any run.
"""

from __future__ import annotations

import csv
import io
import itertools
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError, CoopctlError
from .experiment import atomic_write, check_overrides, out_folder, run_experiment

#: Thread-count variables of the BLAS libraries, set to 1 in local workers.
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

#: Columns every row has, before the grid values and metrics.
BASE_COLUMNS = ("run", "folder", "complete", "stop_reason", "error")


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
        One mapping per run: :data:`BASE_COLUMNS`, the grid keys and ``metrics.*``.
    columns
        Column order of the CSV.
    csv
        Path of ``sweep.csv``.
    """

    folder: Path
    grid: Mapping[str, tuple[str, ...]]
    rows: tuple[Mapping[str, Any], ...]
    columns: tuple[str, ...]
    csv: Path

    @property
    def failed(self) -> tuple[Mapping[str, Any], ...]:
        """Rows of the runs that raised."""
        return tuple(r for r in self.rows if r["error"])

    def summary(self, max_metrics: int = 4) -> str:
        """A printable table: run, grid values, status and the first metrics."""
        metric_cols = [c for c in self.columns if c.startswith("metrics.")][:max_metrics]
        cols = ["run", *self.grid, "status", *metric_cols]
        table = [[_fmt(r["run"]), *[_fmt(r[k]) for k in self.grid],
                  ("error: " + str(r["error"]))[:60] if r["error"] else
                  ("complete" if r["complete"] else f"stopped: {r['stop_reason']}"[:60]),
                  *[_fmt(r.get(c)) for c in metric_cols]] for r in self.rows]
        widths = [max(len(c), *(len(row[i]) for row in table)) if table else len(c)
                  for i, c in enumerate(cols)]
        lines = ["  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True))]
        lines += ["  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True))
                  for row in table]
        n_fail = len(self.failed)
        lines.append(f"{len(self.rows)} runs, {n_fail} failed; table: {self.csv}")
        return "\n".join(lines)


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


def run_one(config: str, overrides: Sequence[str], out_dir: str, record: bool) -> dict[str, Any]:
    """One run of the sweep (in a worker): a row, with the error instead of raising."""
    row: dict[str, Any] = {"folder": out_dir, "complete": False, "stop_reason": None,
                           "error": None}
    try:
        res = run_experiment(config, list(overrides), out_dir=out_dir, record=record,
                             progress=False)
        row["folder"] = str(res.folder)
        row["complete"] = bool(res.complete)
        reason = res.stop_reason
        row["stop_reason"] = None if reason is None else str(reason)
        row.update(flatten(dict(res.metrics), "metrics"))
    except Exception as exc:  # noqa: BLE001 - a failing run is a row, not a crash
        row["error"] = f"{type(exc).__name__}: {exc}"
    return row


def sweep(config: str | Path, grid: Mapping[str, Sequence[str]] | Sequence[str],
          fixed: Sequence[str] = (), workers: int | None = None,
          dask_address: str | None = None, out_dir: str | Path | None = None,
          record: bool = True, progress: bool = False) -> SweepResult:
    """Run ``config`` at every combination of ``grid``.

    Parameters
    ----------
    config
        Path to a YAML config.
    grid
        Key path -> values (strings, as on the command line), or specs
        ``"key.path=v1,v2"``.
    fixed
        Overrides ``"key.path=value"`` applied to every run (before the grid's).
    workers
        Local worker processes; default ``min(2, os.cpu_count())``.  Ignored with
        ``dask_address``.
    dask_address
        Address of a Dask scheduler (``tcp://host:8786``): the runs go there.
    out_dir
        The sweep folder; default ``sweeps/<config stem>-<YYYYmmdd-HHMMSS>``.
    record
        Passed to each run (write its recording or not).
    progress
        Print one line as each run finishes.

    Raises
    ------
    ConfigError
        Before any run, for a bad grid spec, an unknown key or an invalid value.
    """
    cfg_path = Path(config).resolve()
    if not cfg_path.is_file():
        raise ConfigError(str(config), "config file not found")
    spec = parse_grid(list(grid)) if not isinstance(grid, Mapping) else {
        k: tuple(str(v) for v in vals) for k, vals in grid.items()}
    points = combinations(spec)
    for point in points:  # every key and value, before any run
        check_overrides(cfg_path, [*fixed, *(f"{k}={v}" for k, v in point.items())])
    if workers is not None and workers < 1:
        raise ConfigError("--workers", f"must be >= 1, got {workers}")
    folder = out_folder(cfg_path, out_dir, root="sweeps")
    folder.mkdir(parents=True, exist_ok=True)
    width = max(3, len(str(len(points) - 1)))
    jobs = [(str(cfg_path), [*fixed, *(f"{k}={v}" for k, v in p.items())],
             str((folder / f"run-{i:0{width}d}").resolve()), record)
            for i, p in enumerate(points)]
    rows = _dispatch(jobs, workers, dask_address, progress)
    table = []
    for i, (point, row) in enumerate(zip(points, rows, strict=True)):
        table.append({"run": i, **point, **row})
    metric_cols = sorted({k for r in table for k in r if k.startswith("metrics.")})
    columns = (*BASE_COLUMNS[:1], *spec, *BASE_COLUMNS[1:], *metric_cols)
    csv_path = folder / "sweep.csv"
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=list(columns), extrasaction="ignore")
    writer.writeheader()
    for r in table:
        writer.writerow({c: "" if r.get(c) is None else r.get(c) for c in columns})
    atomic_write(csv_path, lambda fh: fh.write(text.getvalue().encode()))
    return SweepResult(folder, spec, tuple(table), tuple(columns), csv_path)


def _collect(futures: Sequence[Any], jobs: list[tuple[str, list[str], str, bool]],
             note: Callable[[int, dict[str, Any]], None]) -> list[dict[str, Any]]:
    """The rows of finished futures (local or Dask), in job order; a worker that was
    lost or crashed is a failed row."""
    rows = []
    for i, fut in enumerate(futures):
        try:
            row = fut.result()
        except Exception as exc:  # noqa: BLE001 - a lost worker is a failed row
            row = {"folder": jobs[i][2], "complete": False, "stop_reason": None,
                   "error": f"{type(exc).__name__}: {exc}"}
        note(i, row)
        rows.append(row)
    return rows


def _dispatch(jobs: list[tuple[str, list[str], str, bool]], workers: int | None,
              dask_address: str | None, progress: bool) -> list[dict[str, Any]]:
    def note(i: int, row: dict[str, Any]) -> None:
        if progress:
            status = ("error: " + str(row["error"])) if row["error"] else (
                "complete" if row["complete"] else f"stopped: {row['stop_reason']}")
            print(f"sweep: run {i} {' '.join(jobs[i][1])}: {status}", flush=True)

    if dask_address is not None:
        try:
            from dask.distributed import Client
        except ImportError as exc:
            raise CoopctlError("--dask needs the 'dask' extra: pip install "
                               "'coopctl[dask]'") from exc
        with Client(dask_address) as client:
            return _collect([client.submit(run_one, *job, pure=False) for job in jobs],
                            jobs, note)
    n = workers if workers is not None else min(2, os.cpu_count() or 1)
    # One BLAS thread a worker, as Dask's nannies set: no oversubscription, and the
    # same summation order (bit-identical metrics) locally and on a cluster.
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ.setdefault(k, "1")
    try:
        with ProcessPoolExecutor(max_workers=n, mp_context=get_context("spawn")) as pool:
            return _collect([pool.submit(run_one, *job) for job in jobs], jobs, note)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
