"""A respawned node resumes the parameters set at runtime (issue 26, item 5): under the
launcher (MTS_STATE_DIR) every accepted runtime change is kept in the launch's state
directory and a new process of the node starts from it. Real processes; the values are set
and read through the parameter services (mts param, as ros2 param)."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from tests.graph import mts, start_node, stop  # noqa: E402

pytestmark = pytest.mark.graph

NS = "/resume"
NODE = f"{NS}/fuzzy_controller"


def param_set(name: str, value: str, timeout: float = 30.0) -> None:
    end = time.monotonic() + timeout
    while True:
        r = mts("param", "set", NODE, name, value)
        if r.returncode == 0 and "Set parameter successful" in r.stdout:
            return
        assert time.monotonic() < end, (r.returncode, r.stdout, r.stderr)
        time.sleep(0.5)


def param_get(name: str, timeout: float = 30.0) -> str:
    end = time.monotonic() + timeout
    while True:
        r = mts("param", "get", NODE, name)
        if r.returncode == 0:
            return r.stdout.strip()
        assert time.monotonic() < end, (r.returncode, r.stdout, r.stderr)
        time.sleep(0.5)


def test_a_respawned_controller_resumes_the_target_and_limits_set_at_runtime(tmp_path, monkeypatch):
    """Target 0 m/s and max_speed lowered to 0.1 at runtime, the controller SIGKILLed: its
    next process starts at target 0 and max_speed 0.1, and says so. (Before, the respawn
    came back at the launch's 0.06 m/s and drove the motor 4.75 s later.) A kept value that
    would loosen a safety limit beyond the launch's start-up value is not resumed."""
    state = tmp_path / "state"
    state.mkdir()
    monkeypatch.setenv("MTS_STATE_DIR", str(state))
    params = {"controller": "pi", "target_speed": 0.06, "max_speed": 0.2}
    log1, log2, log3 = (tmp_path / f"run{i}.log" for i in (1, 2, 3))
    proc = start_node("fuzzy_controller", params, ns=NS, log=log1)
    try:
        param_set("target_speed", "0.0")
        param_set("max_speed", "0.1")
        kept = state / "resume.fuzzy_controller.params.yaml"
        assert kept.is_file(), sorted(p.name for p in state.iterdir())
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc = start_node("fuzzy_controller", params, ns=NS, log=log2)
        assert param_get("target_speed") == "Double value is: 0.0"
        assert param_get("max_speed") == "Double value is: 0.1"
        # the safety bound stays the launch's start-up value, not the resumed one
        param_set("max_speed", "0.15")
        stop(proc)
        text = log2.read_text()
        assert "resumed the values set at runtime" in text and "target_speed=0.0" in text, text
        # a kept file that loosens a limit (written by hand here) is refused on resume
        kept.write_text("max_speed: 0.5\ntarget_speed: 0.05\n")
        proc = start_node("fuzzy_controller", params, ns=NS, log=log3)
        assert param_get("max_speed") == "Double value is: 0.2"
        assert param_get("target_speed") == "Double value is: 0.05"
        stop(proc)
        text = log3.read_text()
        assert "max_speed not resumed" in text and "safety limit" in text, text
    finally:
        stop(proc)


def test_without_a_state_directory_a_node_keeps_nothing(tmp_path, monkeypatch):
    """Standalone (ros2 run, no launcher) nothing is written: a restart starts from its
    start-up values, as a ROS 2 node does."""
    monkeypatch.delenv("MTS_STATE_DIR", raising=False)
    monkeypatch.chdir(tmp_path)
    proc = start_node("fuzzy_controller", {"controller": "pi"}, ns=NS)
    try:
        param_set("target_speed", "0.0")
    finally:
        stop(proc)
    assert not list(Path(tmp_path).rglob("*.params.yaml"))
    proc = start_node("fuzzy_controller", {"controller": "pi"}, ns=NS)
    try:
        assert param_get("target_speed") == "Double value is: 0.06"
    finally:
        stop(proc)
