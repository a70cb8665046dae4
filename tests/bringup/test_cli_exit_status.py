"""The exit convention (README): 2 and ``mts VERB: ...`` for a request that is wrong, nothing
done; the ros2cli stand-ins keep ros2cli's codes (``mts run`` of an unknown executable is 1,
as ``ros2 run``'s is); the one workspace-root lookup every verb uses."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mts_bringup.graph.files import workspace_root
from mts_core.estimation.lut import LineTable, write_profile_csv
from mts_core.lines import generate

from tests.graph import mts

WS = Path(__file__).resolve().parents[2]


def test_calibrate_refuses_a_missing_or_malformed_input_with_2(tmp_path: Path) -> None:
    out = tmp_path / "lut.csv"
    bad = tmp_path / "edges.csv"
    bad.write_text("t_s,sensor,rising\n0.1,0,1\n0.2,5,0\n")
    r = mts("calibrate", "lut", "--from-edges", str(bad), "--out", str(out))
    assert r.returncode == 2, r.stderr
    assert "mts calibrate lut: " in r.stderr and "edges.csv:3: sensor must be 0 or 1" in r.stderr
    r = mts("calibrate", "lut", "--from-profile", str(tmp_path / "missing.csv"), "--out", str(out))
    assert r.returncode == 2 and r.stderr.startswith("mts calibrate lut: ") and "missing.csv" in r.stderr
    assert not out.exists()


def test_calibrate_refuses_a_validation_it_cannot_make_before_writing(tmp_path: Path) -> None:
    """--validate-seed against a pattern of another line count: refused, no table written."""
    true = LineTable.from_pattern(generate(0))
    three = LineTable(true.leading[:3], true.trailing[:3])
    prof, out = tmp_path / "werth.csv", tmp_path / "lut.csv"
    write_profile_csv(three, prof, datum_x_mm=5.0)
    r = mts("calibrate", "lut", "--from-profile", str(prof), "--out", str(out), "--validate-seed", "0")
    assert r.returncode == 2 and "mts calibrate lut: the table has 3 lines" in r.stderr, r.stderr
    assert not out.exists()


def test_fuzzy_errors_name_the_verb(tmp_path: Path) -> None:
    csv = tmp_path / "in.csv"
    csv.write_text("e,a\n1,x\n")
    r = mts("fuzzy", "eval", "fuzzy2", "--csv", str(csv))
    assert r.returncode == 2 and r.stderr.startswith("mts fuzzy eval: "), r.stderr
    r = mts("fuzzy", "bench", "no_such_rules")
    assert r.returncode == 2 and r.stderr.startswith("mts fuzzy bench: rule base 'no_such_rules'"), r.stderr
    r = mts("fuzzy", "bench", "fuzzy2", "--calls", "0")
    assert r.returncode == 2 and r.stderr.startswith("mts fuzzy bench: --calls must be >= 1"), r.stderr
    assert "mts_core/data" in mts("fuzzy", "eval", "--help").stdout


def test_run_of_an_unknown_executable_is_1_as_ros2_run(tmp_path: Path) -> None:
    r = mts("run", "mts_nodes", "no_such_node")
    assert r.returncode == 1 and r.stderr.startswith("mts run: no executable 'no_such_node'"), r.stderr
    r = mts("run", "no_such_package", "x")
    assert r.returncode == 1 and r.stderr.startswith("mts run: package 'no_such_package'"), r.stderr


def test_test_refuses_bad_workers_before_anything_runs() -> None:
    r = mts("test", "--workers", "0")
    assert r.returncode == 2 and "--workers 0: must be >= 1" in r.stderr, r.stderr
    assert "==" not in r.stdout, r.stdout  # neither ruff nor mypy nor pytest started


@pytest.mark.parametrize("cwd_inside", [True, False])
def test_workspace_root_without_mts_workspace_is_this_checkout(tmp_path: Path, cwd_inside: bool) -> None:
    env = {k: v for k, v in os.environ.items() if k != "MTS_WORKSPACE"}
    r = subprocess.run(
        [sys.executable, "-c", "from mts_bringup.graph.files import workspace_root; print(workspace_root())"],
        capture_output=True, text=True, env=env, cwd=WS / "docs" if cwd_inside else tmp_path, timeout=60,
    )  # fmt: skip
    assert r.returncode == 0 and Path(r.stdout.strip()) == WS, r.stderr


def test_workspace_root_follows_mts_workspace(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MTS_WORKSPACE", str(tmp_path))
    assert workspace_root() == tmp_path


def _hanging(
    tmp_path: Path, limit: str, patch: str, argv: list[str]
) -> tuple[subprocess.CompletedProcess[str], float]:
    """An `mts` command line run as its own process (``python -m mts_bringup.cli``, so the
    guards are armed) with session's ``limit`` set to 1 s and ``patch`` (an assignment that
    makes an rclpy call sleep) applied first: the result and its wall time."""
    script = tmp_path / "hang.py"
    script.write_text(
        "import runpy, sys, time\n"
        "import rclpy\n"
        "import mts_bringup.rostools.session as s\n"
        f"s.{limit} = 1.0\n"
        f"{patch}\n"
        f"sys.argv = {['mts', *argv]!r}\n"
        "runpy.run_module('mts_bringup.cli', run_name='__main__', alter_sys=True)\n"
    )
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    return r, time.monotonic() - t0


def test_a_command_whose_rclpy_teardown_hangs_still_exits_with_its_status(tmp_path: Path) -> None:
    """session._guard: the command's work done and printed, a teardown that hangs
    (here rclpy.try_shutdown made to sleep) ends the process with the command's status and
    every thread's stack on stderr, instead of hanging (a CI run's `topic pub -1` hung 60 s)."""
    r, took = _hanging(
        tmp_path, "TEARDOWN_LIMIT", "rclpy.try_shutdown = lambda *a, **k: time.sleep(120)",
        ["topic", "pub", "/probe_teardown", "std_msgs/msg/Float64", "{data: 1}", "-1", "-w", "0"],
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    assert "publishing #1: std_msgs.msg.Float64(data=1.0)" in r.stdout
    assert "teardown did not end within 1 s" in r.stderr and "File" in r.stderr, r.stderr[-2000:]
    assert took < 30, took


def test_a_command_whose_rclpy_start_up_hangs_exits_1_naming_it(tmp_path: Path) -> None:
    """session._guard at start-up: rclpy.init that never returns (here made to sleep) ends
    the command with 1, the stage named and every thread's stack on stderr, within the
    limit (a CI run's `topic echo --once --timeout 20` ran past 80 s)."""
    r, took = _hanging(
        tmp_path, "STARTUP_LIMIT", "rclpy.init = lambda *a, **k: time.sleep(120)",
        ["topic", "echo", "/probe_startup", "std_msgs/msg/Float64", "--once"],
    )  # fmt: skip
    assert r.returncode == 1, r.stdout + r.stderr
    assert "rclpy's start-up (the DDS participant) did not end within 1 s" in r.stderr, r.stderr[-2000:]
    assert "in <lambda>" in r.stderr and "File" in r.stderr, r.stderr[-2000:]
    assert took < 30, took
