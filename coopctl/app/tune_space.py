"""The search space of ``coopctl tune``: a YAML file, read and checked before any trial.

A space file names what varies, what is minimised, what must hold, and on which plants::

    parameters:                      # config keys (as for --set) and their ranges
      controller.lqr.pose_weight: {low: 1.0, high: 1.0e5, log: true}
      controller.gains.joint_kp: {low: 500.0, high: 5000.0}
      controller.modes.count: {low: 3, high: 8, type: int}
      controller.distribution.qp_solver: {choices: [osqp, proxqp]}
    objectives: [pose_excursion, decay_time]     # metrics (coopctl.app.tune_metrics), minimised
    constraints: {torque_ratio: 1.6}             # metric: its largest allowed value
    variants:                                    # each trial's worst case is over these plants
      - {name: nominal}
      - {name: heavy, set: [plant.mismatch.mass_scale=1.05]}
    screen: {duration: 2.0}                      # the linear loop's horizon [s]
    confirm: {duration: 1.0, max_trials: 8}      # nonlinear runs of the screened front
    sampler: {name: nsga2, seed: 0, batch: 20}
    band: [0.002, 0.002, 0.01]                   # pose_excursion's unit per direction [m, rad]
    bound: {decay_times: [0.2, 0.3, 0.5]}        # the LP bound's points on the plot [s]
    choose: {pose_excursion: 1.0, decay_time: 1.0}   # best.yaml's weighting

:func:`load_space` validates the file against the config it tunes: every key and the
ends of every range are applied to the config as overrides (an unknown key or a value
the config refuses is the config's :class:`~coopctl.errors.ConfigError`, prefixed with
the space's field), and every metric name is checked against
:data:`~coopctl.app.tune_metrics.METRICS`.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from coopctl.app.overrides import check_overrides, resolve_config
from coopctl.app.tune_metrics import METRICS
from coopctl.errors import ConfigError


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Parameter(_Strict):
    """One searched config key: a range (``low``, ``high``, ``log``, ``type``) or ``choices``."""

    low: float | None = None
    high: float | None = None
    log: bool = False
    type: Literal["float", "int"] = "float"
    choices: tuple[Any, ...] | None = None

    def values_to_check(self) -> tuple[Any, ...]:
        """Return the values the config must accept: the range's ends, or every choice."""
        if self.choices is not None:
            return self.choices
        assert self.low is not None and self.high is not None
        if self.type == "int":
            return (int(self.low), int(self.high))
        return (self.low, self.high)


class Variant(_Strict):
    """One plant a trial is evaluated on: a name and the overrides that make it."""

    name: str = Field(min_length=1)
    set: tuple[str, ...] = ()


class Screen(_Strict):
    """The screen: how, over what horizon [s] (the decay time ``inf`` beyond it), pruning.

    ``method``: ``linear`` (the closed loop linearised about the hold: the flexible
    class held still), ``plant`` (a nonlinear run of ``duration``: any class or
    reference, e.g. a rigid object's QP weights), ``auto`` (linear where it applies,
    else plant).

    ``prune_infeasible``: end a trial at the first variant that violates a constraint
    (the worst case can only be larger: the trial is infeasible whatever the others
    give).  It saves the remaining variants' screens, but the sampler then never sees
    that trial's objectives (NSGA-II otherwise ranks infeasible trials by how far they
    miss): on paper_flexible's space, 200 trials screened in 51 s instead of 92 s (156
    pruned), and none of the 8 confirmed designs dominated the shipped one (without it,
    trial 156 does).
    """

    duration: float = Field(1.0, gt=0.0)
    prune_infeasible: bool = False
    method: Literal["auto", "linear", "plant"] = "auto"


class Confirm(_Strict):
    """The nonlinear confirmation: run length [s], and how many front trials at most.

    ``max_trials: 0`` skips the stage (the baseline's confirmation too): a screen only.
    """

    duration: float = Field(1.0, gt=0.0)
    max_trials: int = Field(8, ge=0)


class Sampler(_Strict):
    """Optuna's sampler (``nsga2``, ``tpe`` or ``random``), its seed, trials a batch."""

    name: Literal["nsga2", "tpe", "random"] = "nsga2"
    seed: int = Field(0, ge=0)
    batch: int = Field(20, ge=2)


