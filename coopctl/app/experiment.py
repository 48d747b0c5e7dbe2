"""The experiment runner: one closed-loop run of a config into a run folder.

:func:`run_experiment` reads a YAML config, applies ``key.path=value``
overrides (list items by index: ``arms.0.base.position``), validates the
result before anything runs, runs the closed loop and writes a run folder:

``config.yaml``
    The resolved config (overrides applied, defaults filled, file paths made
    absolute); :func:`coopctl.load_config` reads it back to the same config.
``timeseries.npz``
    Every series of the run, :meth:`ClosedLoopResult.arrays` (keys listed there).
``metrics.json``
    :func:`coopctl.sim.metrics.metrics_from_arrays` of the same arrays (a
    :class:`~coopctl.sim.metrics.RunMetrics`, :meth:`~coopctl.sim.metrics.RunMetrics.to_dict`),
    extended with ``model_range`` and ``missing_files``
    (:func:`coopctl.app.run_folder.write_run_folder`).
``*.png``
    Plots (:mod:`coopctl.app.figures`): ``pose_error``, ``torques`` (limits dashed
    where there are limits), ``internal_wrench`` (when the class has internal
    wrenches), ``elastic`` (when N > 0), ``solve_time``.
``recording.rrd``
    The rerun recording (:func:`coopctl.app.recording.write_recording`), unless
    ``record=False``.

Every file is written under a temporary name and renamed, so none is ever half
written.  A run stopped by Ctrl-C, SIGTERM, a diverging plant or a non-finite QP
still writes every file for its ticks so far, with ``complete: false`` and the
reason in the metrics.  A file that cannot be written (a full disk) is named in
``metrics.json``'s ``missing_files`` (``complete: false``); never ``complete: true``
with a file missing.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import yaml

from coopctl.app.files import atomic_write, error_text, out_folder
from coopctl.app.overrides import resolve_config
from coopctl.app.progress import Progress
from coopctl.app.recording_options import RecordingOptions, urdf_files
from coopctl.app.run_folder import CONFIG_FILE, write_run_folder
from coopctl.config.loop_builder import build_closed_loop
from coopctl.errors import ConfigError
from coopctl.sim.loop import close_loop


@dataclass(frozen=True)
class RunSummary:
    """What a run left behind.

    :func:`run_experiment` returns it; :func:`format_summary` prints it as ``coopctl
    run`` does.

    Attributes
    ----------
    folder
        The run folder.
    metrics
        The content of ``metrics.json``.
    complete
        False if the run stopped early (Ctrl-C or SIGTERM, a diverging plant, a
        non-finite QP) or a file of the folder could not be written.
    stop_reason
        None when complete; else starts with ``"interrupted"`` (``"interrupted:
        SIGTERM ..."`` for SIGTERM), ``"diverged"``, ``"failed"`` or, for a loop that
        completed but a file that could not be written, ``"write failed"``.
    missing_files
        Files of the folder that could not be written (as ``metrics.json``'s
        ``missing_files``; ``metrics.json`` itself if even it could not be).
    """

    folder: Path
    metrics: dict[str, object]
    complete: bool
    stop_reason: str | None
    missing_files: tuple[str, ...] = ()


def _fmt(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, dict):
        return ", ".join(f"{k} {_fmt(v)}" for k, v in value.items()) or "-"
    return str(value)


def format_summary(summary: RunSummary) -> str:
    """Format the metrics as a plain-text table (name, value), with the run folder."""
    rows = [(k, _fmt(v)) for k, v in summary.metrics.items()]
    width = max(len(k) for k, _ in rows)
    lines = [f"run folder  {summary.folder}", f"{'metric':<{width}}  value",
             f"{'-' * width}  {'-' * 5}"]
    lines += [f"{k:<{width}}  {v}" for k, v in rows]
    rng = summary.metrics.get("model_range")
    if isinstance(rng, dict):
        lines += [f"WARNING: {w}" for w in rng.get("warnings") or ()]
    return "\n".join(lines)


class _Signals:
    """SIGINT and SIGTERM as requests to stop between two ticks.

    SIGINT and SIGTERM, while installed (main thread only), are requests to stop
    between two ticks: calling the object returns the first one's name (``"Ctrl-C"``,
    ``"SIGTERM"``) or None.  While ``writing`` is set, a signal only prints that the
    run folder is being finished (the writes are not cut short).
    """

    NAMES = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.received: str | None = None
        self.writing = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():
            for sig in self.NAMES:
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    def _handle(self, signum: int, frame: object) -> None:
        name = self.NAMES.get(signal.Signals(signum), f"signal {signum}")
        if self.received is None:
            self.received = name
        # os.write: a print here could re-enter a progress line being written.
        text = (f"\ncoopctl: {name}: finishing the run folder {self.folder} (its files are "
                "written before the exit)\n" if self.writing else
                f"\ncoopctl: {name}: stopping after this tick\n")
        try:
            os.write(2, text.encode())
        except OSError:
            pass

    def __call__(self) -> str | None:
        return self.received


def run_experiment(config: str | Path, overrides: Sequence[str] = (),
                   out_dir: str | Path | None = None, record: bool = True,
                   progress: bool = True,
                   stop: Callable[[], str | None] | None = None,
                   recording: RecordingOptions | None = None) -> RunSummary:
    """Run a config's closed loop into a run folder.

    Parameters
    ----------
    config
        Path to the YAML config.
    overrides
        ``key.path=value`` strings applied to the YAML before validation (values read
        as YAML; list items by index, ``grasps.1.position=[0.3, 0, 0]``).
    out_dir
        The run folder; default ``runs/<config file name>-<YYYYmmdd-HHMMSS>`` under the
        current folder.  It may exist only if empty.
    record
        Also write ``recording.rrd`` (needs rerun-sdk).
    progress
        Print a progress line on stderr (simulated time, wall time, real-time factor).
    stop
        Called after every tick besides the signal handlers; a text it returns ends
        the run there as a signal does (``stop_reason`` ``"interrupted: <text> at t =
        ..."``): how a sweep stops a run that is not in the main thread.
    recording
        The recording's scene rate, magnification and force scale (``coopctl run
        --scene-rate/--magnify``); default every automatic choice.  The config's URDF
        arms are drawn with their meshes where these options name no URDF files.

    Returns
    -------
    RunSummary
        The folder and the metrics; ``complete`` is False (and ``stop_reason`` set)
        when Ctrl-C or SIGTERM (acted on between two ticks; the handlers are
        installed for the loop and the writes, in the main thread), a diverging
        plant or a non-finite QP stopped the run: the folder then holds the ticks up
        to the stop; or when a file could not be written (``missing_files``).

    Raises
    ------
    ConfigError
        Before any folder is created: an unknown key (with the valid keys), a wrong
        value (what the field takes), an out folder that is not empty or where
        ``config.yaml`` cannot be written (``--out``; the folder is removed if it was
        made), an unreachable reference, missing recording support.
    """
    cfg = resolve_config(config, overrides)
    folder = out_folder(config, out_dir)   # checked before the (slow) build
    base = Path(config).parent
    setup = build_closed_loop(cfg, base)
    plant, plant_system = setup.plant, setup.plant.system
    if record:
        try:
            import coopctl.app.recording  # noqa: F401
        except ImportError as exc:
            raise ConfigError("--no-record", f"the recording needs rerun-sdk ({exc}); "
                              "pip install rerun-sdk or pass --no-record") from None
    text = yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False)
    created = not folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write(folder / CONFIG_FILE, lambda fh: fh.write(text.encode()))
    except OSError as exc:
        if created:
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise ConfigError("--out", f"cannot write {folder / CONFIG_FILE} "
                          f"({error_text(exc)}); nothing was run: free some space or "
                          "choose another folder") from None

    ticker = Progress(cfg.run.duration) if progress else None
    with _Signals(folder) as signals:
        try:
            def stopped() -> str | None:
                return signals() or (stop() if stop is not None else None)

            result = close_loop(plant, setup.controller, setup.reference, setup.duration,
                                setup.period, on_tick=ticker, stop=stopped,
                                substeps=setup.substeps,
                                max_elastic_energy=setup.max_elastic_energy)
        finally:
            if ticker is not None:
                ticker.close()
        signals.writing = True
        opts = RecordingOptions() if recording is None else recording
        if record and not opts.arm_urdfs:
            opts = replace(opts, arm_urdfs=urdf_files(cfg, base))
        metrics = write_run_folder(folder, result, plant_system, record, opts)
    missing = metrics.get("missing_files") or []
    assert isinstance(missing, list)
    reason = metrics.get("stop_reason")
    return RunSummary(folder=folder, metrics=metrics, complete=bool(metrics["complete"]),
                      stop_reason=None if reason is None else str(reason),
                      missing_files=tuple(str(m) for m in missing))
