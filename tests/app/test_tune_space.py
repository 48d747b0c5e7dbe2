"""Bad tune input is a named ConfigError before any trial (issue 19, must-show 5)."""

from __future__ import annotations

from pathlib import Path

import pytest

from coopctl.app.cli import main
from coopctl.app.tune import tune
from coopctl.app.tune_space import load_space
from coopctl.errors import ConfigError
from tests.app.tune_spaces import CONFIG, small_space

P = "controller.lqr.pose_weight"


@pytest.mark.parametrize(("changes", "field", "words"), [
    ({"parameters": {"controller.lqr.pose_weigth": {"low": 1.0, "high": 2.0}}},
     "space.parameters.controller.lqr.pose_weigth", "pose_weight"),
    ({"parameters": {P: {"low": 10.0, "high": 1.0}}}, f"space.parameters.{P}.low",
     "above the upper end"),
    ({"parameters": {P: {"low": -1.0, "high": 1.0, "log": True}}},
     f"space.parameters.{P}.low", "positive lower end"),
    ({"parameters": {P: {"low": 1.0, "high": 2.0, "choices": [1.0]}}},
     f"space.parameters.{P}", "not both"),
    ({"parameters": {"controller.observer.torque_noise": {"low": 0.0, "high": 1.0}}},
     "space.parameters.controller.observer.torque_noise", "greater than 0"),
    ({"objectives": ["pose_excursion", "settling"]}, "space.objectives.1", "names no metric"),
    ({"constraints": {"peak_force": 1.0}}, "space.constraints.peak_force", "names no metric"),
    ({"choose": {"tau_peak": 1.0}}, "space.choose.tau_peak", "weights an objective"),
    ({"variants": [{"name": "a", "set": ["plant.mismatch.mass_scal=1.05"]}]},
     "space.variants.0.set", "mass_scale"),
    ({"variants": [{"name": "a"}, {"name": "a"}]}, "space.variants", "share a name"),
    ({"band": [0.002, 0.01]}, "space.band", "give 3 positive values"),
    ({"objective": ["decay_time"]}, "space.objective", "Extra inputs"),
    ({"screen": {"duration": float("inf")}}, "space.screen.duration", "finite number"),
    ({"band": [0.002, float("nan"), 0.01]}, "space.band.1", "finite number"),
    ({"constraints": {"torque_ratio": float("inf")}}, "space.constraints.torque_ratio",
     "finite number"),
    ({"choose": {"pose_excursion": 0.0}}, "space.choose", "at least one positive weight"),
    ({"sampler": {"seed": -1}}, "space.sampler.seed", "greater than or equal to 0"),
])
def test_a_bad_space_is_named_before_any_trial(tmp_path: Path, changes: dict[str, object],
                                               field: str, words: str) -> None:
    space = small_space(tmp_path, **changes)
    with pytest.raises(ConfigError) as err:
        load_space(space, CONFIG)
    assert err.value.field == field
    assert words in str(err.value)
    out = tmp_path / "tune"
    with pytest.raises(ConfigError):
        tune(CONFIG, space, budget=4, out_dir=out)
    assert not out.exists()   # nothing made, no trial run


