"""Faults on the running graph (sim profile, real time, the project's runner).

* SIGKILL the controller: the stepper output ramps down and is disabled within 200 ms (the
  driver's command watchdog, command_timeout 0.1 s), and stepper_driver's diagnostics say
  "watchdog". The runner respawns the controller and the loop returns to the target speed.
* SIGKILL the estimator: within the controller's stale_timeout the controller flags
  stale_input and commands the feedforward (the target speed); the runner respawns the
  estimator and the loop closes again.
* SIGTERM to `mts launch sim record:=true`: the motor is stopped first (its log lines come
  before any other node's stop), exit status 0, the bag is closed and readable, and it holds
  the driver's final disabled output.
"""

from __future__ import annotations

import io
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from mts_bringup.graph import load_graph  # noqa: E402
from mts_bringup.runner import Runner  # noqa: E402
from mts_nodes.framework import SAMPLE_QOS  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from mts_interfaces.msg import ControllerState, PlantTruth, StepperOutput  # noqa: E402
from tests.graph import read_until_graph_up, stopped_in_order  # noqa: E402

# realtime: its assertions are wall-clock figures; `mts test` runs these alone, after the rest
pytestmark = [pytest.mark.graph, pytest.mark.realtime]

TARGET = 0.06  # m/s
WATCHDOG_BUDGET = (
    0.200  # s, from the kill to a disabled stepper output (the stop budget docs/reliability.md sets)
)
WS = Path(__file__).resolve().parents[2]
# The loop at 250 Hz (the rig's default is 500 Hz). What these tests assert is in seconds and
# does not depend on the rate: the driver's command_timeout (0.1 s), the controller's
# stale_timeout, the respawn. At 500 Hz the real-time graph alone takes 1.7-1.9 of this
# machine's two cores (sim_plant, controller and estimator about a third of a core each), so
# this probe, an ordinary process that takes every controller state and stepper output,
# fell seconds behind and the tests failed on its lag; bench_graph measures the 500 Hz loop.
SAMPLE_PERIOD = "0.004"  # s


