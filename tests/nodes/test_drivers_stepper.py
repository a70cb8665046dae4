"""stepper_driver as a real process: sim and pwm_sysfs backends, lockstep, watchdog, services."""

from __future__ import annotations

import math
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState  # noqa: E402
from mts_nodes.framework import SAMPLE_QOS  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from mts_interfaces.msg import SpeedCommand, StepperOutput  # noqa: E402
from tests.graph import probe_node, start_node, stop, wait_for  # noqa: E402

pytestmark = pytest.mark.graph

RATE_60 = 0.06 / (2 * math.pi * 0.010) * 3200  # microsteps/s at 60 mm/s, R 10 mm, 200 x 16


@pytest.fixture(scope="module")
def probe():
    with probe_node("stepper_probe") as node:
        yield node


class Outputs:
    def __init__(self, node, topic: str = "sim/stepper") -> None:
        self.msgs: list[tuple[float, StepperOutput]] = []
        self.node = node
        self.sub = node.create_subscription(StepperOutput, topic, self._cb, SAMPLE_QOS)

    def _cb(self, m: StepperOutput) -> None:
        self.msgs.append((time.monotonic(), m))

    def spin(self, dt: float = 0.01) -> None:
        rclpy.spin_once(self.node, timeout_sec=dt)

    def close(self) -> None:
        self.node.destroy_subscription(self.sub)


def call(node, srv_type, name: str, req, timeout: float = 10.0):
    cli = node.create_client(srv_type, name)
    try:
        assert cli.wait_for_service(timeout_sec=timeout), f"no service {name}"
        fut = cli.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=timeout)
        assert fut.done(), f"{name} did not answer"
        return fut.result()
    finally:
        node.destroy_client(cli)