def test_the_command_line_names_the_field_and_exits_2(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    space = small_space(tmp_path, objectives=["pose_excursion", "decay"])
    assert main(["tune", str(CONFIG), "--space", str(space), "--out",
                 str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err
    assert "coopctl: error: space.objectives.1: 'decay' names no metric" in err
    assert not (tmp_path / "t").exists()


@pytest.mark.parametrize("storage", ["sqlite:////nonexistent-folder/none/study.db",
                                     "nosuchdialect://host/db", "garbage"])
def test_a_database_that_cannot_be_opened_is_named_before_any_trial(tmp_path: Path,
                                                                    storage: str) -> None:
    with pytest.raises(ConfigError) as err:
        tune(CONFIG, small_space(tmp_path), budget=4, out_dir=tmp_path / "t", storage=storage)
    assert err.value.field == "--storage"
    assert "cannot open the study database" in str(err.value)
    assert not (tmp_path / "t" / "trials.csv").exists()


def test_a_file_that_is_not_a_database_is_named(tmp_path: Path) -> None:
    out = tmp_path / "t"
    out.mkdir()
    (out / "space.yaml").write_text("a tune folder\n")
    (out / "study.db").write_text("not an SQLite file\n")
    with pytest.raises(ConfigError) as err:
        tune(CONFIG, small_space(tmp_path), budget=4, out_dir=out)
    assert err.value.field == "--storage"


def test_a_study_of_another_space_is_not_resumed(tmp_path: Path) -> None:
    out = tmp_path / "t"
    tune(CONFIG, small_space(tmp_path), budget=1, out_dir=out, workers=1)
    other = small_space(tmp_path, screen={"duration": 0.2})
    with pytest.raises(ConfigError) as err:
        tune(CONFIG, other, budget=2, out_dir=out, study="space")
    assert err.value.field == "--study"
    assert "another space or config" in str(err.value)


@pytest.mark.parametrize(("kwargs", "field"), [({"budget": 0}, "--budget"),
                                                ({"workers": 0}, "--workers")])
def test_bad_counts_are_named(tmp_path: Path, kwargs: dict[str, int], field: str) -> None:
    with pytest.raises(ConfigError) as err:
        tune(CONFIG, small_space(tmp_path), out_dir=tmp_path / "t", **kwargs)  # type: ignore[arg-type]
    assert err.value.field == field


def test_a_folder_that_is_not_a_tune_folder_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "t"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    with pytest.raises(ConfigError) as err:
        tune(CONFIG, small_space(tmp_path), budget=1, out_dir=out)
    assert err.value.field == "--out"


def test_ranges_integers_and_choices_become_optuna_distributions_and_overrides(
        tmp_path: Path) -> None:
    """Each kind of parameter: a log float range, an integer range, a choice of
    booleans; their overrides are read back by the config as the same values."""
    from optuna.distributions import (
        CategoricalDistribution,
        FloatDistribution,
        IntDistribution,
    )

    from coopctl.app.overrides import resolve_config
    from coopctl.app.tune_study import distributions, overrides

    space = load_space(small_space(tmp_path, parameters={
        P: {"low": 1.0, "high": 1.0e4, "log": True},
        "controller.modes.count": {"low": 3, "high": 6, "type": "int"},
        "controller.observer.disturbance": {"choices": [True, False]}}), CONFIG)
    d = distributions(space)
    assert d[P] == FloatDistribution(1.0, 1.0e4, log=True)
    assert d["controller.modes.count"] == IntDistribution(3, 6)
    assert d["controller.observer.disturbance"] == CategoricalDistribution([True, False])
    cfg = resolve_config(CONFIG, overrides({P: 12.5, "controller.modes.count": 5,
                                            "controller.observer.disturbance": False}))
    assert cfg.controller.lqr is not None and cfg.controller.lqr.pose_weight == 12.5
    assert cfg.controller.modes is not None and cfg.controller.modes.count == 5
    assert cfg.controller.observer.disturbance is False


RIGID = CONFIG.parent / "paper_rigid.yaml"


def test_the_linear_screen_is_refused_where_it_does_not_apply(tmp_path: Path) -> None:
    space = small_space(tmp_path, parameters={
        "controller.distribution.w_internal": {"low": 1.0, "high": 100.0, "log": True}},
        objectives=["internal_error", "tau_peak"], screen={"duration": 0.05,
                                                           "method": "linear"})
    with pytest.raises(ConfigError) as err:
        tune(RIGID, space, budget=2, out_dir=tmp_path / "t")
    assert err.value.field == "space.screen.method" and "give method: plant" in str(err.value)
    assert not (tmp_path / "t").exists()
