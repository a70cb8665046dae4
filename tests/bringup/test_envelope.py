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
    """The point run again on the lockstep graph gives the same steady RMS within 1e-6 %
    (2e-12 % measured). Two ties once told them apart by up to 1e-3 %: the counted lines' end
    of a sheet (t - last edge exactly at leave_periods edge intervals, both on the DAQ's grid:
    the graph's integer ns and the core's floats broke it apart, the sheet gone one sample
    apart) and the table the graph's estimator read (written to 1 nm where the core reads the
    pattern to the last bit)."""
    out = tmp_path / "env"
    r = mts("envelope", "--controllers", "fuzzy4", "--estimators", "fused", "--forces", "0.7", "--speeds",
            "0.09", "--workers", "1", "--verify", "1", "--out", str(out), timeout=300, cwd=WS)  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    (v,) = rows(out / "verify.csv")
    assert abs(float(v["true_steady_rms_pct_diff"])) < 1e-6, v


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


def test_the_law_reading_the_truth_is_asked_from_the_command_line_and_kept_off_the_graph(
    tmp_path: Path,
) -> None:
    """--sheet-source truth: the same point with the law on the plant's true sheet state (the
    counted lines' Fig. 11 limit cycle, about 11 %, is the estimate's: on the truth 0.14 %),
    filed as such; the graph engine and --verify refuse it before any output exists."""
    point = ["envelope", "--controllers", "fuzzy2", "--estimators", "counting", "--forces", "0.7",
             "--speeds", "0.06", "--workers", "1"]  # fmt: skip
    got = {}
    for src in ("estimate", "truth"):
        out = tmp_path / src
        r = mts(*point, "--sheet-source", src, "--out", str(out), timeout=300, cwd=WS)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
        (run,) = rows(out / "envelope.csv")
        assert run["sheet_source"] == src
        got[src] = float(run["true_steady_rms_pct"])
    assert got["estimate"] > 5.0 and got["truth"] < 0.5, got
    for extra in (["--engine", "graph"], ["--verify", "1"]):
        out = tmp_path / f"refused{extra[0].strip('-')}"
        r = mts(*point, "--sheet-source", "truth", *extra, "--out", str(out), timeout=120, cwd=WS)
        assert r.returncode == 2 and "core loop's ablation" in r.stderr, r.stderr
        assert not out.exists()


def test_phases_turn_the_run_out_and_a_point_meets_only_at_every_one(tmp_path: Path) -> None:
    """--phases 2: each seed also runs with the driven rollers' run-out half a turn from the
    plant's (2.0 rad -> 2.0 - pi). On the controller of before the load cells' force fed the
    slip map (force_feedforward off, the run-out feed-forward at 2 % and learning at up to 1.8
    per second: the turned phase's miss is what that feed-forward was shown for;
    docs/fuzzy.md), 0.2 N / 120 mm/s meets at the plant's phase (0.22 / 0.49 % when this test
    was written) and misses at the other (0.96 / 0.90 %: the ripple once per turn), so the
    point misses, filed under the phase that failed it; the ideal profile, which has no
    run-out, refuses --phases."""
    import math

    out = tmp_path / "phases"
    r = mts("envelope", "--controllers", "fuzzy4", "--estimators", "fused", "--forces", "0.2", "--speeds", "0.12",
            "--phases", "2", "--set", "controller.force_feedforward=false", "--set", "controller.runout_limit=0.02",
            "--set", "controller.runout_max_rate=1.8", "--workers", "1", "--out", str(out), timeout=300,
            cwd=WS)  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    runs = {round(float(x["runout_phase_driven"]), 4): x for x in rows(out / "envelope.csv")}
    assert sorted(runs) == [round(2.0 - math.pi, 4), 2.0], runs
    assert float(runs[2.0]["true_steady_rms_pct"]) <= 0.3 and float(runs[2.0]["true_whole_rms_pct"]) <= 0.5
    assert float(runs[round(2.0 - math.pi, 4)]["true_steady_rms_pct"]) > 0.6
    (point,) = rows(out / "points.csv")
    assert point["meets"] == "False" and float(point["worst_runout_phase_driven"]) < 0, point
    assert (point["seeds"], point["runs"]) == ("1", "2"), point
    assert "run-out phase -1.14 rad" in r.stdout and "each of 2 run-out phases" in r.stdout, r.stdout
    ideal = mts("envelope", "--controllers", "fuzzy4", "--estimators", "fused", "--forces", "0.7", "--speeds", "0.06",
                "--profile", "ideal", "--phases", "2", "--out", str(tmp_path / "ideal"), timeout=120, cwd=WS)  # fmt: skip
    assert ideal.returncode == 2 and "has none" in ideal.stderr and not (tmp_path / "ideal").exists(), (
        ideal.stderr
    )


