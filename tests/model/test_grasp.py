"""Selection matrices (paper eq. 18) and the grasp types."""

from __future__ import annotations

import numpy as np
import pytest

import coopctl
from coopctl.model.grasp import Grasp


def test_eq18_planar_and_ty() -> None:
    lp = np.zeros((6, 3))
    lp[0, 0] = lp[1, 1] = lp[5, 2] = 1.0
    np.testing.assert_array_equal(coopctl.selection_matrix("planar"), lp)
    np.testing.assert_array_equal(coopctl.selection_matrix("ty"), np.eye(6)[:, [1]])


@pytest.mark.parametrize(("kind", "c"), [("weld", 6), ("point", 3), ("planar", 3),
                                         (("tx", "rz"), 2)])
def test_component_counts(kind: str | tuple[str, ...], c: int) -> None:
    assert coopctl.selection_matrix(kind).shape == (6, c)


def test_direction_set_that_rotates_with_object_is_refused() -> None:
    g = Grasp(0, "ty", np.zeros(3), np.eye(3), 1.0)
    with pytest.raises(coopctl.ModelError, match="not invariant under the object's rotation"):
        g.task_selection(3)


def test_planar_task_selection_is_identity() -> None:
    g = Grasp(0, "planar", np.zeros(3), np.eye(3), 1.0)
    np.testing.assert_array_equal(g.task_selection(3), np.eye(3))


def test_task_dimension_other_than_3_or_6_is_a_model_error() -> None:
    """_spatial.task_selection used to raise a bare ValueError."""
    g = Grasp(0, "weld", np.zeros(3), np.eye(3), 1.0)
    with pytest.raises(coopctl.ModelError, match=r"task dimension dim must be 3 .* or 6 .*got 4"):
        g.task_selection(4)