def drive(pub, out: Outputs, speed: float, seconds: float) -> None:
    """Publish speed commands at about 500 Hz for ``seconds`` (wall), spinning the probe."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        command(pub, speed)
        nxt = time.monotonic() + 0.002
        while time.monotonic() < nxt:
            out.spin(max(0.0, nxt - time.monotonic()))


def drive_until_running(pub, out: Outputs, speed: float = 0.06, timeout: float = 15.0) -> None:
    """Command until the driver answers with a moving output stamped after this call began
    (discovery takes a moment; an output that an earlier driver process sent before it
    stopped, taken from the queue only now, is not an answer: it once let a test kill a
    driver that had not come up yet)."""
    since = time.time()
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        drive(pub, out, speed, 0.05)
        last = out.msgs[-1][1] if out.msgs else None
        if last is not None and last.enabled and last.step_rate != 0.0 and stamp_s(last) > since:
            return
    raise AssertionError("stepper_driver never answered the speed commands")


def stamp_s(m: StepperOutput) -> float:
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def command(pub, speed: float, stamp: Time | None = None) -> None:
    m = SpeedCommand()
    m.speed = speed
    if stamp is not None:
        m.header.stamp = stamp
    pub.publish(m)


def test_sim_backend_ramps_to_the_exact_step_rate_at_the_acceleration_limit(probe):
    out = Outputs(probe)
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    proc = start_node("stepper_driver", {"autostart": True, "accel_limit": 1.0})
    try:
        drive_until_running(pub, out)
        drive(pub, out, 0.06, 0.4)
        last = out.msgs[-1][1]
        assert last.enabled and last.microsteps == 16
        assert last.step_rate == pytest.approx(RATE_60, rel=1e-9)
        # the ramp: no two outputs further apart in speed than accel_limit x the time between them
        stamps = [(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.step_rate) for _, m in out.msgs]
        per_rate = 2 * math.pi * 0.010 / 3200
        for (t0, r0), (t1, r1) in zip(stamps, stamps[1:], strict=False):
            assert abs(r1 - r0) * per_rate <= 1.0 * (t1 - t0) * 1e-9 + 1e-12
    finally:
        stop(proc)
        out.close()
        probe.destroy_publisher(pub)


def test_lockstep_answers_each_command_with_its_stamp_and_ramps_per_sample(probe):
    out = Outputs(probe)
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    clock = probe.create_publisher(Clock, "/clock", SAMPLE_QOS)
    proc = start_node("stepper_driver", {"autostart": True, "use_sim_time": True, "accel_limit": 2.0})
    try:
        # before sim time runs the driver repeats a ready output so the plant can start
        wait_for(
            lambda: sum(m.enabled for _, m in out.msgs) >= 2, 15, out.spin, "ready outputs without /clock"
        )
        ready = [m for _, m in out.msgs if m.enabled]
        assert all(m.step_rate == 0.0 and m.header.stamp.sec == 0 for m in ready)
        answered = []
        for k in range(1, 31):
            t = Time(sec=10, nanosec=2_000_000 * k)
            clock.publish(Clock(clock=t))
            time.sleep(0.002)  # /clock first, as the plant does
            n = len(out.msgs)
            command(pub, 0.06, t)
            wait_for(
                lambda n=n, t=t: any(m.command_stamp == t for _, m in out.msgs[n:]),
                5,
                out.spin,
                f"answer {k}",
            )
            answered.append(next(m for _, m in out.msgs[n:] if m.command_stamp == t))
        per_rate = 2 * math.pi * 0.010 / 3200
        speeds = [m.step_rate * per_rate for m in answered]
        # activated at sim time 0, first sample at 10.002 s: that gap ramps as max_dt = 10 ms
        # (20 mm/s at 2 m/s^2); then 4 mm/s per 2 ms sample up to 60 mm/s
        assert speeds[0] == pytest.approx(0.02, abs=1e-12)
        for k, v in enumerate(speeds):
            assert v == pytest.approx(min(0.06, 0.02 + 0.004 * k), abs=1e-12)
        assert speeds[-1] == pytest.approx(0.06, abs=1e-12)
    finally:
        stop(proc)
        out.close()
        probe.destroy_publisher(pub)
        probe.destroy_publisher(clock)


COMMANDER = textwrap.dedent(
    """
    import sys, time, rclpy
    from mts_interfaces.msg import SpeedCommand
    from mts_nodes.framework import SAMPLE_QOS
    rclpy.init()
    n = rclpy.create_node("commander", namespace="/rig")
    pub = n.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    period = 0.002
    nxt = time.monotonic()
    while True:
        m = SpeedCommand(); m.speed = 0.06; m.header.stamp = n.get_clock().now().to_msg()
        pub.publish(m)
        nxt += period
        time.sleep(max(0.0, nxt - time.monotonic()))
    """
)


@pytest.mark.realtime  # a stop time against the wall clock
def test_watchdog_stops_and_disables_within_200_ms_of_a_sigkilled_commander(probe, tmp_path):
    out = Outputs(probe)
    last_cmd: list[float] = []
    cmd_stamps: list[float] = []

    def on_cmd(m: SpeedCommand) -> None:
        last_cmd.append(time.monotonic())
        cmd_stamps.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)

    cmd_sub = probe.create_subscription(SpeedCommand, "feed/speed_command", on_cmd, SAMPLE_QOS)
    script = tmp_path / "commander.py"
    script.write_text(COMMANDER)
    driver = start_node("stepper_driver", {"autostart": True, "command_timeout": 0.1, "accel_limit": 2.0})
    commander = subprocess.Popen([sys.executable, str(script)], start_new_session=True)
    try:
        wait_for(lambda: out.msgs and out.msgs[-1][1].step_rate == pytest.approx(RATE_60) and len(last_cmd) > 50,
                 20, out.spin, "motor at 60 mm/s and the commands seen here")  # fmt: skip
        t_spin = time.monotonic() + 0.2
        while time.monotonic() < t_spin:
            out.spin(0.001)
        commander.send_signal(signal.SIGKILL)
        commander.wait(5)
        t_kill = time.monotonic()
        wait_for(lambda: out.msgs[-1][0] > t_kill and not out.msgs[-1][1].enabled, 2, lambda: out.spin(0.001),
                 "watchdog stop")  # fmt: skip
        t_last = max(last_cmd)
        stopped = next(t for t, m in out.msgs if t > t_last and not m.enabled and m.step_rate == 0.0)
        ramp = [m.step_rate for t, m in out.msgs if t > t_last and t <= stopped]
        assert min(ramp) >= 0.0 and ramp[-1] == 0.0
        assert any(0.0 < r < RATE_60 for r in ramp), "ramped, not cut"
        seen_here = stopped - t_last
        # the budget is the driver's: timed on the stamps, the commander's last command to the
        # driver's disabled output (both on this machine's clock), so a stall of this test
        # process while it watches does not count
        last_stamp = max(cmd_stamps)
        off = next(m for _t, m in out.msgs if not m.enabled and m.step_rate == 0.0
                   and m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec > last_stamp)  # fmt: skip
        stop_time = off.header.stamp.sec + 1e-9 * off.header.stamp.nanosec - last_stamp
        print(f"\nwatchdog: last command -> step_rate 0 and disabled in {stop_time * 1000:.1f} ms "
              f"on the stamps, {seen_here * 1000:.1f} ms as seen here "
              f"(timeout 100 ms, ramp 30 ms at 2 m/s^2)")  # fmt: skip
        assert stop_time < 0.200
    finally:
        if commander.poll() is None:
            commander.kill()
        stop(driver)
        out.close()
        probe.destroy_subscription(cmd_sub)


def test_estop_disables_at_once_and_latches_until_enable_through_reactivation(probe):
    out = Outputs(probe)
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    proc = start_node("stepper_driver", {"autostart": True, "command_timeout": 5.0})
    try:
        drive_until_running(pub, out)
        drive(pub, out, 0.06, 0.1)
        assert out.msgs[-1][1].step_rate > 0
        r = call(probe, Trigger, "stepper_driver/emergency_stop", Trigger.Request())
        assert r.success
        n = len(out.msgs)
        end = time.monotonic() + 10.0  # commands keep coming: the e-stop must hold
        while len(out.msgs) - n < 40 and time.monotonic() < end:  # (a loaded machine is slow)
            drive(pub, out, 0.06, 0.05)
        after = [m for _, m in out.msgs[n:]]
        first_off = next(i for i, m in enumerate(after) if not m.enabled)
        # at once: nothing ramps down after the stop, and it stays off (latched)
        assert all(not m.enabled and m.step_rate == 0.0 for m in after[first_off:])
        assert len(after) - first_off > 20
        # deactivate + activate does not clear the latch
        for tid in (Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_ACTIVATE):
            req = ChangeState.Request()
            req.transition.id = tid
            assert call(probe, ChangeState, "stepper_driver/change_state", req).success
        n = len(out.msgs)
        drive(pub, out, 0.06, 0.3)
        assert out.msgs[n:] and all(not m.enabled and m.step_rate == 0.0 for _, m in out.msgs[n:])
        r = call(probe, SetBool, "stepper_driver/enable", SetBool.Request(data=True))
        assert r.success
        drive(pub, out, 0.06, 0.1)
        assert out.msgs[-1][1].enabled and out.msgs[-1][1].step_rate > 0
    finally:
        stop(proc)
        out.close()
        probe.destroy_publisher(pub)


def test_an_estop_and_a_crash_while_driving_survive_a_respawn_until_enable(probe, tmp_path):
    """The latch lives outside the process (latch_file; under the launcher the launch's state
    directory): e-stop, SIGKILL of the driver, a new driver process: it comes up active with
    the output off and commands do not move it until stepper_driver/enable true. A driver
    SIGKILLed while driving comes back latched off the same way. (Before, the latch lived in
    process memory: the respawn drove the motor at 0.06 m/s 50 ms after its activation.)"""
    # a namespace of its own: the killed drivers' services linger in discovery for a while,
    # and a later test's request to /rig/stepper_driver must not be answered by a ghost
    ns = "/latch"
    out = Outputs(probe, f"{ns}/sim/stepper")
    pub = probe.create_publisher(SpeedCommand, f"{ns}/feed/speed_command", SAMPLE_QOS)
    latch = tmp_path / "stepper.latch"
    params = {"autostart": True, "command_timeout": 5.0, "latch_file": str(latch)}

    def respawned_stays_off(log: Path) -> None:
        drive(pub, out, 0.0, 0.2)  # what the killed process sent before its end, taken now
        t_start = time.time()
        mark = latch.read_text().strip() if latch.exists() else None
        proc = start_node("stepper_driver", params, ns=ns, log=log)
        try:

            def new_outputs() -> list[StepperOutput]:  # stamped by the new process (wall clock)
                return [m for _, m in out.msgs if stamp_s(m) > t_start]

            end = time.monotonic() + 10.0
            while len(new_outputs()) < 40 and time.monotonic() < end:
                drive(pub, out, 0.06, 0.05)
            after = new_outputs()
            moving = [(stamp_s(m) - t_start, m.step_rate) for m in after if m.enabled or m.step_rate != 0.0]
            assert len(after) >= 20 and not moving, (
                f"latch {mark!r} at the respawn; enabled outputs (s after the respawn, steps/s) "
                f"{moving[:5]}; the respawn's log:\n{log.read_text()}"
            )
            assert call(probe, SetBool, f"{ns}/stepper_driver/enable", SetBool.Request(data=True)).success
            drive_until_running(pub, out)  # and only then it moves
        finally:
            stop(proc)

    try:
        proc = start_node("stepper_driver", params, ns=ns)
        drive_until_running(pub, out)
        assert latch.read_text().strip() == "running"
        assert call(probe, Trigger, f"{ns}/stepper_driver/emergency_stop", Trigger.Request()).success
        assert latch.read_text().strip() == "estop"
        proc.kill()
        proc.wait()
        respawned_stays_off(tmp_path / "respawn1.log")  # the e-stop survived the crash
        assert not latch.exists(), "a clean stop leaves nothing latched"
        proc = start_node("stepper_driver", params, ns=ns)
        drive_until_running(pub, out)
        proc.kill()  # killed while driving
        proc.wait()
        respawned_stays_off(tmp_path / "respawn2.log")
    finally:
        if proc.poll() is None:
            stop(proc)
        out.close()
        probe.destroy_publisher(pub)


def _param(name: str, value) -> Parameter:
    v = ParameterValue()
    if isinstance(value, str):
        v.type, v.string_value = ParameterType.PARAMETER_STRING, value
    elif isinstance(value, float):
        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, value
    else:
        v.type, v.integer_value = ParameterType.PARAMETER_INTEGER, value
    return Parameter(name=name, value=v)


@pytest.mark.parametrize("name,bad,why", [
    ("roller_radius", 0.0, "out of range Min: 0.0001"),
    ("microsteps", -16, "out of range"),
    ("microsteps", 12, "power of two"),
    ("backend", "stepper9000", "not one of"),
])  # fmt: skip
def test_bad_parameter_is_refused_with_a_reason_and_the_old_value_kept(
    probe, sd_unconfigured, name, bad, why
):
    r = call(
        probe,
        SetParameters,
        "/params/stepper_params/set_parameters",
        SetParameters.Request(parameters=[_param(name, bad)]),
    )
    assert not r.results[0].successful
    assert r.results[0].reason and re.search(why, r.results[0].reason), r.results[0].reason
    g = call(
        probe, GetParameters, "/params/stepper_params/get_parameters", GetParameters.Request(names=[name])
    )
    v = g.values[0]
    kept = {"roller_radius": 0.010, "microsteps": 16, "backend": "sim"}[name]
    assert (
        v.double_value
        if name == "roller_radius"
        else v.integer_value
        if name == "microsteps"
        else v.string_value
    ) == kept


@pytest.fixture(scope="module")
def sd_unconfigured(probe):
    # a namespace of its own: it lives for the module, and the requests later tests make to
    # /rig/stepper_driver/... (lifecycle, enable, e-stop) must not reach it
    proc = start_node("stepper_driver", {}, ns="/params", name="stepper_params")
    yield proc
    stop(proc)


def test_lifecycle_transitions_drive_the_output_and_sigterm_disables_it(probe):
    out = Outputs(probe)
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    proc = start_node("stepper_driver", {"command_timeout": 5.0})
    try:
        for tid in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
            req = ChangeState.Request()
            req.transition.id = tid
            assert call(probe, ChangeState, "stepper_driver/change_state", req, timeout=15).success
        drive_until_running(pub, out)
        assert out.msgs[-1][1].enabled and out.msgs[-1][1].step_rate > 0
        req = ChangeState.Request()
        req.transition.id = Transition.TRANSITION_DEACTIVATE
        assert call(probe, ChangeState, "stepper_driver/change_state", req).success
        wait_for(lambda: not out.msgs[-1][1].enabled, 2, out.spin, "disabled on deactivate")
        req.transition.id = Transition.TRANSITION_ACTIVATE
        assert call(probe, ChangeState, "stepper_driver/change_state", req).success
        drive(pub, out, 0.06, 0.20)
        assert out.msgs[-1][1].step_rate > 0
        n = len(out.msgs)
        proc.send_signal(signal.SIGTERM)
        wait_for(lambda: proc.poll() is not None, 10, out.spin, "exit on SIGTERM")
        for _ in range(20):
            out.spin(0.01)
        final = out.msgs[-1][1]
        assert len(out.msgs) > n and not final.enabled and final.step_rate == 0.0
        assert proc.returncode == 0
    finally:
        stop(proc)
        out.close()
        probe.destroy_publisher(pub)


def _fake_pwm(root: Path) -> tuple[Path, Path]:
    ch = root / "pwm" / "pwmchip0" / "pwm0"
    ch.mkdir(parents=True)
    for f, v in (("period", "0"), ("duty_cycle", "0"), ("enable", "0")):
        (ch / f).write_text(v + "\n")
    (root / "pwm" / "pwmchip0" / "export").write_text("")
    g = root / "gpio" / "gpio12"
    g.mkdir(parents=True)
    (g / "direction").write_text("in\n")
    (g / "value").write_text("0\n")
    (root / "gpio" / "export").write_text("")
    return ch, g


def test_pwm_sysfs_node_writes_the_exact_period_and_disables_on_sigterm(probe, tmp_path):
    ch, gpio = _fake_pwm(tmp_path)
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    proc = start_node("stepper_driver", {
        "autostart": True, "backend": "pwm_sysfs", "pwm_root": str(tmp_path / "pwm"),
        "gpio_root": str(tmp_path / "gpio"), "direction_gpio": 12, "command_timeout": 5.0,
        "allow_reverse": True})  # fmt: skip
    try:

        def running() -> bool:
            command(pub, -0.06)
            time.sleep(0.002)
            # (the node rewrites these files as it runs: read until all three agree)
            files = [(ch / f).read_text().strip() for f in ("period", "duty_cycle", "enable")]
            return files == ["327249", "163624", "1"]

        wait_for(running, 20, what="PWM period 327249 ns, duty 163624 ns, enabled, for -60 mm/s")
        assert (gpio / "direction").read_text().strip() == "out"
        assert (gpio / "value").read_text().strip() == "0"  # reverse
        proc.send_signal(signal.SIGTERM)
        proc.wait(10)
        assert (ch / "enable").read_text().strip() == "0"
    finally:
        stop(proc)
        probe.destroy_publisher(pub)


def test_an_event_queued_before_a_deactivate_cannot_re_enable_the_drive(tmp_path):
    """Issue 26, item 2: with the PWM backend, 9 of 100 deactivations under a 500 Hz
    commander left enable=1 at the running period 0.3 s later: a tick or backstop event
    already queued when the deactivate ran was served after it and wrote the still-running
    ramp out. Made deterministic here: the driver (its own process, fake sysfs tree) runs at
    60 mm/s, is deactivated, then each queued callback runs once more, and an enabled output
    goes to the output gate directly: every output stays disabled, the gate's counted."""
    ch, _ = _fake_pwm(tmp_path)
    script = tmp_path / "race.py"
    script.write_text(
        textwrap.dedent(f"""
        import sys, time
        import rclpy
        from mts_interfaces.msg import SpeedCommand
        from mts_core.devices.stepper import StepperState
        from mts_nodes.stepper_driver import StepperDriver

        rclpy.init(args=["x", "--ros-args", "-r", "__ns:=/race", "-p", "autostart:=true",
                         "-p", "backend:=pwm_sysfs", "-p", "pwm_root:={tmp_path / "pwm"}",
                         "-p", "gpio_root:={tmp_path / "gpio"}", "-p", "direction_gpio:=12"])
        d = StepperDriver()
        d.autostart()  # as run_nodes does once the process's nodes are built
        enable = lambda: open("{ch / "enable"}").read().strip()
        for _ in range(100):  # 0.2 s at 500 Hz: up to speed
            m = SpeedCommand()
            m.speed = 0.06
            m.header.stamp = d.get_clock().now().to_msg()
            d._on_command(m)
            time.sleep(0.002)
        print("running", enable(), d._last_state.step_rate, flush=True)
        d.trigger_deactivate()
        print("deactivated", enable(), flush=True)
        m.header.stamp = d.get_clock().now().to_msg()
        running = StepperState(0.06, 3055.8, True, "running")  # what any other path would write
        for queued in (d._on_tick, d._on_backstop, d._on_ready, lambda: d._on_command(m),
                       lambda: d._output(running)):
            queued()
            print("after", enable(), d._last_state.enabled, flush=True)
        print("counted", d.diag.counts.get("output_after_deactivate", 0), flush=True)
        d.destroy_node()
        rclpy.shutdown()
    """)
    )
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    lines = out.stdout.splitlines()
    assert out.returncode == 0, out.stdout + out.stderr
    assert lines[0].startswith("running 1 ") and float(lines[0].split()[2]) > 3000, lines
    assert lines[1] == "deactivated 0", lines
    assert lines[2:7] == ["after 0 False"] * 5, lines
    assert lines[7] == "counted 1", lines  # the gate itself, reached by the last path


