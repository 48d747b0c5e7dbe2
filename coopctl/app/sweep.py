"""Parameter sweeps: every combination of a grid of config overrides, run in parallel.

Each run is :func:`coopctl.app.experiment.run_experiment` on the config with the
overrides ``key.path=value`` of one grid point (plus the fixed ones), in its own
sub-folder of the sweep folder.  Runs go to local worker processes or to a Dask
distributed cluster (``dask.distributed.Client(address)``, the ``dask`` extra).
The result is one table, a row per run: its grid values, folder, completion, stop
reason or error, and its metrics flattened to columns (``pose_rms.0``, ``a.b``),
saved as ``sweep.csv``.  A failing run is a row with its error, never a crash of
the sweep; bad grid keys fail before any run.  :attr:`SweepResult.exit_code` is
the command line's: 0 when every run completed, 3 otherwise.

The local workers are plain interpreters on :mod:`coopctl.app._sweep_worker` (jobs
and rows as JSON lines over pipes), not :mod:`multiprocessing` children: a
``spawn`` child re-imports the caller's ``__main__``, so a script that calls
:func:`sweep` at its top level, without an ``if __name__ == "__main__":`` guard,
would run again in every worker (and its nested sweep would break the pool).
These workers never import it, so such a script works, and runs once.

The parts: the grid and the table (:mod:`coopctl.app.sweep_table`), one point's run
(:mod:`coopctl.app.sweep_point`), the local workers (:mod:`coopctl.app.sweep_local`)
and the Dask cluster (:mod:`coopctl.app.sweep_dask`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from coopctl.app.files import out_folder
from coopctl.app.overrides import check_overrides, resolve_config
from coopctl.app.signal_record import SignalRecord
from coopctl.app.sweep_dask import connect, run_remote
from coopctl.app.sweep_local import run_local
from coopctl.app.sweep_point import Job
from coopctl.app.sweep_table import (
    SweepResult,
    combinations,
    parse_grid,
    row_state,
    status_text,
    write_table,
)
from coopctl.errors import ConfigError, CoopctlError


def sweep(config: str | Path, grid: Mapping[str, Sequence[str]] | Sequence[str],
          fixed: Sequence[str] = (), workers: int | None = None,
          dask_address: str | None = None, out_dir: str | Path | None = None,
          record: bool = True, progress: bool = False, point_timeout: float | None = None,
          connect_timeout: float = 5.0) -> SweepResult:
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
    point_timeout
        Wall-time limit of one point [s] (None: none), from the start of its run (its
        worker's imports excluded).  A point over it gets SIGINT, so it writes its
        partial folder, and is killed if it has not answered
        :data:`~coopctl.app.sweep_local.KILL_GRACE` s later; its state is ``timeout``.
        On Dask each point then runs in its own interpreter on the Dask worker, limited
        the same way.
    connect_timeout
        Seconds to connect to the Dask scheduler before giving up.

    Returns
    -------
    SweepResult
        The table, a ``state`` (:data:`~coopctl.app.sweep_table.STATES`) a point;
        :attr:`SweepResult.exit_code` is the command line's: 0 when every point is
        done, 3 when one failed, diverged or timed out, 130 when Ctrl-C interrupted the
        sweep and 143 for SIGTERM.

    Raises
    ------
    ConfigError
        Before any run, for a bad grid spec, an unknown key or an invalid value, a
        bad ``workers`` or ``point_timeout``.
    CoopctlError
        Before any run, for a Dask scheduler that does not answer within
        ``connect_timeout``.

    Ctrl-C or SIGTERM (in the main thread) cancels the points not started, forwards
    SIGINT to the running local workers (each run writes its partial folder, within a
    tick) and waits for them (:data:`~coopctl.app.sweep_local.KILL_GRACE` s at most; a
    second signal kills them at once), then writes ``sweep.csv`` with every point's
    state and returns (``exit_code`` 130, or 143 for SIGTERM).  On Dask the same holds
    through a Dask ``Event`` that every point polls
    (:data:`~coopctl.app.sweep_point.STOP_POLL` s): points not started return
    cancelled, running ones stop and write their partial folders, and the sweep waits
    for them.

    A script may call this at its top level: the local workers are not
    :mod:`multiprocessing` children and never import the caller's ``__main__``.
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
    if point_timeout is not None and not (math.isfinite(point_timeout) and point_timeout > 0):
        raise ConfigError("--point-timeout", f"must be a positive number of seconds, got "
                          f"{point_timeout}")
    folder = out_folder(cfg_path, out_dir, root="sweeps")
    client = connect(dask_address, connect_timeout) if dask_address is not None else None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        width = max(3, len(str(len(points) - 1)))
        jobs = [(str(cfg_path), [*fixed, *(f"{k}={v}" for k, v in p.items())],
                 str((folder / f"run-{i:0{width}d}").resolve()), record)
                for i, p in enumerate(points)]
        rows, interrupted = _dispatch(jobs, workers, client, progress, point_timeout)
    finally:
        if client is not None:
            client.close()
    return write_table(folder, spec, points, rows, interrupted,
                       object_class=_object_class(cfg_path, fixed, spec))


def _object_class(cfg_path: Path, fixed: Sequence[str],
                  spec: Mapping[str, tuple[str, ...]]) -> str | None:
    """Return the swept system's object class, or None where the grid may change it.

    The table's summary columns follow it (:func:`~coopctl.app.sweep_table.summary_class`);
    a grid over the object, the arms or the grasps leaves the table to guess it from
    each row's metrics.
    """
    if any(k.split(".")[0] in ("object", "arms", "grasps") for k in spec):
        return None
    try:
        from coopctl.config.system_builder import build_system

        return build_system(resolve_config(cfg_path, list(fixed)), cfg_path.parent).object_class
    except CoopctlError:
        return None


def _dispatch(jobs: list[Job], workers: int | None, client: Any, progress: bool,
              point_timeout: float | None) -> tuple[list[dict[str, Any]], str | None]:
    """Run the jobs; return their rows and the signal that interrupted them (or None)."""
    def note(i: int, row: dict[str, Any]) -> None:
        if progress:
            status = status_text({**row, "state": row_state(row)})
            print(f"sweep: run {i} {' '.join(jobs[i][1])}: {status}", flush=True)

    with SignalRecord() as signals:
        if client is not None:
            rows = run_remote(client, jobs, note, point_timeout, signals.names)
        else:
            n = workers if workers is not None else min(2, os.cpu_count() or 1)
            rows = run_local(jobs, n, note, point_timeout, signals.names)
    return rows, (signals.names[0] if signals.names else None)
