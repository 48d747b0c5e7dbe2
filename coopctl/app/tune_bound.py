"""The LP pose bound a tune draws beside its front (:mod:`coopctl.control.pose_bound`).

For each decay time T of the space's ``bound.decay_times``: the least pose excursion
(band units, the tune's band) that any torque sequence within the config's torque
limits reaches over the first T seconds on the nominal plant linearised about the
hold, with the vibration energy at 1 % of its start at T; and, once, the same without
the energy condition over the longest T.  A lower bound for every controller: full
state, no delay, no noise, no rate limit.  Only for a flexible object held still
(``reference.type: hold``); otherwise none.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from coopctl.app.overrides import resolve_config
from coopctl.app.tune_eval import band_of
from coopctl.app.tune_space import TuneSpace
from coopctl.config.loop_builder import build_closed_loop, distribution_from_config
from coopctl.control.pose_bound import pose_bound_model, pose_lower_bound


def bound_points(config: Path, space: TuneSpace, stop: Callable[[], bool] | None = None
                 ) -> list[dict[str, Any]] | None:
    """Return the bound's points, or None if ``stop()`` became True between two.

    Parameters
    ----------
    config
        The tuned config (its nominal plant, without the variants' overrides).
    space
        The space: its ``bound.decay_times`` [s] and ``band`` [m, rad].
    stop
        Polled before each linear program.

    Returns
    -------
    list of dict
        ``{"decay_time": T [s] or None (no energy condition), "scale": s [band units]
        or None (infeasible), "horizon": K [ticks], "solve_time": [s]}``; empty for a
        config without a hold of a flexible object or without torque limits.
    """
    if not space.bound.decay_times:
        return []
    cfg = resolve_config(config)
    setup = build_closed_loop(cfg, config.parent)
    system = setup.plant.system
    if cfg.reference.type != "hold" or system.n_elastic == 0:
        return []
    limits = distribution_from_config(setup.controller.system, cfg.controller)
    if limits.tau_max is None or limits.tau_min is None:
        return []
    limit = np.minimum(np.asarray(limits.tau_max), -np.asarray(limits.tau_min))
    band = band_of(space, system.dim)
    model = pose_bound_model(system, np.asarray(setup.reference.at(0.0).pose, float),
                             setup.plant.state, setup.period)
    out = []
    times = sorted(space.bound.decay_times)
    for t, energy in [*((t, True) for t in times), (times[-1], False)]:
        if stop is not None and stop():
            return None
        k = max(1, int(round(t / setup.period)))
        b = pose_lower_bound(model, k, limit, energy, band=band)
        out.append({"decay_time": t if energy else None, "scale": b.scale, "horizon": k,
                    "solve_time": b.solve_time})
    return out