def test_pwm_sysfs_without_a_chip_exits_naming_the_path(tmp_path):
    proc = start_node("stepper_driver", {"autostart": True, "backend": "pwm_sysfs", "pwm_root": str(tmp_path),
                                         "direction_gpio": 3}, log=tmp_path / "log.txt")  # fmt: skip
    assert proc.wait(20) == 2
    assert f"no PWM chip at {tmp_path}/pwmchip0" in (tmp_path / "log.txt").read_text()


@pytest.mark.parametrize("exe", ["stepper_driver", "encoder_reader"])
def test_an_invalid_lifecycle_request_is_answered_with_failure_and_the_driver_keeps_running(probe, exe):
    """rclpy's lifecycle service raises on a transition its state machine does not have; a
    second configure (a retried request) or an activate while unconfigured is answered
    success=false, and the process goes on."""
    from lifecycle_msgs.srv import ChangeState, GetState

    def call(srv_type, name, req):
        cli = probe.create_client(srv_type, name)
        try:
            assert cli.wait_for_service(timeout_sec=15.0), f"no service {name}"
            fut = cli.call_async(req)
            rclpy.spin_until_future_complete(probe, fut, timeout_sec=10.0)
            return fut.result() if fut.done() else None
        finally:
            probe.destroy_client(cli)

    # a name of its own: the services of the drivers stopped by earlier tests stay
    # discovered a while, and a request to one of those would go nowhere
    name = f"{exe}_dup"
    proc = start_node(exe, {}, name=name)
    try:
        req = ChangeState.Request()
        req.transition.id = Transition.TRANSITION_ACTIVATE  # not from unconfigured
        refused = call(ChangeState, f"/rig/{name}/change_state", req)
        assert refused is not None and not refused.success
        req.transition.id = Transition.TRANSITION_CONFIGURE
        first = call(ChangeState, f"/rig/{name}/change_state", req)
        assert first is not None and first.success
        again = call(ChangeState, f"/rig/{name}/change_state", req)
        assert again is not None and not again.success, "a duplicate configure got no failure reply"
        assert proc.poll() is None, "a duplicate configure ended the driver"
        state = call(GetState, f"/rig/{name}/get_state", GetState.Request())
        assert state is not None and state.current_state.label == "inactive"
    finally:
        stop(proc)


