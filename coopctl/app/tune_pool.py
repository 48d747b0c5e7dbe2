"""Where ``coopctl tune`` evaluates its trials: local worker processes or a Dask cluster.

Both pools take a batch of jobs, ``(name, args)`` with ``name`` ``"screen"`` or
``"confirm"`` (:mod:`coopctl.app.tune_eval`), and return their answers in the batch's
order, None for a job not done because the tune was interrupted.  A local worker
that dies during a job (a crash, the memory killer) is replaced and the job asked
again once; a second death answers ``{"error": ...}`` (the trial fails).  ``stop`` is polled
while they run: once it returns True no further job starts; the local workers get
SIGINT (a running confirmation writes its partial folder and answers interrupted),
a Dask cluster's pending futures are cancelled (a running one finishes on its
worker, its answer dropped).

Every worker runs one BLAS thread (:func:`coopctl.app.sweep_local.worker_env`, as
Dask's nannies set), so that a trial's numbers do not depend on where it ran.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from coopctl.app._tune_worker import BOOTSTRAP
from coopctl.app.sweep_local import worker_env

#: A job: the function's name in :mod:`coopctl.app._tune_worker` and its arguments.
TuneJob = tuple[str, list[Any]]

#: How often [s] a pool checks ``stop`` while jobs run.
POLL = 0.1


class Pool(Protocol):
    """What the tune asks of a pool."""

    def map(self, jobs: Sequence[TuneJob], stop: Callable[[], bool]
            ) -> list[dict[str, Any] | None]:
        """Return each job's answer in order (None: not done)."""

    def close(self) -> None:
        """Release the pool's workers."""


class _Worker:
    """One local worker process (:mod:`coopctl.app._tune_worker`)."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen([sys.executable, "-c", BOOTSTRAP], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, env=worker_env(), text=True,
                                     encoding="ascii", start_new_session=os.name == "posix")
        self.ask([str(p) for p in sys.path], answer=False)

    def ask(self, value: Any, answer: bool = True) -> dict[str, Any] | None:
        """Send one line; return the answer line (None: the worker ended)."""
        assert self.proc.stdin is not None and self.proc.stdout is not None
        try:
            self.proc.stdin.write(json.dumps(value) + "\n")
            self.proc.stdin.flush()
            if not answer:
                return None
            line = self.proc.stdout.readline()
        except (OSError, ValueError):
            return None
        return json.loads(line) if line.strip() else None

    def interrupt(self) -> None:
        """SIGINT the worker if it runs."""
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(signal.SIGINT)
            except OSError:
                pass

    def close(self) -> None:
        """End its input; kill it if it has not exited 30 s later."""
        try:
            if self.proc.stdin is not None:
                self.proc.stdin.close()
            self.proc.wait(timeout=30.0)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.kill()


class LocalPool:
    """``n`` local worker processes, each fed one job at a time."""

    def __init__(self, n: int) -> None:
        self.workers = [_Worker() for _ in range(n)]
        self.stale = False

    def map(self, jobs: Sequence[TuneJob], stop: Callable[[], bool]
            ) -> list[dict[str, Any] | None]:
        """Run ``jobs`` on the workers; see the module docstring."""
        if self.stale:   # interrupted last time: their processes have exited
            self.workers = [_Worker() for _ in self.workers]
            self.stale = False
        out: list[dict[str, Any] | None] = [None] * len(jobs)
        lock, todo = threading.Lock(), list(range(len(jobs)))[::-1]
        halted = threading.Event()

        def serve(slot: int) -> None:
            while not halted.is_set():
                with lock:
                    if not todo:
                        return
                    i = todo.pop()
                answer = self._ask(slot, jobs[i], halted)
                out[i] = answer
                if answer is None or "interrupted" in answer:
                    return

        self._watch([threading.Thread(target=serve, args=(k,), daemon=True)
                     for k in range(len(self.workers))], halted, stop)
        if halted.is_set():   # the interrupted workers have exited: fresh ones next time
            self.close()
            self.stale = True
        return [None if a is not None and "interrupted" in a else a for a in out]

    def _ask(self, slot: int, job: TuneJob, halted: threading.Event) -> dict[str, Any] | None:
        """Return the answer of worker ``slot`` to ``job``.

        A worker that dies during the job (a crash, the memory killer) is replaced and
        the job asked once more of the new one; a second death answers the error.
        """
        codes = []
        for _ in range(2):
            answer = self.workers[slot].ask(list(job))
            if answer is not None or halted.is_set():
                return answer
            codes.append(self.workers[slot].proc.wait())
            self.workers[slot] = _Worker()
        return {"error": f"the worker process ended twice during this job (exit codes "
                f"{codes[0]}, {codes[1]})"}

    def _watch(self, threads: list[threading.Thread], halted: threading.Event,
               stop: Callable[[], bool]) -> None:
        """Run the threads; on ``stop()`` set ``halted`` and SIGINT every worker."""
        for t in threads:
            t.start()
        while any(t.is_alive() for t in threads):
            if not halted.is_set() and stop():
                halted.set()
                for w in self.workers:
                    w.interrupt()
            for t in threads:
                t.join(POLL)

    def close(self) -> None:
        """End every worker (once: an interrupted pool has closed them already)."""
        if not self.stale:
            for w in self.workers:
                w.close()


class DaskPool:
    """The jobs as futures on a Dask cluster (``distributed.Client``)."""

    def __init__(self, client: Any) -> None:
        self.client = client

    def map(self, jobs: Sequence[TuneJob], stop: Callable[[], bool]
            ) -> list[dict[str, Any] | None]:
        """Submit ``jobs``; see the module docstring."""
        from distributed import wait

        from coopctl.app.tune_eval import confirm_trial, screen_trial

        calls = {"screen": screen_trial, "confirm": confirm_trial}
        futures = [self.client.submit(calls[name], *args, pure=False) for name, args in jobs]
        while True:
            try:
                wait(futures, timeout=POLL)
                break
            except TimeoutError:   # not all done yet
                if stop():
                    self.client.cancel([f for f in futures if not f.done()])
                    break
        out: list[dict[str, Any] | None] = []
        for f in futures:
            if f.status == "finished":
                out.append(f.result())
            elif f.status == "error":
                exc = f.exception()
                out.append({"error": f"{type(exc).__name__}: {exc}"})
            else:
                out.append(None)
        return out

    def close(self) -> None:
        """Close the client (the cluster stays)."""
        self.client.close()
