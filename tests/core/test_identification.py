"""Identification (mts_core.identification): the protocol, the fit's recovery of hidden rigs
from core-twin recordings (the same signals a graph bag holds, test-bed sensor noise on), the
twin's prediction of a closed-loop run, and what the fit refuses.

The hidden rigs differ from the shipped test-bed by 20-60 % in the creep law, each roller's
run-out (amplitude and phase), the adjuster stiffness and the driven shaft's drag; the fit is
given the shipped plant.yaml and the recording, nothing else. The graph path (mts identify
record + fit as processes over DDS) is tests/bringup/test_identify.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mts_core.data import data_file
from mts_core.identification.examples import HIDDEN_RIGS
from mts_core.identification.fit import FitError, fit
from mts_core.identification.protocol import Segment, default_protocol, protocol_seconds
from mts_core.identification.recording import holdout_indices
from mts_core.identification.twin import planned_drive, simulate
from mts_core.identification.twin_config import fitted_overrides, plant_yaml
from mts_core.plant import load_plant_config

HIDDEN = HIDDEN_RIGS
OMEGA = 6.0  # rad/s, 60 mm/s on the 10 mm rollers: where the driven drag is compared


def shipped():
    return load_plant_config(data_file("plant.yaml"), {"profile": "testbed"})


def hidden(name: str):
    return load_plant_config(data_file("plant.yaml"), {"profile": "testbed", **HIDDEN[name]})


def driven_drag(cfg, omega: float = OMEGA) -> float:
    ro, tb = cfg.rollers, cfg.testbed
    return ro.bearing_torque_driven + tb.encoder_torque + ro.bearing_viscous_driven * omega


def phase_error(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


@pytest.fixture(scope="module")
def fits():
    """Each hidden rig recorded by the core twin over the default protocol, fitted."""
    out = {}
    for i, name in enumerate(HIDDEN):
        cfg = hidden(name)
        rec = simulate(cfg, planned_drive(default_protocol()), seed=11 + i)
        assert cfg.load_cells.noise > 0 and cfg.line_sensors.jitter > 0  # the test-bed's sensor noise is on
        out[name] = (cfg, rec, fit(rec, shipped(), exclude=holdout_indices(rec)))
    return out


@pytest.mark.parametrize("name", list(HIDDEN))
def test_the_fit_recovers_a_hidden_rig(fits, name):
    cfg, _rec, res = fits[name]
    e = {k: v.value for k, v in res.estimates.items()}
    co, tb = cfg.contact, cfg.testbed
    assert e["contact.creep_coefficient"] == pytest.approx(co.creep_coefficient, rel=0.10)
    assert e["contact.creep_exponent"] == pytest.approx(co.creep_exponent, rel=0.10)
    assert e["testbed.runout_driving"] == pytest.approx(tb.runout_driving, rel=0.10)
    assert e["testbed.runout_driven"] == pytest.approx(tb.runout_driven, rel=0.10)
    assert phase_error(e["testbed.runout_phase_driving"], tb.runout_phase_driving) < 0.2
    assert phase_error(e["testbed.runout_phase_driven"], tb.runout_phase_driven) < 0.2
    assert e["testbed.adjuster_stiffness"] == pytest.approx(tb.adjuster_stiffness, rel=0.15)
    fitted_drag = e["driven.coulomb_torque"] + e["driven.viscous"] * OMEGA
    assert fitted_drag == pytest.approx(driven_drag(cfg), rel=0.15)
    # the encoders' own estimate of the run-out, through the slip model, agrees (the check rows)
    assert e["check.runout_driving_encoders"] == pytest.approx(tb.runout_driving, rel=0.15)
    # and the coast-down's total drag of both shafts
    total = driven_drag(cfg, 0.0) + cfg.rollers.bearing_torque_driving + tb.encoder_torque
    assert e["coast.coulomb_torque_total"] == pytest.approx(total, rel=0.1)


@pytest.mark.parametrize("name", list(HIDDEN))
def test_the_fitted_twin_predicts_the_hidden_rigs_closed_loop(fits, name, tmp_path):
    """fuzzy4 on the paper's sensing at 0.7 N, 60 mm/s: true sheet speed RMS of the twin within
    20 % of the hidden rig's (core loop, the graph-equivalent one the batch verbs run). For
    H3 the shipped test-bed is 55 % off the hidden rig: there the check could fail."""
    from mts_core.experiment import Experiment, run_experiment
    from mts_core.plant.config import plant_yaml_with

    cfg, _rec, res = fits[name]
    twin = tmp_path / "plant.yaml"
    twin.write_text(plant_yaml(res, shipped(), "shipped", ["test"]), encoding="utf-8")
    hidden_file = tmp_path / "hidden.yaml"
    hidden_file.write_text(plant_yaml_with("profile: testbed\n", HIDDEN[name]), encoding="utf-8")
    exp = Experiment(controller="fuzzy4", profile="testbed", normal_force=0.7, target=0.06)
    a = run_experiment(exp, config_file=str(hidden_file))["true_steady_rms_pct"]
    b = run_experiment(exp, config_file=str(twin))["true_steady_rms_pct"]
    assert b == pytest.approx(a, rel=0.20), (a, b)
    if name == "H3":
        c = run_experiment(exp, config_file=str(data_file("plant.yaml")))["true_steady_rms_pct"]
        assert c != pytest.approx(a, rel=0.20), (a, c)


def test_the_fitted_plant_yaml_loads_and_carries_its_intervals(fits, tmp_path):
    from mts_core.plant import load_uncertainty

    _cfg, _rec, res = fits["H2"]
    path = tmp_path / "plant.yaml"
    path.write_text(plant_yaml(res, shipped(), "the shipped plant.yaml", ["bag"]), encoding="utf-8")
    cfg = load_plant_config(path)
    assert cfg.profile == "testbed"
    assert cfg.testbed.encoder_torque == 0.0  # the shafts' whole drag sits in the bearings
    assert cfg.contact.creep_coefficient == pytest.approx(res.estimates["contact.creep_coefficient"].value)
    unc = load_uncertainty(path)
    lo, hi = unc["contact.creep_coefficient"]
    assert lo < cfg.contact.creep_coefficient < hi
    assert "fitted: 95 %" in path.read_text()


def test_parameters_the_data_cannot_part_are_reported_as_one():
    """Encoder drag and bearing drag on one shaft act the same way: the fit reports each
    shaft's total and the plant file puts it in the bearing term (encoder_torque 0)."""
    cfg = hidden("H3")
    rec = simulate(cfg, planned_drive(default_protocol([0.7, 1.0], [0.06, 0.15])), seed=5)
    res = fit(rec, shipped())
    assert "testbed.encoder_torque" not in res.estimates
    over = fitted_overrides(res, shipped())
    assert over["testbed.encoder_torque"] == 0.0
    assert over["rollers.bearing_torque_driven"] == pytest.approx(
        res.estimates["driven.coulomb_torque"].value
    )


