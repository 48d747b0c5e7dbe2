"""Whether a state, or a run, stays in the range the object's model may claim.

A flexible object's modal model is linear: its node frames turn by the small
rotation ``Phi_r(k) q_e`` and its elastic forces are ``K_ee q_e``.  Two figures say
how far a deflection has left that range:

- the largest rotation of a grasp frame relative to the object frame R_p, the
  angle of ``R_p^T R_grasp`` without the grasp's rest offset (for a modal body
  ``|Phi_r(k) q_e|``), against :data:`GRASP_ROTATION_LIMIT` (0.1 rad: the small-
  rotation model's error, ``1 - sin(a)/a`` or ``1 - cos(a)``, is then below 0.5 %);
- the largest bending stress of a beam, ``sigma = E |kappa| c`` at the outermost
  fibre, the curvature ``kappa`` of each Euler-Bernoulli element from its nodal
  displacements and rotations (cubic Hermite: linear along the element, so its
  largest value is at one of its ends;
  :func:`coopctl.model.objects.strain.end_curvatures`), against the material's yield strength
  (``object.material.yield_strength``) when the config gives one.  A spatial
  beam's bending about z and about y add at the section's corner.

:func:`model_range` evaluates both on any number of elastic states (each tick of
a run: a few matrix products for the whole run); :class:`ModelRange` holds the
maxima, the limits and a warning per limit exceeded.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from coopctl.model.objects.fem import FEModel
from coopctl.model.objects.strain import end_curvatures
from coopctl.model.spatial import Array

GRASP_ROTATION_LIMIT = 0.1
"""Largest grasp-frame rotation relative to R_p a small-rotation modal model claims [rad]."""

_CHUNK = 4096   # states a block: bounds the memory of the nodal displacements


@dataclass(frozen=True)
class ModelRange:
    """How far states went from the object's rest shape, against the model's limits.

    Attributes
    ----------
    grasp_rotation_max
        Largest rotation of any grasp frame relative to R_p [rad], over the grasps and
        the states; None for a rigid object.
    grasp_rotation_limit
        Its limit [rad] (:data:`GRASP_ROTATION_LIMIT` for a modal body; None for an
        articulated one, whose parts' kinematics are exact).
    stress_max
        Largest bending stress [Pa] over the elements and the states; None where the
        object is not a beam with a known section height.
    stress_limit
        The yield strength [Pa], None if the config gives none.
    within
        True if no figure exceeds its limit.
    warnings
        One sentence for each limit exceeded.
    evaluated
        On which states the figures were taken (e.g. ``"every tick (2000)"``).
    """

    grasp_rotation_max: float | None
    grasp_rotation_limit: float | None
    stress_max: float | None
    stress_limit: float | None
    within: bool
    warnings: tuple[str, ...]
    evaluated: str

    def as_dict(self) -> dict[str, object]:
        """Return a JSON-ready mapping (the ``model_range`` entry of ``metrics.json``)."""
        out = asdict(self)
        out["warnings"] = list(self.warnings)
        return out

    def text(self) -> str:
        """One line: both figures against their limits, and the verdict."""
        rot = "n/a" if self.grasp_rotation_max is None else f"{self.grasp_rotation_max:.3g} rad"
        if self.grasp_rotation_limit is not None:
            rot += f" (limit {self.grasp_rotation_limit:g})"
        stress = "n/a" if self.stress_max is None else f"{self.stress_max / 1e6:.4g} MPa"
        if self.stress_max is not None:
            stress += " (limit " + ("none given" if self.stress_limit is None
                                    else f"{self.stress_limit / 1e6:.4g} MPa") + ")"
        verdict = "within the model's range" if self.within else "OUTSIDE the model's range"
        return f"grasp rotation max {rot}, bending stress max {stress}: {verdict}"


def grasp_rotations(system: object, q_e: Array) -> Array:
    """Rotation of each grasp frame relative to R_p [rad], shape (T, n_grasps).

    ``q_e`` (T, N): elastic coordinates of T states.  For a modal body
    (:class:`coopctl.model.objects.flexible.FlexibleBody`) the angle is ``|Phi_r(k) q_e|``;
    otherwise the object's ``grasp_rotation`` is evaluated state by state.
    """
    from coopctl.model.objects.articulated import ArticulatedBody
    from coopctl.model.objects.flexible import FlexibleBody

    q = np.atleast_2d(np.asarray(q_e, dtype=float))
    grasps = system.grasps  # type: ignore[attr-defined]
    obj = system.obj  # type: ignore[attr-defined]
    out = np.zeros((q.shape[0], len(grasps)))
    for j, g in enumerate(grasps):
        if g.node is None:
            continue
        if isinstance(obj, FlexibleBody) and not isinstance(obj, ArticulatedBody):
            out[:, j] = np.linalg.norm(q @ obj.node_shapes(g.node)[1].T, axis=1)
            continue
        for t in range(q.shape[0]):
            rot = obj.grasp_rotation(np.eye(3), q[t], g.node)
            cos = np.clip(0.5 * (np.trace(rot) - 1.0), -1.0, 1.0)
            out[t, j] = float(np.arccos(cos))
    return out


def bending_stress(fe: FEModel, phi: Array, q_e: Array) -> Array | None:
    """Largest bending stress over the elements of a beam [Pa], shape (T,).

    ``sigma = E |kappa| c`` at each element's ends, ``kappa`` from the nodal
    displacements ``u = Phi q_e`` (T states, ``q_e`` shape (T, N)); bending about z
    (in-plane, ``c_y``) and, for a spatial beam, about y (``c_z``) add at the corner.
    None if ``fe`` is not a beam of :func:`coopctl.model.objects.fem.beam` with the
    section's height.
    """
    fib = fe.fibres
    if fib is None or fib.c_y is None:
        return None
    q = np.atleast_2d(np.asarray(q_e, dtype=float))
    dpn, length = fe.dofs_per_node, fib.element_length
    out = np.zeros(q.shape[0])
    for start in range(0, q.shape[0], _CHUNK):
        u = (q[start:start + _CHUNK] @ phi.T).reshape(-1, fe.nodes.shape[0], dpn)
        rz = 2 if dpn == 3 else 5
        # |kappa| at both ends of each element (T, elements, 2): objects.strain's formula.
        sigma = np.abs(end_curvatures(u[:, :, 1], u[:, :, rz], length)) * fib.c_y
        if dpn == 6 and fib.c_z is not None:
            # Bending in x-z: w = uz with dw/dx = -ry (objects.fem's convention).
            sigma = sigma + np.abs(end_curvatures(u[:, :, 2], -u[:, :, 4], length)) * fib.c_z
        out[start:start + _CHUNK] = fib.youngs_modulus * sigma.reshape(sigma.shape[0], -1).max(
            axis=1)
    return out


def model_range(system: object, q_e: Array, evaluated: str | None = None) -> ModelRange:
    """Evaluate both figures against their limits.

    The figures are taken over the states ``q_e`` (T, N) of ``system``'s object and
    compared with the limits.

    Parameters
    ----------
    system
        A :class:`coopctl.model.system.CooperativeSystem` (the plant's, for a run).
    q_e
        Elastic coordinates, shape (T, N) (or (N,) for one state).
    evaluated
        Which states these are, for the report; default ``"every tick (T)"``.
    """
    from coopctl.model.objects.articulated import ArticulatedBody
    from coopctl.model.objects.flexible import FlexibleBody

    q = np.atleast_2d(np.asarray(q_e, dtype=float))
    obj = system.obj  # type: ignore[attr-defined]
    where = evaluated if evaluated is not None else f"every tick ({q.shape[0]})"
    if not isinstance(obj, FlexibleBody) or q.shape[0] == 0 or q.shape[1] == 0:
        return ModelRange(None, None, None, None, True, (), where)
    rot = float(grasp_rotations(system, q).max()) if len(system.grasps) else 0.0  # type: ignore[attr-defined]
    rot_limit = None if isinstance(obj, ArticulatedBody) else GRASP_ROTATION_LIMIT
    stress_all = bending_stress(obj.fe, obj.basis.phi, q)
    stress = None if stress_all is None else float(stress_all.max())
    fib = obj.fe.fibres
    stress_limit = None if fib is None else fib.yield_strength
    warnings = []
    if rot_limit is not None and rot > rot_limit:
        warnings.append(f"a grasp frame turns {rot:.3g} rad relative to the object frame, "
                        f"beyond the {rot_limit:g} rad a small-rotation modal model claims: "
                        "the linear model's results are not to be trusted there")
    if stress is not None and stress_limit is not None and stress > stress_limit:
        warnings.append(f"the bending stress reaches {stress / 1e6:.4g} MPa, beyond the "
                        f"yield strength {stress_limit / 1e6:.4g} MPa: the object would "
                        "yield, which the elastic model does not describe")
    return ModelRange(rot, rot_limit, stress, stress_limit, not warnings, tuple(warnings),
                      where)
