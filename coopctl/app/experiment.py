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
    :func:`coopctl.sim.loop.metrics_from_arrays` of the same arrays (a
    :class:`~coopctl.sim.loop.RunMetrics`, :meth:`~coopctl.sim.loop.RunMetrics.to_dict`),
    extended with ``model_range`` and ``missing_files`` (:func:`write_run_folder`).
``*.png``
    Plots: ``pose_error``, ``torques`` (limits dashed), ``internal_wrench`` (when the
    class has internal wrenches), ``elastic`` (when N > 0), ``solve_time``.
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

import argparse
import contextlib
import functools
import json
import math
import os
import re
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import yaml

from coopctl.config.loop_builder import build_closed_loop
from coopctl.config.parsing import (
    parse_config,
    read_yaml_mapping,
    schema_fields,
    schema_item,
    unknown_key_message,
)
from coopctl.config.schema import SystemConfig
from coopctl.errors import ConfigError, CoopctlError, ModelError
from coopctl.model.model_range import model_range
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem
from coopctl.sim.loop import ClosedLoopResult, close_loop, metrics_from_arrays

#: Files of a run folder (plots only when they apply, the recording unless disabled).
CONFIG_FILE, METRICS_FILE, SERIES_FILE, RECORDING_FILE = (
    "config.yaml", "metrics.json", "timeseries.npz", "recording.rrd")


