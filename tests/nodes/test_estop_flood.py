"""The e-stop of a stepper_driver under floods, as real processes: two command publishers at
2.2 kHz in all, a flood of parameter requests, 100 e-stop calls at once, and the latched
e-stop topic. The e-stop disables the output within 50 ms of the request whatever else the
driver is asked to do (issue: 5.03 s behind a command flood, 40 s behind a service flood)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from mts_nodes.framework import LATCHED_QOS, SAMPLE_QOS  # noqa: E402
from mts_nodes.stepper_driver import ESTOP_SERVICE_QOS  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from mts_interfaces.msg import SpeedCommand, StepperOutput  # noqa: E402
from tests.graph import probe_node, start_node, stop, wait_for  # noqa: E402

pytestmark = [pytest.mark.graph, pytest.mark.realtime]

ESTOP_BUDGET = 0.05  # s, from the e-stop request to the disabled output

# A flood process: publishers of feed/speed_command at ``rate`` Hz each, or clients hammering
# a service with as many requests in flight as it can, until killed.
FLOOD = textwrap.dedent(
    """
    import sys, time
    import rclpy
    from mts_nodes.framework import SAMPLE_QOS
    from mts_interfaces.msg import SpeedCommand
    from rcl_interfaces.srv import GetParameters
    kind, value, rate = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node("flood", namespace="/rig")
    if kind == "commands":
        pub = node.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
        period, nxt = 1.0 / rate, time.monotonic()
        print("flooding", flush=True)
        while True:
            m = SpeedCommand()
            m.speed = value
            pub.publish(m)
            nxt += period
            while time.monotonic() < nxt:
                pass
    else:
        cli = node.create_client(GetParameters, "stepper_driver/get_parameters")
        cli.wait_for_service(timeout_sec=20.0)
        req = GetParameters.Request(names=["max_speed", "accel_limit", "command_timeout"])
        print("flooding", flush=True)
        pending = []
        while True:
            pending = [f for f in pending if not f.done()]
            while len(pending) < 200:
                pending.append(cli.call_async(req))
            rclpy.spin_once(node, timeout_sec=0.0)
    """
)


def flood(*args: str) -> subprocess.Popen[str]:
    p = subprocess.Popen([sys.executable, "-c", FLOOD, *args], stdout=subprocess.PIPE, text=True,
                         start_new_session=True)  # fmt: skip
    assert p.stdout is not None
    assert p.stdout.readline().strip() == "flooding", "the flood process did not start"
    return p


@pytest.fixture(scope="module")
def probe():
    with probe_node("estop_flood_probe") as node:
        yield node


class Outputs:
    def __init__(self, node) -> None:
        self.msgs: list[tuple[float, StepperOutput]] = []
        self.sub = node.create_subscription(StepperOutput, "sim/stepper", self._cb, SAMPLE_QOS)

    def _cb(self, m: StepperOutput) -> None:
        self.msgs.append((time.monotonic(), m))

    def first_disabled_after(self, t_wall: float) -> float | None:
        """s from ``t_wall`` (wall clock) to the stamp of the first disabled output the
        driver made after it: the instant the driver disabled, not the instant this
        probe, flooded with outputs too, got to read it."""
        return next((s - t_wall for _, m in self.msgs if (s := _stamp(m)) >= t_wall and not m.enabled), None)


def _stamp(m: StepperOutput) -> float:
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def _spin(probe, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(probe, timeout_sec=0.005)


def _driving(out: Outputs, probe, timeout: float = 20.0) -> None:
    wait_for(lambda: bool(out.msgs) and out.msgs[-1][1].enabled and out.msgs[-1][1].step_rate > 0.0, timeout,
             spin=lambda: rclpy.spin_once(probe, timeout_sec=0.01), what="a driven output under the flood")  # fmt: skip


def _command_until_driving(probe, pub, out: Outputs, timeout: float) -> None:
    """Publish 60 mm/s commands until the driver answers with a moving output."""
    end = time.monotonic() + timeout
    while not out.msgs or not out.msgs[-1][1].enabled or out.msgs[-1][1].step_rate <= 0.0:
        pub.publish(SpeedCommand(speed=0.06))
        rclpy.spin_once(probe, timeout_sec=0.002)
        assert time.monotonic() < end, "the driver never drove on the commands"


def _command_for(probe, pub, seconds: float) -> None:
    """Keep publishing 60 mm/s commands for ``seconds``, spinning the probe."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pub.publish(SpeedCommand(speed=0.06))
        rclpy.spin_once(probe, timeout_sec=0.002)


def _estop(probe, cli) -> tuple[float, float]:
    """Call the e-stop; (s to its answer, s to the first disabled output) from the request.

    The driver answers after it has disabled the output, so the answer's latency bounds the
    disable's. The output's own stamp says when it was disabled, but only if this probe,
    flooded with 2.2 kHz of outputs, took every one before the writer's history overwrote it:
    a later one found instead overstates the latency, never understates it."""
    out = probe._estop_outputs
    t0, t0_wall = time.monotonic(), time.time()
    fut = cli.call_async(Trigger.Request())
    while not fut.done() and time.monotonic() - t0 < 60.0:
        rclpy.spin_once(probe, timeout_sec=0.001)
    answered = time.monotonic() - t0 if fut.done() else float("inf")
    end = time.monotonic() + 5.0
    while out.first_disabled_after(t0_wall) is None and time.monotonic() < end:
        rclpy.spin_once(probe, timeout_sec=0.01)
    disabled = out.first_disabled_after(t0_wall)
    return answered, float("inf") if disabled is None else disabled


