"""The Optuna study behind ``coopctl tune``: storage, samplers, batches, results.

The study lives in a real database (SQLite by default, a file of the tune folder; any
SQLAlchemy URL otherwise), so that a tune resumes after Ctrl-C or a crash and can be
read with Optuna's own tools (``optuna.load_study``, optuna-dashboard).  What the
tune adds to Optuna's trials is kept as the study's user attributes, one JSON entry
each, which are written at any time (a finished trial's own attributes are not):

- ``coopctl.fingerprint``: the space and config a resumed study must match;
- ``confirm.<number>``, ``screen.baseline``, ``confirm.baseline``: confirmations, and
  the config's own design;
- ``bound``: the LP pose bound's points.

A trial's screen (:func:`coopctl.app.tune_eval.screen_trial`) is its own user attribute
``screen``, set before it is told; its constraints are Optuna's
(:meth:`optuna.trial.Trial.set_constraint`, one per constraint of the space and
``objectives_finite``), which the samplers read.

Trials are asked in batches of ``sampler.batch`` (each trial's user attribute
``batch`` its index) and told in trial-number order once the whole batch is
evaluated; each batch's sampler is seeded from the space's seed and the batch's
index (:class:`numpy.random.SeedSequence`).  So a trial's parameters depend only on
the seed and the earlier batches' results, not on how many workers evaluated them,
on which machine, or on whether the tune was interrupted in between: a resumed tune
first evaluates the trials an interruption left running (their parameters and batch
stored) and tells them, then asks the next batch, and its trials are those of an
uninterrupted tune.
"""

from __future__ import annotations

import json
import math
import os
import socket
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.distributions import (
    BaseDistribution,
    CategoricalDistribution,
    FloatDistribution,
    IntDistribution,
)
from optuna.samplers import BaseSampler, NSGAIISampler, RandomSampler, TPESampler
from optuna.trial import FrozenTrial, TrialState

from coopctl.app.tune_space import TuneSpace
from coopctl.errors import ConfigError


def storage_url(folder: Path, storage: str | None) -> str:
    """Return the study's SQLAlchemy URL: ``storage`` or ``sqlite:///<folder>/study.db``."""
    return storage if storage is not None else f"sqlite:///{(folder / 'study.db').resolve()}"


def open_study(url: str, name: str, space: TuneSpace, fingerprint: str) -> optuna.Study:
    """Create the study or load it to resume; check it was made for this space and config.

    Raises
    ------
    ConfigError
        (``--storage``) for a database that cannot be opened or is not Optuna's;
        (``--study``) for a study of that name made for another space or config.
    """
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        storage = optuna.storages.RDBStorage(url, skip_compatibility_check=False)
        study = optuna.create_study(storage=storage, study_name=name, load_if_exists=True,
                                    directions=["minimize"] * len(space.objectives))
    except Exception as exc:  # noqa: BLE001 - SQLAlchemy's and Optuna's errors, wrapped
        raise ConfigError("--storage", f"cannot open the study database {url}: "
                          f"{type(exc).__name__}: {str(exc).splitlines()[0]}; give a "
                          "writable folder (--out) or a valid SQLAlchemy URL") from None
    made = study.user_attrs.get("coopctl.fingerprint")
    if made is None:
        study.set_user_attr("coopctl.fingerprint", fingerprint)
        study.set_user_attr("coopctl.objectives", list(space.objectives))
    elif made != fingerprint or len(study.directions) != len(space.objectives):
        raise ConfigError("--study", f"the study '{name}' in {url} was made for another "
                          "space or config; give another --study name or --out folder to "
                          "start a new one")
    return study


def distributions(space: TuneSpace) -> dict[str, BaseDistribution]:
    """Return each searched key's Optuna distribution."""
    out: dict[str, BaseDistribution] = {}
    for key, p in space.parameters.items():
        if p.choices is not None:
            out[key] = CategoricalDistribution(list(p.choices))
        elif p.type == "int":
            assert p.low is not None and p.high is not None
            out[key] = IntDistribution(int(p.low), int(p.high), log=p.log)
        else:
            assert p.low is not None and p.high is not None
            out[key] = FloatDistribution(p.low, p.high, log=p.log)
    return out


def batch_of(trial: FrozenTrial, study: optuna.Study) -> int:
    """Return the batch a trial was asked in (its user attribute ``batch``).

    A trial a crash left between its ask and its ``batch`` attribute belongs to the
    last batch asked.
    """
    if "batch" in trial.user_attrs:
        return int(trial.user_attrs["batch"])
    return max(0, next_batch(study) - 1)


def next_batch(study: optuna.Study) -> int:
    """Return the index of the next batch: one past the last asked (0 for the first).

    Counted from the trials' own ``batch`` attributes, not from the number of trials,
    so that a study whose last batch was short (a smaller ``--budget``) continues with
    a new seed when the budget is raised.
    """
    return 1 + max((int(t.user_attrs["batch"]) for t in study.get_trials(deepcopy=False)
                    if "batch" in t.user_attrs), default=-1)