@dataclass(frozen=True)
class RunSummary:
    """What a run left behind.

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


# --- config and overrides -------------------------------------------------------------

def _unshare(value: Any) -> Any:
    """Return a deep copy without shared sub-objects.

    YAML anchors alias them; an override of one arm's table must not change the other's.
    """
    if isinstance(value, dict):
        return {k: _unshare(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_unshare(v) for v in value]
    return value


def load_config_dict(path: str | Path) -> dict[str, Any]:
    """Load the raw YAML mapping of a config file (no shared sub-objects).

    Raises
    ------
    ConfigError
        Naming the file, for one that cannot be read as a YAML mapping (see
        :func:`coopctl.config.parsing.read_yaml_mapping`).
    """
    return dict(_unshare(read_yaml_mapping(path)))


def _type_text(value: Any) -> str:
    return type(value).__name__


def set_key(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``key`` in a raw config mapping, in place.

    ``key`` is a dotted path, list items by index: ``arms.0.base.position`` or
    ``arms[0].base.position``.

    Missing sections on the way are created.  The key is checked against the
    schema: the value itself is checked by :func:`coopctl.parse_config` later.

    Raises
    ------
    ConfigError
        Naming the key: an unknown key (with the valid keys at that level), an
        index out of range, or a key below a plain value.
    """
    norm = re.sub(r"\[(\d+)\]", r".\1", key.strip())
    parts = norm.split(".")
    if not norm or any(not p for p in parts):
        raise ConfigError(key, "empty key part; write key.path=value, e.g. run.duration=0.5")
    node: Any = data
    ann: Any = SystemConfig
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        where = ".".join(parts[:i])
        item = schema_item(ann)
        if isinstance(node, list) or (node is None and item is not None):
            items = node if isinstance(node, list) else []
            if not part.isdigit():
                raise ConfigError(key, f"'{where}' is a list; use an item index "
                                  f"0..{len(items) - 1}, not '{part}'")
            idx = int(part)
            if idx >= len(items):
                raise ConfigError(key, f"index {idx} out of range: '{where}' has {len(items)} "
                                  "items" + (f" (0..{len(items) - 1})" if items else "")
                                  + "; add the item in the config file")
            ann = item if item is not None else Any
            if last:
                items[idx] = value
                return
            child = items[idx]
            if child is None and schema_fields(ann) is not None:
                child = items[idx] = {}
            node = child
            continue
        fields = schema_fields(ann, node)
        if fields is None or not isinstance(node, dict):
            here = f"'{where}'" if where else "the config"
            raise ConfigError(key, f"{here} is a value ({_type_text(node)}), not a section: "
                              f"it has no key '{part}'")
        if part not in fields:
            raise ConfigError(key, unknown_key_message(part, where, fields))
        ann = fields[part]
        if last:
            node[part] = value
            return
        child = node.get(part)
        if child is None and schema_fields(ann) is not None:
            child = node[part] = {}
        node = child


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Return a copy of a raw config mapping with ``key.path=value`` overrides applied.

    Each value is read as YAML (``0.5``, ``[1, 2, 3]``, ``{kp: 100}``, ``null``, ``osqp``).
    """
    out: dict[str, Any] = _unshare(data)
    for ov in overrides:
        key, sep, text = ov.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {ov}", "expected key.path=value, e.g. run.duration=0.5")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(key.strip(), f"cannot read the value {text!r} as YAML: "
                              f"{exc}") from None
        set_key(out, key, value)
    return out


def _absolute_paths(data: dict[str, Any], base: Path) -> dict[str, Any]:
    """Return a validated dump with its file paths made absolute (relative to ``base``).

    So the resolved config loads from any folder.
    """
    for arm in data.get("arms", []):
        urdf = arm.get("urdf")
        if urdf and urdf.get("package") is None and not Path(urdf["path"]).is_absolute():
            urdf["path"] = str((base / urdf["path"]).resolve())
    obj = data.get("object", {})
    if obj.get("type") == "fe_file" and not Path(obj["path"]).is_absolute():
        obj["path"] = str((base / obj["path"]).resolve())
    return data


def resolve_config(config: str | Path, overrides: Sequence[str] = ()) -> SystemConfig:
    """Read a config file, apply the overrides and validate.

    The result is the config a run uses (file paths absolute).

    Raises
    ------
    ConfigError
        Naming the key: unknown keys list the valid keys, wrong values say what the
        field takes (choices, bounds, types).
    """
    data = apply_overrides(load_config_dict(config), overrides)
    cfg = parse_config(data)
    return parse_config(_absolute_paths(cfg.model_dump(mode="json"), Path(config).parent))


def check_overrides(config: str | Path, overrides: Sequence[str]) -> None:
    """Raise the :class:`ConfigError` :func:`resolve_config` would, or return."""
    resolve_config(config, overrides)


# --- files ----------------------------------------------------------------------------

def atomic_write(path: Path, write: Callable[[IO[bytes]], object]) -> None:
    """Write ``path`` through a temporary file in the same folder, then rename.

    A reader never sees a half-written file.
    """
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        with tmp.open("wb") as fh:
            write(fh)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(path: Path, value: Any) -> None:
    """Write ``value`` (through :func:`json_ready`) as indented JSON, atomically."""
    text = json.dumps(json_ready(value), indent=2) + "\n"
    atomic_write(path, lambda fh: fh.write(text.encode()))


def script_parser(doc: str, default_out: Path, quick_help: str,
                  duration_help: str | None = None) -> argparse.ArgumentParser:
    """Build the command line every experiment script shares.

    ``--out`` (default ``default_out``), ``--quick`` and, with ``duration_help``,
    ``--duration`` [s].
    """
    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=default_out,
                        help=f"output folder (default {default_out})")
    parser.add_argument("--quick", action="store_true", help=quick_help)
    if duration_help is not None:
        parser.add_argument("--duration", type=float, default=None, help=duration_help)
    return parser


def script_main(main: Callable[[], int], script: str) -> None:
    """Run an experiment script's ``main`` and exit with its code.

    A :class:`~coopctl.errors.CoopctlError` is printed as ``<script>: error: ...`` with
    exit code 2 (no traceback: the message names the field and the fix).
    """
    try:
        code = main()
    except CoopctlError as exc:
        print(f"{Path(script).name}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    raise SystemExit(code)


def json_ready(value: Any) -> Any:
    """Return ``value`` ready for ``json.dumps``.

    Numpy scalars as Python numbers, arrays as nested lists, non-finite floats as None
    (JSON has no NaN), recursively through dicts (and other mappings, e.g.
    :class:`~coopctl.sim.loop.RunMetrics`, as dicts), lists and tuples.
    """
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def out_folder(config: str | Path, out_dir: str | Path | None, root: str = "runs") -> Path:
    """Choose the output folder, checked (not created): never an existing non-empty one.

    Default ``<root>/<config stem>-<YYYYmmdd-HHMMSS>`` under the working directory
    (suffixed ``-2``, ``-3``... if taken).

    Raises
    ------
    ConfigError
        (``--out``) if ``out_dir`` is a file or a non-empty folder.
    """
    if out_dir is None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        base = Path.cwd() / root / f"{Path(config).stem}-{stamp}"
        folder, k = base, 1
        while folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
            k += 1
            folder = base.with_name(f"{base.name}-{k}")
        return folder
    folder = Path(out_dir)
    if folder.exists() and not folder.is_dir():
        raise ConfigError("--out", f"{folder} is a file, not a folder; choose another path")
    if folder.is_dir() and any(folder.iterdir()):
        raise ConfigError("--out", f"{folder} exists and is not empty; a run never overwrites "
                          "results: choose another folder or remove it")
    return folder


# --- progress and summary -------------------------------------------------------------

class _Progress:
    r"""A progress line on a stream.

    In place (\r) at most 5 times a second on a terminal, one line every 10 % of the run
    otherwise.
    """

    def __init__(self, duration: float, stream: IO[str] | None = None) -> None:
        self.duration = duration
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.start = time.perf_counter()
        self.last = -math.inf
        self.next = 0.1
        self.width = 0
        self.estimated = False

    def __call__(self, t: float) -> None:
        now = time.perf_counter()
        if not self.estimated and now - self.start >= 1.0 and t > 0:
            self._estimate(t, now - self.start)
        if self.tty:
            if now - self.last < 0.2 and t < self.duration - 1e-12:
                return
        elif t < self.next * self.duration - 1e-12:
            return
        else:
            self.next = math.floor(t / self.duration * 10 + 1e-9) / 10 + 0.1
        self.last = now
        wall = now - self.start
        rtf = f"{t / wall:.3g}" if wall > 0 else "-"
        line = (f"t = {t:.3f} / {self.duration:.3f} s ({100 * t / self.duration:3.0f} %)  "
                f"wall {wall:.1f} s  real-time factor {rtf}")
        if self.tty:
            self.stream.write("\r" + line.ljust(self.width))
            self.width = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def _estimate(self, t: float, wall: float) -> None:
        """Print, once, the wall time the whole run implies at this pace.

        Once, after the first second of wall time: the wall time the whole run implies at
        this pace, when it is over 10 s.
        """
        self.estimated = True
        total = wall * self.duration / t
        if total <= 10.0:
            return
        line = (f"coopctl: at {t / wall:.3g} s simulated per wall second, the {self.duration:g} "
                f"s run takes about {_wall_text(total)} of wall time; Ctrl-C or SIGTERM stops "
                "it and keeps the ticks so far")
        if self.tty and self.width:
            line = "\n" + line
            self.width = 0
        self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.width:
            self.stream.write("\n")
            self.stream.flush()


def _wall_text(seconds: float) -> str:
    """Format a wall time [s] in the largest unit that keeps it >= 1.

    The units are s, min, h, days, years.
    """
    for unit, size in (("years", 365.25 * 86400), ("days", 86400.0), ("h", 3600.0),
                       ("min", 60.0)):
        if seconds >= size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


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


# --- plots ----------------------------------------------------------------------------

def _save(fig: Any, path: Path) -> None:
    for ax in fig.axes:
        if ax.get_yscale() == "linear":
            ax.ticklabel_format(axis="y", useOffset=False)
    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=100))


def _joint_layout(system: CooperativeSystem, a: int) -> list[list[tuple[int, str]]]:
    """(tau column, label) of the actuated joints, arm by arm."""
    out, col = [], 0
    for arm in system.arms:
        row = [(col + j, n if n.startswith(arm.name) else f"{arm.name} {n}")
               for j, n in enumerate(
                   n for n, act in zip(arm.joint_names, arm.actuated, strict=True) if act)]
        col += len(row)
        out.append(row)
    if col != a:
        return [[(j, f"joint {j}") for j in range(a)]]
    return out


def _internal_names(system: CooperativeSystem, k: int) -> list[str]:
    try:
        names = list(system.internal_basis(system.nominal_state).names)
    except Exception:  # noqa: BLE001 - names are a nicety of the plot
        names = []
    return names if len(names) == k else [f"direction {j}" for j in range(k)]


def plot_files(arrays: Mapping[str, Array]) -> list[str]:
    """Return the names of the plots :func:`write_plots` writes for a run's arrays."""
    iw, q = np.asarray(arrays["internal_wrench"]), np.asarray(arrays["q_e"])
    return (["pose_error.png", "torques.png"]
            + (["internal_wrench.png"] if iw.ndim == 2 and iw.shape[1] else [])
            + (["elastic.png"] if q.ndim == 2 and q.shape[1] else []) + ["solve_time.png"])


