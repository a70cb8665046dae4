"""Two hosts: the plant and the drivers on one "host", estimator, controller, slip
monitor and recorder on another, joined by one Ethernet link.

The hosts are two Linux network namespaces joined by a veth pair that the test makes itself
(needs root and iproute2; skipped with the reason otherwise). DDS runs over UDP only
(FASTDDS_BUILTIN_TRANSPORTS=UDPv4: shared memory would bypass the link), discovery on the
subnet with the peer named in ROS_STATIC_PEERS and a multicast route on the link.

* discovery across the link; the loop closes: line edges from host A reach the estimator on
  B, its sheet/state and the controller's commands come back to A, and the stepper runs on them;
* cutting the link (ip link set down) stops the motor within the driver's watchdog time
  (command_timeout 0.1 s + the ramp, <= 200 ms);
* restoring it brings the loop back (the stepper runs again on the controller's commands).

A probe node on host A prints what it sees as JSON lines (it shares A's view of DDS).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from tests.graph import node_executable, ros_args

# realtime: its assertions are wall-clock figures; `mts test` runs these alone, after the rest
pytestmark = [pytest.mark.graph, pytest.mark.realtime]

WATCHDOG_BUDGET = 0.200  # s


def _why_no_namespaces() -> str | None:
    if shutil.which("ip") is None:
        return "iproute2 ('ip') is not installed: cannot make network namespaces"
    if os.geteuid() != 0:
        return "network namespaces need root"
    name = f"mtsprobe{os.getpid()}"
    r = subprocess.run(["ip", "netns", "add", name], capture_output=True, text=True)
    if r.returncode != 0:
        return f"cannot create a network namespace here: {r.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", name], capture_output=True)
    return None


REASON = _why_no_namespaces()

PROBE = r"""
import json, sys, time
import rclpy
from mts_nodes.framework import SAMPLE_QOS
from mts_interfaces.msg import ControllerState, SheetState, StepperOutput
rclpy.init()
n = rclpy.create_node("two_host_probe", namespace="/rig")
last = {"en": None, "t": 0.0}
counts = {"sheet": 0, "ctl": 0}
def out(**kw):
    sys.stdout.write(json.dumps(kw) + "\n"); sys.stdout.flush()
def on_step(m):
    st = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
    now = time.time()
    if m.enabled != last["en"] or now - last["t"] > 0.05 or m.step_rate == 0.0:
        out(k="step", stamp=st, wall=now, enabled=bool(m.enabled), rate=float(m.step_rate))
        last["en"], last["t"] = m.enabled, now
def on_sheet(m):
    counts["sheet"] += 1
def on_ctl(m):
    counts["ctl"] += 1
    if counts["ctl"] % 50 == 1:
        out(k="ctl", wall=time.time(), stale=bool(m.stale_input), error=float(m.error), command=float(m.command),
            sheet=counts["sheet"], n=counts["ctl"])
n.create_subscription(StepperOutput, "sim/stepper", on_step, SAMPLE_QOS)
n.create_subscription(SheetState, "sheet/state", on_sheet, SAMPLE_QOS)
n.create_subscription(ControllerState, "controller/state", on_ctl, SAMPLE_QOS)
out(k="ready", wall=time.time())
while rclpy.ok():
    rclpy.spin_once(n, timeout_sec=0.05)
