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
"""

from __future__ import annotations

import asyncio
import csv
import io
import itertools
import json
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coopctl.app._sweep_worker import BOOTSTRAP
from coopctl.app.experiment import atomic_write, check_overrides, out_folder, run_experiment
from coopctl.errors import ConfigError, CoopctlError

#: Thread-count variables of the BLAS libraries, set to 1 in local workers.
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

#: Columns every row has, before the grid values and metrics.
BASE_COLUMNS = ("run", "folder", "state", "complete", "stop_reason", "error")


#: The state of a point (the ``state`` column): ``done`` (completed), ``failed`` (raised,
#: or its worker was lost), ``diverged`` (the plant diverged: a partial folder),
#: ``timeout`` (over ``point_timeout``: stopped, a partial folder when it could write
#: one), ``cancelled`` (the sweep was interrupted: not started, or stopped with a
#: partial folder).
STATES = ("done", "failed", "diverged", "timeout", "cancelled")

#: Seconds a point's worker has, after the SIGINT of a timeout or an interrupt, to
#: write its partial folder before it is killed.
KILL_GRACE = 30.0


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
    """

    folder: Path
    grid: Mapping[str, tuple[str, ...]]
    rows: tuple[Mapping[str, Any], ...]
    columns: tuple[str, ...]
    csv: Path
    interrupted: str | None = None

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
        """Return a printable table: run, grid values, state and the first metrics."""
        metric_cols = [c for c in self.columns if c.startswith("metrics.")][:max_metrics]
        cols = ["run", *self.grid, "status", *metric_cols]
        table = [[_fmt(r["run"]), *[_fmt(r[k]) for k in self.grid], _status(r)[:60],
                  *[_fmt(r.get(c)) for c in metric_cols]] for r in self.rows]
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


def _status(row: Mapping[str, Any]) -> str:
    """Return a row's state with its error or stop reason."""
    state = str(row["state"])
    detail = row["error"] or (row["stop_reason"] if state != "done" else None)
    if not detail:
        return state
    return str(detail) if str(detail).startswith(state) else f"{state}: {detail}"


def _state(row: Mapping[str, Any]) -> str:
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


def run_one(config: str, overrides: Sequence[str], out_dir: str, record: bool,
            stop_event: str | None = None) -> dict[str, Any]:
    """One run of the sweep (in a worker): a row, with the error instead of raising.

    ``stop_event`` names a Dask ``Event`` (on a Dask worker): set before the run, the
    point is not started (a cancelled row); set during it, the run stops within
    :data:`_STOP_POLL` s and a tick and writes its partial folder.
    """
    row: dict[str, Any] = {"folder": out_dir, "complete": False, "stop_reason": None,
                           "error": None}
    stop = None if stop_event is None else _EventPoll(stop_event)
    if stop is not None and stop():
        return _cancelled_row(out_dir, False)
    try:
        res = run_experiment(config, list(overrides), out_dir=out_dir, record=record,
                             progress=False, stop=stop)
        row["folder"] = str(res.folder)
        row["complete"] = bool(res.complete)
        reason = res.stop_reason
        row["stop_reason"] = None if reason is None else str(reason)
        row.update(flatten(dict(res.metrics), "metrics"))
    except Exception as exc:  # noqa: BLE001 - a failing run is a row, not a crash
        row["error"] = f"{type(exc).__name__}: {exc}"
    return row


#: How often [s of wall time] a point on a Dask worker asks whether the sweep was
#: interrupted (one round trip to the scheduler).
_STOP_POLL = 0.2


class _EventPoll:
    """A Dask ``Event`` read at most every :data:`_STOP_POLL` s.

    A callable that returns ``"the sweep was interrupted"`` once the event is set, else
    None.
    """

    def __init__(self, name: str) -> None:
        from distributed import Event

        self.event = Event(name)
        self.next = 0.0
        self.seen = False

    def __call__(self) -> str | None:
        now = time.monotonic()
        if not self.seen and now >= self.next:
            self.next = now + _STOP_POLL
            self.seen = bool(self.event.is_set())
        return "the sweep was interrupted" if self.seen else None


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
        partial folder, and is killed if it has not answered :data:`KILL_GRACE` s
        later; its state is ``timeout``.  On Dask each point then runs in its own
        interpreter on the Dask worker, limited the same way.
    connect_timeout
        Seconds to connect to the Dask scheduler before giving up.

    Returns
    -------
    SweepResult
        The table, a ``state`` (:data:`STATES`) a point; :attr:`SweepResult.exit_code`
        is the command line's: 0 when every point is done, 3 when one failed, diverged
        or timed out, 130 when Ctrl-C interrupted the sweep and 143 for SIGTERM.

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
    tick) and waits for them (:data:`KILL_GRACE` s at most; a second signal kills
    them at once), then writes ``sweep.csv`` with every point's state and returns
    (``exit_code`` 130, or 143 for SIGTERM).  On Dask the same holds through a Dask
    ``Event`` that every point polls (:data:`_STOP_POLL` s): points not started
    return cancelled, running ones stop and write their partial folders, and the
    sweep waits for them.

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
    client = _connect(dask_address, connect_timeout) if dask_address is not None else None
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
    table = []
    for i, (point, row) in enumerate(zip(points, rows, strict=True)):
        table.append({"run": i, **point, **row, "state": _state(row)})
    metric_cols = sorted({k for r in table for k in r if k.startswith("metrics.")})
    columns = (*BASE_COLUMNS[:1], *spec, *BASE_COLUMNS[1:], *metric_cols)
    csv_path = folder / "sweep.csv"
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=list(columns), extrasaction="ignore")
    writer.writeheader()
    for r in table:
        writer.writerow({c: "" if r.get(c) is None else r.get(c) for c in columns})
    atomic_write(csv_path, lambda fh: fh.write(text.getvalue().encode()))
    return SweepResult(folder, spec, tuple(table), tuple(columns), csv_path, interrupted)