# --- safety invariants --------------------------------------------------------------------
class Diag:
    """The newest /diagnostics status of one node: level, message, values."""

    def __init__(self, node, name: str = "/rig/stepper_driver") -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.name, self.node = name, node
        self.level, self.message, self.values = -1, "", {}
        self.sub = node.create_subscription(DiagnosticArray, "/diagnostics", self._cb, 50)

    def _cb(self, msg) -> None:
        for s in msg.status:
            if s.name == self.name:
                self.level, self.message = s.level[0], s.message
                self.values = {v.key: v.value for v in s.values}

    def dropped(self, key: str) -> int:
        return int(self.values.get(f"dropped.{key}", "0"))

    def close(self) -> None:
        self.node.destroy_subscription(self.sub)


def wall_stamp(offset: float = 0.0) -> Time:
    t = time.time() + offset
    return Time(sec=int(t), nanosec=int((t % 1.0) * 1e9))


def test_enable_after_a_watchdog_stop_moves_only_on_a_newer_command(probe):
    """enable true after a watchdog stop starts from 0 with the watchdog armed: with nobody
    commanding the motor does not move and is disabled again one command_timeout later; a
    command stamped before the enable is dropped; a new one moves it."""
    out = Outputs(probe)
    diag = Diag(probe)
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    proc = start_node("stepper_driver", {"autostart": True, "command_timeout": 0.1})
    try:
        drive_until_running(pub, out)
        drive(pub, out, 0.06, 0.1)
        wait_for(lambda: not out.msgs[-1][1].enabled, 3, out.spin, "watchdog stop")
        stale = wall_stamp()  # a command made before the enable, delivered after it
        n = len(out.msgs)
        t_call = time.monotonic()
        r = call(probe, SetBool, "stepper_driver/enable", SetBool.Request(data=True))
        assert r.success, r.message
        command(pub, 0.06, stale)
        end = time.monotonic() + 0.8
        while time.monotonic() < end:
            out.spin(0.005)
        after = [(t, m) for t, m in out.msgs[n:]]
        assert after and all(m.step_rate == 0.0 for _, m in after), "the motor moved with nobody commanding"
        assert any(m.enabled for _, m in after), "enable did not re-enable the output"
        t_on = next(t for t, m in after if m.enabled)
        t_off = next(t for t, m in after if t > t_on and not m.enabled)
        print(f"\nenable with no commander: disabled again {(t_off - t_on) * 1000:.0f} ms after the "
              f"enabled output ({(t_off - t_call) * 1000:.0f} ms after the request; timeout 100 ms)")  # fmt: skip
        assert t_off - t_on < 0.5
        assert not after[-1][1].enabled
        wait_for(lambda: diag.dropped("command_before_enable") >= 1, 5, out.spin, "the stale command counted")
        drive_until_running(pub, out)  # a new command moves it again
    finally:
        stop(proc)
        out.close()
        diag.close()
        probe.destroy_publisher(pub)


