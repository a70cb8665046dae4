"""Self-describing settings (mts_core.fields): the core configs carry unit, range and
meaning, and a node's parameters are generated from them (issue 28)."""

from __future__ import annotations

import dataclasses

import pytest
from mts_core.control import ControllerConfig
from mts_core.estimation.estimator import EstimatorConfig
from mts_core.fields import described, setting


def _settings(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls) if "doc" in f.metadata]


@pytest.mark.parametrize("cls", [ControllerConfig, EstimatorConfig])
def test_every_setting_has_a_meaning_and_its_default_within_its_own_range(cls: type) -> None:
    names = _settings(cls)
    assert len(names) >= 13
    for d in described(cls, names):
        assert d.description and not d.description.startswith(", "), d
        if d.choices is not None:
            assert d.default in d.choices, d
        if d.lo is not None:
            assert d.lo <= d.default, d
        if d.hi is not None:
            assert d.default <= d.hi, d


def test_described_names_its_unit_first_and_refuses_a_field_that_is_no_setting() -> None:
    @dataclasses.dataclass
    class C:
        speed: float = setting(0.06, "target sheet speed", "m/s", 0.0, 1.0)
        gain: float = setting(2.0, "integral gain")
        plain: float = 1.0

    speed, gain = described(C, ["speed", "gain"])
    assert (speed.description, speed.lo, speed.hi, speed.default) == (
        "m/s, target sheet speed",
        0.0,
        1.0,
        0.06,
    )
    assert gain.description == "integral gain" and gain.unit == ""
    with pytest.raises(ValueError, match=r"C\.plain is not a described setting"):
        described(C, ["plain"])
    with pytest.raises(ValueError, match=r"C\.missing is not a described setting"):
        described(C, ["missing"])
