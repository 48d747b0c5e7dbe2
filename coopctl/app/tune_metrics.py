"""The metrics ``coopctl tune`` minimises and constrains, on the linear loop and on the plant.

Each metric is a cost (smaller is better), computed per plant variant and then taken
as its worst (largest) value over the variants (:func:`worst`):

======================  ==================================================================
``pose_excursion``      peak |pose error| per direction over the run, divided by the band
                        (default 2 mm per position, 0.01 rad per rotation), the largest:
                        1 is the band's edge [-]
``decay_time``          time from which the vibration energy stays below 1 % of its start
                        [s]; ``inf`` when it does not within the horizon
``tau_peak``            peak |tau| over the actuated joints [N m]
``torque_ratio``        peak of tau / tau_max (tau > 0) and tau / tau_min (tau < 0) over the
                        joints; 1 is at a limit [-].  On the plant the limits QP holds it at
                        most 1; on the linear loop, which has no limits, above 1 means the
                        screen's figures are those of a loop the drives cannot follow
``limit_fraction``      fraction of the ticks with some joint at or beyond its limit [-]
``spectral_radius``     the linear loop's largest pole modulus (< 1: stable) [-]; the
                        confirming run has none (0 where it completed, inf where it did not)
``internal_error``      the largest RMS over the run of the internal wrench's error per
                        internal direction [N, N m] (a rigid object held redundantly: the
                        squeeze's tracking); 0 without internal directions and on the
                        linear loop (the flexible class has none)
======================  ==================================================================

:func:`screen_metrics` reads them from a linear response
(:meth:`coopctl.sim.sensed_linear_loop.SensedLinearLoop.response`),
:func:`run_metrics` from a run's ``metrics.json`` (a run that did not complete has
every metric ``inf``: it is infeasible).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from coopctl.model.spatial import Array
from coopctl.sim.metrics import settling_time

#: Metric name -> its unit, as the tables and plots label it.
METRICS: dict[str, str] = {
    "pose_excursion": "band units",
    "decay_time": "s",
    "tau_peak": "N m",
    "torque_ratio": "-",
    "limit_fraction": "-",
    "spectral_radius": "-",
    "internal_error": "N, N m",
}

INF = math.inf


def _ratio(tau: Array, tau_min: Array | None, tau_max: Array | None) -> tuple[float, float]:
    """Peak limit ratio and the fraction of rows at or beyond a limit, tau (T, a)."""
    if tau_min is None or tau_max is None or tau.size == 0:
        return 0.0, 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(tau > 0, tau / np.where(tau_max != 0, tau_max, np.nan), 0.0)
        down = np.where(tau < 0, tau / np.where(tau_min != 0, tau_min, np.nan), 0.0)
    r = np.nan_to_num(np.maximum(up, down), nan=INF)
    return float(r.max()), float(np.mean(np.any(r >= 1.0 - 1e-12, axis=1)))


def screen_metrics(t: Array, pose_error: Array, energy: Array, tau: Array, band: Array,
                   tau_min: Array | None, tau_max: Array | None,
                   spectral_radius: float) -> dict[str, float]:
    """Return the metrics of one linear response.

    Parameters
    ----------
    t
        Tick times (T,) [s].
    pose_error
        Pose error (T, d) [m, rad], the reference less the pose.
    energy
        Vibration energy (T,) [J].
    tau
        Joint torque (T, a) [N m], total (holding torque included).
    band
        The pose band (d,) [m, rad].
    tau_min, tau_max
        The drives' limits (a,) [N m], or None.
    spectral_radius
        The loop's largest pole modulus.
    """
    if not spectral_radius < 1.0 or not np.all(np.isfinite(pose_error)):
        return unstable(spectral_radius)
    decay = settling_time(t, energy, 0.01) if energy[0] > 0 else 0.0
    ratio, fraction = _ratio(tau, tau_min, tau_max)
    return {"pose_excursion": float((np.abs(pose_error).max(axis=0) / band).max()),
            "decay_time": INF if decay is None else float(decay),
            "tau_peak": float(np.abs(tau).max()) if tau.size else 0.0,
            "torque_ratio": ratio, "limit_fraction": fraction,
            "spectral_radius": float(spectral_radius), "internal_error": 0.0}


def unstable(spectral_radius: float = INF) -> dict[str, float]:
    """Return the metrics of a loop that is not stable: every cost ``inf``."""
    out = dict.fromkeys(METRICS, INF)
    out["spectral_radius"] = float(spectral_radius)
    return out


def _peak(values: Any) -> float:
    """Return the largest entry of a list of floats (None entries, unbounded, are inf)."""
    if values is None:
        return 0.0
    return max((INF if v is None else float(v)) for v in values) if values else 0.0


def run_metrics(metrics: Mapping[str, Any], complete: bool, band: Array) -> dict[str, float]:
    """Return the metrics of a confirming run from its ``metrics.json`` content.

    ``pose_max`` (d,), ``elastic_decay_time``, ``tau_max`` (a,), ``tau_limit_ratio_max``,
    ``torque_limit_active_fraction`` (a,) and ``internal_error_rms`` of
    :class:`coopctl.sim.metrics.RunMetrics`.  Without an elastic mode (the decay time
    None and no vibration to damp) the decay time is 0.
    A run that did not complete is not a design to keep: every metric ``inf``.
    """
    if not complete:
        return unstable()
    pose = np.asarray(metrics["pose_max"], dtype=float)
    decay = metrics.get("elastic_decay_time")
    if decay is None and not metrics.get("elastic_energy_initial"):
        decay = 0.0   # nothing to damp: no elastic mode, or none excited
    ratio = metrics.get("tau_limit_ratio_max")
    return {"pose_excursion": float((pose / band).max()),
            "decay_time": INF if decay is None else float(decay),
            "tau_peak": _peak(metrics.get("tau_max")),
            "torque_ratio": 0.0 if ratio is None else float(ratio),
            "limit_fraction": _peak(metrics.get("torque_limit_active_fraction")),
            "spectral_radius": 0.0,
            "internal_error": _peak(metrics.get("internal_error_rms"))}


def worst(per_variant: Sequence[Mapping[str, float]]) -> dict[str, float]:
    """Return each metric's worst (largest) value over the variants."""
    return {k: max(float(m[k]) for m in per_variant) for k in METRICS}


def dominates(a: Mapping[str, float], b: Mapping[str, float], names: Sequence[str]) -> bool:
    """Return True if ``a`` is no worse than ``b`` in every metric of ``names``, better in one."""
    return all(a[k] <= b[k] for k in names) and any(a[k] < b[k] for k in names)


def front(points: Sequence[Mapping[str, float]], names: Sequence[str]) -> list[int]:
    """Return the indices of the points no other point dominates (finite ones only)."""
    finite = [i for i, p in enumerate(points) if all(math.isfinite(p[k]) for k in names)]
    return [i for i in finite
            if not any(dominates(points[j], points[i], names) for j in finite if j != i)]