"""


def ip(*args: str, check: bool = True) -> None:
    r = subprocess.run(["ip", *args], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {r.stderr.strip()}")


class Hosts:
    """Two namespaces A and B and a veth link between them, removed by close()."""

    def __init__(self) -> None:
        tag = f"{os.getpid() % 100000}"
        self.a, self.b = f"mtsA{tag}", f"mtsB{tag}"
        self.va, self.vb = f"mva{tag}", f"mvb{tag}"
        octet = os.getpid() % 250 + 1
        self.ip_a, self.ip_b = f"10.231.{octet}.1", f"10.231.{octet}.2"
        ip("netns", "add", self.a)
        ip("netns", "add", self.b)
        ip("link", "add", self.va, "type", "veth", "peer", "name", self.vb)
        ip("link", "set", self.va, "netns", self.a)
        ip("link", "set", self.vb, "netns", self.b)
        for ns, dev, addr in ((self.a, self.va, self.ip_a), (self.b, self.vb, self.ip_b)):
            ip("-n", ns, "link", "set", "lo", "up")
            ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
        self.up()

    def up(self) -> None:
        for ns, dev in ((self.a, self.va), (self.b, self.vb)):
            ip("-n", ns, "link", "set", dev, "up")
            ip("-n", ns, "route", "replace", "224.0.0.0/4", "dev", dev)

    def cut(self) -> None:
        ip("-n", self.a, "link", "set", self.va, "down")

    def close(self) -> None:
        for ns in (self.a, self.b):
            ip("netns", "del", ns, check=False)  # deletes the veth with it


def env_for(peer: str) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env["ROS_STATIC_PEERS"] = peer
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"  # no shared memory across the "hosts"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def start_in(ns: str, peer: str, exe: str, params: dict[str, Any], log: Path) -> subprocess.Popen[bytes]:
    cmd = [
        "ip",
        "netns",
        "exec",
        ns,
        sys.executable,
        str(node_executable("mts_nodes", exe)),
        *ros_args(params),
    ]
    return subprocess.Popen(cmd, stdout=open(log, "wb"), stderr=subprocess.STDOUT, env=env_for(peer),
                            start_new_session=True)  # fmt: skip


class Probe:
    def __init__(self, ns: str, peer: str) -> None:
        cmd = ["ip", "netns", "exec", ns, sys.executable, "-c", PROBE]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env_for(peer),
                                     start_new_session=True)  # fmt: skip
        self.lines: list[dict[str, Any]] = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for raw in iter(self.proc.stdout.readline, b""):
            try:
                self.lines.append(json.loads(raw))
            except ValueError:
                pass

    def wait(self, pred, timeout: float, what: str) -> dict[str, Any]:
        end = time.monotonic() + timeout
        seen = 0
        while time.monotonic() < end:
            while seen < len(self.lines):
                line = self.lines[seen]
                seen += 1
                if pred(line):
                    return line
            time.sleep(0.01)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}; last: {self.lines[-5:]}")


def stop_all(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


@pytest.mark.skipif(REASON is not None, reason=REASON or "")
def test_loop_across_two_hosts_stops_on_a_cut_link_and_recovers(tmp_path: Path) -> None:
    hosts = Hosts()
    procs: list[subprocess.Popen[bytes]] = []
    probe: Probe | None = None
    try:
        a, b = hosts.a, hosts.b
        pa, pb = hosts.ip_b, hosts.ip_a  # each side names the other as its static peer
        procs.append(start_in(a, pa, "sim_plant", {"autofeed": True}, tmp_path / "sim_plant.log"))
        procs.append(start_in(a, pa, "stepper_driver", {"autostart": True, "command_timeout": 0.1},
                              tmp_path / "stepper_driver.log"))  # fmt: skip
        procs.append(start_in(a, pa, "encoder_reader", {"autostart": True}, tmp_path / "encoder_reader.log"))
        procs.append(start_in(b, pb, "line_velocity_estimator", {}, tmp_path / "estimator.log"))
        procs.append(
            start_in(b, pb, "fuzzy_controller", {"controller": "fuzzy4"}, tmp_path / "controller.log")
        )
        procs.append(start_in(b, pb, "slip_monitor", {}, tmp_path / "slip_monitor.log"))
        procs.append(start_in(b, pb, "bag_recorder", {"output": str(tmp_path / "bag"), "all": True},
                              tmp_path / "recorder.log"))  # fmt: skip
        probe = Probe(a, pa)

        # discovery across the link, loop closed: the stepper on A runs on B's commands, and
        # B's sheet/state (answers to A's line edges) arrives back on A
        probe.wait(lambda x: x["k"] == "step" and x["enabled"] and x["rate"] > 0, 40.0,
                   "the stepper on host A running on commands from host B")  # fmt: skip
        probe.wait(lambda x: x["k"] == "ctl" and x["sheet"] > 100, 20.0,
                   "sheet/state and controller/state from host B seen on host A")  # fmt: skip
        time.sleep(0.5)

        # cut the link: the stepper's watchdog stops the motor
        t_cut = time.time()
        hosts.cut()
        off = probe.wait(lambda x: x["k"] == "step" and x["wall"] > t_cut and not x["enabled"], 3.0,
                         "the stepper disabled after the link was cut")  # fmt: skip
        latency = off["stamp"] - t_cut
        print(f"link cut -> stepper disabled: {latency * 1000:.0f} ms")
        assert latency <= WATCHDOG_BUDGET, f"motor stopped {latency * 1000:.0f} ms after the cut"
        time.sleep(1.0)
        assert all(
            not x["enabled"] for x in probe.lines if x["k"] == "step" and x["wall"] > off["wall"] + 0.05
        )

        # restore: the loop comes back
        t_up = time.time()
        hosts.up()
        back = probe.wait(lambda x: x["k"] == "step" and x["wall"] > t_up and x["enabled"] and x["rate"] > 0,
                          30.0, "the stepper running again after the link came back")  # fmt: skip
        print(f"link restored -> stepper running again: {back['wall'] - t_up:.2f} s")
        probe.wait(lambda x: x["k"] == "ctl" and x["wall"] > back["wall"], 10.0,
                   "controller/state from host B again")  # fmt: skip
        for p in procs:
            assert p.poll() is None, f"{p.args} exited with {p.returncode}"
    except BaseException:
        for log in sorted(tmp_path.glob("*.log")):
            print(f"--- {log.name}\n{log.read_text(errors='replace')[-1500:]}")
        raise
    finally:
        stop_all(procs + ([probe.proc] if probe else []))
        hosts.close()
