"""One trial of ``coopctl tune``: its screen on the linear loop, its confirmation on the plant.

Both are plain functions of JSON-ready arguments (the config's path, the trial's
overrides, the space as a mapping), so that a local worker
(:mod:`coopctl.app._tune_worker`) or a Dask worker runs them as the main process
would, and the same inputs give the same numbers anywhere (one BLAS thread a worker).

:func:`screen_trial` builds the closed loop of each variant and linearises it about
the hold (on a cell's sensors :func:`~coopctl.config.loop_builder.linearize_sensed_loop`
from the run's own start, the observer's estimate the plant's initial state as the
controller's coordinates; on the oracle set
:func:`~coopctl.config.loop_builder.linearize_loop`), then reads the metrics of
:mod:`coopctl.app.tune_metrics` from its response over ``screen.duration``.  A
variant whose controller cannot be designed or whose loop is not stable (or, with
``screen.prune_infeasible``, which already violates a constraint: the worst case
over the variants can only be larger) ends the trial there: it is pruned, with the
reason, the remaining variants not evaluated.

:func:`confirm_trial` runs each variant's nonlinear closed loop
(:func:`coopctl.app.experiment.run_experiment`, ``confirm.duration`` s, no recording)
into ``<folder>/<variant>/`` and reads the same metrics from its ``metrics.json``.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from coopctl.app.experiment import run_experiment
from coopctl.app.overrides import resolve_config
from coopctl.app.tune_metrics import run_metrics, screen_metrics, worst
from coopctl.app.tune_space import TuneSpace
from coopctl.config.loop_builder import (
    ClosedLoopSetup,
    build_closed_loop,
    distribution_from_config,
    linearize_loop,
    linearize_sensed_loop,
)
from coopctl.control.flexible_controller import FlexibleController
from coopctl.control.pose_bound import default_band
from coopctl.errors import ConfigError, CoopctlError
from coopctl.model.spatial import Array
from coopctl.sim.linear_loop import LinearResponse, close_linear_loop
from coopctl.sim.loop import close_loop


def band_of(space: TuneSpace, dim: int) -> Array:
    """Return the space's band (dim,) [m, rad], or the default for a task of ``dim``."""
    return np.asarray(space.band, dtype=float) if space.band is not None else default_band(dim)


def _response(setup: ClosedLoopSetup, ticks: int) -> tuple[float, LinearResponse]:
    """Return the linear loop's spectral radius and its response over ``ticks`` ticks."""
    if setup.plant.sensors.kind == "cell":
        lin = linearize_sensed_loop(setup, start="plant")
        rho = lin.spectral_radius
        return rho, (lin.response(ticks) if rho < 1.0 else _empty())
    loop = close_linear_loop(linearize_loop(setup), setup.controller.lqr)  # type: ignore[attr-defined]
    rho = float(np.abs(loop.poles).max())
    return rho, (loop.response(ticks) if rho < 1.0 else _empty())


def _empty() -> LinearResponse:
    z = np.zeros((0, 0))
    return LinearResponse(np.zeros(0), z, np.zeros(0), z)


def linear_screen(setup: ClosedLoopSetup, space: TuneSpace) -> bool:
    """Return True where the screen is the linear loop (``screen.method``).

    Raises
    ------
    ConfigError
        (``space.screen.method``) for ``linear`` where it does not apply.
    """
    applies = (isinstance(setup.controller, FlexibleController)
               and setup.config.reference.type == "hold")
    if space.screen.method == "linear" and not applies:
        raise ConfigError("space.screen.method", "the linear screen is for the flexible "
                          "class held still (reference.type: hold); give method: plant or "
                          "auto")
    return applies and space.screen.method != "plant"


def check_screen(config: str | Path, space: TuneSpace) -> None:
    """Build the config's closed loop once and check the screen applies to it.

    Raises
    ------
    CoopctlError
        The config's own error (a config that does not build), or
        :func:`linear_screen`'s, before any trial.
    """
    linear_screen(build_closed_loop(resolve_config(config), Path(config).parent), space)


def _plant_screen(setup: ClosedLoopSetup, space: TuneSpace) -> dict[str, float]:
    """Return the metrics of a nonlinear run of ``screen.duration`` (no folder)."""
    res = close_loop(setup.plant, setup.controller, setup.reference, space.screen.duration,
                     setup.period, substeps=setup.substeps,
                     max_elastic_energy=setup.max_elastic_energy)
    if res.stop_reason is not None and res.stop_reason.startswith("interrupted"):
        raise KeyboardInterrupt(res.stop_reason)   # the worker answers interrupted
    metrics = res.metrics().to_dict()
    pose = metrics.get("pose_max")
    dim = len(pose) if isinstance(pose, list) else setup.plant.system.dim
    return run_metrics(metrics, bool(res.complete), band_of(space, dim))


