"""Batches of core experiments: the same results on a Dask cluster as in the local pool,
Monte Carlo sets independent of how they are run, results that survive a killed batch and
are reused on --resume, and the robust and tune verbs end to end (small sets)."""

from __future__ import annotations

import csv
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.graph import CORE_DATA
from tests.graph import mts as mts_cli

WS = Path(__file__).resolve().parents[2]


def mts(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return mts_cli(*args, timeout=timeout, cwd=WS)


def same(a: dict, b: dict) -> bool:
    """Equal metrics, NaN equal to NaN."""
    if a.keys() != b.keys():
        return False
    for k, v in a.items():
        w = b[k]
        if isinstance(v, float) and isinstance(w, float) and math.isnan(v) and math.isnan(w):
            continue
        if v != w:
            return False
    return True


def test_a_local_dask_cluster_gives_the_local_pools_results(tmp_path: Path) -> None:
    """A real LocalCluster of 2 worker processes and the local pool run one Monte Carlo set:
    every metric of every run is identical, in the same order."""
    from mts_bringup.experiments.batch import run_batch
    from mts_core.experiment import Experiment
    from mts_core.montecarlo import monte_carlo_set

    exps = monte_carlo_set(4, 7, Experiment(controller="pi", seconds=1.5))
    cfg = str(CORE_DATA / "plant.yaml")
    local = run_batch(exps, cfg, workers=1)
    dask = run_batch(exps, cfg, cluster="local:2", store=tmp_path / "results")
    assert len(local) == len(dask) == 4
    assert all(same(a, b) for a, b in zip(local, dask, strict=True))
    assert [r["sample"] for r in dask] == [0, 1, 2, 3]
    assert len(list((tmp_path / "results").glob("*.json"))) == 4


def test_a_monte_carlo_sample_depends_on_its_index_only() -> None:
    """Sample i is child i of SeedSequence(root).spawn: the same in a set of 3 and of 6, and
    every draw inside the documented ranges."""
    from mts_core.experiment import Experiment
    from mts_core.montecarlo import monte_carlo_set

    a = monte_carlo_set(3, 11, Experiment(controller="fuzzy4"))
    b = monte_carlo_set(6, 11, Experiment(controller="fuzzy4"))
    assert a == b[:3] and [e.extra for e in a] == [e.extra for e in b[:3]]
    assert monte_carlo_set(3, 12, Experiment(controller="fuzzy4")) != a
    for e in b:
        p = dict(e.plant)
        assert 0.060 <= p["sheet.grammage"] <= 0.200
        assert 700 <= p["sheet.grammage"] / p["sheet.thickness"] <= 900
        assert 0.3 <= p["contact.mu_driving"] == p["contact.mu_driven"] <= 0.6
        assert 0.7 * 0.8 <= e.normal_force <= 0.7 * 1.2
        assert 0.0 <= p["testbed.runout_driving"] <= 38e-6


SWEEP = ["sweep", "--forces", "0.2,0.4,0.7,1.0", "--speeds", "0.03,0.06,0.12", "--sim-seconds", "3",
         "--period", "0.002", "--workers", "1"]  # fmt: skip


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_a_killed_sweep_loses_only_its_unfinished_runs(tmp_path: Path, sig: int) -> None:
    """A real mts sweep process is signalled mid-batch: every result it stored is whole and
    is reused by --resume, which runs only the rest; the resumed results equal a batch
    that was never stopped (the core loop is deterministic)."""
    out = tmp_path / "b"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mts_bringup.cli", *SWEEP, "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=WS,
        # as in a terminal: a test session started in the background inherits SIGINT ignored
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and len(list((out / "results").glob("*.json"))) < 2:
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    stored = sorted((out / "results").glob("*.json"))
    assert 2 <= len(stored) < 12, f"{len(stored)} stored"
    for p in stored:  # written atomically: whole files only
        assert json.loads(p.read_text())["metrics"]["completed"] is True
    if sig == signal.SIGINT:
        assert proc.returncode == 130, err[-2000:]
        assert f"{len(stored)} of 12 runs finished" in err and "--resume" in err
    mtimes = {p.name: p.stat().st_mtime_ns for p in stored}
    r = mts(*SWEEP, "--out", str(out), "--resume")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert {p.name: p.stat().st_mtime_ns for p in stored} == mtimes, "a finished run was run again"
    assert len(list((out / "results").glob("*.json"))) == 12
    ref = tmp_path / "ref"
    r = mts(*SWEEP, "--out", str(ref))
    assert r.returncode == 0, r.stderr[-2000:]
    assert (out / "results.csv").read_text() == (ref / "results.csv").read_text()


def test_sweep_resume_reuses_every_result_and_runs_none_again(tmp_path: Path) -> None:
    """mts sweep --out D (today's columns plus run_hash, CSV and Parquet), then the same with
    --resume: every stored result is reused (none written again), the same table; without
    --resume the batch directory is refused (exit 2). How fast a resume is belongs to the
    batch benchmark, not here."""
    import pyarrow.parquet as pq
    from mts_bringup.experiments.sweep import COLUMNS

    r = mts("sweep", "--out", str(tmp_path / "s"))
    assert r.returncode == 0, r.stderr[-2000:]
    first = (tmp_path / "s" / "results.csv").read_text()
    rows = list(csv.DictReader(first.splitlines()))
    assert list(rows[0]) == COLUMNS and len(rows) == 16 and all(r["run_hash"] for r in rows)
    assert pq.read_table(tmp_path / "s" / "results.parquet").num_rows == 16
    stored = {
        p: p.stat().st_mtime_ns for p in (tmp_path / "s").rglob("*") if p.is_file() and "results" in p.parts
    }
    assert len(stored) >= 16, sorted(stored)
    r = mts("sweep", "--out", str(tmp_path / "s"), "--resume")
    assert r.returncode == 0, r.stderr[-2000:]
    assert (tmp_path / "s" / "results.csv").read_text() == first
    after = {p: p.stat().st_mtime_ns for p in stored}
    assert after == stored, "a stored result was written again: --resume ran it"
    r = mts("sweep", "--out", str(tmp_path / "s"))
    assert r.returncode == 2 and "--overwrite" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "args, says",
    [
        (["robust", "--cluster", "local:0"], "local:N"),
        (["robust", "--controller", "pi,nope"], "one of"),
        (["robust", "--samples", "0"], "samples"),
        (["robust", "--resume"], "--resume needs --out"),
        (["tune", "--controller", "open_loop"], "invalid choice"),
    ],
)
def test_bad_batch_input_is_refused_with_exit_2(args: list[str], says: str) -> None:
    r = mts(*args, timeout=120)
    assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr, r.stderr[-1000:]


