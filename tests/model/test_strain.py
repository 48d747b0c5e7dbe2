"""Surface strain of a beam at its FE nodes (coopctl.model.objects.strain).

Oracles independent of the code: nodal fields the cubic elements hold exactly (a
uniform curvature, a uniform stretch) whose strain is known in closed form at every
node; Euler-Bernoulli's free-free mode shape, whose curvature at the midpoint is a
textbook formula.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopctl.errors import ConfigError
from coopctl.model.objects.fem import BeamSection, FEModel, beam
from coopctl.model.objects.modal import free_free_modes
from coopctl.model.objects.strain import (
    GAUGE_FIELD,
    nodal_strains,
    object_strain_rows,
    strain_rows,
)

#: paper_flexible's strip: 0.6 m of steel, 3 mm in-plane height, 50 mm width.
LENGTH, HEIGHT, WIDTH, E = 0.6, 0.003, 0.05, 210e9


def _strip(elements: int, planar: bool = True) -> FEModel:
    return beam(LENGTH, BeamSection.rectangle(HEIGHT, WIDTH), E, 7850.0, elements, planar,
                poisson=0.3, height=HEIGHT, width=WIDTH)


def _field(fe: FEModel, kappa: float, stretch: float, kappa_y: float = 0.0,
           twist: float = 0.0) -> np.ndarray:
    """Nodal DOFs of ``u = stretch x``, ``v = kappa x^2 / 2`` (``rz = kappa x``) and, on a
    spatial beam, ``w = kappa_y x^2 / 2`` (``ry = -dw/dx``) and a uniform twist ``rx``."""
    x = fe.nodes[:, 0]
    u = np.zeros((x.size, fe.dofs_per_node))
    u[:, 0] = stretch * x
    u[:, 1] = 0.5 * kappa * x**2
    if fe.planar:
        u[:, 2] = kappa * x
    else:
        u[:, 5] = kappa * x
        u[:, 2] = 0.5 * kappa_y * x**2
        u[:, 4] = -kappa_y * x
        u[:, 3] = twist * x
    return u.ravel()


@pytest.mark.parametrize("planar", [True, False])
def test_uniform_curvature_and_stretch_read_exactly_at_every_node(planar: bool) -> None:
    """``v = kappa x^2 / 2`` with ``u = e0 x``: the top fibre (+h/2) reads
    ``e0 - kappa h / 2`` at every node, the two end nodes (one element) and the interior
    ones (two averaged) alike, to round-off: 1e-12 relative (measured 5e-14).  On the
    spatial beam bending about y and a twist strain the +y fibre's centre line not at all.
    A positive curvature (bending towards +y) compresses the top fibre: the sign."""
    fe = _strip(12, planar)
    nodes = list(range(13))
    kappa, e0 = 0.02, 1e-5   # top fibre: -3e-5 from the bending
    extra = {} if planar else {"kappa_y": 0.05, "twist": 0.1}
    for kap, stretch, want in ((kappa, 0.0, -kappa * HEIGHT / 2), (0.0, e0, e0),
                               (kappa, e0, e0 - kappa * HEIGHT / 2)):
        got = nodal_strains(fe, _field(fe, kap, stretch, **extra), nodes)
        assert got.shape == (1, 13)
        np.testing.assert_allclose(got[0], want, rtol=1e-12, atol=0.0)


def test_an_interior_node_averages_the_curvature_of_its_two_elements() -> None:
    """A curvature that jumps at the midpoint node (``kappa_1`` for x < 0, ``kappa_2``
    for x > 0; ``v = kappa_i x^2 / 2``, ``rz = kappa_i x``: continuous in v and its
    slope, so the elements hold it exactly) reads ``-c_y (kappa_1 + kappa_2) / 2`` at
    the midpoint node, the average of its two elements' end values, and each side's own
    curvature at every other node, to 1e-12 relative (round-off; measured 1e-15).  A
    one-sided value or swapped sides would read ``-c_y kappa_1`` or ``-c_y kappa_2``
    there, 50 % off."""
    fe = _strip(12)
    x = fe.nodes[:, 0]
    k1, k2 = 0.01, 0.05
    kap = np.where(x < 0.0, k1, k2)
    u = np.zeros((x.size, 3))
    u[:, 1] = 0.5 * kap * x**2
    u[:, 2] = kap * x
    got = nodal_strains(fe, u.ravel(), list(range(13)))[0]
    mid = 6
    assert abs(x[mid]) < 1e-12
    want = -0.5 * HEIGHT * kap
    want[mid] = -0.5 * HEIGHT * 0.5 * (k1 + k2)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0.0)


@settings(max_examples=25, deadline=None)
@given(a=st.floats(-1e3, 1e3), b=st.floats(-1e3, 1e3), seed=st.integers(0, 2**32 - 1))
def test_strain_is_linear_in_the_modal_coordinates(a: float, b: float, seed: int) -> None:
    """The strain of the displacements ``phi (a q1 + b q2)`` is ``a S q1 + b S q2`` with
    ``S`` the rows :func:`strain_rows` returns (relative 1e-9 of the terms' size:
    round-off of sums of ~1e3 terms; measured 8.5e-15 at most)."""
    fe = _strip(10)
    phi = free_free_modes(fe, 3, 6).phi
    rng = np.random.default_rng(seed)
    q1, q2 = rng.normal(size=6), rng.normal(size=6)
    nodes = [0, 3, 5, 10]
    s = strain_rows(fe, phi, nodes)
    direct = nodal_strains(fe, phi @ (a * q1 + b * q2), nodes)[0]
    scale = np.abs(a * s @ q1).max() + np.abs(b * s @ q2).max() + 1e-300
    assert np.abs(direct - (a * s @ q1 + b * s @ q2)).max() <= 1e-9 * scale


def _free_free_ratio(elements: int) -> float:
    """FE: the first free-free mode's midpoint curvature over its end deflection [1/m]."""
    fe = _strip(elements)
    phi = free_free_modes(fe, 3, 1).phi
    mid = elements // 2
    kappa = -strain_rows(fe, phi, [mid])[0, 0] / (HEIGHT / 2)
    return float(kappa / phi.reshape(-1, 3)[0, 1])


