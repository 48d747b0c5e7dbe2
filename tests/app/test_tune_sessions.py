"""Tune sessions: a raised budget, one session a study, lost answers, a dying worker."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import optuna
import pytest

import coopctl.app.tune as tune_module
from coopctl.app.tune import tune
from coopctl.app.tune_pool import LocalPool
from coopctl.app.tune_space import load_space
from coopctl.app.tune_study import claim, release
from coopctl.errors import ConfigError, CoopctlError
from tests.app.tune_spaces import CONFIG, small_space


def _study(folder: Path) -> optuna.Study:
    return optuna.load_study(study_name="space", storage=f"sqlite:///{folder / 'study.db'}")


@pytest.mark.slow  # two tunes of 3 and 5 trials on a 0.1 s screen: about 6 s
def test_a_raised_budget_continues_with_new_batches(tmp_path: Path) -> None:
    """Budget 3 (batches of 2: the second cut to 1), then 5: the new trials are a new
    batch with its own seed.  The random sampler, so that equal seeds would show as
    repeated parameters (NSGA-II may ask a parent's design again by itself)."""
    space = small_space(tmp_path, screen={"duration": 0.1},
                        sampler={"name": "random", "seed": 3, "batch": 2})
    out = tmp_path / "t"
    assert tune(CONFIG, space, budget=3, workers=1, out_dir=out).screened == 3
    assert tune(CONFIG, space, budget=5, workers=1, out_dir=out).screened == 5
    trials = _study(out).get_trials()
    assert [t.user_attrs["batch"] for t in trials] == [0, 0, 1, 2, 2]
    params = [tuple(sorted(t.params.items())) for t in trials]
    assert len(set(params)) == 5


def test_one_session_a_study(tmp_path: Path) -> None:
    """A mark of a live process (this one, or another on this host) is refused; a dead
    process's mark is taken over; release clears only its own session's mark."""
    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 's.db'}", study_name="s")
    token = claim(study)
    with pytest.raises(ConfigError) as err:   # a second tune in this process
        claim(study)
    assert err.value.field == "--study" and "another tune session" in str(err.value)
    release(study, "not-mine")
    assert study.user_attrs["coopctl.session"]["token"] == token
    release(study, token)
    assert study.user_attrs["coopctl.session"] is None
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        study.set_user_attr("coopctl.session", {"host": os.uname().nodename,
                                                "pid": child.pid, "token": "x"})
        with pytest.raises(ConfigError):
            claim(study)
    finally:
        child.kill()
        child.wait()
    mine = claim(study)   # the child is dead: its mark is stale
    assert study.user_attrs["coopctl.session"]["token"] == mine


class _Lost:
    """A pool whose jobs never come back (a lost Dask future), without any signal."""

    def map(self, jobs: list[Any], stop: Any) -> list[None]:
        return [None] * len(jobs)

    def close(self) -> None:
        pass


def test_a_lost_answer_is_an_error_not_a_quiet_end(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tune_module, "_pool", lambda *a: _Lost())
    with pytest.raises(CoopctlError, match="the pool returned no answer without an "
                       "interruption"):
        tune(CONFIG, small_space(tmp_path), budget=4, out_dir=tmp_path / "t")
    assert _study(tmp_path / "t").user_attrs["coopctl.session"] is None   # released


@pytest.mark.slow  # a worker killed during a 0.3 s screen, the job asked again: about 8 s
def test_a_worker_killed_during_a_job_is_replaced_and_the_job_retried(tmp_path: Path) -> None:
    space = load_space(small_space(tmp_path), CONFIG).model_dump(mode="json")
    pool = LocalPool(1)
    try:
        first = pool.workers[0].proc

        def kill() -> None:
            time.sleep(1.0)   # inside the job (its imports and the screen take > 1 s)
            first.kill()

        threading.Thread(target=kill).start()
        (answer,) = pool.map([("screen", [str(CONFIG), [], space])], lambda: False)
        assert pool.workers[0].proc is not first and first.poll() is not None
        assert answer is not None and "worst" in answer   # the retried job's screen
    finally:
        pool.close()
