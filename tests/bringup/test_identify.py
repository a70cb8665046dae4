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


def test_the_rig_protocol_with_a_scripted_operator(tmp_path: Path) -> None:
    """The --rig path on the simulated plant: the operator (scripted: the plant's parameter and
    feed service as the hands) sets the force until the load cells read it and feeds the
    sheet when asked; the sheet segment ends when the line sensors have lost the sheet, not
    at a nominal time; the markers carry the load cells' reading."""
    from mts_bringup.experiments.identify import Operator, run_protocol
    from mts_bringup.graph import load_graph
    from mts_core.identification.protocol import Segment, sheet_seconds
    from mts_core.identification.recording import from_bag
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from std_srvs.srv import Trigger

    class Scripted(Operator):
        def __init__(self) -> None:
            super().__init__(ask=self.prompts_append)
            self.prompts: list[str] = []
            self.fed = 0
            self.runner = None

        def prompts_append(self, text: str) -> str:
            self.prompts.append(text)
            return ""

        def _call(self, runner, srv, name, req):  # type: ignore[no-untyped-def]
            cli = runner.node.create_client(srv, f"/{runner.graph.namespace}/{name}")
            assert cli.wait_for_service(timeout_sec=10.0)
            fut = cli.call_async(req)
            while not fut.done():
                runner.spin_once(0.02)
            runner.node.destroy_client(cli)
            return fut.result()

        def set_force(self, runner, force, tolerance):  # type: ignore[no-untyped-def]
            # the adjuster: the shipped rig reads k t = 0.1 N less with no sheet in the nip
            req = SetParameters.Request()
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=force + 0.1)
            req.parameters = [Parameter(name="normal_force", value=value)]
            assert self._call(runner, SetParameters, "sim_plant/set_parameters", req).results[0].successful
            self.runner = runner
            return super().set_force(runner, force, tolerance)

        def feed(self, index, total, seg):  # type: ignore[no-untyped-def]
            assert self.runner is not None
            assert self._call(self.runner, Trigger, "sim/feed_sheet", Trigger.Request()).success
            self.fed += 1

    out = tmp_path / "rec"
    out.mkdir()
    protocol = [
        Segment("rollers", 0.5, 0.12, 2.0),
        Segment("sheet", 0.5, 0.12, sheet_seconds(0.12)),
        Segment("coast", 0.5, 0.12, 1.0),
    ]
    args = {"controller": "open_loop", "target_speed": "0.12", "record": "true", "bag": str(out / "bag"),
            "normal_force": "0.3", "profile": "testbed", "lockstep": "true"}  # fmt: skip
    graph = load_graph("sim", args, {"sim_plant": {"autofeed": False}})
    op = Scripted()
    orch = run_protocol(out, protocol, graph, rig=True, force_tolerance=0.03, operator=op)
    assert orch.finished and op.fed == 1
    assert op.prompts and "0.50 N" in op.prompts[0]
    rec = from_bag(out / "bag")
    assert [m.segment.kind for m in rec.markers] == ["rollers", "sheet", "coast"]
    assert rec.markers[0].force_read == pytest.approx(0.5, abs=0.03)
    sheet_span = rec.markers[2].t - rec.markers[1].t
    assert 294e-3 / 0.12 < sheet_span < sheet_seconds(0.12), sheet_span  # ended on the sensors, not the clock
