"""The whole simulated rig started by the runner, as a user starts it (real processes, DDS)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mts_bringup.experiments.common import run_recorded
from mts_core.analysis.series import load_run

from tests.graph import CORE_DATA

pytestmark = pytest.mark.graph


@pytest.mark.parametrize("compose", ["false", "true"])
def test_mts_launch_sim_closes_the_loop_and_stops_cleanly_on_sigint(tmp_path: Path, compose: str) -> None:
    import rclpy
    from mts_nodes.framework import SAMPLE_QOS
    from rclpy.node import Node

    from mts_interfaces.msg import ControllerState, SheetState

    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mts_bringup.cli",
            "launch",
            "sim",
            "controller:=fuzzy4",
            f"compose:={compose}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=os.environ.copy(),
        start_new_session=True,
    )
    rclpy.init()
    try:
        node = Node("bringup_probe")
        states: list[SheetState] = []
        ctrl: list[ControllerState] = []
        node.create_subscription(SheetState, "/rig/sheet/state", states.append, SAMPLE_QOS)
        node.create_subscription(ControllerState, "/rig/controller/state", ctrl.append, SAMPLE_QOS)
        end = time.monotonic() + 60
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
            closed = [c for c in ctrl if not c.stale_input and abs(c.trim) > 1e-6]
            if len(closed) > 50 and any(s.sheet_present for s in states):
                break
        assert any(s.sheet_present for s in states), "the estimator never saw the sheet"
        closed = [c for c in ctrl if not c.stale_input and abs(c.trim) > 1e-6]
        assert len(closed) > 50, "the controller never trimmed the roller speed on fresh sheet state"
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
    text = out.decode("utf-8", "replace")
    assert proc.returncode == 0, text[-3000:]
    assert "all nodes stopped cleanly" in text
    lines = text.splitlines()
    if compose == "false":
        # the motor goes first
        stops = [line for line in lines if line.startswith("[mts launch] stopped ")]
        assert stops and "stepper_driver" in stops[0], stops
        # every node's lines are prefixed with its name
        assert "[sim_plant] " in text and "[stepper_driver] " in text
    else:
        # the driver in the container is deactivated before any process is signalled
        first = next(i for i, line in enumerate(lines) if line.startswith("[mts launch] stopped "))
        off = next(i for i, line in enumerate(lines) if "stepper_driver: deactivated (motor stopped)" in line)
        assert off < first, lines[-12:]
        # a container's lines name the process and the node
        assert "[rig_container] [INFO] [rig.sim_plant] " in text
        assert "hosting slip_monitor, load_cell_reader" in text


def test_two_lockstep_runs_record_identical_sheet_state_composed_or_not(tmp_path: Path) -> None:
    """Determinism, and the process layout changes nothing: one run composed into containers,
    one with a process per node, identical recorded values."""
    values = []
    for k, compose in enumerate(("true", "false")):
        out = tmp_path / f"run{k}"
        out.mkdir()
        res = run_recorded(
            out,
            {"controller": "fuzzy4", "normal_force": "0.7", "seed": "3", "compose": compose},
            max_sim_time=2.0,
            settle_after=0.0,
        )
        run = load_run(res.bag)
        s = run["sheet"]
        assert len(s) > 500, f"run {k}: only {len(s)} sheet/state messages"
        assert run.lockstep_stalls == 0, f"run {k} (compose {compose}): {run.lockstep_stalls} lockstep stalls"
        values.append(np.column_stack([s.t, s["position"], s["velocity"], s["acceleration"]]))
    # the recorder may join a few samples later in one run: compare at the common stamps
    common, i0, i1 = np.intersect1d(values[0][:, 0], values[1][:, 0], return_indices=True)
    assert common.size > 500
    np.testing.assert_array_equal(values[0][i0], values[1][i1])


@pytest.mark.parametrize(
    ("profile", "method", "runout", "creep_time"),
    [
        ("ideal", "kalman", False, 0.0),
        ("testbed", "counting", False, 0.0),
        ("testbed", "fused", False, 0.0),
        ("testbed", "fused", True, 0.0),
        ("testbed", "fused", True, 1.0),
        # the fused estimate's defaults (ESTIMATOR_DEFAULTS): nothing given, each side applies
        # them itself, the graph through load_graph and the core through run_closed_loop
        ("testbed", "fused", None, None),
    ],
)
def test_graph_in_lockstep_agrees_with_the_core_only_scenario(
    tmp_path: Path, profile: str, method: str, runout: bool | None, creep_time: float | None
) -> None:
    """The same scenario (fuzzy4, 0.7 N, 60 mm/s, seed 0, the shipped look-up table) run in
    one process through the core alone and through the full graph in lockstep, on each plant
    profile (the test-bed's graph runs the counting estimator; and the fused one, which reads
    the driven shaft's angle besides the edges; and with the run-out feed-forward, which reads
    both shafts' angles; and with the driven roller's error read against its learned creep,
    ``driven_creep_time``; and with none of them given, the fused estimate's defaults:
    run-out and slip-map feed-forward, the creep, the gain schedule). Stated tolerance: the true
    sheet speed agrees at every common sample within 1e-6 m/s (the graph carries times as
    integer nanoseconds, the core as floats; nothing else differs)."""
    from mts_bringup.graph.files import config_dir
    from mts_core.estimation.lut import load_lut
    from mts_core.simulation.closed_loop import run_closed_loop

    # the whole sheet for the fused estimate: an edge on a sample instant went one way in the
    # graph (integer ns) and the other in the core (floats) from 2.0 s on, 7e-5 m/s apart
    seconds = 4.5 if method == "fused" else 2.0
    given = {} if runout is None else {"runout_feedforward": runout, "driven_creep_time": creep_time}
    res = run_recorded(
        tmp_path,
        {"controller": "fuzzy4", "normal_force": "0.7", "seed": "0", "profile": profile, "estimator": method},
        overrides={"fuzzy_controller": given},
        max_sim_time=seconds,
        settle_after=0.0,
    )
    graph = load_run(res.bag)["truth"]
    core = run_closed_loop(
        "fuzzy4",
        normal_force=0.7,
        target=0.06,
        seconds=seconds,
        seed=0,
        table=load_lut(config_dir() / "line_lut.csv"),
        config_file=str(CORE_DATA / "plant.yaml"),
        profile=profile,
        estimator=method,
        controller_overrides=given,
    )
    t_core = np.round(np.array(core.estimated_t) * 1e9).astype(np.int64)
    t_graph = np.round(graph.t * 1e9).astype(np.int64)
    common, ic, ig = np.intersect1d(t_core, t_graph, return_indices=True)
    assert common.size > 0.9 * seconds / 0.002, f"only {common.size} common samples"
    diff = np.abs(np.array(core.truth_all)[ic] - graph["sheet_velocity"][ig])
    assert float(diff.max()) <= 1e-6, (
        f"max |core - graph| = {diff.max():.3e} m/s at t = {common[diff.argmax()] * 1e-9} s"
    )


def test_a_killed_container_is_respawned_whole_and_its_drivers_brought_up_again(tmp_path: Path) -> None:
    """Composed: SIGKILL the monitor container (slip_monitor, load_cell_reader, both
    respawn: true); the runner restarts the process, configures and activates its lifecycle
    node again, and both nodes publish again."""
    from geometry_msgs.msg import WrenchStamped
    from mts_bringup.graph import load_graph
    from mts_bringup.runner import Runner
    from mts_nodes.framework import SAMPLE_QOS

    from mts_interfaces.msg import Slip

    graph = load_graph("sim", {"compose": "true"})
    with open(tmp_path / "log.txt", "w") as log:
        runner = Runner(graph, out=log)
        try:
            runner.start()
            seen: dict[str, float] = {}
            runner.node.create_subscription(
                Slip, "sheet/slip", lambda m: seen.__setitem__("slip", time.monotonic()), SAMPLE_QOS
            )
            runner.node.create_subscription(
                WrenchStamped, "nip/force", lambda m: seen.__setitem__("force", time.monotonic()), SAMPLE_QOS
            )

            def fresh(since: float) -> bool:
                return all(seen.get(k, 0.0) > since for k in ("slip", "force"))

            t0 = time.monotonic()
            runner.run(lambda: fresh(t0) or time.monotonic() > t0 + 20, period=0.01)
            assert fresh(t0), f"monitors not publishing before the kill: {seen}"
            monitors = runner.proc_of("load_cell_reader")
            assert monitors is runner.proc_of("slip_monitor") and monitors.spec.container
            pid = monitors.pid
            assert pid is not None
            os.kill(pid, signal.SIGKILL)
            t_kill = time.monotonic()
            runner.run(
                lambda: (monitors.restarts >= 1 and fresh(t_kill + 0.5)) or time.monotonic() > t_kill + 30,
                period=0.01,
            )
            assert monitors.restarts >= 1 and monitors.pid != pid, "the container was not respawned"
            assert "load_cell_reader" in monitors.active, "its lifecycle node was not brought up again"
            assert fresh(t_kill + 0.5), f"monitors silent after the respawn: {seen}"
        finally:
            runner.shutdown()
    text = (tmp_path / "log.txt").read_text()
    assert "restarted monitor_container" in text
