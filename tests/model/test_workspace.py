"""The system's workspace: an immutable description, its caches in a SystemData."""

from __future__ import annotations

import copy
import dataclasses
import pickle
import threading

import numpy as np
import pytest

from coopctl.model import compiled
from tests.conftest import random_pose, shipped


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_each_workspace_gives_the_same_numbers(backend: str) -> None:
    """Two workspaces, the system's own and a new one, give the same state and terms
    to the last bit; on the Python backend, a state another workspace built is
    evaluated afresh there (the compiled closure keeps no grasp evaluations)."""
    if backend == "compiled" and compiled.core_status()[0] is None:
        pytest.skip("no compiled core")
    system = dataclasses.replace(shipped("paper_flexible"), backend=backend)
    rng = np.random.default_rng(3)
    pose = random_pose(system, rng)
    mine = system.create_data()
    assert mine is not system.data
    a = system.state_at(pose)
    b = system.state_at(pose, data=mine)
    for x, y in zip(a.arm_q, b.arm_q, strict=True):
        np.testing.assert_array_equal(x, y)
    if backend == "python":
        assert mine.recall(b) is not None and mine.recall(a) is None
    ta, tb = system.terms(a), system.terms(a, data=mine)
    for name in ("M_sys", "b_sys", "W_s", "A_x"):
        np.testing.assert_array_equal(getattr(ta, name), getattr(tb, name))
    assert system.energy(a) == system.energy(a, data=mine)


def test_workspace_keeps_a_few_recent_states_only() -> None:
    """The Python backend's closure keeps its grasp evaluations for the last KEPT
    states."""
    system = dataclasses.replace(shipped("paper_rigid"), backend="python")
    data = system.create_data()
    rng = np.random.default_rng(5)
    states = [system.state_at(random_pose(system, rng), data=data)
              for _ in range(data.KEPT + 2)]
    assert data.recall(states[0]) is None and data.recall(states[1]) is None
    assert all(data.recall(s) is not None for s in states[2:])


def test_a_workspace_serves_only_its_system() -> None:
    """Another system's workspace is refused by name (it used to fail inside Pinocchio,
    or pass silently when the arms had the same shape); a copy's is its own."""
    import pytest

    import coopctl

    rigid, flexible = shipped("paper_rigid"), shipped("paper_flexible")
    with pytest.raises(coopctl.ConfigError, match=r"^data: the workspace belongs to another"):
        rigid.state_at(rigid.nominal_pose, data=flexible.create_data())
    state = rigid.state_at(rigid.nominal_pose)
    with pytest.raises(coopctl.ConfigError, match=r"^data: the workspace belongs to another"):
        rigid.terms(state, data=shipped("ur5_pair_rigid").create_data())
    twin = copy.deepcopy(rigid)
    rigid.terms(state, data=twin.create_data())   # the same system (owner_id)


def test_the_description_pickles_and_copies_without_its_workspace() -> None:
    system = shipped("paper_rigid")
    state = system.state_at(system.nominal_pose)
    assert "data" in system.__dict__
    for other in (pickle.loads(pickle.dumps(system)), copy.deepcopy(system)):
        assert "data" not in other.__dict__
        assert other.owner_id == system.owner_id  # the same system: its states are valid
        np.testing.assert_array_equal(other.terms(state).M_sys, system.terms(state).M_sys)


def test_one_workspace_per_thread() -> None:
    """Four threads, each with its own workspace (distinct Pinocchio Data objects),
    reproduce the serial terms exactly.  (A shared workspace gave one wrong M_sys in
    640 evaluations in a review: this checks the separate ones agree, not the race.)"""
    system = shipped("ur5_pair_rigid")
    rng = np.random.default_rng(9)
    poses = [random_pose(system, rng) for _ in range(8)]
    serial = [system.terms(system.state_at(p)).M_sys for p in poses]
    out: dict[int, list[np.ndarray]] = {}

    def work(k: int) -> None:
        data = system.create_data()
        out[k] = [system.terms(system.state_at(p, data=data), data=data).M_sys
                  for p in poses]

    a, b = system.create_data(), system.create_data()
    assert a is not b and all(x is not y for x, y in zip(a.arm_data, b.arm_data, strict=True))
    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in range(4):
        for x, y in zip(out[k], serial, strict=True):
            np.testing.assert_array_equal(x, y)
