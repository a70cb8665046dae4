"""``mts envelope``: the grid through the core, its tables and heat maps, --resume, --verify
on the graph, and its refusals."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from tests.graph import mts

WS = Path(__file__).resolve().parents[2]
GRID = ["envelope", "--controllers", "fuzzy2", "--estimators", "fused", "--forces", "0.1,0.7",
        "--speeds", "0.06", "--workers", "1"]  # fmt: skip


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_envelope_writes_the_grid_its_points_and_heat_maps_and_resumes(tmp_path: Path) -> None:
    """0.7 N meets the bars on the fused estimate, 0.1 N (stick-slip) does not; a resumed batch
    runs nothing again and gives the same table."""
    out = tmp_path / "env"
    r = mts(*GRID, "--out", str(out), timeout=300, cwd=WS)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    runs = rows(out / "envelope.csv")
    assert [(x["normal_force_n"], x["estimator"]) for x in runs] == [("0.1", "fused"), ("0.7", "fused")]
    points = {p["normal_force_n"]: p for p in rows(out / "points.csv")}
    assert points["0.7"]["meets"] == "True" and float(points["0.7"]["true_steady_rms_pct"]) <= 0.3
    assert points["0.1"]["meets"] == "False" and float(points["0.1"]["true_whole_rms_pct"]) > 2.0
    # why it misses: the sheet stalls in the nip (the printed list and points.csv say so)
    assert points["0.1"]["why"].startswith("stick-slip: the sheet stalls"), points["0.1"]["why"]
    assert points["0.7"]["why"] == ""
    assert "0.1 N 60 mm/s" in r.stdout and "stick-slip" in r.stdout
    assert "1 of 2 points meet" in r.stdout
    png = out / "envelope_fuzzy2_fused.png"
    assert png.stat().st_size > 10_000
    first = (out / "envelope.csv").read_text()
    stored = {p: p.stat().st_mtime_ns for p in (out / "results").glob("*.json")}
    assert len(stored) == 2
    r = mts(*GRID, "--out", str(out), "--resume", timeout=300, cwd=WS)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert (out / "envelope.csv").read_text() == first
    # nothing ran again: every stored result is the one the first batch wrote
    assert {p: p.stat().st_mtime_ns for p in (out / "results").glob("*.json")} == stored


@pytest.mark.graph
def test_envelope_verify_runs_a_point_again_on_the_graph(tmp_path: Path) -> None:
    out = tmp_path / "env"
    r = mts("envelope", "--controllers", "fuzzy4", "--estimators", "fused", "--forces", "0.7", "--speeds",
            "0.09", "--workers", "1", "--verify", "1", "--out", str(out), timeout=300, cwd=WS)  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    (v,) = rows(out / "verify.csv")
    assert abs(float(v["true_steady_rms_pct_diff"])) < 1e-4, v


@pytest.mark.parametrize("argv,reason", [
    (["--estimators", "fused,median"], "--estimators 'fused,median': each once, of kalman, counting, fused"),
    (["--controllers", "fuzzy9"], "each must be one of"),
    (["--seeds", "1,1"], "--seeds '1,1': at least one, each once"),
    (["--forces", "0"], "forces (N) = 0 is outside"),
    (["--set", "controller.kp=x"], "--set controller.kp must be a number"),
])  # fmt: skip
def test_envelope_refuses_a_bad_argument_with_exit_2(argv: list[str], reason: str, tmp_path: Path) -> None:
    r = mts("envelope", *argv, "--out", str(tmp_path / "out"), cwd=WS)
    assert r.returncode == 2, r.stdout + r.stderr
    assert reason in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()