def test_first_free_free_mode_curvature_matches_euler_bernoulli() -> None:
    """The textbook free-free mode ``W = cosh bx + cos bx - s (sinh bx + sin bx)``
    (``bL = 4.7300407``, ``s = (cosh bL - cos bL) / (sinh bL - sin bL)``): its midpoint
    curvature over its end deflection, ``W''(L/2) / W(0) = 49.350 1/m`` on the 0.6 m
    strip.  The 40-element strip's gauge at node 20 gives 49.394 (measured 8.9e-4 above;
    20 elements 3.5e-3): bound 2e-3 relative, and the error falls with the square of the
    element length (ratio of the errors at 20 and 40 elements measured 3.98, bounds 3.5
    to 4.5), the cubic element's order for curvature at a node."""
    bl = 4.730040744862704
    sig = (np.cosh(bl) - np.cos(bl)) / (np.sinh(bl) - np.sin(bl))
    beta, x = bl / LENGTH, LENGTH / 2
    w0 = 2.0   # cosh 0 + cos 0
    curv = beta**2 * (np.cosh(beta * x) - np.cos(beta * x)
                      - sig * (np.sinh(beta * x) - np.sin(beta * x)))
    ref = curv / w0
    assert ref == pytest.approx(49.350, abs=1e-3)
    err40 = _free_free_ratio(40) / ref - 1.0
    err20 = _free_free_ratio(20) / ref - 1.0
    assert abs(err40) < 2e-3, err40
    assert 3.5 < err20 / err40 < 4.5, (err20, err40)


def test_objects_without_fibres_and_bad_nodes_are_refused() -> None:
    """A model that is not a beam with a section height (an imported FE model, a beam
    built without its height, a rigid object), or a node it does not have, is a
    ConfigError naming the gauges' nodes."""
    fe = _strip(4)
    imported = FEModel(fe.mass, fe.stiffness, fe.nodes, 3)
    no_height = beam(LENGTH, BeamSection.rectangle(HEIGHT, WIDTH), E, 7850.0, 4, True)
    phi = free_free_modes(fe, 3, 2).phi
    for model in (imported, no_height):
        with pytest.raises(ConfigError, match="need a beam object") as info:
            strain_rows(model, phi, [1])
        assert info.value.field == GAUGE_FIELD
    with pytest.raises(ConfigError, match="need a beam object"):
        object_strain_rows(object(), [1])
    for nodes, msg in (([5], "node 5 is not a node"), ([-1], "node -1 is not a node"),
                       ([1, 1], "listed twice"), ([], "at least one node")):
        with pytest.raises(ConfigError, match=msg) as info:
            strain_rows(fe, phi, nodes)
        assert info.value.field == GAUGE_FIELD
