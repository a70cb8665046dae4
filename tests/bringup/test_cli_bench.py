"""`mts bench NAME`: a benchmark runs from any directory with the workspace environment
(`python benchmarks/...` from a bare venv cannot import mts_bringup)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

WS = Path(__file__).resolve().parents[2]


def mts(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(WS / "mts"), *args], capture_output=True, text=True, timeout=300, cwd=cwd, env=os.environ.copy()
    )


def test_bench_lists_the_benchmarks_with_their_first_sentence(tmp_path: Path) -> None:
    r = mts("bench", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    names = {line.split()[0] for line in r.stdout.splitlines()[1:]}
    assert names == {p.stem for p in (WS / "benchmarks").glob("*.py")}
    assert (
        "Real-time factor of the simulated plant, per sheet model, profile and step build, on one core"
        in r.stdout
    )


def test_bench_runs_a_benchmark_that_imports_the_workspace_packages_from_elsewhere(tmp_path: Path) -> None:
    graph = mts("bench", "graph", "--help", cwd=tmp_path)  # imports mts_bringup and tests.graph first
    assert graph.returncode == 0 and "--layout" in graph.stdout, graph.stderr
    plant = mts("bench", "plant", "--repeat", "1", "--sheets", "1", "--segments", "", cwd=tmp_path)
    assert "ModuleNotFoundError" not in plant.stderr, plant.stderr
    lines = plant.stdout.splitlines()
    i = next((k for k, line in enumerate(lines) if line.split()[:3] == ["model", "profile", "step"]), None)
    assert i is not None, plant.stdout
    rows = [line.split()[:3] for line in lines[i + 1 : i + 9]]
    assert rows == [
        [m, p, b] for m in ("rigid", "flexible") for p in ("ideal", "testbed") for b in ("python", "numba")
    ], plant.stdout
    assert mts("bench", "nope", cwd=tmp_path).returncode == 2


def test_a_bare_venv_python_cannot_import_the_workspace_packages(tmp_path: Path) -> None:
    """Why `mts bench` exists: the colcon-installed packages are on no path of a bare venv."""
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH")
    }
    r = subprocess.run([sys.executable, str(WS / "benchmarks/bench_graph.py"), "--help"], capture_output=True,
                       text=True, cwd=tmp_path, env=env, timeout=120)  # fmt: skip
    assert r.returncode != 0 and "No module named 'mts_bringup'" in r.stderr
