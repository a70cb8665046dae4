"""The experiments a lab runs, end to end on the simulated rig (real processes, DDS, bags)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.graph

WS = Path(__file__).resolve().parents[2]


def mts(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mts_bringup.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=os.environ.copy(),
        cwd=WS,
    )


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    r = mts("demo", "--out", str(out))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "steady-state error" in r.stdout and str(out) in r.stdout
    return out


def test_demo_writes_bag_report_and_summary(demo_dir: Path) -> None:
    summary = json.loads((demo_dir / "summary.json").read_text())
    for key in (
        "controller",
        "normal_force_n",
        "target_speed_mps",
        "sheet_speed_mean_mps",
        "steady_state_error_pct",
        "slip_pct",
        "bag",
    ):
        assert key in summary, key
    assert summary["controller"] == "fuzzy4"
    assert summary["normal_force_n"] == pytest.approx(0.7, abs=0.02)  # read back from the load cells
    assert summary["target_speed_mps"] == pytest.approx(0.06)
    assert abs(summary["steady_state_error_pct"]) <= 0.5
    assert 0.5 < summary["slip_pct"] < 10.0, "the roller runs faster than the sheet by the slip"
    assert (demo_dir / "bag" / "metadata.yaml").is_file()
    png = (demo_dir / "report.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 30_000


def test_demo_records_where_its_wall_time_went(demo_dir: Path) -> None:
    """timing.json (issue 29): each phase of the run, in order, adding up to the total."""
    t = json.loads((demo_dir / "timing.json").read_text())
    phases = ["verb_to_graph", "start", "first_sample", "run", "stop", "analysis"]
    assert list(t) == [*phases, "total"], t
    assert all(t[k] >= 0.0 for k in phases), t
    assert t["run"] > 0.5 and t["start"] > 0.1, t  # a sheet was run through a started graph
    assert sum(t[k] for k in phases) == pytest.approx(t["total"], abs=0.02), t


def test_phases_leave_out_a_phase_the_run_never_reached() -> None:
    from mts_bringup.experiments.common import _phases

    full = _phases(10.0, {"started": 11.0, "first_sample": 11.5, "ended": 15.0, "stopped": 16.25})
    assert full == {"start": 1.0, "first_sample": 0.5, "run": 3.5, "stop": 1.25}
    no_sample = _phases(10.0, {"started": 11.0, "ended": 12.0, "stopped": 12.5})
    assert no_sample == {"start": 1.0, "first_sample": 1.0, "run": 0.0, "stop": 0.5}
    failed_early = _phases(10.0, {"started": 11.0, "stopped": 11.2})
    assert failed_early == {"start": 1.0, "stop": 0.0}


def test_analyze_recomputes_the_demo_summary_from_its_bag(demo_dir: Path, tmp_path: Path) -> None:
    r = mts("analyze", str(demo_dir / "bag"), "--out", str(tmp_path), "--json")
    assert r.returncode == 0, r.stderr
    again = json.loads((tmp_path / "summary.json").read_text())
    first = json.loads((demo_dir / "summary.json").read_text())
    assert again == first
    assert (tmp_path / "report.png").is_file()


def test_analyze_refuses_a_missing_or_foreign_bag(tmp_path: Path) -> None:
    r = mts("analyze", str(tmp_path / "nope"))
    assert r.returncode == 2 and "no such bag" in r.stderr
    sample = WS / "tests/data/rosbag2-samples/talker"  # rosbag2's own test bag: no rig topics
    r = mts("analyze", str(sample), "--out", str(tmp_path))
    assert r.returncode == 2 and "no sheet/state" in r.stderr and "Traceback" not in r.stderr


def test_sweep_shows_the_papers_trends(tmp_path: Path) -> None:
    r = mts("sweep", "--forces", "0.3,1.0", "--speeds", "0.03,0.12", "--out", str(tmp_path))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    assert len(rows) == 4
    for col in ("normal_force_n", "roller_speed_mps", "slip_mps", "slip_pct"):
        assert col in rows[0]
    slip = {(float(r["normal_force_n"]), float(r["roller_speed_mps"])): float(r["slip_mps"]) for r in rows}
    for v in (0.03, 0.12):
        assert slip[(0.3, v)] > slip[(1.0, v)], f"slip must fall with normal force at {v} m/s"
    for f in (0.3, 1.0):
        assert slip[(f, 0.12)] > slip[(f, 0.03)], f"slip must grow with speed at {f} N"
    assert (tmp_path / "slip.png").stat().st_size > 20_000


def test_rig_force_confirmation_reads_the_load_cells(tmp_path: Path) -> None:
    """The --rig sweep asks the operator for each force and checks it on the load cells;
    here the simulated load cells stand in for the rig's."""
    from mts_bringup.experiments.common import run_recorded
    from mts_bringup.experiments.rigio import confirm_force

    seen: list[float] = []
    prompts: list[str] = []

    def before(runner: object) -> None:
        seen.append(confirm_force(runner, 0.3, 0.05, ask=prompts.append))

    run_recorded(
        tmp_path, {"controller": "open_loop", "normal_force": "0.3"}, sim_seconds=0.3, before_run=before
    )
    assert prompts and "0.30 N" in prompts[0]
    assert seen and seen[0] == pytest.approx(0.3, abs=0.05)


