"""What a tune leaves in its folder: the trial table, the front, the chosen design.

:func:`write_report` reads the study (:mod:`coopctl.app.tune_study`) and writes

- ``trials.csv``: a row per trial (and ``baseline``, the config's own design): its state,
  parameters, the screen's worst case and per-variant figures (``screen.<metric>``,
  ``screen.<variant>.<metric>``), the confirmation's (``confirm.*``), the pruning reason,
  the error of a trial that failed (``error``) or of a confirmation that raised
  (``confirm.error``);
- ``front.csv``: the confirmed Pareto front (feasible, non-dominated on the objectives,
  worst case over the variants), sorted by the first objective;
- ``front.png``: the objectives' plane (:mod:`coopctl.app.tune_plot`);
- ``best.yaml``: the front's design of least weighted cost (``choose`` weights, each
  objective divided by the baseline's confirmed value) as a ready config, its header
  saying which weighting picked it and where its confirming runs are;
- ``summary.json``: counts, the baseline, the best, which confirmed trials dominate the
  baseline, the front's extremes (per objective, the front's trial of its least value:
  with ``decay_time <= 1`` a constraint, the first is the least pose excursion reachable
  with the vibration at 1 % within 1 s on every variant), the LP bound, and the
  interruption if any.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import optuna
import yaml

from coopctl.app.files import atomic_write, write_json
from coopctl.app.overrides import resolve_config
from coopctl.app.tune_metrics import METRICS, dominates, front
from coopctl.app.tune_plot import plot_front
from coopctl.app.tune_space import TuneSpace
from coopctl.app.tune_study import bound_of, confirmations, feasible, overrides, screens


@dataclass(frozen=True)
class TuneResult:
    """What :func:`coopctl.app.tune.tune` did.

    Attributes
    ----------
    folder, storage, study
        The tune folder, the study's URL and name.
    screened, pruned, confirmed
        Trials told, of them pruned, and trials confirmed on the plant.
    front
        The confirmed front's trial numbers, by the first objective.
    best
        The chosen trial's number (None: nothing feasible was confirmed).
    dominating
        Confirmed trials that dominate the baseline on the objectives (worst case).
    baseline
        The baseline's worst-case figures: ``{"screen": ..., "confirm": ...}``.
    interrupted
        The signal that stopped the tune (``"SIGINT"``, ``"SIGTERM"``), the text the
        ``stop`` hook returned, or None.
    table
        The baseline and the confirmed front as a text table (screened / confirmed).
    """

    folder: Path
    storage: str
    study: str
    screened: int
    pruned: int
    confirmed: int
    front: tuple[int, ...]
    best: int | None
    dominating: tuple[int, ...]
    baseline: dict[str, Any]
    interrupted: str | None
    table: str = ""

    @property
    def exit_code(self) -> int:
        """The command line's: 0 when finished, 143 after SIGTERM, 130 otherwise."""
        return {None: 0, "SIGTERM": 143}.get(self.interrupted, 130)


def _flat(prefix: str, res: Mapping[str, Any] | None) -> dict[str, Any]:
    if not res:
        return {}
    out: dict[str, Any] = {}
    for k, v in (res.get("worst") or {}).items():
        out[f"{prefix}.{k}"] = v
    for name, m in (res.get("variants") or {}).items():
        for k, v in m.items():
            out[f"{prefix}.{name}.{k}"] = v
    return out


def trial_rows(study: optuna.Study, space: TuneSpace) -> list[dict[str, Any]]:
    """Return a row per trial, the baseline first (module docstring)."""
    scr, con = screens(study), confirmations(study, space)
    attrs = study.user_attrs
    rows = [{"trial": "baseline", "state": "BASELINE",
             **_flat("screen", attrs.get("screen.baseline")),
             **_flat("confirm", con.get("baseline"))}]
    for t in study.get_trials(deepcopy=False):
        res = scr.get(t.number, {})
        c = con.get(str(t.number)) or {}
        rows.append({"trial": t.number, "state": t.state.name, **t.params,
                     "pruned": res.get("pruned", ""), "error": res.get("error", ""),
                     **_flat("screen", res), "confirm.error": c.get("error", ""),
                     **_flat("confirm", c)})
    return rows


def _csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, restval="")
    w.writeheader()
    w.writerows(rows)
    atomic_write(path, lambda fh: fh.write(buf.getvalue().encode()))


def confirmed_front(study: optuna.Study, space: TuneSpace) -> list[int]:
    """Return the confirmed, feasible, non-dominated trials, by the first objective."""
    con = {int(k): v["worst"] for k, v in confirmations(study, space).items() if k.isdigit()}
    ok = [n for n in sorted(con) if feasible(space, con[n])]
    on = [ok[i] for i in front([con[n] for n in ok], space.objectives)]
    return sorted(on, key=lambda n: (con[n][space.objectives[0]], n))