@pytest.fixture()
def driver(probe):
    out = Outputs(probe)
    probe._estop_outputs = out
    proc = start_node("stepper_driver", {"autostart": True, "command_timeout": 0.1})
    cli = probe.create_client(Trigger, "stepper_driver/emergency_stop")
    enable = probe.create_client(SetBool, "stepper_driver/enable")
    assert cli.wait_for_service(timeout_sec=20.0) and enable.wait_for_service(timeout_sec=20.0)
    try:
        yield proc, out, cli, enable
    finally:
        stop(proc)
        probe.destroy_client(cli)
        probe.destroy_client(enable)
        probe.destroy_subscription(out.sub)


def test_an_estop_behind_a_2_khz_two_publisher_command_flood_disables_within_50_ms(probe, driver):
    proc, out, cli, _ = driver
    floods = [flood("commands", "0.3", "1100"), flood("commands", "0.0", "1100")]
    try:
        _driving(out, probe)
        _spin(probe, 3.0)  # the flood as long as it takes to build a backlog
        answered, disabled = _estop(probe, cli)
        print(f"command flood: e-stop answered after {answered * 1e3:.1f} ms, output disabled after "
              f"{disabled * 1e3:.1f} ms")  # fmt: skip
        assert answered <= ESTOP_BUDGET, (
            f"e-stop answered (output disabled) {answered:.3f} s after the request"
        )
        assert disabled < 5.0, "no disabled output after the e-stop"
        # and it stays off: the flood goes on, the latch holds
        n = len(out.msgs)
        _spin(probe, 0.5)
        assert all(not m.enabled for _, m in out.msgs[n:])
    finally:
        for f in floods:
            f.kill()
            f.wait()


def test_an_estop_behind_a_parameter_service_flood_disables_within_50_ms(probe, driver):
    proc, out, cli, _ = driver
    floods = [flood("services", "0", "0"), flood("services", "0", "0")]
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    try:
        _command_until_driving(probe, pub, out, 30.0)
        _command_for(probe, pub, 3.0)  # keep it driving while the flood builds a backlog
        answered, disabled = _estop(probe, cli)
        print(f"service flood: e-stop answered after {answered * 1e3:.1f} ms, output disabled after "
              f"{disabled * 1e3:.1f} ms")  # fmt: skip
        assert answered <= ESTOP_BUDGET, (
            f"e-stop answered (output disabled) {answered:.3f} s after the request"
        )
        assert disabled < 5.0, "no disabled output after the e-stop"
    finally:
        probe.destroy_publisher(pub)
        for f in floods:
            f.kill()
            f.wait()


def test_a_hundred_estop_calls_at_once_are_all_answered(probe, driver):
    proc, out, _, _ = driver
    # the caller's side needs room for 100 answers too (rclpy's default keeps 10)
    cli = probe.create_client(Trigger, "stepper_driver/emergency_stop", qos_profile=ESTOP_SERVICE_QOS)
    assert cli.wait_for_service(timeout_sec=20.0)
    t0 = time.monotonic()
    futs = [cli.call_async(Trigger.Request()) for _ in range(100)]
    while not all(f.done() for f in futs) and time.monotonic() - t0 < 20.0:
        rclpy.spin_once(probe, timeout_sec=0.005)
    done = sum(f.done() and f.result().success for f in futs)
    print(f"100 parallel e-stop calls: {done} answered in {time.monotonic() - t0:.2f} s")
    probe.destroy_client(cli)
    assert done == 100


def test_the_latched_estop_topic_stops_the_drive_and_holds_enable_off_while_pressed(probe, driver):
    proc, out, cli, enable = driver
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    button = probe.create_publisher(Bool, "estop", LATCHED_QOS)
    try:
        _command_until_driving(probe, pub, out, 20.0)
        t0, t0_wall = time.monotonic(), time.time()
        button.publish(Bool(data=True))
        _command_for(probe, pub, 0.3)
        disabled = out.first_disabled_after(t0_wall)
        assert disabled is not None and disabled <= ESTOP_BUDGET
        # enable is refused while the button is pressed
        fut = enable.call_async(SetBool.Request(data=True))
        rclpy.spin_until_future_complete(probe, fut, timeout_sec=5.0)
        assert fut.done() and not fut.result().success and "estop" in fut.result().message
        # released: enable allowed again (the release itself enables nothing)
        button.publish(Bool(data=False))
        _spin(probe, 0.3)
        assert all(not m.enabled for tm, m in out.msgs if tm > t0 + 0.05)
        fut = enable.call_async(SetBool.Request(data=True))
        rclpy.spin_until_future_complete(probe, fut, timeout_sec=5.0)
        assert fut.done() and fut.result().success
        # a driver started while the button is pressed latches as soon as it has the latched
        # sample (discovery: it may take a first command before that), and stays latched
        button.publish(Bool(data=True))
        _spin(probe, 0.2)
        stop(proc)
        n, t_start = len(out.msgs), time.time()
        late = start_node("stepper_driver", {"autostart": True, "command_timeout": 0.1})
        try:
            _command_for(probe, pub, 8.0)
            new = [(t, m) for _, m in out.msgs[n:] if (t := _stamp(m)) >= t_start]
            assert new, "the second driver published nothing"
            moving = [t for t, m in new if m.enabled and m.step_rate > 0.0]
            window = (moving[-1] - new[0][0]) if moving else 0.0
            print(f"a driver started with the e-stop pressed: {len(moving)} moving outputs, the last "
                  f"{window * 1e3:.1f} ms after its first output")  # fmt: skip
            assert window <= 0.2
            assert not new[-1][1].enabled
        finally:
            stop(late)
    finally:
        probe.destroy_publisher(pub)
        probe.destroy_publisher(button)