Job = tuple[str, list[str], str, bool]


def _failed_row(out_dir: str, error: str) -> dict[str, Any]:
    return {"folder": out_dir, "complete": False, "stop_reason": None, "error": error}


def _cancelled_row(out_dir: str, started: bool) -> dict[str, Any]:
    """Return the row of a point the interrupt cancelled.

    The point was never started (no folder), or its worker ended without answering.
    """
    why = ("cancelled: the sweep was interrupted during this run, whose worker ended "
           "without answering" if started else "cancelled: not started (the sweep was "
           "interrupted)")
    return {"folder": out_dir if started else "", "complete": False, "stop_reason": why,
            "error": None, "state": "cancelled"}


def _connect(address: str, timeout: float) -> Any:
    """Connect a Dask client to the scheduler at ``address``.

    Raises a :class:`CoopctlError` naming it when it does not answer within
    ``timeout`` s.
    """
    try:
        from dask.distributed import Client
    except ImportError as exc:
        raise CoopctlError("--dask needs the 'dask' extra: pip install "
                           "'coopctl[dask]'") from exc
    try:
        # distributed's connect() bounds the TCP connect but not the handshake read
        # after it: a listener that never speaks would hang Client() for ever.  A
        # probe under a hard deadline first (in its own thread and event loop).
        with ThreadPoolExecutor(1) as pool:
            pool.submit(asyncio.run, _probe(address, timeout)).result()
        return Client(address, timeout=timeout)
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ValueError (address)
        detail = " ".join(str(exc).split())[:300] or "no answer to the handshake"
        raise CoopctlError(f"--dask {address}: no Dask scheduler answered within {timeout:g} s "
                           f"({type(exc).__name__}: {detail}); check the address and that "
                           "the scheduler runs and is reachable") from None


async def _probe(address: str, timeout: float) -> None:
    """Open and close a comm to ``address`` within ``timeout`` s, or raise.

    The handshake is included.
    """
    from distributed.comm import connect

    comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout)
    await comm.close()


def _worker_command() -> list[str]:
    """Return the command of one local worker (:mod:`coopctl.app._sweep_worker`)."""
    return [sys.executable, "-c", BOOTSTRAP]


def _worker_env() -> dict[str, str]:
    # One BLAS thread a worker, as Dask's nannies set: no oversubscription, and the
    # same summation order (bit-identical metrics) locally and on a cluster.
    env = dict(os.environ)
    for k in _THREAD_VARS:
        env.setdefault(k, "1")
    return env