def write_plots(arrays: Mapping[str, Array], system: CooperativeSystem, folder: Path
                ) -> list[Path]:
    """Write the PNG plots of a run's arrays (:meth:`ClosedLoopResult.arrays`) into ``folder``.

    Returns
    -------
    list of Path
        ``pose_error.png``, ``torques.png`` (limits dashed), ``internal_wrench.png``
        (actual solid, demand dashed; when k > 0), ``elastic.png`` (vibration energy
        and modal coordinates; when N > 0) and ``solve_time.png``
        (:func:`plot_files`).
    """
    written = []
    for name, fig in _figures(arrays, system):
        _save(fig, folder / name)
        written.append(folder / name)
    return written


def _figures(arrays: Mapping[str, Array], system: CooperativeSystem
             ) -> Iterator[tuple[str, Any]]:
    """(file name, matplotlib figure) of each plot of :func:`write_plots`, one at a time."""
    from matplotlib.figure import Figure

    t = np.asarray(arrays["t"], dtype=float)

    e = np.asarray(arrays["pose_error"], dtype=float)
    d = e.shape[1] if e.ndim == 2 and e.shape[1] else system.dim
    names = ["x [m]", "y [m]", "theta [rad]"] if d == 3 else [
        "x [m]", "y [m]", "z [m]", "rx [rad]", "ry [rad]", "rz [rad]"]
    fig = Figure(figsize=(8, 1.6 * d + 0.8), layout="constrained")
    axes = fig.subplots(d, 1, sharex=True, squeeze=False)[:, 0]
    for j, ax in enumerate(axes):
        if e.shape[0]:
            ax.plot(t, e[:, j])
        ax.set_ylabel(names[j] if j < len(names) else f"e{j}")
        ax.grid(True, alpha=0.3)
    axes[0].set_title("pose error (reference - actual, world axes)")
    axes[-1].set_xlabel("time [s]")
    yield "pose_error.png", fig

    tau = np.asarray(arrays["tau"], dtype=float)
    layout = _joint_layout(system, tau.shape[1])
    cols = max(1, max(len(r) for r in layout))
    fig = Figure(figsize=(3.2 * cols, 2.2 * len(layout) + 0.6), layout="constrained")
    grid = fig.subplots(len(layout), cols, sharex=True, squeeze=False)
    lo = np.asarray(arrays["tau_min"], float) if "tau_min" in arrays else None
    hi = np.asarray(arrays["tau_max"], float) if "tau_max" in arrays else None
    for r, row in enumerate(layout):
        for c in range(cols):
            ax = grid[r, c]
            if c >= len(row):
                ax.set_visible(False)
                continue
            col, label = row[c]
            if tau.shape[0]:
                ax.plot(t, tau[:, col], label="tau")
            for lim in (lo, hi):
                if lim is not None:
                    ax.axhline(float(lim[col]), color="tab:red", linestyle="--", linewidth=1.0)
            ax.set_title(label, fontsize=9)
            ax.grid(True, alpha=0.3)
            if c == 0:
                ax.set_ylabel("torque [N m]")
            if r == len(layout) - 1:
                ax.set_xlabel("time [s]")
    fig.suptitle("joint torques (dashed: limits)")
    yield "torques.png", fig

    iw = np.asarray(arrays["internal_wrench"], dtype=float)
    k = iw.shape[1] if iw.ndim == 2 else 0
    if k:
        demand = np.asarray(arrays["internal_demand"], dtype=float)
        fig = Figure(figsize=(8, 1.8 * k + 0.8), layout="constrained")
        axes = fig.subplots(k, 1, sharex=True, squeeze=False)[:, 0]
        for j, name in enumerate(_internal_names(system, k)):
            ax = axes[j]
            if iw.shape[0]:
                ax.plot(t, iw[:, j], label="actual")
                ax.plot(t, demand[:, j], linestyle="--", color="k", label="demand")
            unit = "N m" if name.startswith(("bending", "torsion")) else "N"
            ax.set_ylabel(f"{name} [{unit}]")
            ax.grid(True, alpha=0.3)
        axes[0].legend(loc="best", fontsize=8)
        axes[0].set_title("internal wrench vs demand")
        axes[-1].set_xlabel("time [s]")
        yield "internal_wrench.png", fig

    q = np.asarray(arrays["q_e"], dtype=float)
    n = q.shape[1] if q.ndim == 2 else 0
    if n:
        energy = np.asarray(arrays["elastic_energy"], dtype=float)
        fig = Figure(figsize=(8, 6), layout="constrained")
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        if t.size:
            ax1.plot(t, energy)
            if energy[0] > 0:
                ax1.axhline(0.01 * energy[0], color="k", linestyle=":",
                            label="1 % of initial")
                ax1.legend(loc="best", fontsize=8)
            for j in range(n):
                ax2.plot(t, q[:, j], label=f"q_{j}" if j < 10 else None)
            ax2.legend(loc="best", fontsize=7, ncol=5)
        ax1.set_ylabel("vibration energy [J]")
        ax1.set_title("elastic energy and modal coordinates")
        ax2.set_ylabel("q_e [sqrt(kg) m]")
        ax2.set_xlabel("time [s]")
        for ax in (ax1, ax2):
            ax.grid(True, alpha=0.3)
        yield "elastic.png", fig

    fig = Figure(figsize=(8, 3.5), layout="constrained")
    ax = fig.subplots()
    for name, label in (("solve_time", "QP / distribution solve"), ("tick_time", "whole tick")):
        v = 1e6 * np.asarray(arrays[name], dtype=float)
        if v.size:
            line, = ax.plot(t, v, linewidth=0.8, label=f"{label} (median {np.median(v):.0f} us)")
            ax.axhline(float(np.median(v)), color=line.get_color(), linestyle="--",
                       linewidth=0.8)
    ax.set_ylabel("wall time [us]")
    ax.set_xlabel("simulated time [s]")
    ax.set_title("controller timing per tick")
    ax.grid(True, alpha=0.3)
    if t.size:
        ax.legend(loc="best", fontsize=8)
    yield "solve_time.png", fig


