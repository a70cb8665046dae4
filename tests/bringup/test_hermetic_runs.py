"""A simulated run never reads or writes the user's rig calibration: a tare on the rig with
the nip loaded at 0.70 N, saved in ~/.config/mts/load_cells.yaml, once made every later
simulated demo on that machine report the normal force wrong with no warning (-0.0006 N at
0.7 N). The sim backend reads the datasheet calibration, and a simulated tare or span writes
the run's own directory (graph argument run_dir; the experiments pass their --out)."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mts_bringup.graph import load_graph
from mts_core.devices.load_cell import load_calibration, save_calibration

from tests.graph import NODES_DATA

WS = Path(__file__).resolve().parents[2]
K = 7400.0  # counts/N of the shipped calibration
OFF = {"left": 12000.0, "right": -8000.0}


def _tared_user_calibration(config: Path, loaded: float) -> Path:
    """The user's rig calibration as a tare with ``loaded`` N on each cell left it."""
    cal = load_calibration(NODES_DATA / "load_cells.yaml")
    user = config / "mts" / "load_cells.yaml"
    user.parent.mkdir(parents=True)
    save_calibration(user, {c: dataclasses.replace(cal[c], offset=OFF[c] + loaded * K) for c in cal})
    return user


def test_the_graph_gives_the_sim_load_cell_reader_the_runs_directory() -> None:
    params = load_graph("sim", {"run_dir": "/tmp/some-run"}).node("load_cell_reader").parameters
    assert params["calibration_dir"] == "/tmp/some-run"
    assert load_graph("sim", {}).node("load_cell_reader").parameters["calibration_dir"] == ""


@pytest.mark.graph
def test_a_demo_beside_a_tared_user_calibration_reports_the_set_normal_force(tmp_path: Path) -> None:
    home = tmp_path / "home"
    config = home / ".config"
    user = _tared_user_calibration(config, 0.35)  # read 0 N at 0.70 N
    before = user.read_bytes()
    env = os.environ.copy() | {"HOME": str(home), "XDG_CONFIG_HOME": str(config)}
    out = tmp_path / "demo"
    r = subprocess.run(
        [sys.executable, "-m", "mts_bringup.cli", "demo", "--out", str(out)],
        capture_output=True, text=True, timeout=400, env=env, cwd=WS,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    force = json.loads((out / "summary.json").read_text())["normal_force_n"]
    print(f"demo at 0.7 N beside a user calibration tared at 0.70 N: normal force {force:.4f} N")
    assert force == pytest.approx(0.7, abs=0.02)
    assert user.read_bytes() == before
