"""The files of a run folder, each written on its own, every failure named.

:func:`write_run_folder` writes a closed-loop result's ``metrics.json``,
``timeseries.npz``, plots (:mod:`coopctl.app.figures`) and recording
(:mod:`coopctl.app.recording`) into a folder; :func:`coopctl.app.experiment.run_experiment`
writes ``config.yaml`` before the run.  The folder's layout is described in
:mod:`coopctl.app.experiment` and docs/run-folder.md.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from coopctl.app.figures import figures, plot_files, save_next
from coopctl.app.files import atomic_write, error_text, json_ready, write_json
from coopctl.app.recording_options import RecordingOptions
from coopctl.model.model_range import model_range
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem
from coopctl.sim.metrics import RunMetrics, metrics_from_arrays
from coopctl.sim.result import ClosedLoopResult

#: Files of a run folder (plots only when they apply, the recording unless disabled).
CONFIG_FILE, METRICS_FILE, SERIES_FILE, RECORDING_FILE = (
    "config.yaml", "metrics.json", "timeseries.npz", "recording.rrd")

#: One file of the folder: its name and the call that writes it.
Step = tuple[str, Callable[[], object]]


def _metrics(base: RunMetrics, errors: dict[str, str], missing: list[str],
             writing: bool) -> dict[str, Any]:
    """Return the JSON-ready metrics with ``missing`` as the files not (yet) written.

    With files missing the run is incomplete; if the loop itself completed, its stop
    reason says the folder is being written (``writing``) or which files failed and
    why (``errors``: file name -> reason).
    """
    out = base.extended(missing_files=missing)
    if missing:
        reason = out.stop_reason
        if reason is None:
            reason = ("run folder being written (cut off if this stays)" if writing else
                      "write failed: " + ", ".join(f"{n} ({errors.get(n, 'not written')})"
                                                   for n in missing))
        out = out.extended(complete=False, stop_reason=reason)
    ready: dict[str, Any] = json_ready(out.to_dict())
    return ready


def _attempt(errors: dict[str, str], name: str, write: Callable[[], object]) -> None:
    """Call ``write``; an exception (not a ``KeyboardInterrupt``) goes to ``errors[name]``."""
    try:
        write()
    except Exception as exc:  # noqa: BLE001 - named in missing_files, never lost
        errors[name] = error_text(exc)


def _write_recording(result: ClosedLoopResult, system: CooperativeSystem, path: Path,
                     options: RecordingOptions | None) -> None:
    """Write the rerun recording of ``result`` (its torque limits drawn) to ``path``."""
    from coopctl.app.recording import write_recording

    write_recording(result, system, path, tau_limits=(result.tau_min, result.tau_max),
                    options=options)


def _steps(folder: Path, result: ClosedLoopResult, system: CooperativeSystem,
           arrays: dict[str, Array], record: bool,
           recording: RecordingOptions | None = None) -> list[Step]:
    """Return the writes after the first ``metrics.json``, in order.

    ``timeseries.npz``, the plots (drawn one at a time, as each is written) and, with
    ``record``, the recording.
    """
    series: dict[str, Any] = dict(arrays)
    steps: list[Step] = [
        (SERIES_FILE, lambda: atomic_write(folder / SERIES_FILE,
                                           lambda fh: np.savez_compressed(fh, **series)))]
    drawn = figures(arrays, system)
    for name in plot_files(arrays):
        steps.append((name, functools.partial(save_next, drawn, name, folder)))
    if record:
        steps.append((RECORDING_FILE, functools.partial(_write_recording, result, system,
                                                        folder / RECORDING_FILE, recording)))
    return steps


def _run_steps(steps: list[Step], errors: dict[str, str]) -> KeyboardInterrupt | None:
    """Run the writes, each failure in ``errors``; return the interrupt that cut them.

    A ``KeyboardInterrupt`` marks its step and those after it ``"interrupted"``.
    """
    for k, (name, write) in enumerate(steps):
        try:
            _attempt(errors, name, write)
        except KeyboardInterrupt as exc:
            for rest, _ in steps[k:]:
                errors[rest] = "interrupted"
            return exc
    return None


def _write_final(folder: Path, final: dict[str, Any], missing: list[str]) -> None:
    """Write the last ``metrics.json``; if it fails, say on stderr what was lost.

    ``final`` then lists ``metrics.json`` as missing too (in place).
    """
    try:
        write_json(folder / METRICS_FILE, final)
    except (OSError, KeyboardInterrupt) as exc:
        present = sorted(p.name for p in folder.iterdir() if not p.name.endswith(".tmp")) \
            if folder.is_dir() else []
        final["missing_files"] = [*missing, METRICS_FILE]
        final["complete"] = False
        sys.stderr.write(
            f"coopctl: error: could not write {folder / METRICS_FILE} ({error_text(exc)}); "
            f"lost: {', '.join(final['missing_files'])}; the rest of the run is in {folder}: "
            f"{', '.join(present) or 'nothing'}"
            + (" (its metrics.json is the first one, which lists every file as missing)"
               if METRICS_FILE in present else "") + "\n")
        sys.stderr.flush()


def write_run_folder(folder: Path, result: ClosedLoopResult, system: CooperativeSystem,
                     record: bool = True, recording: RecordingOptions | None = None
                     ) -> dict[str, object]:
    """Write a result's files into an existing folder; return the metrics.

    The files are ``metrics.json``, ``timeseries.npz``, plots and (``record``) the
    recording, drawn as ``recording`` says (None: every automatic choice).

    Each file is written on its own (under a temporary name, then renamed): one that
    fails (a full disk, no permission, an error of a plot) does not stop the others.
    ``metrics.json`` is written first with every other file listed as missing, and
    again last with ``missing_files`` the files that could not be written:
    ``complete`` is then false and ``stop_reason`` (if the loop itself completed)
    ``"write failed: <file> (<why>), ..."``.  If even the last ``metrics.json``
    cannot be written, stderr says what was lost and where the rest is (the returned
    metrics then list ``metrics.json`` as missing).  A ``KeyboardInterrupt`` during
    the writes marks the files not yet written as missing, writes ``metrics.json``
    and is raised again.

    The metrics are the :class:`~coopctl.sim.metrics.RunMetrics` of the arrays (their
    :meth:`~coopctl.sim.metrics.RunMetrics.to_dict`, JSON-ready), with the extension keys
    ``model_range`` and ``missing_files`` after them
    (:meth:`~coopctl.sim.metrics.RunMetrics.extended`).
    """
    arrays = result.arrays()
    # The run folder's extension of RunMetrics: model_range (the object model's range over
    # every tick, coopctl.model.model_range: grasp rotations and bending stress against
    # their limits) and, below, missing_files (the files that could not be written).
    base = metrics_from_arrays(arrays).extended(
        model_range=json_ready(model_range(system, np.asarray(arrays["q_e"])).as_dict()))
    planned = [SERIES_FILE, *plot_files(arrays)] + ([RECORDING_FILE] if record else [])
    errors: dict[str, str] = {}
    _attempt(errors, METRICS_FILE,
             lambda: write_json(folder / METRICS_FILE, _metrics(base, errors, planned, True)))
    errors.pop(METRICS_FILE, None)   # the final write below decides
    interrupted = _run_steps(_steps(folder, result, system, arrays, record, recording),
                             errors)
    missing = [n for n in planned if n in errors]
    final = _metrics(base, errors, missing, False)
    _write_final(folder, final, missing)
    if interrupted is not None:
        raise interrupted
    return dict(final)