class _Worker:
    """One local worker process, asked one job at a time.

    A thread reads its answers into a queue (None at the end of its output).
    """

    def __init__(self, env: Mapping[str, str]) -> None:
        # Its own session on POSIX: a terminal's Ctrl-C reaches the sweep only, which
        # forwards exactly one SIGINT to each running worker.
        self.proc = subprocess.Popen(_worker_command(), stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, env=dict(env), text=True,
                                     encoding="ascii", start_new_session=os.name == "posix")
        self.answers: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self.retire = False
        threading.Thread(target=self._read, daemon=True).start()
        self._send([str(entry) for entry in sys.path])

    def _read(self) -> None:
        assert self.proc.stdout is not None
        try:
            for line in self.proc.stdout:
                if line.strip():
                    self.answers.put(json.loads(line))
        except (OSError, ValueError):
            pass
        finally:
            self.answers.put(None)

    def _send(self, value: Any) -> bool:
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(json.dumps(value) + "\n")
            self.proc.stdin.flush()
        except (OSError, ValueError):  # a dead worker's pipe
            return False
        return True

    def get(self, timeout: float | None) -> dict[str, Any] | None:
        """Return the next answer (None: the worker ended).

        Raises :class:`queue.Empty` after ``timeout`` s.
        """
        return self.answers.get(timeout=timeout)

    def interrupt(self) -> None:
        """SIGINT: its run stops within a tick and writes its partial folder."""
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(signal.SIGINT)
            except OSError:
                pass

    def kill(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.kill()
            except OSError:
                pass

    def close(self, grace: float = KILL_GRACE) -> None:
        """End the worker's input: it exits once its current job is done.

        It is killed if it has not ``grace`` s later.
        """
        try:
            if self.proc.stdin is not None:
                self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(grace)
        except subprocess.TimeoutExpired:
            self.kill()
            self.proc.wait()

    def run(self, job: Job, point_timeout: float | None, grace: float,
            stop: Callable[[], str | None] | None = None) -> dict[str, Any] | None:
        """Run a job and return its row, or None if the worker ended without answering.

        The row has ``state`` set for a timeout.  Over ``point_timeout`` s from the start
        of the run: SIGINT, then kill after ``grace`` s; the worker is then retired.
        ``stop()`` (polled every :data:`_STOP_POLL` s) returning a text sends the SIGINT
        at once, and the row of the partial run is returned.
        """
        if not self._send(list(job)):
            return None
        answer = self.get(None)
        if answer is None or not answer.get("started"):
            return answer
        end = math.inf if point_timeout is None else time.monotonic() + point_timeout
        while True:
            wait = end - time.monotonic()
            if stop is not None:
                wait = min(wait, _STOP_POLL)
            try:
                return self.get(max(wait, 0.0) if math.isfinite(wait) else None)
            except queue.Empty:
                pass
            if stop is not None and stop():
                self.retire = True
                self.interrupt()
                try:
                    return self.get(grace)
                except queue.Empty:
                    self.kill()
                    return None
            if time.monotonic() >= end:
                break
        self.retire = True
        self.interrupt()
        try:
            row = self.get(grace)
        except queue.Empty:
            row = None
        limit = f"timeout: over point_timeout = {point_timeout:g} s"
        if row is None:
            self.kill()
            return _failed_row(job[2], f"Timeout: over point_timeout = {point_timeout:g} s "
                               f"and killed {grace:g} s after its SIGINT (no partial "
                               "results)") | {"state": "timeout", "stop_reason": limit}
        reason = row.get("stop_reason")
        return {**row, "state": "timeout",
                "stop_reason": limit + (f"; the run: {reason}" if reason else "")}


def run_isolated(config: str, overrides: Sequence[str], out_dir: str, record: bool,
                 point_timeout: float, grace: float = KILL_GRACE,
                 stop_event: str | None = None) -> dict[str, Any]:
    """Run one sweep point in a fresh local worker process.

    The run is limited to ``point_timeout`` s (the Dask path with a point timeout: a
    Dask worker's thread cannot be stopped, a process can); ``stop_event`` as for
    :func:`run_one` (the process gets a SIGINT).
    """
    stop = None if stop_event is None else _EventPoll(stop_event)
    if stop is not None and stop():
        return _cancelled_row(out_dir, False)
    worker = _Worker(_worker_env())
    try:
        row = worker.run((config, list(overrides), out_dir, record), point_timeout, grace,
                         stop)
    finally:
        worker.close(grace)
    if row is None:
        return _failed_row(out_dir, "WorkerLost: the run's process exited with code "
                           f"{worker.proc.returncode} during this run")
    return row


class _Signals:
    """SIGINT and SIGTERM recorded, not raised, while the sweep runs.

    Main thread only: elsewhere nothing is installed and :attr:`names` stays empty.
    """

    def __init__(self) -> None:
        self.names: list[str] = []
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._record)
        return self

    def _record(self, signum: int, frame: Any) -> None:
        self.names.append(signal.Signals(signum).name)

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _local(jobs: list[Job], n: int, note: Callable[[int, dict[str, Any]], None],
           point_timeout: float | None, signals: _Signals) -> list[dict[str, Any]]:
    """Run the jobs on ``n`` local workers.

    Each worker is a thread feeding its own worker process the next job; a worker that
    dies is a failed row for its job and is replaced.  A signal in ``signals`` cancels
    the jobs not started and interrupts the running ones (see :func:`sweep`).
    """
    env = _worker_env()
    todo = list(range(len(jobs)))[::-1]
    rows: list[dict[str, Any] | None] = [None] * len(jobs)
    lock = threading.Lock()
    stop = threading.Event()
    busy: set[_Worker] = set()
    every: list[_Worker] = []

    def serve() -> None:
        worker: _Worker | None = None
        try:
            while True:
                with lock:
                    if stop.is_set() or not todo:
                        return
                    i = todo.pop()
                if worker is None:
                    worker = _Worker(env)
                    with lock:
                        every.append(worker)
                with lock:  # a job starts only while the sweep is not stopped
                    if stop.is_set():
                        todo.append(i)
                        return
                    busy.add(worker)
                row = worker.run(jobs[i], point_timeout, KILL_GRACE)
                with lock:
                    busy.discard(worker)
                if row is None:
                    worker.close(0.0)
                    row = _cancelled_row(jobs[i][2], True) if stop.is_set() else _failed_row(
                        jobs[i][2], f"WorkerLost: the worker process exited with code "
                        f"{worker.proc.returncode} during this run")
                    worker = None
                elif worker.retire:
                    worker.close()
                    worker = None
                rows[i] = row
                with lock:
                    note(i, row)
        finally:
            if worker is not None:
                worker.close()

    threads = [threading.Thread(target=serve, daemon=True)
               for _ in range(min(n, len(jobs)))]
    for t in threads:
        t.start()
    seen, deadline = 0, math.inf
    while any(t.is_alive() for t in threads):
        for t in threads:
            t.join(0.05)
        if len(signals.names) > seen:
            seen = len(signals.names)
            if stop.is_set():  # a second signal: no more waiting
                for w in every:
                    w.kill()
                continue
            with lock:
                stop.set()
                running = list(busy)
            for w in running:
                w.interrupt()
            deadline = time.monotonic() + KILL_GRACE
        if time.monotonic() > deadline:
            for w in every:
                w.kill()
            deadline = math.inf
    return [r if r is not None else (_cancelled_row(jobs[i][2], False) if stop.is_set()
                                     else _failed_row(jobs[i][2], "WorkerLost: not run"))
            for i, r in enumerate(rows)]


