"""``coopctl tune``: a multi-objective search over a config's controller settings.

A space file (:mod:`coopctl.app.tune_space`) names the config keys to search and
their ranges, the metrics to minimise and to bound (:mod:`coopctl.app.tune_metrics`)
and the plant variants each trial's worst case is taken over.  The tune runs in two
stages:

1. **screen**: Optuna (:mod:`coopctl.app.tune_study`) asks trials in batches; each is
   evaluated on the linearised closed loop of every variant
   (:func:`coopctl.app.tune_eval.screen_trial`, about 0.4 s a variant of
   paper_flexible), pruned at the first variant it cannot be designed for or is not
   stable on; up to ``budget`` trials;
2. **confirm**: the feasible screened trials of the first Pareto fronts (the front,
   then the front of the rest, up to ``confirm.max_trials``) and the config's own
   design run on the nonlinear plant of every variant (:func:`coopctl.app.tune_eval.confirm_trial`).

The tune folder (:mod:`coopctl.app.tune_report`): ``study.db`` (the Optuna study),
``trials.csv`` (every trial's parameters and both stages' figures), ``front.csv`` and
``front.png`` (the confirmed front, with the LP pose bound), ``best.yaml`` (the chosen
design as a ready config), ``summary.json``, and ``confirm/`` (the confirming runs'
folders).  Ctrl-C or SIGTERM stops it between trials: the finished ones are in the
study, the running ones are evaluated again (the same parameters) when the same
command is run again, which resumes the study.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import optuna

from coopctl.app.signal_record import SignalRecord
from coopctl.app.sweep_dask import connect
from coopctl.app.tune_bound import bound_points
from coopctl.app.tune_eval import check_screen
from coopctl.app.tune_metrics import front, unstable
from coopctl.app.tune_pool import DaskPool, LocalPool, Pool, TuneJob
from coopctl.app.tune_report import TuneResult, write_report
from coopctl.app.tune_space import TuneSpace, load_space
from coopctl.app.tune_study import (
    batch_of,
    claim,
    confirmations,
    counted,
    distributions,
    feasible,
    live,
    next_batch,
    open_study,
    overrides,
    release,
    sampler_for,
    screens,
    storage_url,
    tell,
    unfinished,
)
from coopctl.errors import ConfigError, CoopctlError


class _Run:
    """One tune session: the study, the pool, the stop flag and the console."""

    def __init__(self, config: Path, space: TuneSpace, study: optuna.Study, pool: Pool,
                 folder: Path, stop: Callable[[], bool], progress: bool) -> None:
        self.config, self.space, self.study, self.pool = config, space, study, pool
        self.folder, self.stop, self.progress = folder, stop, progress
        self.space_json = space.model_dump(mode="json")
        self.start = time.monotonic()

    def _lost(self, what: str) -> CoopctlError:
        return CoopctlError(f"{what}: the pool returned no answer without an interruption "
                            "(a lost Dask future or worker); the study keeps every told "
                            "trial: run the same command again to resume")

    def _evaluate(self, trials: list[optuna.trial.Trial]) -> bool:
        """Screen the trials, tell them in order; False if interrupted before all."""
        jobs: list[TuneJob] = [("screen", [str(self.config), overrides(t.params),
                                           self.space_json]) for t in trials]
        answers = self.pool.map(jobs, self.stop)
        for t, a in zip(trials, answers, strict=True):
            if a is None:
                if not self.stop():
                    raise self._lost(f"trial {t.number}")
                return False
            tell(self.study, t, a, self.space)
        return True

    def _baseline(self) -> bool:
        """Screen the config's own design once; False if interrupted."""
        if "screen.baseline" in self.study.user_attrs:
            return True
        (a,) = self.pool.map([("screen", [str(self.config), [], self.space_json])],
                             self.stop)
        if a is None:
            if not self.stop():
                raise self._lost("the config's own design")
            return False
        self.study.set_user_attr("screen.baseline", a)
        return True

    def screen(self, budget: int) -> bool:
        """Screen until ``budget`` trials are told; False if interrupted."""
        first = counted(self.study)
        if not self._baseline():
            return False
        left = unfinished(self.study)
        if left:   # the batch an interruption cut: its sampler, its trials
            self.study.sampler = sampler_for(self.space, batch_of(left[0], self.study))
            if not self._evaluate([live(self.study, t) for t in left]):
                return False
        dists = distributions(self.space)
        while (done := counted(self.study)) < budget:
            if self.stop():
                return False
            batch = next_batch(self.study)
            self.study.sampler = sampler_for(self.space, batch)
            trials = [self.study.ask(dists) for _ in range(min(self.space.sampler.batch,
                                                                budget - done))]
            for t in trials:
                t.set_user_attr("batch", batch)
            if not self._evaluate(trials):
                return False
            self._note(budget, first)
        return not self.stop()

    def _note(self, budget: int, first: int) -> None:
        """Print the trials done, the best so far and the screen's time left."""
        if not self.progress:
            return
        res = screens(self.study)
        good = [r["worst"] for r in res.values() if "worst" in r
                and feasible(self.space, r["worst"])]
        pruned = sum(1 for r in res.values() if "pruned" in r)
        objs = self.space.objectives
        best = min(good, key=lambda w: w[objs[0]], default=None)
        text = "" if best is None else f", least {objs[0]}: " + ", ".join(
            f"{k} {best[k]:.4g}" for k in objs)
        wall = time.monotonic() - self.start
        left = wall / max(1, len(res) - first) * (budget - len(res))
        print(f"tune: {len(res)}/{budget} trials screened ({pruned} pruned, {len(good)} "
              f"feasible), front {len(front(good, objs))}{text}; {wall:.0f} s, about "
              f"{left:.0f} s of screening left", flush=True)

    def confirm(self) -> bool:
        """Confirm the screened front and the baseline on the plant; False if interrupted."""
        kept = confirmations(self.study, self.space)
        todo = [n for n in self._front_to_confirm() if str(n) not in kept]
        names = [str(n) for n in todo] + ([] if "baseline" in kept else ["baseline"])
        trials = {t.number: t for t in self.study.get_trials(deepcopy=False)}
        jobs: list[TuneJob] = []
        for name in names:
            params = {} if name == "baseline" else trials[int(name)].params
            sub = "baseline" if name == "baseline" else f"trial-{int(name):04d}"
            jobs.append(("confirm", [str(self.config), overrides(params), self.space_json,
                                     str(self.folder / "confirm" / sub)]))
        if self.progress and jobs:
            print(f"tune: confirming {len(jobs)} designs on the nonlinear plant "
                  f"({len(self.space.variants)} runs of {self.space.confirm.duration:g} s "
                  "each)", flush=True)
        answers = self.pool.map(jobs, self.stop)
        for name, a in zip(names, answers, strict=True):
            if a is None:
                if not self.stop():
                    raise self._lost(f"the confirmation of {name}")
                continue
            if "worst" not in a:   # a run that raised: kept, infeasible, with its error
                a = {**a, "variants": {}, "worst": unstable()}
            self.study.set_user_attr(f"confirm.{name}",
                                     {**a, "duration": self.space.confirm.duration})
        return all(a is not None for a in answers)

    def _front_to_confirm(self) -> list[int]:
        """Return the feasible screened trials to confirm, at most ``max_trials``.

        The screened Pareto front first, then the next fronts (the front of what is
        left, as NSGA-II ranks), until ``max_trials`` are chosen; a front larger than
        the places left gives trials spread along it (by the first objective).  A
        design asked twice is confirmed once.
        """
        objs, k = self.space.objectives, self.space.confirm.max_trials
        res = {n: r["worst"] for n, r in screens(self.study).items()
               if "worst" in r and feasible(self.space, r["worst"])}
        params = {t.number: t.params for t in self.study.get_trials(deepcopy=False)}
        left = [n for n in sorted(res)   # a sampler may ask a design twice: once
                if all(params[n] != params[m] for m in res if m < n)]
        chosen: list[int] = []
        while left and len(chosen) < k:
            on = sorted((left[i] for i in front([res[n] for n in left], objs)),
                        key=lambda n: (res[n][objs[0]], n))
            room = k - len(chosen)
            if len(on) > room:
                on = [on[i] for i in np.unique(np.round(np.linspace(0, len(on) - 1, room)
                                                        ).astype(int))]
            chosen += on
            left = [n for n in left if n not in on]
        return chosen