def sampler_for(space: TuneSpace, batch: int) -> BaseSampler:
    """Return the sampler of batch ``batch`` (seeded from the space's seed and ``batch``)."""
    s = space.sampler
    seed = int(np.random.SeedSequence([s.seed, batch]).generate_state(1)[0])
    if s.name == "nsga2":
        return NSGAIISampler(population_size=s.batch, seed=seed)
    if s.name == "tpe":
        return TPESampler(seed=seed, multivariate=True, n_startup_trials=s.batch)
    return RandomSampler(seed=seed)


def overrides(params: Mapping[str, Any]) -> list[str]:
    """Return a trial's parameters as ``key=value`` overrides (values as JSON, YAML-read)."""
    return [f"{k}={json.dumps(v)}" for k, v in params.items()]


def violations(space: TuneSpace, worst: Mapping[str, float]) -> list[float]:
    """Return the constraints' violations (<= 0: met), one per constraint of the space."""
    return [worst[k] - bound for k, bound in space.constraints.items()]


def feasible(space: TuneSpace, worst: Mapping[str, float]) -> bool:
    """Return True when every constraint holds and every objective is finite."""
    return all(v <= 0 for v in violations(space, worst)) and all(
        math.isfinite(worst[k]) for k in space.objectives)


def live(study: optuna.Study, trial: FrozenTrial) -> optuna.trial.Trial:
    """Return a running trial of an earlier session as a trial to tell (resume)."""
    return optuna.trial.Trial(study, trial._trial_id)


def tell(study: optuna.Study, trial: optuna.trial.Trial, result: Mapping[str, Any],
         space: TuneSpace) -> None:
    """Record a screen and tell Optuna: its worst-case objectives, or pruned, or failed."""
    trial.set_user_attr("screen", dict(result))
    if "worst" in result:
        worst = result["worst"]
        for key, v in zip(space.constraints, violations(space, worst), strict=True):
            trial.set_constraint(key, v)
        trial.set_constraint("objectives_finite", 0.0 if all(
            math.isfinite(worst[k]) for k in space.objectives) else 1.0)
        study.tell(trial, [worst[k] for k in space.objectives])
    elif "pruned" in result:
        study.tell(trial, state=TrialState.PRUNED)
    else:
        study.tell(trial, state=TrialState.FAIL)


def counted(study: optuna.Study) -> int:
    """Return the number of trials screened so far (complete, pruned or failed)."""
    return sum(1 for t in study.get_trials(deepcopy=False) if t.state.is_finished())


def unfinished(study: optuna.Study) -> list[FrozenTrial]:
    """Return the trials an interruption left asked but not told, by number."""
    return [t for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,
                                                                 TrialState.WAITING))]


def screens(study: optuna.Study) -> dict[int, dict[str, Any]]:
    """Return every told trial's screen, by trial number."""
    return {t.number: t.user_attrs["screen"] for t in study.get_trials(deepcopy=False)
            if "screen" in t.user_attrs}


def confirmations(study: optuna.Study, space: TuneSpace) -> dict[str, dict[str, Any]]:
    """Return the confirmations of the space's run length, by trial number as text.

    The config's own design is ``"baseline"``.  Confirmations of another
    ``confirm.duration`` (a space file changed between sessions) are not returned:
    the tune confirms those designs again.
    """
    return {k.split(".", 1)[1]: v for k, v in study.user_attrs.items()
            if k.startswith("confirm.") and v.get("duration") == space.confirm.duration}


def bound_of(study: optuna.Study, space: TuneSpace) -> list[dict[str, Any]]:
    """Return the LP bound's points kept for the space's decay times (empty: none)."""
    kept = study.user_attrs.get("bound")
    if not isinstance(kept, dict) or kept.get("decay_times") != list(space.bound.decay_times):
        return []
    return list(kept.get("points", []))


#: The study's user attribute naming the session that writes it.
SESSION = "coopctl.session"


def claim(study: optuna.Study) -> str:
    """Mark the study as written by this session; refuse one another session writes.

    Returns the session's token (:func:`release` clears the mark only if it is still
    this one's).

    Raises
    ------
    ConfigError
        (``--study``) when the study's session mark names a live process on this host
        (this one included: a tune in another thread), or a process on another host
        (whose liveness cannot be checked from here).
    """
    mark = study.user_attrs.get(SESSION)
    host, pid = socket.gethostname(), os.getpid()
    if mark:
        here = mark.get("host") == host
        alive = not here or mark.get("pid") == pid or _alive(int(mark.get("pid", 0)))
        if alive:
            raise ConfigError("--study", f"the study '{study.study_name}' is being written "
                              f"by another tune session (pid {mark.get('pid')} on "
                              f"{mark.get('host')}); wait for it to end, or, if it has "
                              "ended without releasing the study, clear its mark: "
                              f"optuna.load_study(...).set_user_attr('{SESSION}', None)")
    token = uuid.uuid4().hex
    study.set_user_attr(SESSION, {"host": host, "pid": pid, "token": token})
    return token


def release(study: optuna.Study, token: str) -> None:
    """Clear the study's session mark if it is still the session's of ``token``."""
    mark = study.user_attrs.get(SESSION)
    if mark and mark.get("token") == token:
        study.set_user_attr(SESSION, None)


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