def test_why_names_each_mechanism_on_one_basis_and_never_guesses() -> None:
    """The shares of a run's steady error are compared on its mean square (a bias with a small
    once-per-turn wobble is a bias); a run without the figures (stored before them) is
    'unknown', not 'the loop'; a seed with no figure is the worst whatever the seeds' order."""
    from mts_bringup.experiments.envelope import point_rows, why

    base = {"completed": True, "true_steady_rms_pct": 2.0, "true_whole_rms_pct": 2.0, "true_stall_fraction": 0.0,
            "true_start_share": 0.1, "true_steady_mean_pct": 1.96}  # fmt: skip
    bias = why({**base, "true_turn_share": 1.0, "true_mean_share": 0.96}, 0.3, 0.5)
    assert bias.startswith("a bias (steady mean +1.96 %): 96 %") and "ripple" not in bias, bias
    ripple = why({**base, "true_turn_share": 0.9, "true_mean_share": 0.05}, 0.3, 0.5)
    assert ripple.startswith("a ripple once per roller turn (run-out): 86 %"), ripple
    assert why({**base, "true_turn_share": 0.2, "true_mean_share": 0.1}, 0.3, 0.5).startswith("the loop")
    stick = {**base, "true_stall_fraction": 0.2, "true_turn_share": 0.2, "true_mean_share": 0.1}
    assert why(stick, 0.3, 0.5).startswith("stick-slip") and "nip force" not in why(stick, 0.3, 0.5)
    swing = why({**stick, "normal_force_n": 0.1, "true_nip_force_min_n": 0.0318, "true_nip_force_max_n": 0.1758},
                0.3, 0.5)  # fmt: skip
    assert "the nip force swings 0.032-0.176 N (set 0.1 N)" in swing, swing
    held = why({**stick, "true_nip_force_min_n": 0.1, "true_nip_force_max_n": 0.1}, 0.3, 0.5)
    assert "the nip force holds at 0.100 N" in held and "swings" not in held, held
    stored = {k: v for k, v in base.items() if k != "true_stall_fraction"}
    assert why(stored, 0.3, 0.5).startswith("unknown"), why(stored, 0.3, 0.5)
    labels = {"controller": "fuzzy4", "estimator": "fused", "normal_force_n": 0.1, "target_speed_mps": 0.06}
    nan_seed = {**labels, **base, "seed": 0, "true_steady_rms_pct": float("nan"), "true_whole_rms_pct": 0.4}
    bad_seed = {**labels, **base, "seed": 1, "true_stall_fraction": 0.2, "true_turn_share": 0.0,
                "true_mean_share": 0.0, "true_steady_rms_pct": 30.0, "true_whole_rms_pct": 40.0}  # fmt: skip
    # a figure missing on either side is the worst, whichever it is; a bar of 0 divides nothing
    from mts_bringup.experiments.envelope import over_bars

    assert over_bars({**base, "true_whole_rms_pct": float("nan")}, 0.3, 0.5) == float("inf")
    assert over_bars({**base, "true_steady_rms_pct": float("nan")}, 0.3, 0.5) == float("inf")
    assert over_bars(base, 0.0, 4.0) == float("inf") and over_bars(base, 4.0, 4.0) == 0.5
    for order in ([nan_seed, bad_seed], [bad_seed, nan_seed]):
        (p,) = point_rows(order, 0.3, 0.5)
        assert p["worst_seed"] == 0 and not p["meets"] and p["why"].startswith("unknown"), p


@pytest.mark.graph
def test_the_graph_engine_files_a_point_under_the_force_it_was_run_at(tmp_path: Path) -> None:
    """A recorded run's summary measures the normal force (the load cells: 0.69 N at 0.7 N);
    the point stays filed under the 0.7 N it was run at (it was filed under 0.690541 N), and
    its figures carry the error's mechanisms as the core's do."""
    out = tmp_path / "env"
    r = mts("envelope", "--engine", "graph", "--controllers", "fuzzy4", "--estimators", "fused", "--forces",
            "0.7", "--speeds", "0.06", "--workers", "1", "--out", str(out), timeout=300, cwd=WS)  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    (run,) = rows(out / "envelope.csv")
    (point,) = rows(out / "points.csv")
    assert run["normal_force_n"] == point["normal_force_n"] == "0.7"
    assert float(run["true_turn_share"]) > 0.5 and float(run["true_stall_fraction"]) == 0.0
    # the nip force from the recorded truth: the spring's swing about the setting, as the core's
    assert 0.5 < float(run["true_nip_force_min_n"]) < 0.7 < float(run["true_nip_force_max_n"]) < 0.9, run