def choose(study: optuna.Study, space: TuneSpace, on: Sequence[int]) -> tuple[int | None, str]:
    """Return the front's trial of least weighted cost, and the weighting in words."""
    con = confirmations(study, space)
    base = con.get("baseline", {}).get("worst")
    weights = {k: space.choose.get(k, 1.0) for k in space.objectives}

    def ref(k: str) -> float:
        v = None if base is None else base.get(k)
        return float(v) if v is not None and math.isfinite(v) and v > 0 else 1.0

    if not on:
        return None, ""
    cost = {n: sum(w * con[str(n)]["worst"][k] / ref(k) for k, w in weights.items())
            for n in on}
    best = min(on, key=lambda n: (cost[n], n))
    words = " + ".join(f"{w:g} x {k} / {ref(k):.4g}" for k, w in weights.items())
    return best, words


def _write_best(folder: Path, config: Path, study: optuna.Study, space: TuneSpace,
                number: int, words: str) -> None:
    trial = study.trials[number]
    cfg = resolve_config(config, overrides(trial.params))
    runs = confirmations(study, space)[str(number)].get("runs", {})
    head = [f"# coopctl tune: trial {number} of study '{study.study_name}', config {config}",
            f"# chosen on the confirmed front as the least of {words}",
            "# (each objective's worst case over the variants, divided by the config's own",
            "# design's; weights from the space file's `choose`).",
            "# Its parameters: " + ", ".join(f"{k}={v!r}" for k, v in trial.params.items()),
            *(f"# confirming run ({name}): {path}" for name, path in runs.items())]
    text = "\n".join(head) + "\n" + yaml.safe_dump(cfg.model_dump(mode="json"),
                                                   sort_keys=False)
    atomic_write(folder / "best.yaml", lambda fh: fh.write(text.encode()))


def _extreme(con: Mapping[str, Any], on: Sequence[int], metric: str) -> dict[str, Any] | None:
    """Return the front's trial of least ``metric`` and its confirmed worst case."""
    if not on:
        return None
    n = min(on, key=lambda n: (con[str(n)]["worst"][metric], n))
    return {"trial": n, **con[str(n)]["worst"]}


def write_report(folder: Path, study: optuna.Study, space: TuneSpace, config: Path, url: str,
                 interrupted: str | None) -> TuneResult:
    """Write the tune folder's files (module docstring) and return the result.

    Parameters
    ----------
    folder
        The tune folder.
    study, space, config
        The study, its space and the tuned config's path.
    url
        The study's storage URL (reported).
    interrupted
        The signal or ``stop`` text that stopped the session, or None.
    """
    rows = trial_rows(study, space)
    _csv(folder / "trials.csv", rows)
    on = confirmed_front(study, space)
    by_trial = {r["trial"]: r for r in rows}
    _csv(folder / "front.csv", [by_trial[n] for n in on])
    con = confirmations(study, space)
    base = con.get("baseline", {}).get("worst")
    dom = tuple(n for n in on if base is not None
                and dominates(con[str(n)]["worst"], base, space.objectives))
    best, words = choose(study, space, on)
    if best is not None:
        _write_best(folder, config, study, space, best, words)
    plot_front(folder / "front.png", study, space, on, best)
    scr = screens(study)
    result = TuneResult(folder, url, study.study_name, len(scr),
                        sum(1 for r in scr.values() if "pruned" in r),
                        sum(1 for k in con if k.isdigit()), tuple(on), best, dom,
                        {"screen": (study.user_attrs.get("screen.baseline") or {}).get("worst"),
                         "confirm": base}, interrupted,
                        format_front(study, space, on, best))
    write_json(folder / "summary.json", {
        "study": study.study_name, "storage": url, "state": "interrupted" if interrupted
        else "finished", "interrupted_by": interrupted, "screened": result.screened,
        "pruned": result.pruned, "confirmed": result.confirmed, "objectives":
        list(space.objectives), "units": {k: METRICS[k] for k in space.objectives},
        "front": list(on), "best": best, "best_weighting": words or None,
        "dominating_baseline": list(dom), "baseline": result.baseline,
        "front_extremes": {k: _extreme(con, on, k) for k in space.objectives},
        "bound": bound_of(study, space)})
    return result


def format_front(study: optuna.Study, space: TuneSpace, on: Sequence[int], best: int | None
                 ) -> str:
    """Return the confirmed front as a text table (screened and confirmed figures)."""
    con, scr = confirmations(study, space), screens(study)
    objs = space.objectives
    head = ["trial", *(f"{k} screen/confirm" for k in objs), "tau_peak [N m]"]
    lines = [head]
    entries: list[tuple[str, Any, Any]] = [
        ("baseline", study.user_attrs.get("screen.baseline"), con.get("baseline"))]
    entries += [(str(n) + (" *" if n == best else ""), scr.get(n), con.get(str(n)))
                for n in on]
    for name, s, c in entries:
        sw, cw = (s or {}).get("worst") or {}, (c or {}).get("worst") or {}
        lines.append([name, *(f"{sw.get(k, math.nan):.4g} / {cw.get(k, math.nan):.4g}"
                              for k in objs), f"{cw.get('tau_peak', math.nan):.4g}"])
    widths = [max(len(r[i]) for r in lines) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True))
                     for r in lines)