def test_sweep_engines_agree_per_condition(tmp_path: Path) -> None:
    """The same open-loop condition through the core engine and as a recorded lockstep graph
    run: the plant's true slip agrees within 1e-6 m/s (the graph carries times as integer
    nanoseconds; nothing else differs)."""
    rows = {}
    for engine in ("core", "graph"):
        out = tmp_path / engine
        r = mts("sweep", "--forces", "0.7", "--speeds", "0.06", "--engine", engine, "--out", str(out))
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
        rows[engine] = next(csv.DictReader(open(out / "results.csv")))
    assert rows["core"]["run_hash"] and not rows["core"]["bag"]
    assert float(rows["core"]["true_slip_mps"]) == pytest.approx(
        float(rows["graph"]["true_slip_mps"]), abs=1e-6
    )


def test_paper_reproduces_its_claims_in_one_report(tmp_path: Path) -> None:
    r = mts("paper", "--out", str(tmp_path), timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    claims = list(csv.DictReader(open(tmp_path / "claims.csv")))
    assert {c["figure"] for c in claims} == {"5", "7", "9", "10", "11", "12", "13"}
    assert all(c["holds"] in ("yes", "n/a") for c in claims), [c for c in claims if c["holds"] == "no"]
    # each tested claim says what it is: the simulated trends and the open loop hold for any
    # positive creep law (model-consistency checks); each reproduction names where it fails
    tested = [c for c in claims if c["holds"] != "n/a"]
    consistency = [c for c in tested if c["kind"] == "model-consistency check"]
    assert len(consistency) == 5 and {c["figure"] for c in consistency} == {"5", "9"}
    for c in tested:
        assert c["kind"] and c["fails_when"], c
    att = {(r["row"], r["controller"]): r for r in csv.DictReader(open(tmp_path / "attribution.csv"))}
    # Fig. 11 comes from the counting window: W = 0.1 s converges, W = 0.5 s does not, with
    # every rig effect off too
    assert float(att[("W = 0.1 s", "fuzzy2")]["true_steady_rms_pct"]) < 1.0
    assert float(att[("W = 0.5 s", "fuzzy2")]["true_steady_rms_pct"]) > 3.0
    everything_off = next(k for k in att if k[0].startswith("all of those off") and k[1] == "fuzzy2")
    assert float(att[everything_off]["true_steady_rms_pct"]) > 3.0
    # run-out is most of fuzzy4's residual on the paper's rig
    base = float(att[("all test-bed effects on (the paper's rig)", "fuzzy4")]["true_steady_rms_pct"])
    assert float(att[("run-out off", "fuzzy4")]["true_steady_rms_pct"]) < 0.5 * base
    assert len(list(csv.DictReader(open(tmp_path / "envelope.csv")))) == 75
    assert len(list(csv.DictReader(open(tmp_path / "fig7_ablation.csv")))) == 64
    rows = list(csv.DictReader(open(tmp_path / "controllers.csv")))
    assert len(rows) == 15 and {r["controller"] for r in rows} == {
        "open_loop",
        "pi",
        "fuzzy2",
        "fuzzy4",
        "slipmap",
    }
    page = (tmp_path / "report.html").read_text()
    assert "Attribution: which mechanism produces Figs. 11 and 13" in page and "Beside Fig. 13" in page
    for img in (
        "fig5.png",
        "fig7.png",
        "fig9.png",
        "fig10.png",
        "fig11.png",
        "fig12_fuzzy4.png",
        "fig13.png",
    ):
        assert f"src='{img}'" in page and (tmp_path / img).stat().st_size > 10_000


def test_a_simulated_run_reads_its_own_sheets_line_table(tmp_path: Path) -> None:
    """common.sheet_table: seed 0's is the shipped table; another seed's sheet gets the table
    the same calibration gives for it (within 3 um of its true lines), never seed 0's, whose
    lines lie tens of um away (a sheet read through it: fuzzy4 1.03 % RMS instead of 0.37 %)."""
    import numpy as np
    from mts_bringup.experiments.common import sheet_table
    from mts_bringup.graph.files import config_dir
    from mts_core.estimation.lut import load_lut
    from mts_core.lines import generate

    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    assert sheet_table(a, 0).read_bytes() == (config_dir() / "line_lut.csv").read_bytes()
    own = load_lut(sheet_table(b, 4))
    true4 = generate(seed=4)
    seed0 = load_lut(config_dir() / "line_lut.csv")
    err_own = np.max(np.abs(np.asarray(own.leading) - np.asarray(true4.leading)))
    err_0 = np.max(np.abs(np.asarray(seed0.leading) - np.asarray(true4.leading)))
    assert err_own < 3e-6 < 10 * 3e-6 < err_0, (err_own, err_0)
