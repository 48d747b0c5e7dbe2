"""The workspace of a cooperative system's algorithms, as ``pinocchio.Data`` is a model's.

A :class:`~coopctl.model.system.CooperativeSystem` is an immutable description.
What its algorithms write while they run lives in a :class:`SystemData`: one
``pinocchio.Data`` per arm, and the grasp evaluations that
:meth:`~coopctl.model.system.CooperativeSystem.state_at` computed on the way and
:meth:`~coopctl.model.system.CooperativeSystem.terms` needs again at the same state
(the object's grasp map and the inverse of each arm's grasp Jacobian), on the Python
backend.  The evaluations are found by the state's identity, so a state built by hand,
copied or replaced is evaluated afresh: the same numbers to the last bit, a little
later.  On the compiled backend the workspace holds the core's chain instead
(:mod:`coopctl.model.compiled`), and a closure the core computed keeps no evaluations.

A workspace belongs to the system that made it (a copy or an unpickled system is the
same system) and serves one thread at a time.  ``state_at``, ``terms`` and ``energy``
take one (``data=``): with one workspace per thread
(:meth:`~coopctl.model.system.CooperativeSystem.create_data`) they may run in
parallel.  Every other algorithm (direct and inverse dynamics without given terms,
the modes, the equilibrium, the linearisation, the controllers and the plant) uses the
system's own workspace, ``system.data``: not from two threads at once.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pinocchio as pin

from coopctl.model.spatial import Array

if TYPE_CHECKING:
    from coopctl.model.state import SystemState

#: Per grasp, at one state: the object's grasp map ``W_i`` (6 + N, 6) and ``h_i`` (6,),
#: the grasp point's offset ``r_i`` from R_p's origin [m] (3,), world axes, and the
#: inverse of the arm's grasp Jacobian restricted to ``L_i`` (m_i, c_i).
GraspEvaluation = tuple[Array, Array, Array, Array]


class SystemData:
    """Workspace of one cooperative system (module docstring).

    Parameters
    ----------
    arm_data
        One ``pinocchio.Data`` per arm, in arm order (``Arm.create_data()``).
    owner
        The identity of the system it belongs to (``CooperativeSystem.owner_id``).

    Attributes
    ----------
    arm_data
        The arms' Pinocchio workspaces, in arm order.
    owner
        The identity of the system it belongs to.
    """

    #: How many recent states' grasp evaluations are kept (the plant's step builds a
    #: few trial states before it evaluates their terms).
    KEPT = 4

    def __init__(self, arm_data: tuple[pin.Data, ...], owner: str) -> None:
        """Hold the arms' workspaces; no state evaluated yet."""
        self.arm_data = arm_data
        self.owner = owner
        #: The compiled core's chain for this workspace (``coopctl.model.compiled``),
        #: made on first use; None until then or on the Python backend.
        self.core: Any = None
        #: The core's one-call direct model of the object it holds
        #: (``compiled._DirectOwn``), made with :attr:`core`; else None.
        self.direct: Any = None
        self._kept: list[tuple[SystemState, tuple[GraspEvaluation, ...]]] = []

    def __getstate__(self) -> dict[str, Any]:
        """Pickle and copy the workspace without the compiled core's chain (remade)."""
        out = dict(self.__dict__)
        out["core"] = None
        out["direct"] = None
        return out

    def remember(self, state: SystemState, evaluations: tuple[GraspEvaluation, ...]) -> None:
        """Keep ``state``'s grasp evaluations (one per grasp) for :meth:`recall`."""
        self._kept.append((state, evaluations))
        if len(self._kept) > self.KEPT:
            del self._kept[0]

    def recall(self, state: SystemState) -> tuple[GraspEvaluation, ...] | None:
        """Return the grasp evaluations kept for this very state object, or None."""
        for kept, evaluations in reversed(self._kept):
            if kept is state:
                return evaluations
        return None