# --- the run --------------------------------------------------------------------------

def _error_text(exc: BaseException) -> str:
    if isinstance(exc, OSError):
        return exc.strerror or str(exc)
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted"
    return f"{type(exc).__name__}: {exc}"


def write_run_folder(folder: Path, result: ClosedLoopResult, system: CooperativeSystem,
                     record: bool = True) -> dict[str, object]:
    """Write a result's files into an existing folder; return the metrics.

    The files are ``metrics.json``, ``timeseries.npz``, plots and (``record``) the
    recording.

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

    The metrics are the :class:`~coopctl.sim.loop.RunMetrics` of the arrays (their
    :meth:`~coopctl.sim.loop.RunMetrics.to_dict`, JSON-ready), with the extension keys
    ``model_range`` and ``missing_files`` after them
    (:meth:`~coopctl.sim.loop.RunMetrics.extended`).
    """
    arrays = result.arrays()
    # The run folder's extension of RunMetrics: model_range (the object model's range over
    # every tick, coopctl.model.model_range: grasp rotations and bending stress against
    # their limits) and, below, missing_files (the files that could not be written).
    base = metrics_from_arrays(arrays).extended(
        model_range=json_ready(model_range(system, np.asarray(arrays["q_e"])).as_dict()))
    planned = [SERIES_FILE, *plot_files(arrays)] + ([RECORDING_FILE] if record else [])
    errors: dict[str, str] = {}

    def metrics(missing: list[str], writing: bool) -> dict[str, Any]:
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

    def attempt(name: str, write: Callable[[], object]) -> None:
        try:
            write()
        except Exception as exc:  # noqa: BLE001 - named in missing_files, never lost
            errors[name] = _error_text(exc)

    attempt(METRICS_FILE, lambda: write_json(folder / METRICS_FILE, metrics(planned, True)))
    errors.pop(METRICS_FILE, None)   # the final write below decides
    interrupted: KeyboardInterrupt | None = None
    series: dict[str, Any] = dict(arrays)
    steps: list[tuple[str, Callable[[], object]]] = [
        (SERIES_FILE, lambda: atomic_write(folder / SERIES_FILE,
                                           lambda fh: np.savez_compressed(fh, **series)))]
    figures = _figures(arrays, system)
    for name in plot_files(arrays):
        steps.append((name, functools.partial(_save_next, figures, name, folder)))
    if record:
        def recording() -> None:
            from coopctl.app.recording import write_recording

            write_recording(result, system, folder / RECORDING_FILE,
                            tau_limits=(result.tau_min, result.tau_max))
        steps.append((RECORDING_FILE, recording))
    for k, (name, write) in enumerate(steps):
        try:
            attempt(name, write)
        except KeyboardInterrupt as exc:
            interrupted = exc
            for rest, _ in steps[k:]:
                errors[rest] = "interrupted"
            break
    missing = [n for n in planned if n in errors]
    final = metrics(missing, False)
    try:
        write_json(folder / METRICS_FILE, final)
    except (OSError, KeyboardInterrupt) as exc:
        present = sorted(p.name for p in folder.iterdir() if not p.name.endswith(".tmp")) \
            if folder.is_dir() else []
        final["missing_files"] = [*missing, METRICS_FILE]
        final["complete"] = False
        sys.stderr.write(
            f"coopctl: error: could not write {folder / METRICS_FILE} ({_error_text(exc)}); "
            f"lost: {', '.join(final['missing_files'])}; the rest of the run is in {folder}: "
            f"{', '.join(present) or 'nothing'}"
            + (" (its metrics.json is the first one, which lists every file as missing)"
               if METRICS_FILE in present else "") + "\n")
        sys.stderr.flush()
    if interrupted is not None:
        raise interrupted
    return dict(final)


