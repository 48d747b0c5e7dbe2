"""Tests of coopctl.model.linalg: what LAPACK leaves free is fixed independently of the kernel."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from coopctl.model.linalg import all_finite, canonical_basis, canonical_signs

ROOT = Path(__file__).resolve().parents[2]


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6), st.integers(0, 10_000))
def test_canonical_basis_depends_on_the_subspace_only(rank: int, seed: int) -> None:
    """Two different orthonormal bases of one random subspace of R^8 (an SVD's and a
    rotated one) give the same canonical basis to 1e-12 (round-off of a few 8x8
    products, measured ~3e-15), orthonormal to 1e-12, spanning the same subspace."""
    rng = np.random.default_rng(seed)
    u = sla.orth(rng.normal(size=(8, rank)))
    rotated = u @ np.linalg.qr(rng.normal(size=(rank, rank)))[0]
    a, b = canonical_basis(u), canonical_basis(rotated)
    assert a.shape == (8, rank)
    np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(a.T @ a, np.eye(rank), atol=1e-12)
    np.testing.assert_allclose(a @ a.T, u @ u.T, atol=1e-12)


def test_canonical_basis_of_a_null_space_and_a_rank_deficient_set() -> None:
    """A spanning set with a repeated column gives the basis of its span; an empty
    set gives (n, 0)."""
    a = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 2.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(canonical_basis(a), np.eye(3)[:, :2], atol=1e-15)
    assert canonical_basis(np.zeros((4, 0))).shape == (4, 0)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000))
def test_canonical_signs_undo_any_sign_flip(seed: int) -> None:
    """Flipping the sign of any columns does not change the result; each column keeps
    its magnitude and its first entry above 1 % of its largest is positive."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(7, 4))
    flips = rng.choice([-1.0, 1.0], size=4)
    a, b = canonical_signs(v), canonical_signs(v * flips)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(np.abs(a), np.abs(v))
    for col in a.T:
        j = int(np.argmax(np.abs(col) >= 1e-2 * np.abs(col).max()))
        assert col[j] > 0


_PROBE = """
import json, sys
import numpy as np
import coopctl
out = {}
flex = coopctl.load_system(sys.argv[1] + "/paper_flexible.yaml")
out["phi"] = flex.obj.basis.phi[:, :6].tolist()
_, locked = flex.locked_modes()
out["locked"] = locked[:, :4].tolist()
rigid = coopctl.load_system(sys.argv[1] + "/three_arm_spatial.yaml")
out["internal"] = rigid.internal_basis(rigid.nominal_state).grasp_wrenches.tolist()
print(json.dumps(out))
"""


@pytest.mark.numeric
def test_modes_and_internal_basis_are_the_same_on_another_blas_kernel() -> None:
    """The modal shapes (paper_flexible's first 6), the locked closed-chain modes and
    three_arm_spatial's internal-wrench basis (3 named squeezes and 9 unnamed
    directions) computed under OpenBLAS's Prescott kernel on one thread agree with
    this process's to 1e-6 (relative to entries of order 1; the eigenvectors of
    close eigenvalues carry round-off of ~eps / gap, measured below 1e-9).  Before
    the signs and the basis were fixed, whole columns came out negated or rotated."""
    env = dict(os.environ, OPENBLAS_CORETYPE="Prescott", OPENBLAS_NUM_THREADS="1")
    here = json.loads(subprocess.run(
        [sys.executable, "-c", _PROBE, str(ROOT / "configs")], capture_output=True,
        text=True, check=True).stdout)
    other = json.loads(subprocess.run(
        [sys.executable, "-c", _PROBE, str(ROOT / "configs")], capture_output=True,
        text=True, check=True, env=env).stdout)
    for key in ("phi", "locked", "internal"):
        a, b = np.array(here[key]), np.array(other[key])
        scale = np.abs(a).max(axis=0)
        np.testing.assert_allclose(a / scale, b / scale, atol=1e-6, err_msg=key)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=12))
def test_all_finite_is_numpys_isfinite_all(values: list[float]) -> None:
    """Exactly ``numpy.isfinite(x).all()``, for NaN, +-inf, huge entries whose sum
    overflows (hypothesis draws up to 1.8e308) and the empty array."""
    x = np.array(values, dtype=float)
    assert all_finite(x) == bool(np.isfinite(x).all())


def test_all_finite_on_overflowing_and_cancelling_sums() -> None:
    """The cases the fast sum cannot decide alone: an overflowing sum of finite
    entries, inf - inf, and a NaN next to an infinity."""
    big = np.finfo(float).max
    assert all_finite(np.array([big, big, -1.0]))
    assert not all_finite(np.array([np.inf, -np.inf]))
    assert not all_finite(np.array([np.nan, np.inf, 1.0]))
    assert not all_finite(np.array([1.0, np.nan]))