def _fingerprint(space: TuneSpace, config: Path) -> str:
    digest = hashlib.sha256(config.read_bytes()).hexdigest()[:16]
    return f"{space.fingerprint()}-{digest}"


def _folder(out_dir: str | Path | None, config: Path, name: str) -> Path:
    """Return the tune folder: new, or one a tune made (it holds ``space.yaml``)."""
    folder = (Path(out_dir) if out_dir is not None
              else Path.cwd() / "tunes" / f"{config.stem}-{name}").resolve()
    if folder.exists() and not folder.is_dir():
        raise ConfigError("--out", f"{folder} is a file, not a folder; choose another path")
    if folder.is_dir() and any(folder.iterdir()) and not (folder / "space.yaml").is_file():
        raise ConfigError("--out", f"{folder} exists, is not empty and is not a tune folder "
                          "(no space.yaml): choose another folder")
    return folder


def _pool(workers: int | None, dask_address: str | None, connect_timeout: float) -> Pool:
    if dask_address is not None:
        return DaskPool(connect(dask_address, connect_timeout))
    return LocalPool(workers if workers is not None else min(2, os.cpu_count() or 1))


def tune(config: str | Path, space: str | Path, budget: int = 200, study: str | None = None,
         workers: int | None = None, dask_address: str | None = None,
         out_dir: str | Path | None = None, storage: str | None = None,
         progress: bool = False, connect_timeout: float = 5.0,
         stop: Callable[[], str | None] | None = None) -> TuneResult:
    """Tune ``config`` over the space file ``space`` (module docstring).

    Parameters
    ----------
    config, space
        Paths to the YAML config and the space file.
    budget
        Trials to screen in the study, counting those of earlier sessions (>= 1).
    study
        The study's name; default the space file's stem.
    workers
        Local worker processes; default ``min(2, os.cpu_count())``.  Ignored with
        ``dask_address``.
    dask_address
        A Dask scheduler's address: the trials are evaluated there.
    out_dir
        The tune folder; default ``tunes/<config stem>-<study>``.  Run again with the
        same folder and study, the tune resumes.
    storage
        A SQLAlchemy URL for the study (default ``sqlite:///<tune folder>/study.db``).
    progress
        Print a line a batch.
    connect_timeout
        Seconds to reach the Dask scheduler.
    stop
        Polled while the tune runs, besides the signal handlers (which only the main
        thread has): a text it returns stops the tune as Ctrl-C does, the text its
        ``interrupted`` reason (how a tune in another thread is stopped).

    Returns
    -------
    TuneResult
        What the folder holds; ``exit_code`` 0, or 130 (Ctrl-C) / 143 (SIGTERM).

    Raises
    ------
    ConfigError
        Before any trial: a config or space that cannot be read, a bad space (unknown
        key, range upside down, unknown metric), a bad budget or worker count, a
        database that cannot be opened, a study made for another space, a study
        another session is writing.
    """
    cfg_path = Path(config).resolve()
    if not cfg_path.is_file():
        raise ConfigError(str(config), "config file not found; give the path of a YAML "
                          "config")
    sp = load_space(space, cfg_path)
    check_screen(cfg_path, sp)
    if budget < 1:
        raise ConfigError("--budget", f"must be >= 1 trial, got {budget}")
    if workers is not None and workers < 1:
        raise ConfigError("--workers", f"must be >= 1, got {workers}")
    name = study if study is not None else Path(space).stem
    folder = _folder(out_dir, cfg_path, name)
    folder.mkdir(parents=True, exist_ok=True)
    url = storage_url(folder, storage)
    st = open_study(url, name, sp, _fingerprint(sp, cfg_path))
    token = claim(st)
    try:
        (folder / "space.yaml").write_text(Path(space).read_text())
        pool = _pool(workers, dask_address, connect_timeout)
        with SignalRecord() as sig:
            def halt() -> bool:
                if stop is not None and not sig.names and (text := stop()):
                    sig.names.append(text)
                return bool(sig.names)

            run = _Run(cfg_path, sp, st, pool, folder, halt, progress)
            try:
                if run.screen(budget) and (sp.confirm.max_trials == 0 or run.confirm()):
                    _bound(st, cfg_path, sp, halt)
            finally:
                pool.close()
        interrupted = sig.names[0] if sig.names else None
        return write_report(folder, st, sp, cfg_path, url, interrupted)
    finally:
        release(st, token)


def _bound(study: optuna.Study, config: Path, space: TuneSpace, stop: Callable[[], bool]
           ) -> None:
    """Compute the LP bound's points once per ``bound.decay_times`` (kept in the study)."""
    times = list(space.bound.decay_times)
    kept = study.user_attrs.get("bound")
    if isinstance(kept, dict) and kept.get("decay_times") == times:
        return
    points = bound_points(config, space, stop)
    if points is not None:
        study.set_user_attr("bound", {"decay_times": times, "points": points})
