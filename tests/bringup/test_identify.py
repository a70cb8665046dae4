"""mts identify record + fit as a user runs them: the protocol on a lockstep graph of real
node processes over DDS, recorded to an MCAP bag, then fitted from that bag alone.

The hidden rig's plant file goes to `record` only; `fit` reads the bag (never sim/* topics,
nor the plant file the recording used) and the shipped plant.yaml for what it does not fit.
A reduced protocol (two forces, two speeds) keeps this test under a minute of graph time; the
default protocol on three hidden rigs is benchmarks/bench_identify.py."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from mts_core.plant import load_plant_config

from tests.graph import SAMPLE_BAGS, mts

pytestmark = pytest.mark.graph

HIDDEN = """\
profile: testbed
contact: {creep_coefficient: 0.434, creep_exponent: 0.70}
rollers: {bearing_torque_driven: 0.35e-4, bearing_viscous_driven: 0.75e-5}
testbed: {encoder_torque: 1.0e-4, runout_driving_mm: 0.0228, runout_driven_mm: 0.0532,
          runout_phase_driving: 2.5, runout_phase_driven: 0.5, adjuster_stiffness: 1400.0}
"""


def fitted(path: Path) -> dict[str, float]:
    with open(path, newline="", encoding="utf-8") as f:
        return {r["parameter"]: float(r["value"]) for r in csv.DictReader(f)}


def test_record_then_fit_recovers_a_hidden_rig_from_its_bag(tmp_path: Path) -> None:
    hidden = tmp_path / "hidden.yaml"
    hidden.write_text(HIDDEN, encoding="utf-8")
    rec, fit_dir = tmp_path / "rec", tmp_path / "fit"
    r = mts("identify", "record", "--plant", str(hidden), "--forces", "0.5,1.0", "--speeds", "0.06,0.15",
            "--seed", "3", "--out", str(rec), timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    assert (rec / "bag" / "metadata.yaml").exists() and (rec / "plant.yaml").exists()
    r = mts("identify", "fit", str(rec), "--out", str(fit_dir), "--holdout", "2", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    e = fitted(fit_dir / "fit.csv")
    assert e["contact.creep_coefficient"] == pytest.approx(0.434, rel=0.10)
    assert e["contact.creep_exponent"] == pytest.approx(0.70, rel=0.10)
    assert e["testbed.runout_driving"] == pytest.approx(22.8e-6, rel=0.10)
    assert e["testbed.runout_driven"] == pytest.approx(53.2e-6, rel=0.10)
    assert abs(math.remainder(e["testbed.runout_phase_driving"] - 2.5, 2 * math.pi)) < 0.2
    assert abs(math.remainder(e["testbed.runout_phase_driven"] - 0.5, 2 * math.pi)) < 0.2
    assert e["testbed.adjuster_stiffness"] == pytest.approx(1400.0, rel=0.15)
    drag = e["driven.coulomb_torque"] + 6.0 * e["driven.viscous"]
    assert drag == pytest.approx(0.35e-4 + 1.0e-4 + 6.0 * 0.75e-5, rel=0.15)
    twin = load_plant_config(fit_dir / "plant.yaml")  # every verb's --plant reads it
    assert twin.profile == "testbed"
    with open(fit_dir / "validation.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert rows and all(0.0 <= float(rows[0][k]) < 0.2 for k in rows[0] if k.startswith("nrmse_")), rows
    report = (fit_dir / "report.html").read_text(encoding="utf-8")
    assert "data:image/png;base64," in report and "Validation" in report
    # a second fit into the same directory is refused unless asked
    r = mts("identify", "fit", str(rec), "--out", str(fit_dir))
    assert r.returncode == 2 and "mts identify fit: " in r.stderr and "--overwrite" in r.stderr


def test_fit_refuses_a_bag_without_the_protocol_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "fit"
    r = mts("identify", "fit", str(SAMPLE_BAGS / "talker"), "--out", str(out))
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.startswith("mts identify fit: ") and "rollers/joint_states" in r.stderr, r.stderr
    assert not out.exists()
    r = mts("identify", "fit", str(tmp_path / "missing"), "--out", str(out))
    assert r.returncode == 2 and "no such file" in r.stderr and not out.exists()


def test_record_refuses_bad_arguments_before_anything_starts(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    r = mts("identify", "record", "--forces", "0.5,nan", "--out", str(out))
    assert r.returncode == 2 and "forces" in r.stderr and not out.exists()
    bad = tmp_path / "bad.yaml"
    bad.write_text("contact:\n  creep_exponent: -1\n", encoding="utf-8")
    r = mts("identify", "record", "--plant", str(bad), "--out", str(out))
    assert r.returncode == 2 and "bad.yaml:2" in r.stderr and not out.exists(), r.stderr
    r = mts("identify", "bogus")
    assert r.returncode == 2 and "unknown verb" in r.stderr
