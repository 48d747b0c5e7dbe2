"""coopctl.model.state's value types: DirectDynamicsResult's one-array layout."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopctl.model.state import DirectDynamicsResult


def _parts(rng: np.random.Generator, d: int, n: int, sizes: list[int]
           ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray]]:
    return (rng.normal(size=d), rng.normal(size=n), [rng.normal(size=c) for c in sizes],
            [rng.normal(size=c) for c in sizes])


@settings(max_examples=60, deadline=None)
@given(d=st.sampled_from([3, 6]), n=st.integers(0, 5),
       sizes=st.lists(st.integers(1, 6), min_size=1, max_size=4), seed=st.integers(0, 99))
def test_the_parts_come_back_as_given(d: int, n: int, sizes: list[int], seed: int) -> None:
    """Whatever the sizes, each attribute returns the array it was built from, exactly,
    and the four are views of one array (a result owns one block of memory)."""
    obj, el, wrenches, qdds = _parts(np.random.default_rng(seed), d, n, sizes)
    res = DirectDynamicsResult(obj, el, wrenches, qdds)
    assert np.array_equal(res.object_acceleration, obj)
    assert np.array_equal(res.elastic_acceleration, el)
    assert res.elastic_acceleration.shape == (n,)
    assert len(res.grasp_wrenches) == len(res.joint_accelerations) == len(sizes)
    for got, want in zip(res.grasp_wrenches + res.joint_accelerations, wrenches + qdds,
                         strict=True):
        assert got.shape == want.shape and np.array_equal(got, want)
    base = res.object_acceleration.base
    assert all(a.base is base for a in (res.elastic_acceleration, *res.grasp_wrenches,
                                        *res.joint_accelerations))
    again = DirectDynamicsResult.of_values(np.array(base), res._slices)
    assert np.array_equal(again.joint_accelerations[-1], qdds[-1])


def test_a_result_is_immutable_and_pickles_and_copies() -> None:
    rng = np.random.default_rng(0)
    res = DirectDynamicsResult(*_parts(rng, 3, 2, [3, 3]))
    with pytest.raises(AttributeError):
        res.object_acceleration = np.zeros(3)  # type: ignore[misc]
    with pytest.raises(AttributeError, match="immutable"):
        res._values = np.zeros(1)
    with pytest.raises(AttributeError, match="cannot delete"):
        del res._values
    for other in (pickle.loads(pickle.dumps(res)), copy.deepcopy(res), copy.copy(res)):
        assert np.array_equal(other.grasp_wrenches[1], res.grasp_wrenches[1])
        assert not np.shares_memory(other.object_acceleration, res.object_acceleration)
    assert "joint_accelerations=(array(" in repr(res)
    # Built from lists and integers: float64 arrays.
    ints = DirectDynamicsResult([1, 2, 3], [], [[1, 2, 3]], [[4, 5, 6]])
    assert ints.object_acceleration.dtype == np.float64
    assert ints.elastic_acceleration.shape == (0,)
    with pytest.raises(ValueError, match="elastic_acceleration must be 1-D"):
        DirectDynamicsResult([1.0, 2.0, 3.0], None, [], [])  # type: ignore[arg-type]
