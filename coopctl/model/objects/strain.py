"""Surface strain of a beam at its FE nodes, a linear map of the modal coordinates.

A strain gauge bonded on a beam of :func:`coopctl.model.objects.fem.beam` reads the
axial strain of the fibre it lies on.  Euler-Bernoulli kinematics give it at a
fibre at ``y`` from the neutral axis (R_p's y, in-plane)::

    eps = du/dx - y kappa,    kappa = d^2 v / dx^2

with ``u`` the axial displacement and ``v`` the transverse (along y) one.  The gauges
here lie on the top fibre, ``y = +c_y`` (half the in-plane height): bending about z
(in the x-y plane: ``v = uy``, ``dv/dx = rz``), plus the axial stretch.  A spatial
beam's gauge lies on the same fibre (the +y face), where bending about y does not
strain it (its neutral axis, z = 0, runs through the face's centre line) and
torsion gives no axial strain: the same formula on the DOFs ``(ux, uy, rz)``.

On each element the cubic Hermite field gives a curvature linear along it, its
end values :func:`end_curvatures` (the formula
:func:`coopctl.model.model_range.bending_stress` uses too), and a constant
stretch ``(u_1 - u_0) / l``.  Between elements the curvature jumps (the element is
C1, not C2), so at an interior node the two adjacent elements' end values are
averaged, and at the beam's first or last node its one element's is taken.  The
map is exact for every field the elements represent exactly: a uniform curvature
(``v = kappa x^2 / 2``) reads ``-kappa c_y`` at every node, a uniform stretch its
``du/dx``.

:func:`strain_rows` returns the rows ``S`` (one per gauge, (n_gauges, N)) with
``eps = S q_e`` [m/m] for a modal basis ``phi`` (``u = phi q_e``); rigid-body
motion strains nothing, so the floating frame's motion does not enter.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coopctl.errors import ConfigError
from coopctl.model.objects.fem import BeamFibres, FEModel
from coopctl.model.spatial import Array

#: The config field the gauges' nodes come from (the default of the errors' field).
GAUGE_FIELD = "plant.sensors.strain_gauges.nodes"


def end_curvatures(v: Array, theta: Array, length: float) -> Array:
    """Return the curvature at both ends of each element, shape (..., elements, 2) [1/m].

    ``v`` and ``theta`` (..., nodes): the nodes' transverse displacements [m] and
    rotations ``dv/dx`` [rad] (any leading axes, e.g. states); ``length`` [m]: the
    elements' length.  ``kappa = d^2 v / dx^2`` of the cubic Hermite field of element
    e (nodes e, e + 1) at its start ``[..., e, 0]`` and its end ``[..., e, 1]``.
    """
    dv = v[..., 1:] - v[..., :-1]
    k0 = (6.0 * dv - length * (4.0 * theta[..., :-1] + 2.0 * theta[..., 1:])) / length**2
    k1 = (-6.0 * dv + length * (2.0 * theta[..., :-1] + 4.0 * theta[..., 1:])) / length**2
    return np.stack([k0, k1], axis=-1)


def beam_fibres(fe: FEModel | None, field: str = GAUGE_FIELD) -> BeamFibres:
    """Return the fibres of a beam with a known in-plane height (what a gauge needs).

    Raises
    ------
    ConfigError
        Naming ``field`` for a model that is not a beam of
        :func:`~coopctl.model.objects.fem.beam` with its section's height (an imported
        FE file, a rigid or articulated object, or no section height).
    """
    fib = None if fe is None else fe.fibres
    if fib is None or fib.c_y is None:
        raise ConfigError(field, "strain gauges need a beam object (object.type: beam) with a "
                          "section height (object.section): this object's model gives no "
                          "fibre to bond them on; remove the gauges, or model the object as "
                          "a beam")
    return fib


def gauge_nodes(fe: FEModel, nodes: Sequence[int], field: str = GAUGE_FIELD) -> tuple[int, ...]:
    """Return the gauges' node indices checked against ``fe`` (0 to n_nodes - 1, distinct).

    Raises
    ------
    ConfigError
        Naming ``field`` for an empty list, an index out of range or a repeated one.
    """
    n = fe.nodes.shape[0]
    out = tuple(int(k) for k in nodes)
    if not out:
        raise ConfigError(field, "give at least one node, or no strain_gauges section")
    bad = [k for k in out if not 0 <= k < n]
    if bad:
        raise ConfigError(field, f"node {bad[0]} is not a node of the beam: its nodes are "
                          f"0 to {n - 1} (node 0 at x = {fe.nodes[0, 0]:g} m)")
    if len(set(out)) != len(out):
        raise ConfigError(field, f"a node is listed twice: {list(out)}")
    return out


def nodal_strains(fe: FEModel, u: Array, nodes: Sequence[int],
                  field: str = GAUGE_FIELD) -> Array:
    """Return the top-fibre strain at ``nodes`` of nodal displacements ``u``, (T, n_gauges).

    Parameters
    ----------
    fe
        A beam of :func:`~coopctl.model.objects.fem.beam` with its section's height.
    u
        Nodal DOFs of T states, (T, n_dof) (or (n_dof,)), R_p axes, objects.fem's order
        [m, rad].
    nodes
        The gauges' nodes.
    field
        The config field named in errors.

    Returns
    -------
    numpy.ndarray
        ``du/dx - c_y kappa`` [m/m] (module docstring), one column per gauge.
    """
    fib = beam_fibres(fe, field)
    idx = np.array(gauge_nodes(fe, nodes, field))
    assert fib.c_y is not None
    dpn, length = fe.dofs_per_node, fib.element_length
    q = np.atleast_2d(np.asarray(u, dtype=float)).reshape(-1, fe.nodes.shape[0], dpn)
    rz = 2 if dpn == 3 else 5
    kappa = end_curvatures(q[:, :, 1], q[:, :, rz], length)      # (T, elements, 2)
    stretch = (q[:, 1:, 0] - q[:, :-1, 0]) / length                # (T, elements)
    # Element e ends at node e + 1 and starts at node e: a node's two sides.
    before = np.concatenate([kappa[:, :1, 0], kappa[:, :, 1]], axis=1)   # (T, nodes)
    after = np.concatenate([kappa[:, :, 0], kappa[:, -1:, 1]], axis=1)
    s_before = np.concatenate([stretch[:, :1], stretch], axis=1)
    s_after = np.concatenate([stretch, stretch[:, -1:]], axis=1)
    eps = 0.5 * (s_before + s_after) - fib.c_y * 0.5 * (before + after)
    return np.asarray(eps[:, idx], dtype=float)


def strain_rows(fe: FEModel, phi: Array, nodes: Sequence[int],
                field: str = GAUGE_FIELD) -> Array:
    """Return ``S`` (n_gauges, N): the gauges' strains ``eps = S q_e`` [m/m].

    ``phi`` (n_dof, N): the modal basis (``u = phi q_e``, mass-normalised ``q_e``
    [sqrt(kg) m]), so ``S`` is in [m/m per sqrt(kg) m].  Raises ConfigError naming
    ``field`` as :func:`nodal_strains`.
    """
    basis = np.asarray(phi, dtype=float)
    return np.asarray(nodal_strains(fe, basis.T, nodes, field).T, dtype=float)


def object_strain_rows(obj: object, nodes: Sequence[int], field: str = GAUGE_FIELD) -> Array:
    """Return :func:`strain_rows` of an object model on its own FE and modal basis.

    ``obj``: a :class:`~coopctl.model.objects.flexible.FlexibleBody` on a beam (its
    ``fe`` and ``basis.phi``).  Raises ConfigError naming ``field`` for any other
    object (rigid, articulated, an imported FE file), or nodes out of range.
    """
    fe = getattr(obj, "fe", None)
    basis = getattr(obj, "basis", None)
    if not isinstance(fe, FEModel) or basis is None:
        beam_fibres(None, field)   # raises: no beam to bond the gauges on
    assert isinstance(fe, FEModel) and basis is not None
    return strain_rows(fe, basis.phi, nodes, field)
