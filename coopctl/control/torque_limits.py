r"""Torque and torque-rate limits for the classes without a distribution QP.

In the articulated and flexible classes the control law gives one torque ``tau*``
(a,) [N m] (the square inverse dynamics; the joint loop and the LQR).  What the
drives apply is the solution of the limits QP

.. math::

    \min_\tau \; \|\tau - \tau^*\|^2 \quad \text{s.t.} \quad
    \ell \le \tau \le u, \qquad
    \ell = \max(\tau_{min}, \tau_{prev} - \dot\tau_{max} T), \quad
    u = \min(\tau_{max}, \tau_{prev} + \dot\tau_{max} T),

the torque box intersected with the rate limit over one control period ``T`` around
the previous applied torque.  The cost is separable and the constraints are a box,
so the QP's unique solution is the projection ``clip(tau*, l, u)``, exact and in
closed form (tests/control/test_torque_limits.py checks it against qpsolvers).  The
first tick has no previous torque: only the box holds.  When the two disagree (limits
tightened under a running torque outside the new box) the box wins: a drive's torque
limit is hard, its rate limit is not.

Grasp-wrench bounds couple the joints (they are linear in ``tau`` through the direct
dynamics) and need the rigid class's distribution QP; these classes refuse them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopctl.control.distribution_types import DistributionSettings
from coopctl.errors import ConfigError
from coopctl.model.linalg import all_finite
from coopctl.model.spatial import Array


@dataclass(frozen=True)
class LimitedTorque:
    """The applied torque of one tick and the limits that shaped it.

    Attributes
    ----------
    tau
        The applied torque (a,) [N m]: ``tau*`` projected on the limits.
    active
        Indices into ``tau`` of the joints at a limit (box or rate), ascending.
    """

    tau: Array
    active: tuple[int, ...]


class TorqueLimiter:
    """Apply the torque box and the torque-rate limit of ``settings`` tick after tick.

    Parameters
    ----------
    settings
        The controller's settings, sized for its system
        (:meth:`DistributionSettings.for_system`): ``tau_min``, ``tau_max`` (a,) [N m]
        or None, ``rate_limit`` (a,) [N m/s] or None, ``period`` [s].

    Raises
    ------
    ConfigError
        (``controller.distribution.wrench_min`` / ``wrench_max`` / ``friction``) for
        grasp-wrench bounds, which only the rigid class's QP enforces.
    """

    def __init__(self, settings: DistributionSettings) -> None:
        """Keep the limits; no torque applied yet."""
        for name in ("wrench_min", "wrench_max", "friction"):
            if getattr(settings, name, None) is not None:
                raise ConfigError(
                    f"controller.distribution.{name}",
                    "grasp-wrench bounds and friction cones are enforced by the rigid "
                    "class's distribution QP only; this controller's class applies the "
                    "torque and torque-rate limits; remove the bound")
        self.settings = settings
        self.previous: Array | None = None
        s = settings   # immutable: the box and the step per tick, once
        self._lo = None if s.tau_min is None else np.asarray(s.tau_min, dtype=float)
        self._hi = None if s.tau_max is None else np.asarray(s.tau_max, dtype=float)
        self._step = None if s.rate_limit is None else \
            np.asarray(s.rate_limit, dtype=float) * s.period

    def bounds(self) -> tuple[Array | None, Array | None]:
        """Return this tick's lower and upper torque bounds (a,) [N m] (None: unbounded)."""
        lo, hi, step = self._lo, self._hi, self._step
        if step is None or self.previous is None:
            return lo, hi
        r_lo, r_hi = self.previous - step, self.previous + step
        lo = r_lo if lo is None else np.maximum(lo, r_lo)
        hi = r_hi if hi is None else np.minimum(hi, r_hi)
        # A previous torque outside the box: the box wins (l = u at the box's edge).
        return np.minimum(lo, hi), hi

    def apply(self, target: Array) -> LimitedTorque:
        """Return the applied torque for the law's ``target`` (a,) [N m] and keep it.

        A non-finite target is passed on unchanged (the plant names it).
        """
        tau = np.asarray(target, dtype=float)
        lo, hi = self.bounds()
        finite = all_finite(tau) if tau.ndim == 1 else bool(np.isfinite(tau).all())
        if not finite:
            return LimitedTorque(tau.copy(), ())
        out = tau if lo is None else np.maximum(tau, lo)
        if hi is not None:
            out = np.minimum(out, hi)
        self.previous = out.copy()
        if out is tau:
            return LimitedTorque(out, ())
        held = (out != tau).nonzero()[0]
        return LimitedTorque(out, tuple(held.tolist()) if held.size else ())

    def reset(self) -> None:
        """Forget the previous torque (the next tick applies only the box)."""
        self.previous = None