def _remote(client: Any, jobs: list[Job], note: Callable[[int, dict[str, Any]], None],
            point_timeout: float | None, signals: _Signals) -> list[dict[str, Any]]:
    """Run the jobs on a Dask cluster, in job order.

    A worker that was lost or a run that raised there is a failed row.  A signal sets
    the sweep's Dask ``Event``: points not started return cancelled at once, running
    ones stop within a tick (and :data:`_STOP_POLL` s) and write their partial folders,
    and the sweep waits for them (:data:`KILL_GRACE` s at most; a second signal stops
    the waiting).
    """
    from dask.distributed import Event, wait

    name = f"coopctl-sweep-stop-{uuid.uuid4().hex}"
    event = Event(name, client=client)
    if point_timeout is None:
        futures = [client.submit(run_one, *job, name, pure=False) for job in jobs]
    else:
        futures = [client.submit(run_isolated, *job, point_timeout, KILL_GRACE, name,
                                 pure=False) for job in jobs]
    rows: list[dict[str, Any] | None] = [None] * len(jobs)
    pending = dict(enumerate(futures))
    seen, deadline = 0, math.inf
    while pending and time.monotonic() < deadline:
        if len(signals.names) > seen:
            if seen:  # a second signal: no more waiting
                break
            seen = len(signals.names)
            event.set()
            deadline = time.monotonic() + KILL_GRACE
        try:  # short waits, so that a signal is seen at once
            wait(list(pending.values()), timeout=0.2, return_when="FIRST_COMPLETED")
        except TimeoutError:
            pass
        for i in [i for i, f in pending.items() if f.done()]:
            fut = pending.pop(i)
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker is a failed row
                row = _failed_row(jobs[i][2], f"{type(exc).__name__}: {exc}")
            rows[i] = row
            note(i, row)
    if pending:
        client.cancel(list(pending.values()))
    # The event stays set (its name is this sweep's own): a point still being built
    # or written when the waiting ended sees it at its first tick and stops there.
    return [r if r is not None else {
        **_cancelled_row(jobs[i][2], False),
        "stop_reason": "cancelled: the sweep was interrupted and did not wait for this "
        "point (a second signal, or over KILL_GRACE s); a run already started on a Dask "
        "worker may still finish its folder there"} for i, r in enumerate(rows)]


def _dispatch(jobs: list[Job], workers: int | None, client: Any, progress: bool,
              point_timeout: float | None) -> tuple[list[dict[str, Any]], str | None]:
    """Run the jobs; return their rows and the signal that interrupted them (or None)."""
    def note(i: int, row: dict[str, Any]) -> None:
        if progress:
            status = _status({**row, "state": _state(row)})
            print(f"sweep: run {i} {' '.join(jobs[i][1])}: {status}", flush=True)

    with _Signals() as signals:
        if client is not None:
            rows = _remote(client, jobs, note, point_timeout, signals)
        else:
            n = workers if workers is not None else min(2, os.cpu_count() or 1)
            rows = _local(jobs, n, note, point_timeout, signals)
    return rows, (signals.names[0] if signals.names else None)