class Rig:
    """The sim graph under the runner, watched through the runner's own node: the rig's
    default real-time layout (a process per node, the loop under SCHED_FIFO where permitted)."""

    def __init__(self, log: io.TextIOBase) -> None:
        graph = load_graph("sim", {"lockstep": "false", "realtime": "true", "target_speed": str(TARGET),
                                   "sample_period": SAMPLE_PERIOD})  # fmt: skip
        self.runner = Runner(graph, out=log)
        self.runner.start()
        n = self.runner.node
        self.stepper: list[tuple[float, StepperOutput]] = []
        self.ctl: list[tuple[float, ControllerState]] = []
        self.diag: list[tuple[float, Any]] = []
        n.create_subscription(StepperOutput, "sim/stepper", lambda m: self.stepper.append((time.monotonic(), m)),
                              SAMPLE_QOS)  # fmt: skip
        n.create_subscription(ControllerState, "controller/state",
                              lambda m: self.ctl.append((time.monotonic(), m)), SAMPLE_QOS)  # fmt: skip
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)
        self._feed = n.create_client(Trigger, "sim/feed_sheet")
        # for why_not: what the plant answered to each feed request (its truth, where the
        # sheet is and what the rollers do, is read only when a test fails: a 500 Hz topic
        # more would cost this probe, an ordinary process beside a real-time graph that
        # takes most of two cores, the CPU it needs to keep up with the rest)
        self.feeds: list[tuple[bool, str]] = []

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            self.diag.append((time.monotonic(), s))

    def proc(self, name: str):
        return self.runner.proc_of(name)

    def run_until(self, pred, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        self.runner.run(lambda: pred() or time.monotonic() > end, period=0.005)
        if not pred():
            raise AssertionError(f"timed out after {timeout} s waiting for {what}: {self.why_not()}")

    def feed_sheet(self) -> None:
        assert self._feed.wait_for_service(timeout_sec=10.0)
        fut = self._feed.call_async(Trigger.Request())
        self.run_until(fut.done, 10.0, "sim/feed_sheet")
        answer = fut.result()
        self.feeds.append((bool(answer.success), str(answer.message)))

    def tracking(self, since: float, tol: float = 0.05, span: float = 0.3) -> bool:
        """The loop is closed and on target over the last ``span`` seconds: controller states
        arriving (>= 50), none stale, and the sheet velocity error within tol of the target."""
        now = time.monotonic()
        ctl = [m for t, m in self.ctl if t > max(since, now - span)]
        if len(ctl) < 50:
            return False
        return not any(m.stale_input or abs(m.error) > tol * TARGET for m in ctl)

    def until_tracking(self, since: float, timeout: float, what: str) -> None:
        """Wait for the loop on target, feeding a new sheet when none is under the sensors."""
        end = time.monotonic() + timeout
        fed = 0.0
        while not self.tracking(since):
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}: {self.why_not()}")
            stale = [m for t, m in self.ctl[-300:] if t > time.monotonic() - 0.5 and m.stale_input]
            if len(stale) > 100 and time.monotonic() - fed > 6.0:  # no sheet (or no estimate)
                self.feed_sheet()
                fed = time.monotonic()
            slice_end = time.monotonic() + 0.05
            self.runner.run(lambda: time.monotonic() > slice_end, period=0.005)  # noqa: B023

    def why_not(self) -> str:
        """What the last second looked like: the controller's (stale, error, command)
        states, the stepper's output and each node's last diagnostics."""
        now = time.monotonic()
        recent = [m for t, m in self.ctl if t > now - 1.0]
        states = sorted({(m.stale_input, round(m.error, 4), round(m.command, 4)) for m in recent})
        out = [m for t, m in self.stepper if t > now - 1.0]
        status = {st.name: (st.level[0], st.message) for _, st in self.diag[-300:]}
        # the controller's and the estimator's own counters (dropped inputs by reason, samples)
        counters = {
            st.name: {kv.key: kv.value for kv in st.values}
            for _, st in self.diag[-300:]
            if st.name in ("/rig/fuzzy_controller", "/rig/line_velocity_estimator")
        }
        return (
            f"{len(recent)} controller states in the last 1 s, (stale, error, command) {states[:12]}; "
            f"stepper (enabled, rate) {sorted({(m.enabled, round(m.step_rate)) for m in out})[:6]}; "
            f"diagnostics {status}; counters {counters}; the plant's last answers to feed_sheet "
            f"{self.feeds[-3:]}; its last truth {self._truth_now()}"
        )

    def _truth_now(self) -> dict[str, Any]:
        got: list[PlantTruth] = []
        sub = self.runner.node.create_subscription(PlantTruth, "sim/truth", got.append, SAMPLE_QOS)
        end = time.monotonic() + 2.0
        self.runner.run(lambda: bool(got) or time.monotonic() > end, period=0.005)
        self.runner.node.destroy_subscription(sub)
        if not got:
            return {}
        t = got[-1]
        fields = ("sheet_id", "sheet_in_nip", "sheet_position", "sheet_velocity", "driving_roller_speed",
                  "driven_roller_speed", "lost_steps", "load_angle")  # fmt: skip
        return {f: round(v, 5) if isinstance(v := getattr(t, f), float) else v for f in fields}

    def close(self) -> None:
        self.runner.shutdown()


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    log_path = tmp_path_factory.mktemp("faults") / "runner.log"
    with open(log_path, "w", encoding="utf-8") as log:
        r = Rig(log)
        try:
            r.until_tracking(0.0, 40.0, "the sim loop to close on target at start")
            yield r
        except BaseException:
            print(log_path.read_text()[-4000:])
            raise
        finally:
            r.close()