class Bound(_Strict):
    """Decay times [s] at which the LP pose bound is drawn (empty: none)."""

    decay_times: tuple[float, ...] = (0.2, 0.3, 0.5)

    @field_validator("decay_times")
    @classmethod
    def _positive(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(not (t > 0 and math.isfinite(t)) for t in v):
            raise ValueError("every decay time must be a positive number of seconds")
        return v


class TuneSpace(_Strict):
    """A validated space file (module docstring)."""

    parameters: dict[str, Parameter] = Field(min_length=1)
    objectives: tuple[str, ...] = Field(min_length=1)
    constraints: dict[str, float] = {}
    variants: tuple[Variant, ...] = (Variant(name="nominal"),)
    screen: Screen = Screen()
    confirm: Confirm = Confirm()
    sampler: Sampler = Sampler()
    band: tuple[float, ...] | None = None
    bound: Bound = Bound()
    choose: dict[str, float] = {}

    def fingerprint(self) -> str:
        """Return a hash of everything that defines the trials (a resumed study checks it)."""
        data = self.model_dump(mode="json", exclude={"confirm", "bound", "choose"})
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def _pydantic_error(exc: ValidationError, path: Path) -> ConfigError:
    err = exc.errors()[0]
    where = ".".join(str(p) for p in err["loc"])
    return ConfigError(f"space.{where}", f"{err['msg']} (in {path})")


def _check_parameter(key: str, p: Parameter) -> None:
    field = f"space.parameters.{key}"
    if p.choices is not None:
        if p.low is not None or p.high is not None or p.log:
            raise ConfigError(field, "give either choices or a range (low, high), not both")
        if not p.choices:
            raise ConfigError(f"{field}.choices", "give at least one choice")
        return
    if p.low is None or p.high is None:
        raise ConfigError(field, "give a range {low: ..., high: ...} or {choices: [...]}")
    if not (math.isfinite(p.low) and math.isfinite(p.high)):
        raise ConfigError(field, f"the range's ends must be finite numbers, got {p.low} and "
                          f"{p.high}")
    if p.low > p.high:
        raise ConfigError(f"{field}.low", f"the lower end {p.low:g} is above the upper "
                          f"end {p.high:g}; swap them")
    if p.log and p.low <= 0:
        raise ConfigError(f"{field}.low", f"a log range needs a positive lower end, got "
                          f"{p.low:g}; give low > 0 or log: false")
    if p.type == "int" and (p.low != int(p.low) or p.high != int(p.high)):
        raise ConfigError(field, f"an integer range needs whole ends, got {p.low:g} and "
                          f"{p.high:g}; round them or drop type: int")


def _check_metrics(space: TuneSpace) -> None:
    known = ", ".join(sorted(METRICS))
    for i, name in enumerate(space.objectives):
        if name not in METRICS:
            raise ConfigError(f"space.objectives.{i}", f"'{name}' names no metric; known: "
                              f"{known}")
    twice = sorted({k for k in space.objectives if space.objectives.count(k) > 1})
    if twice:
        raise ConfigError("space.objectives", f"{', '.join(twice)} named twice; name each "
                          "objective once")
    for name, bound in space.constraints.items():
        if name not in METRICS:
            raise ConfigError(f"space.constraints.{name}", f"names no metric; known: {known}")
        if not math.isfinite(bound):
            raise ConfigError(f"space.constraints.{name}", f"the largest allowed value must "
                              f"be a finite number, got {bound}")
    _check_weights(space)


def _check_weights(space: TuneSpace) -> None:
    for name, weight in space.choose.items():
        if name not in space.objectives:
            raise ConfigError(f"space.choose.{name}", f"weights an objective; the objectives "
                              f"are {', '.join(space.objectives)}")
        if not (math.isfinite(weight) and weight >= 0):
            raise ConfigError(f"space.choose.{name}", f"a weight is a finite number >= 0, "
                              f"got {weight}")
    if space.choose and not any(w > 0 for w in space.choose.values()):
        raise ConfigError("space.choose", "give at least one positive weight (all zero "
                          "would choose no design)")


def _check_against_config(space: TuneSpace, config: Path) -> None:
    dim = 3 if resolve_config(config).task == "planar" else 6
    if space.band is not None and (len(space.band) != dim or min(space.band) <= 0
                                   or not all(math.isfinite(b) for b in space.band)):
        raise ConfigError("space.band", f"give {dim} positive values (the task's pose "
                          f"directions [m, rad]), got {list(space.band)}")
    names = [v.name for v in space.variants]
    if len(set(names)) != len(names):
        raise ConfigError("space.variants", "two variants share a name; name each once")
    for key, p in space.parameters.items():
        _check_parameter(key, p)
        for value in p.values_to_check():
            try:
                check_overrides(config, [f"{key}={json.dumps(value)}"])
            except ConfigError as exc:
                raise ConfigError(f"space.parameters.{key}", str(exc)) from None
    for i, v in enumerate(space.variants):
        try:
            check_overrides(config, list(v.set))
        except ConfigError as exc:
            raise ConfigError(f"space.variants.{i}.set", str(exc)) from None
        if any(s.partition("=")[0].strip() in space.parameters for s in v.set):
            raise ConfigError(f"space.variants.{i}.set", "a variant sets a searched key; a "
                              "variant changes the plant, the parameters the controller")


def load_space(path: str | Path, config: str | Path) -> TuneSpace:
    """Read and validate a space file against ``config``.

    Raises
    ------
    ConfigError
        Naming the space's field (``space.parameters.<key>.low``, ``space.objectives.0``,
        ...): a file that cannot be read, an unknown field, a key the config does not
        have, a range with its lower end above the upper, a value the config refuses, a
        metric that does not exist, a variant the config refuses.
    """
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError("--space", f"cannot read {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ConfigError("--space", f"{path} is not valid YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise ConfigError("--space", f"{path} must be a mapping with parameters and "
                          "objectives")
    try:
        space = TuneSpace.model_validate(raw)
    except ValidationError as exc:
        raise _pydantic_error(exc, path) from None
    _check_metrics(space)
    _check_against_config(space, Path(config))
    return space