def test_robust_writes_distributions_per_controller(tmp_path: Path) -> None:
    r = mts("robust", "--controller", "pi,fuzzy4", "--samples", "3", "--seconds", "2", "--out", str(tmp_path))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    assert len(rows) == 6 and {r["controller"] for r in rows} == {"pi", "fuzzy4"}
    # common random numbers: sample i is the same paper for both controllers
    by = {(r["controller"], r["sample"]): r["grammage_kg_m2"] for r in rows}
    assert all(by[("pi", s)] == by[("fuzzy4", s)] for s in ("0", "1", "2"))
    summary = list(csv.DictReader(open(tmp_path / "summary.csv")))
    assert [s["controller"] for s in summary] == ["pi", "fuzzy4"]
    assert all(float(s["true_steady_rms_pct_p95"]) < 5.0 for s in summary)
    for png in ("cdf.png", "box.png"):
        assert (tmp_path / png).stat().st_size > 20_000
    assert "worst samples" in r.stdout


@pytest.mark.graph
def test_robust_on_the_graph_engine_agrees_with_the_core(tmp_path: Path) -> None:
    """The same Monte Carlo sample through both engines: a recorded lockstep graph run (the
    sample's paper and friction in a plant.yaml of its own, its sheet's table) against the
    core. The plant's true slip agrees to 1e-6 m/s, the steady RMS error within 0.001 % of the
    target: the graph run is analysed up to the same simulated time as the core's (before the
    cut, a graph run's steady window ended wherever its recording stopped, and two graph runs
    of one point differed by 0.02 % of target)."""
    base = ["robust", "--controller", "fuzzy4", "--samples", "1", "--seconds", "3"]
    core, graph = tmp_path / "core", tmp_path / "graph"
    for out, extra in ((core, ["--verify", "1"]), (graph, ["--engine", "graph"])):
        r = mts(*base, *extra, "--out", str(out))
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    (c,) = list(csv.DictReader(open(core / "results.csv")))
    (g,) = list(csv.DictReader(open(graph / "results.csv")))
    assert g["run_hash"] == c["run_hash"] + "-graph" and (graph / "runs" / g["run_hash"] / "bag").is_dir()
    assert {k: g[k] for k in ("grammage_kg_m2", "mu_roller")} == {
        k: c[k] for k in ("grammage_kg_m2", "mu_roller")
    }
    assert abs(float(g["true_slip_mps"]) - float(c["true_slip_mps"])) < 1e-6
    assert abs(float(g["true_steady_rms_pct"]) - float(c["true_steady_rms_pct"])) < 1e-3
    assert g["completed"] == "True"
    # --verify on the core batch ran the same point on the graph: the same figures
    (v,) = list(csv.DictReader(open(core / "verify.csv")))
    assert (core / "runs" / g["run_hash"] / "bag").is_dir()
    assert float(v["true_steady_rms_pct_graph"]) == pytest.approx(float(g["true_steady_rms_pct"]), abs=1e-4)
    assert abs(float(v["true_slip_mps_diff"])) < 1e-6
    r = mts(*base, "--engine", "graph", "--cluster", "local:2", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "graph engine" in r.stderr


def test_tune_writes_a_rule_base_the_controller_loads(tmp_path: Path) -> None:
    """Two trials (the hand design first) over two samples: the tuned rule base and the
    node parameters it is loaded with; hand and tuned compared on the same sets."""
    import yaml
    from mts_core.control import Controller, ControllerConfig

    r = mts("tune", "--controller", "fuzzy2", "--trials", "2", "--samples", "2", "--seconds", "2",
            "--out", str(tmp_path))  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    node = yaml.safe_load((tmp_path / "tuned.yaml").read_text())["fuzzy_controller"]["ros__parameters"]
    assert node["controller"] == "fuzzy2" and (Path(node["rule_base_dir"]) / node["fuzzy2_file"]).exists()
    cfg = {k: v for k, v in node.items() if k != "controller"}
    Controller(ControllerConfig(controller="fuzzy2", **cfg))  # loads it unchanged
    hist = list(csv.DictReader(open(tmp_path / "history.csv")))
    assert len(hist) == 2 and float(hist[1]["best"]) <= float(hist[0]["objective"])
    variants = {r["variant"] for r in csv.DictReader(open(tmp_path / "compare.csv"))}
    assert variants == {"hand (tuning)", "tuned (tuning)", "hand (validation)", "tuned (validation)"}
    assert (tmp_path / "history.png").stat().st_size > 10_000