def _wait_for_the_motor_to_run(timeout: float, log: str) -> None:
    """Watch /rig/sim/stepper (the test shares the launched graph's domain) until the driver
    outputs steps; AssertionError with ``log`` when it does not within ``timeout`` s."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("motor_watch", context=ctx)
    running: list[StepperOutput] = []
    node.create_subscription(
        StepperOutput,
        "/rig/sim/stepper",
        lambda m: running.append(m) if m.enabled and m.step_rate > 0 else None,
        SAMPLE_QOS,
    )
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        end = time.monotonic() + timeout
        while not running and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert running, f"the motor did not run within {timeout} s of graph up:\n{log}"
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.shutdown(context=ctx)


# First in the module: the `rig` fixture's graph (same domain, same /rig names) must not be
# running yet when this test starts its own.
def test_sigterm_to_mts_launch_stops_the_motor_first_and_closes_a_readable_bag(tmp_path: Path) -> None:
    from mts_core.bag.reader import decode_messages, open_bag

    bag = tmp_path / "bag"
    cmd = [str(WS / "mts"), "launch", "sim", "record:=true", f"bag:={bag}", "lockstep:=false"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    lines: list[str] = []
    try:
        # up, the loop running: wait for the graph, then a few seconds of closed loop
        read_until_graph_up(proc, lines, 40.0)
        # "graph up" means the lifecycle drivers are active; the controller may still be
        # starting (imports, rule base): wait for the motor to run, then a while of closed loop
        _wait_for_the_motor_to_run(60.0, "\n".join(lines[-40:]))
        time.sleep(2.0)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
        lines += out.decode("utf-8", "replace").splitlines()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = "\n".join(lines)
    assert proc.returncode == 0, text[-4000:]
    stops = stopped_in_order(lines)
    assert stops and stops[0][1] == "stepper_driver", f"first stop was not the motor: {stops}"
    motor_off = next(i for i, line in enumerate(lines) if "deactivated (motor stopped)" in line)
    assert motor_off < stops[0][0]
    assert stops[-1][1] == "bag_recorder", f"the recorder did not stop last: {stops}"

    info = open_bag(bag).info()
    assert info.message_count > 1000, info
    outputs = [m for topic, _, _, m in _decoded(decode_messages(bag, ["/rig/sim/stepper"]))]
    assert outputs and outputs[-1].enabled is False and outputs[-1].step_rate == 0.0
    assert any(m.enabled and m.step_rate > 0 for m in outputs), (len(outputs), text[-4000:])


def test_sigkill_controller_watchdog_stops_the_motor_within_200_ms_and_respawn_recovers(rig) -> None:
    ctl = rig.proc("fuzzy_controller")
    pid = ctl.pid
    others = {p.spec.name: p.pid for p in rig.runner.procs if p is not ctl}
    assert rig.stepper[-1][1].enabled and rig.stepper[-1][1].step_rate > 0
    t_kill, wall_kill = time.monotonic(), time.time()
    os.kill(pid, signal.SIGKILL)

    def stopped() -> bool:
        return any(t > t_kill and not m.enabled and m.step_rate == 0.0 for t, m in rig.stepper)

    # how long this probe waits to *receive* the disabled output; the budget is checked below
    # on the driver's own stamp (a loaded clean clone's probe once took more than 2 s to read
    # an output the plant's truth showed applied)
    rig.run_until(stopped, 10.0, "a disabled stepper output after the controller was killed")
    t_off, off = next((t, m) for t, m in rig.stepper if t > t_kill and not m.enabled and m.step_rate == 0.0)
    # the driver's own stamp of that output (wall clock in real time), not when we read it
    latency = stamp_s(off.header.stamp) - wall_kill
    print(f"controller SIGKILL -> stepper disabled: {latency * 1000:.0f} ms "
          f"(seen by the probe after {(t_off - t_kill) * 1000:.0f} ms)")  # fmt: skip
    assert latency <= WATCHDOG_BUDGET, f"stepper disabled {latency * 1000:.0f} ms after the kill"
    # a ramp, not a cut: from its last running rate the output falls monotonically to 0 over
    # at least (speed / accel_limit), accel_limit 2 m/s^2 (the drive's default)
    after = [m for t, m in rig.stepper if t_kill < t <= t_off]
    top = max(range(len(after)), key=lambda i: after[i].step_rate)
    down = after[top:]
    rates = [m.step_rate for m in down]
    # (commands already on their way when the controller died still move it by a step or so:
    # 0.1 % of the rate; a cut would drop it to 0)
    tol = 1e-3 * rates[0]
    assert all(b <= a + tol for a, b in zip(rates, rates[1:], strict=False)), rates
    speed = rates[0] * 2 * math.pi * 0.010 / 3200  # m/s at the roller surface
    ramp = stamp_s(down[-1].header.stamp) - stamp_s(down[0].header.stamp)
    assert ramp >= 0.8 * speed / 2.0, f"stopped from {speed:.4f} m/s in {ramp * 1000:.1f} ms"

    def said_watchdog() -> bool:
        return any(t > t_kill and s.name == "/rig/stepper_driver" and "watchdog" in s.message
                   and s.level[0] >= 1 for t, s in rig.diag)  # fmt: skip

    rig.run_until(said_watchdog, 3.0, "stepper_driver diagnostics to report the watchdog")

    # the runner respawns the controller (respawn: true in graph.yaml) and the loop recovers
    rig.run_until(
        lambda: ctl.restarts >= 1 and ctl.alive() and ctl.pid != pid, 10.0, "the controller respawn"
    )
    rig.run_until(lambda: any(t > t_off and m.enabled and m.step_rate > 0 for t, m in rig.stepper), 15.0,
                  "the stepper to run again on the respawned controller's commands")  # fmt: skip
    rig.until_tracking(t_off, 30.0, "the loop back on target after the controller respawn")
    # isolated: the crash restarted the controller alone
    assert {p.spec.name: p.pid for p in rig.runner.procs if p is not ctl} == others


def test_sigkill_estimator_holds_the_command_flags_stale_and_respawn_recovers(rig) -> None:
    """The estimator dies: the controller flags stale input and holds its command bumplessly
    (the feedforward plus the trim it had learned, frozen), never driving on a dead input."""
    rig.until_tracking(time.monotonic(), 30.0, "the loop on target before the estimator is killed")
    est = rig.proc("line_velocity_estimator")
    pid = est.pid
    t_kill, wall_kill = time.monotonic(), time.time()
    os.kill(pid, signal.SIGKILL)

    def held(m) -> bool:
        return m.stale_input and abs(m.command - (m.feedforward + m.trim)) < 1e-9

    def holding() -> bool:
        return any(t > t_kill and held(m) for t, m in rig.ctl)

    rig.run_until(holding, 2.0, "controller/state stale with the command held at feedforward + trim")
    t_hold = next(t for t, m in rig.ctl if t > t_kill and held(m))
    trims = [m.trim for t, m in rig.ctl if t >= t_hold and m.stale_input]
    assert max(trims) - min(trims) < 1e-12, "the trim must stay frozen while the input is stale"
    first_stale = next(m for t, m in rig.ctl if t > t_kill and m.stale_input)
    hold = next(m for t, m in rig.ctl if t == t_hold)
    stale_after = stamp_s(first_stale.header.stamp) - wall_kill
    print(f"estimator SIGKILL -> stale_input {stale_after * 1000:.0f} ms, "
          f"command = feedforward {(stamp_s(hold.header.stamp) - wall_kill) * 1000:.0f} ms")  # fmt: skip
    assert hold.feedforward == pytest.approx(TARGET, abs=1e-12)
    # stale_timeout 0.05 s + the controller's watchdog period (25 ms) + scheduling
    assert stale_after <= 0.2
    # the motor keeps running on the feedforward (the stepper's watchdog stays fed)
    assert not any(t > t_kill and not m.enabled for t, m in rig.stepper)
    rig.run_until(lambda: est.restarts >= 1 and est.alive() and est.pid != pid, 10.0, "the estimator respawn")
    rig.until_tracking(t_hold, 30.0, "the loop back on target after the estimator respawn")


# --- hostile input --------------------------------------------------------------------------
HUGE = 1e300
FAR = 10**6  # s: far-future / far-past stamps
INT_LIMITS = {"int8": (-(2**7), 2**7 - 1), "int16": (-(2**15), 2**15 - 1), "int32": (-(2**31), 2**31 - 1),
              "int64": (-(2**63), 2**63 - 1), "uint8": (0, 2**8 - 1), "uint16": (0, 2**16 - 1),
              "uint32": (0, 2**32 - 1), "uint64": (0, 2**64 - 1), "byte": (0, 255), "char": (0, 255)}  # fmt: skip
FLOAT_MAX = {"double": 1.7e308, "float": 3.4e38}
# /rig/sim/power_stage: a latched Bool (no number or stamp to corrupt; its one sample reaches
# only a latched subscriber), the simulated power stage's input, which false cuts (fail-safe)
SKIP_TOPICS = {"/parameter_events", "/clock", "/rosout", "/rig/sim/power_stage"}
RECOVERY = 20.0  # s: the loop is back on target this long after the hostile messages stop


def _scalar(kind: str, variant: str, old: Any) -> Any:
    """The hostile value of one scalar field (unchanged where the variant does not apply)."""
    if kind in FLOAT_MAX:
        big = min(HUGE, FLOAT_MAX[kind])
        return {"nan": math.nan, "inf": math.inf, "huge": big, "negative": -big}.get(variant, old)
    if kind in INT_LIMITS:
        lo, hi = INT_LIMITS[kind]
        return {"huge": hi, "negative": lo}.get(variant, old)
    return old


def hostile(msg: Any, variant: str, now: int) -> Any:
    """A copy of ``msg`` with every numeric field set to the variant's value (nan, inf, huge,
    negative), or every stamp moved far into the future or past (far_future, far_past)."""
    import copy

    from builtin_interfaces.msg import Time

    out = copy.deepcopy(msg)

    def walk(m: Any) -> None:
        for name, kind in m.get_fields_and_field_types().items():
            v = getattr(m, name)
            if isinstance(v, Time):
                if variant in ("far_future", "far_past"):
                    setattr(m, name, Time(sec=now + (FAR if variant == "far_future" else -FAR), nanosec=0))
                continue
            if hasattr(v, "get_fields_and_field_types"):
                walk(v)
            elif kind.startswith("sequence<") or kind.endswith("]"):
                inner = kind.split("<", 1)[1].rstrip(">").split(",")[0] if kind.startswith("sequence<") \
                    else kind.split("[", 1)[0]  # fmt: skip
                items = list(v)
                if items and hasattr(items[0], "get_fields_and_field_types"):
                    for it in items:
                        walk(it)
                elif inner in FLOAT_MAX or inner in INT_LIMITS:
                    setattr(m, name, [_scalar(inner, variant, x) for x in items])
            else:
                setattr(m, name, _scalar(kind, variant, v))

    walk(out)
    return out


def test_hostile_input_on_every_input_topic_every_node_survives_and_the_loop_recovers(rig) -> None:
    """Every node of the running graph (discovered), every topic it subscribes: a real message
    of that topic with every number NaN, inf, huge, hugely negative, or every stamp far in the
    future or the past, three of each, then a burst of far-future ones. Every node survives
    without a respawn, its drops are counted on /diagnostics, the stepper driver's output never
    exceeds its max_speed, and the loop is back on target within RECOVERY s."""
    from mts_nodes.framework import interface_class as get_message

    rig.until_tracking(time.monotonic(), 30.0, "the loop on target before the hostile input")
    n = rig.runner.node
    me = n.get_name()

    def graph_node(name: str) -> bool:  # a node of the graph, not a companion or this probe
        try:
            rig.proc(name)
        except KeyError:
            return False
        return name != me

    nodes = sorted(
        {name for name, ns in n.get_node_names_and_namespaces() if ns == "/rig" and graph_node(name)}
    )
    assert {"sim_plant", "stepper_driver", "fuzzy_controller", "line_velocity_estimator"} <= set(nodes), nodes
    inputs: dict[str, set[str]] = {}
    types: dict[str, str] = {}
    for name in nodes:
        for topic, tys in n.get_subscriber_names_and_types_by_node(name, "/rig"):
            if topic not in SKIP_TOPICS:
                inputs.setdefault(topic, set()).add(name)
                types[topic] = tys[0]
    assert "/rig/feed/speed_command" in inputs and "/rig/sim/line_edges" in inputs, inputs
    # one real message of each topic as the template (the graph is running: all have traffic)
    templates: dict[str, Any] = {}
    subs = [n.create_subscription(get_message(types[t]), t, lambda m, t=t: templates.__setitem__(t, m), SAMPLE_QOS)
            for t in inputs]  # fmt: skip
    rig.run_until(lambda: set(templates) == set(inputs), 10.0, f"a message on each of {sorted(inputs)}")
    for sub in subs:
        n.destroy_subscription(sub)

    def drops() -> dict[str, int]:
        last: dict[str, int] = {}
        for _, st in rig.diag:
            name = st.name.rsplit("/", 1)[-1]
            if name in nodes:
                last[name] = sum(int(v.value) for v in st.values if v.key.startswith("dropped."))
        return last

    before = drops()
    pids = {name: rig.proc(name).pid for name in nodes}
    restarts = {name: rig.proc(name).restarts for name in nodes}
    pubs = {t: n.create_publisher(get_message(types[t]), t, SAMPLE_QOS) for t in inputs}
    rig.run_until(lambda: all(p.get_subscription_count() >= len(inputs[t]) for t, p in pubs.items()), 10.0,
                  "the hostile publishers matched")  # fmt: skip
    t_start = time.monotonic()
    for variant in ("nan", "inf", "huge", "negative", "far_future", "far_past"):
        for t, pub in pubs.items():
            msg = hostile(templates[t], variant, int(time.time()))
            for _ in range(3):
                pub.publish(msg)
        slice_end = time.monotonic() + 0.1
        rig.runner.run(lambda: time.monotonic() > slice_end, period=0.005)  # noqa: B023
    for t, pub in pubs.items():  # the burst
        msg = hostile(templates[t], "far_future", int(time.time()))
        for _ in range(300):
            pub.publish(msg)
    t_end = time.monotonic()
    for pub in pubs.values():
        n.destroy_publisher(pub)

    try:
        rig.until_tracking(
            t_end, RECOVERY, f"the loop back on target within {RECOVERY} s of the hostile input"
        )
    except AssertionError:
        recent = [m for t, m in rig.ctl if t > time.monotonic() - 1.0]
        reasons = sorted({(m.stale_input, round(m.error, 3), round(m.command, 4)) for m in recent})[:20]
        status = {st.name: (st.level[0], st.message) for _, st in rig.diag[-200:]}
        raise AssertionError(f"not back on target: controller (stale, error, command) {reasons}; "
                             f"diagnostics {status}") from None  # fmt: skip
    t_back = time.monotonic()
    rate_max = 0.3 / (2 * math.pi * 0.010 / 3200)  # stepper_driver max_speed 0.3 m/s, microsteps/s
    ours = {HUGE, -HUGE, math.inf, -math.inf}
    driver = [
        m for t, m in rig.stepper if t >= t_start and not math.isnan(m.step_rate) and m.step_rate not in ours
    ]
    assert driver and max(abs(m.step_rate) for m in driver) <= rate_max * (1 + 1e-9), (
        "the motor exceeded max_speed"
    )
    # (a node's diagnostics come at 1 Hz, and on a loaded machine late: 5 s ran out once with
    # the slip monitor's status not yet in)
    rig.run_until(lambda: all(drops().get(k, 0) > before.get(k, 0) for k in nodes), 20.0,
                  "every node to count the hostile messages it dropped")  # fmt: skip
    for name in nodes:
        proc = rig.proc(name)
        assert proc.alive() and proc.pid == pids[name] and proc.restarts == restarts[name], (
            f"{name} did not survive"
        )
    print(f"hostile input to {len(nodes)} nodes on {len(inputs)} topics ({sorted(inputs)}): "
          f"{sum(drops().values()) - sum(before.values())} drops counted; loop back on target "
          f"{t_back - t_end:.1f} s after (budget {RECOVERY} s)")  # fmt: skip


def stamp_s(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def _decoded(it):
    for item in it:
        yield item[0], item[1], item[2], item[-1]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q", "-s"]))