def _save_next(figures: Iterator[tuple[str, Any]], name: str, folder: Path) -> None:
    """Draw the next figure of ``figures`` (it must be ``name``) and save it."""
    got, fig = next(figures)
    if got != name:
        raise ModelError(f"plot {got} came where {name} was expected")
    _save(fig, folder / name)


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
                   stop: Callable[[], str | None] | None = None) -> RunSummary:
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
            from coopctl.app import recording  # noqa: F401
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
                          f"({_error_text(exc)}); nothing was run: free some space or "
                          "choose another folder") from None

    ticker = _Progress(cfg.run.duration) if progress else None
    with _Signals(folder) as signals:
        try:
            def stopped() -> str | None:
                return signals() or (stop() if stop is not None else None)

            result = close_loop(plant, setup.controller, setup.reference, setup.duration,
                                setup.period, on_tick=ticker, stop=stopped,
                                substeps=setup.substeps)
        finally:
            if ticker is not None:
                ticker.close()
        signals.writing = True
        metrics = write_run_folder(folder, result, plant_system, record)
    missing = metrics.get("missing_files") or []
    assert isinstance(missing, list)
    reason = metrics.get("stop_reason")
    return RunSummary(folder=folder, metrics=metrics, complete=bool(metrics["complete"]),
                      stop_reason=None if reason is None else str(reason),
                      missing_files=tuple(str(m) for m in missing))