def test_a_recording_without_sheets_is_refused_naming_what_is_missing():
    cfg = shipped()
    p = [
        Segment("rollers", 0.7, 0.06, 2.0),
        Segment("rollers", 0.7, 0.12, 2.0),
        Segment("coast", 0.7, 0.12, 1.0),
    ]
    rec = simulate(cfg, planned_drive(p), seed=1)
    with pytest.raises(FitError, match="no 'sheet' segment"):
        fit(rec, cfg)


def test_the_protocol_covers_what_each_parameter_needs():
    p = default_protocol()
    kinds = [s.kind for s in p]
    assert {"rollers", "sheet", "step", "coast"} <= set(kinds)
    assert sorted({s.force for s in p if s.kind == "sheet"}) == [0.3, 0.5, 0.7, 1.0]
    assert sorted({s.speed for s in p if s.kind == "sheet"}) == [0.03, 0.06, 0.12, 0.15]
    assert sum(1 for k in kinds if k == "coast") == 2  # two initial speeds: Coulomb from viscous
    assert 100.0 < protocol_seconds(p) < 200.0
    with pytest.raises(ValueError, match="force"):
        default_protocol([0.0], [0.06])
    with pytest.raises(ValueError, match="speed"):
        default_protocol([0.7], [math.nan])


def test_held_out_segments_are_sheets_with_their_rollers_segment():
    rec = simulate(shipped(), planned_drive(default_protocol([0.7], [0.06, 0.12, 0.15])), seed=2)
    held = holdout_indices(rec, every=2)
    kinds = {m.index: m.segment.kind for m in rec.markers}
    assert held and all(kinds[i] in ("sheet", "rollers") for i in held)
    assert sum(kinds[i] == "sheet" for i in held) == 1  # sheets 0, 1, 2: every 2nd from the 2nd
    assert holdout_indices(rec, every=0) == set()
    assert np.all(np.diff(rec.enc_t) > 0)


def test_intervals_where_the_nip_slides_are_dropped_not_fitted():
    """At 0.1 N the shipped test-bed's run-out takes the nip into gross sliding every
    revolution (the sheet stalls): those intervals are counted as dropped, and the fit of
    the rest still recovers the rig."""
    cfg = shipped()
    rec = simulate(cfg, planned_drive(default_protocol([0.1, 0.7, 1.0], [0.06, 0.15])), seed=4)
    res = fit(rec, shipped())
    dropped = res.details["dropped"] + res.details["sheets_not_found"]
    assert dropped and all(rec.markers[d[0]].segment.force == 0.1 for d in dropped), dropped
    assert res.estimates["contact.creep_coefficient"].value == pytest.approx(
        cfg.contact.creep_coefficient, rel=0.1
    )


def test_several_recordings_fit_as_one():
    """Two bags of one rig (two force levels each, recorded apart) fit as one recording:
    the segments renumbered, the angles free to jump between them."""
    from mts_core.identification.recording import merge

    cfg = hidden("H1")
    a = simulate(cfg, planned_drive(default_protocol([0.5, 1.0], [0.06, 0.15])), seed=21)
    b = simulate(cfg, planned_drive(default_protocol([0.3, 0.7], [0.06, 0.15])), seed=22)
    m = merge([a, b])
    assert len(m.markers) == len(a.markers) + len(b.markers)
    assert len({mk.index for mk in m.markers}) == len(m.markers)
    assert np.all(np.diff(m.enc_t) > 0) and m.markers[len(a.markers)].t > a.end
    e = {k: v.value for k, v in fit(m, shipped()).estimates.items()}
    assert e["contact.creep_exponent"] == pytest.approx(cfg.contact.creep_exponent, rel=0.1)
    assert e["testbed.adjuster_stiffness"] == pytest.approx(cfg.testbed.adjuster_stiffness, rel=0.15)
