"""`mts calibrate lut`: tables from constant-speed runs, validated against the true lines."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from mts_core.estimation.calibration import CalibrationError, table_from_edges, validate
from mts_core.estimation.lut import LineTable, load_lut, write_profile_csv
from mts_core.lines import generate
from mts_core.simulation import edges as syn
from mts_core.simulation.calibration_run import simulate_run

TRUE = LineTable.from_pattern(generate(0))
SPAN = float(TRUE.leading[-1] - TRUE.leading[0])
FIRST = float(TRUE.leading[0])


def edges_of(stream: syn.EdgeStream) -> list[tuple[float, int, bool]]:
    return list(zip(stream.t.tolist(), stream.sensor.tolist(), stream.rising.tolist(), strict=True))


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mts_bringup.cli", "calibrate", *args],
                          capture_output=True, text=True, timeout=120)  # fmt: skip


def test_exact_run_gives_the_true_table() -> None:
    stream = syn.edges(TRUE, syn.constant_speed(0.06, 4.9))
    t = table_from_edges(edges_of(stream), SPAN, first=FIRST)
    v = validate(t, TRUE)
    assert v.max_position < 1e-9 and v.rms_trailing < 1e-9  # m


def test_jittered_run_within_2_um_and_tolerates_bounces() -> None:
    stream = syn.edges(TRUE, syn.constant_speed(0.06, 4.9), jitter=10e-6, seed=9)
    stream = syn.add_bounce(stream, np.arange(100, 1700, 97), chatter=0.3e-3, n_pairs=2)
    v = validate(table_from_edges(edges_of(stream), SPAN, first=FIRST), TRUE)
    assert v.rms_position < 2e-6 and v.max_position < 6e-6


def test_a_missed_edge_is_refused_with_its_time() -> None:
    stream = syn.drop_edges(syn.edges(TRUE, syn.constant_speed(0.06, 4.9)), np.array([500]))
    with pytest.raises(CalibrationError, match="do not alternate"):
        table_from_edges(edges_of(stream), SPAN, first=FIRST)


def test_cli_converts_a_profile_export_and_validates(tmp_path) -> None:
    prof, out = tmp_path / "werth.csv", tmp_path / "lut.csv"
    write_profile_csv(TRUE, prof, datum_x_mm=5.0)
    r = cli("lut", "--from-profile", str(prof), "--out", str(out), "--validate-seed", "0")
    assert r.returncode == 0, r.stderr
    assert "RMS 0.0" in r.stdout
    assert np.max(np.abs(load_lut(out).leading - TRUE.leading)) < 1e-7


def test_cli_bad_input_names_the_file_and_line(tmp_path) -> None:
    bad = tmp_path / "edges.csv"
    bad.write_text("t_s,sensor,rising\n0.1,0,1\n0.2,5,0\n")
    r = cli("lut", "--from-edges", str(bad), "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2  # the request is wrong: nothing written
    assert "edges.csv:3: sensor must be 0 or 1" in r.stderr
    assert not (tmp_path / "x.csv").exists()


def test_cli_from_a_bag_of_sim_line_edges(tmp_path) -> None:
    from mts_core.bag import BagWriter
    from rclpy.serialization import serialize_message

    from mts_interfaces.msg import LineEdge, LineEdgeArray

    stream = syn.edges(TRUE, syn.constant_speed(0.06, 4.9), jitter=10e-6, seed=5)
    bag = tmp_path / "run"
    w = BagWriter(bag)
    w.add_topic("/rig/sim/line_edges", "mts_interfaces/msg/LineEdgeArray")
    period = 2e-3
    k_of = np.floor(stream.t / period).astype(int)
    for k in range(int(k_of.max()) + 1):
        msg = LineEdgeArray()
        t_k = (k + 1) * period
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t_k), int(round((t_k % 1) * 1e9)) % 1_000_000_000
        for i in np.flatnonzero(k_of == k):
            e = LineEdge(sensor=int(stream.sensor[i]), rising=bool(stream.rising[i]))
            e.stamp.sec, e.stamp.nanosec = (
                int(stream.t[i]),
                int(round((stream.t[i] % 1) * 1e9)) % 1_000_000_000,
            )
            msg.edges.append(e)
        w.write("/rig/sim/line_edges", int(t_k * 1e9), int(t_k * 1e9), serialize_message(msg))
    w.close()
    out = tmp_path / "lut.csv"
    r = cli("lut", "--from-bag", str(bag), "--length", repr(SPAN), "--first", repr(FIRST),
            "--validate-seed", "0", "--out", str(out))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert validate(load_lut(out), TRUE).rms_position < 2e-6


def test_from_sim_runs_the_plant_and_reports_against_its_lines(tmp_path) -> None:
    out = tmp_path / "lut.csv"
    r = cli("lut", "--from-sim", "--speed", "0.06", "--seed", "0", "--out", str(out))
    assert r.returncode == 0, r.stderr
    print(r.stdout)
    edges, truth = simulate_run(0.06, 0)
    v = validate(load_lut(out), truth)
    # the plant's sheet speed carries its stepper's ripple, which a run reads as spacing;
    # the table must still be far better than the uniform pitch (3 % of the pitch)
    assert v.rms_spacing < 0.005
    assert v.rms_position < 5e-6