def screen_variant(config: str | Path, overrides: Sequence[str], space: TuneSpace
                   ) -> dict[str, float]:
    """Return the metrics of one variant's linear loop.

    Parameters
    ----------
    config
        The tuned config's path.
    overrides
        ``key=value`` overrides: the trial's parameters, then the variant's.
    space
        The space: the screen's horizon ``screen.duration`` [s] and the ``band``.

    Returns
    -------
    dict
        :mod:`coopctl.app.tune_metrics`'s metrics; every cost ``inf`` for a loop that
        is not stable.
    """
    cfg = resolve_config(config, list(overrides))
    setup = build_closed_loop(cfg, Path(config).parent)
    if not linear_screen(setup, space):
        return _plant_screen(setup, space)
    rho, res = _response(setup, int(round(space.screen.duration / setup.period)))
    if not rho < 1.0:
        return screen_metrics(res.t, res.pose_error, res.elastic_energy, res.tau,
                              np.ones(1), None, None, rho)
    limits = distribution_from_config(setup.controller.system, cfg.controller)
    lo = None if limits.tau_min is None else np.asarray(limits.tau_min, dtype=float)
    hi = None if limits.tau_max is None else np.asarray(limits.tau_max, dtype=float)
    return screen_metrics(res.t, res.pose_error, res.elastic_energy, res.tau,
                          band_of(space, res.pose_error.shape[1]), lo, hi, rho)


def screen_trial(config: str, overrides: Sequence[str], space: Mapping[str, Any]
                 ) -> dict[str, Any]:
    """Screen one trial on every variant (module docstring).

    Parameters
    ----------
    config
        The tuned config's path.
    overrides
        The trial's parameters as ``key=value`` overrides.
    space
        The space as a mapping (:meth:`TuneSpace.model_dump`, JSON-ready).

    Returns
    -------
    dict
        ``{"variants": {name: metrics}, "worst": metrics}``, or, for a pruned trial,
        ``{"variants": {...}, "pruned": reason}`` with the variants evaluated so far.
    """
    sp = TuneSpace.model_validate(space)
    per: dict[str, dict[str, float]] = {}
    for v in sp.variants:
        try:
            m = screen_variant(config, [*overrides, *v.set], sp)
        except CoopctlError as exc:
            return {"variants": per, "pruned": f"{v.name}: {type(exc).__name__}: {exc}"}
        per[v.name] = m
        if not m["spectral_radius"] < 1.0:
            return {"variants": per, "pruned": f"{v.name}: the linear loop is not stable "
                    f"(spectral radius {m['spectral_radius']:.7f})"}
        over = [f"{k} {m[k]:.4g} > {b:g}" for k, b in sp.constraints.items() if m[k] > b]
        if over and sp.screen.prune_infeasible:   # the worst case can only be larger
            return {"variants": per, "pruned": f"{v.name}: {', '.join(over)}"}
    return {"variants": per, "worst": worst(list(per.values()))}


def confirm_trial(config: str, overrides: Sequence[str], space: Mapping[str, Any],
                  folder: str) -> dict[str, Any]:
    """Run one trial's nonlinear loop on every variant into ``folder``.

    Parameters
    ----------
    config, overrides, space
        As :func:`screen_trial`.
    folder
        The trial's confirmation folder: each variant's run goes to
        ``<folder>/<variant>/`` (a partial one from an interrupted session is
        replaced).

    Returns
    -------
    dict
        ``{"variants": {name: metrics}, "worst": metrics, "runs": {name: run folder},
        "stop_reasons": {name: reason or None}}``; ``{"interrupted": reason}`` when a
        run was interrupted (the confirmation is then not kept: a resumed tune repeats
        it, into the same folder).
    """
    sp = TuneSpace.model_validate(space)
    per: dict[str, dict[str, float]] = {}
    runs: dict[str, str] = {}
    reasons: dict[str, str | None] = {}
    for v in sp.variants:
        out = Path(folder) / v.name
        if out.exists():   # an interrupted confirmation's partial run
            shutil.rmtree(out)
        res = run_experiment(config, [*overrides, *v.set,
                                      f"run.duration={sp.confirm.duration!r}"],
                             out_dir=out, record=False, progress=False)
        if res.stop_reason is not None and res.stop_reason.startswith("interrupted"):
            return {"interrupted": res.stop_reason}
        pose = res.metrics.get("pose_max")
        dim = len(pose) if isinstance(pose, list) else 3
        per[v.name] = run_metrics(res.metrics, res.complete, band_of(sp, dim))
        runs[v.name] = str(res.folder)
        reasons[v.name] = res.stop_reason
    return {"variants": per, "worst": worst(list(per.values())), "runs": runs,
            "stop_reasons": reasons}