def test_stamps_off_the_clock_are_dropped_and_limits_clip_and_count(probe):
    """A far-future command, or one 1.9 s ahead, neither moves the motor nor locks later
    commands out (one 10 ms ahead is taken, for 10 ms at most); a command beyond max_speed drives max_speed, a reverse one 0 (allow_reverse false), both counted;
    use_sim_time cannot be switched at runtime."""
    out = Outputs(probe)
    diag = Diag(probe)
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    proc = start_node("stepper_driver", {"autostart": True, "command_timeout": 0.1, "max_speed": 0.1,
                                         "accel_limit": 10.0})  # fmt: skip
    try:
        drive_until_running(pub, out)
        command(pub, 0.09, wall_stamp(1e6))  # far future
        command(pub, 0.09, wall_stamp(-1e6))  # far past
        drive(pub, out, 0.06, 0.3)  # unstamped: now
        assert out.msgs[-1][1].step_rate == pytest.approx(RATE_60)
        for _ in range(150):
            command(pub, 0.06, wall_stamp())
            out.spin(0.002)
        assert out.msgs[-1][1].step_rate == pytest.approx(RATE_60), "locked out after a far-future stamp"
        # a stamp 1.9 s ahead, inside the 2 s horizon but beyond AHEAD_HORIZON (20 ms on the
        # wall clock), is not obeyed (issue 26, item 8: it drove the motor and held the
        # commander's own, "backwards", commands off for the 0.5 s of RESYNC_AFTER)
        n = len(out.msgs)
        command(pub, 0.09, wall_stamp(1.9))
        for _ in range(150):
            command(pub, 0.06, wall_stamp())
            out.spin(0.002)
        assert max(m.step_rate for _, m in out.msgs[n:]) == pytest.approx(RATE_60), (
            "obeyed a stamp 1.9 s ahead"
        )
        # a stamp 10 ms ahead (clock skew between hosts) is taken, and the commander's own
        # stamps are followed again once they pass it: no lock-out beyond those 10 ms
        n = len(out.msgs)
        command(pub, 0.09, wall_stamp(0.01))
        rate_90 = RATE_60 * 1.5
        wait_for(lambda: any(m.step_rate == pytest.approx(rate_90) for _, m in out.msgs[n:]), 3, out.spin,
                 "the command 10 ms ahead")  # fmt: skip
        t_ahead = next(t for t, m in out.msgs[n:] if m.step_rate == pytest.approx(rate_90))
        end = time.monotonic() + 3.0
        t_back = None
        while time.monotonic() < end and t_back is None:
            command(pub, 0.06, wall_stamp())
            out.spin(0.002)
            if out.msgs[-1][1].step_rate == pytest.approx(RATE_60):
                t_back = time.monotonic()
        assert t_back is not None, "the commander's stream was never followed again"
        print(f"\nstamp 10 ms ahead: commands followed again after {(t_back - t_ahead) * 1000:.0f} ms")
        assert t_back - t_ahead < 0.3
        drive(pub, out, 5.0, 0.3)
        assert out.msgs[-1][1].step_rate == pytest.approx(RATE_60 / 0.06 * 0.1)
        drive(pub, out, -0.06, 0.3)
        assert out.msgs[-1][1].enabled and out.msgs[-1][1].step_rate == 0.0
        assert min(m.step_rate for _, m in out.msgs) >= 0.0
        wait_for(lambda: diag.dropped("command_stamp_off_clock") == 3 and diag.dropped("command_stamp_resync") == 0 and diag.dropped("command_clipped_max_speed")
                 > 10 and diag.dropped("command_clipped_reverse") > 10, 5, out.spin, "drops and clips counted")  # fmt: skip
        p = Parameter(
            name="use_sim_time", value=ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True)
        )
        r = call(probe, SetParameters, "stepper_driver/set_parameters", SetParameters.Request(parameters=[p]))
        assert not r.results[0].successful and "only be set at start" in r.results[0].reason
        g = call(
            probe,
            GetParameters,
            "stepper_driver/get_parameters",
            GetParameters.Request(names=["use_sim_time"]),
        )
        assert g.values[0].bool_value is False
    finally:
        stop(proc)
        out.close()
        diag.close()
        probe.destroy_publisher(pub)


