"""The controller's defaults by the estimate it reads (mts_core.control.config.ESTIMATOR_DEFAULTS):
on the fused estimate the run-out and slip-map feed-forward, the slip map read at the load
cells' force (with the run-out feed-forward bounded near the driving roller's own run-out), the
driven roller's error against its creep (1 s) and the gain schedule (slip_map_speed) are on; on the counted lines and the
Kalman filter the paper's settings (all off), where the run-out feed-forward, phased for the
fused estimate's lag, makes fuzzy4 worse. An explicit setting wins over either."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

from mts_core.control import ControllerConfig
from mts_core.control.config import (
    ESTIMATOR_DEFAULTS,
    NODE_SETTINGS,
    config_for,
    estimator_defaults,
    paper_settings,
)
from mts_core.estimation.counting import METHODS
from mts_core.experiment import Experiment, run_experiment
from mts_core.fields import described

FUSED = {
    "runout_feedforward": True,
    "slip_feedforward": True,
    "force_feedforward": True,
    "force_by_angle": True,
    "runout_limit": 0.005,
    "runout_max_rate": 0.9,
    "driven_creep_time": 1.0,
    "gain_schedule": "slip_map_speed",
}


def test_the_registry_names_known_methods_and_node_settings_with_values_they_accept() -> None:
    assert set(ESTIMATOR_DEFAULTS) <= set(METHODS)
    checks = {d.name: d for d in described(ControllerConfig, NODE_SETTINGS)}
    for method, settings in ESTIMATOR_DEFAULTS.items():
        for name, value in settings.items():
            assert name in checks, (method, name)  # a node parameter, so the graph can give it
            assert checks[name].check(value) == value, (method, name)
        assert config_for(method).check() is None


def test_fused_turns_its_settings_on_and_the_other_methods_keep_the_paper_s() -> None:
    assert estimator_defaults("fused") == FUSED
    cfg = config_for("fused")
    assert {k: getattr(cfg, k) for k in FUSED} == FUSED
    for method in ("counting", "kalman", ""):
        assert estimator_defaults(method) == {}
        assert config_for(method) == ControllerConfig(), method
    defaults = {f.name: f.default for f in fields(ControllerConfig)}
    assert paper_settings() == {k: defaults[k] for k in FUSED}
    assert paper_settings() == {
        "runout_feedforward": False,
        "slip_feedforward": False,
        "force_feedforward": False,
        "force_by_angle": False,
        "runout_limit": 0.02,
        "runout_max_rate": 1.8,
        "driven_creep_time": 0.0,
        "gain_schedule": "none",
    }


def test_an_explicit_setting_wins_over_the_estimator_s_default() -> None:
    cfg = config_for("fused", runout_feedforward=False, gain_schedule="speed")
    assert cfg.runout_feedforward is False and cfg.gain_schedule == "speed"
    assert cfg.slip_feedforward is True and cfg.driven_creep_time == 1.0  # the rest still default
    assert config_for("counting", runout_feedforward=True).runout_feedforward is True


def test_an_experiment_records_the_defaults_it_takes_and_its_key_changes_with_them() -> None:
    fused = Experiment(controller="fuzzy4", profile="testbed", estimator="fused")
    assert fused.inputs()["controller_defaults"] == [[k, v] for k, v in sorted(FUSED.items())]
    given = Experiment(controller="fuzzy4", profile="testbed", estimator="fused",
                       controller_params=(("runout_feedforward", False),))  # fmt: skip
    assert given.controller_defaults() == {k: v for k, v in FUSED.items() if k != "runout_feedforward"}
    assert given.key() != fused.key()
    # the paper's estimators take none: their inputs (and so their stored keys) are as before
    for exp in (
        Experiment(controller="fuzzy4", profile="testbed"),
        Experiment(controller="fuzzy4", profile="testbed", estimator="counting"),
        Experiment(controller="fuzzy4", profile="ideal"),
    ):
        assert exp.controller_defaults() == {} and "controller_defaults" not in exp.inputs()
    # the profile's own estimator decides when none is given
    assert Experiment(controller="fuzzy4", profile="testbed").method() == "counting"
    assert Experiment(controller="fuzzy4", profile="ideal").method() == "kalman"


def _point(estimator: str, **settings: object) -> tuple[float, float]:
    m = run_experiment(
        Experiment(
            controller="fuzzy4",
            profile="testbed",
            estimator=estimator,
            normal_force=0.3,
            target=0.15,
            seed=0,
            controller_params=tuple(sorted(settings.items())),
        )  # fmt: skip
    )
    return float(m["true_steady_rms_pct"]), float(m["true_whole_rms_pct"])


def test_fuzzy4_fused_with_no_setting_meets_the_envelope_s_bars_where_the_paper_s_settings_miss() -> None:
    """0.3 N, 150 mm/s, seed 0: with the fused estimate's defaults fuzzy4 meets steady <= 0.3 %
    and whole sheet <= 0.5 % (0.18 / 0.40 % when written; 0.17 / 0.26 % with the defaults' run-out
    learning at 0.9 per second), exactly as with its settings given;
    with the paper's settings (or the run-out feed-forward alone turned off explicitly, the
    default feeding it no longer) it misses."""
    default = _point("fused")
    assert default[0] <= 0.3 and default[1] <= 0.5, default
    assert default == _point("fused", **FUSED)
    paper = _point("fused", **paper_settings())
    assert paper[0] > 0.3 or paper[1] > 0.5, paper
    assert _point("fused", runout_feedforward=False) != default


def test_the_counted_lines_keep_the_paper_s_controller() -> None:
    """The same point on the counted lines: the defaults change nothing there."""
    assert _point("counting") == _point("counting", **paper_settings())


def test_the_paper_s_attribution_envelope_pins_the_paper_s_settings(tmp_path: Path) -> None:
    """mts paper's envelope runs the paper's controller on the fused estimate too (its claims
    unchanged, "the paper's fuzzy4 fused 7"): no run of it takes an estimator's default."""
    from mts_bringup.experiments.paper_attribution import experiments

    envelope = experiments("", tmp_path, [])["envelope"]
    assert {e.method() for e in envelope} == {"counting", "fused"}
    for e in envelope:
        assert e.controller_defaults() == {}, e
        assert config_for(e.method(), **dict(e.controller_params)) == config_for("counting"), e