@pytest.mark.realtime  # the wall-clock backstop's time
def test_on_sim_time_the_wall_clock_backstop_disables_a_silent_drive(probe):
    """Lockstep: sim time stops with the commander, so the node-clock watchdog never expires;
    the steady-clock backstop disables the output wall_timeout after the last command."""
    out = Outputs(probe)
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    clock = probe.create_publisher(Clock, "/clock", SAMPLE_QOS)
    proc = start_node("stepper_driver", {"autostart": True, "use_sim_time": True, "command_timeout": 0.1,
                                         "wall_timeout": 0.4})  # fmt: skip
    try:
        wait_for(lambda: any(m.enabled for _, m in out.msgs), 15, out.spin, "ready output")
        k = 0
        while not (out.msgs[-1][1].step_rate == pytest.approx(RATE_60)):
            k += 1
            t = Time(sec=10, nanosec=2_000_000 * k)
            clock.publish(Clock(clock=t))
            command(pub, 0.06, t)
            out.spin(0.003)
            assert k < 2000, "never reached 60 mm/s"
        t_last = time.monotonic()
        wait_for(lambda: not out.msgs[-1][1].enabled, 3, lambda: out.spin(0.002), "backstop stop")
        t_off = next(t for t, m in out.msgs if t > t_last and not m.enabled)
        print(f"\nbackstop on sim time: disabled {(t_off - t_last) * 1000:.0f} ms (wall) after the last "
              f"command (wall_timeout 400 ms, checked every 10 ms)")  # fmt: skip
        assert 0.4 <= t_off - t_last < 0.8  # wall_timeout + scheduling on a loaded machine
        assert out.msgs[-1][1].step_rate == 0.0
    finally:
        stop(proc)
        out.close()
        probe.destroy_publisher(pub)
        probe.destroy_publisher(clock)
