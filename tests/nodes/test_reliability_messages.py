"""Bad input on the wire: NaN/inf values, counts out of range and time going
backwards, published to the real nodes (sim backends) over DDS.

For every node: good messages first (the node answers), then each kind of bad message three
times. Each bad message must be dropped (no answer to it where the node answers one-to-one;
no non-finite value on any output), counted under its reason, and reported on /diagnostics as
WARN with that count; a good message afterwards is answered again (the node kept running).

Every node runs in its own namespace (/bad_<node>) so all of them can start at once.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from mts_nodes.framework import SAMPLE_QOS  # noqa: E402

from mts_interfaces.msg import (  # noqa: E402
    ControllerState,
    EncoderCounts,
    LineEdge,
    LineEdgeArray,
    LoadCellRaw,
    PlantTruth,
    RollerSpeeds,
    SheetState,
    Slip,
    SpeedCommand,
    StepperOutput,
)
from tests.graph import probe_node, start_node, stop, wait_for  # noqa: E402

pytestmark = pytest.mark.graph

DT = 0.002  # s
# stamps run on this machine's clock (the nodes drop a stamp off their clock by more than
# common.STAMP_HORIZON): each message is stamped at least at the wall time it is sent
T0 = float(math.floor(time.time()))
FAR = 1e6  # s: a far-future / far-past stamp


def stamp(t: float) -> Time:
    sec = math.floor(t)
    return Time(sec=int(sec), nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)


def finite_fields(msg: Any, names: tuple[str, ...]) -> bool:
    return all(math.isfinite(float(getattr(msg, n))) for n in names)


# --- message factories: k is the index of the good message, so stamps increase -----------
def encoders(t: float, counts: tuple[int, int] = (0, 0)) -> EncoderCounts:
    m = EncoderCounts()
    m.header.stamp = stamp(t)
    m.name = ["driving", "driven"]
    m.count = list(counts)
    return m


def load_cells(t: float, counts: tuple[int, int] = (12000 + 2590, -8000 + 2590)) -> LoadCellRaw:
    m = LoadCellRaw()
    m.header.stamp = stamp(t)
    m.name = ["left", "right"]
    m.adc_counts = list(counts)
    return m


def command(t: float, speed: float = 0.06) -> SpeedCommand:
    m = SpeedCommand()
    m.header.stamp = stamp(t)
    m.speed = speed
    return m


def sheet(t: float, v: float = 0.06, a: float = 0.0, q: float = 1.0) -> SheetState:
    m = SheetState()
    m.header.stamp = stamp(t)
    m.velocity, m.acceleration, m.sheet_present, m.quality = v, a, True, q
    return m


def rollers(t: float, driving: float = 0.061, driven: float = 0.0605) -> RollerSpeeds:
    m = RollerSpeeds()
    m.header.stamp = stamp(t)
    m.driving, m.driven = driving, driven
    return m


def stepper(t: float, rate: float = 3000.0) -> StepperOutput:
    m = StepperOutput()
    m.header.stamp = stamp(t)
    m.command_stamp = stamp(t)
    m.step_rate, m.microsteps, m.enabled = rate, 16, True
    return m


def edges(t: float, items: list[tuple[float, int, bool]] | None = None) -> LineEdgeArray:
    m = LineEdgeArray()
    m.header.stamp = stamp(t)
    for te, s, r in items or []:
        e = LineEdge()
        e.stamp, e.sensor, e.rising = stamp(te), s, r
        m.edges.append(e)
    return m


@dataclass
class Case:
    exe: str
    params: dict[str, Any]
    inputs: dict[str, type]  # relative topic -> type
    good: Callable[[float], list[tuple[str, Any]]]  # t -> [(topic, msg)]
    bad: dict[str, tuple[Callable[[float], list[tuple[str, Any]]], str]]  # label -> (t -> msgs, count key)
    output: tuple[str, type, tuple[str, ...]]  # topic, type, float fields that must stay finite
    one_to_one: bool  # the node answers each good input message with one output (none to a bad one)
    # for a node that answers every message (the estimator: one sheet/state per edge array),
    # what its answer to a bad one must show
    bad_answer: Callable[[Any], bool] | None = None
    # the node publishes on its own at a rate (the stepper's output, the plant's samples): its
    # output never goes quiet, so there is nothing to settle on
    streams: bool = False

    @property
    def ns(self) -> str:
        return f"/bad_{self.exe}"


def _edge_good(t: float) -> list[tuple[str, Any]]:
    return [("sim/line_edges", edges(t, [(t - 0.001, 0, True)]))]


CASES = {
    "encoder_reader": Case(
        "encoder_reader", {"autostart": True},
        {"sim/encoders": EncoderCounts},
        lambda t: [("sim/encoders", encoders(t, (int(t * 1000) % 2**32, int(t * 1000) % 2**32)))],
        {
            "time going backwards": (lambda t: [("sim/encoders", encoders(t - 1.0))], "driving.time_backwards"),
            "unknown shaft names": (lambda t: [("sim/encoders", EncoderCounts(header=encoders(t).header,
                                    name=["a", "b"], count=[1, 2]))], "bad_names"),
            "far-future stamp": (lambda t: [("sim/encoders", encoders(t + FAR))], "far_stamp"),
        },
        ("rollers/surface_speeds", RollerSpeeds, ("driving", "driven")), True,
    ),
    "load_cell_reader": Case(
        "load_cell_reader", {"autostart": True},
        {"sim/load_cells": LoadCellRaw},
        lambda t: [("sim/load_cells", load_cells(t))],
        {
            "negative counts beyond 24 bits": (lambda t: [("sim/load_cells", load_cells(t, (-(2**23) - 5, 0)))],
                                               "left.out_of_range"),
            "counts beyond 24 bits": (lambda t: [("sim/load_cells", load_cells(t, (0, 2**23 + 5)))],
                                      "right.out_of_range"),
            "time going backwards": (lambda t: [("sim/load_cells", load_cells(t - 1.0))], "time_backwards"),
            "far-future stamp": (lambda t: [("sim/load_cells", load_cells(t + FAR))], "far_stamp"),
        },
        ("nip/force", None, ()), True,
    ),
    "stepper_driver": Case(
        "stepper_driver", {"autostart": True, "command_timeout": 5.0},
        {"feed/speed_command": SpeedCommand},
        lambda t: [("feed/speed_command", command(t))],
        {
            "NaN speed": (lambda t: [("feed/speed_command", command(t, math.nan))], "nonfinite_command"),
            "inf speed": (lambda t: [("feed/speed_command", command(t, math.inf))], "nonfinite_command"),
            "time going backwards": (lambda t: [("feed/speed_command", command(t - 1.0))],
                                     "command_stamp_backwards"),
            "far-future stamp": (lambda t: [("feed/speed_command", command(t + FAR))], "command_stamp_off_clock"),
            "far-past stamp": (lambda t: [("feed/speed_command", command(t - FAR))], "command_stamp_off_clock"),
        },
        ("sim/stepper", StepperOutput, ("step_rate",)), False, streams=True,
    ),
    "line_velocity_estimator": Case(
        "line_velocity_estimator", {},
        {"sim/line_edges": LineEdgeArray},
        _edge_good,
        {
            "edge time going backwards": (lambda t: [("sim/line_edges", edges(t, [(t - 0.5, 0, False)]))],
                                          "backwards_stamp"),
            "sensor index out of range": (lambda t: [("sim/line_edges", edges(t, [(t, 7, True)]))], "bad_sensor"),
            "far-future edge": (lambda t: [("sim/line_edges", edges(t, [(t + FAR, 0, False)]))], "far_edge_stamp"),
            "far-past edge": (lambda t: [("sim/line_edges", edges(t, [(t - FAR, 1, False)]))], "far_edge_stamp"),
        },
        ("sheet/state", SheetState, ("position", "velocity", "acceleration", "skew", "quality")), False,
        bad_answer=lambda m: m.extrapolated,  # no edge of the array was accepted
    ),
    "slip_monitor": Case(
        "slip_monitor", {},
        {"sheet/state": SheetState, "rollers/surface_speeds": RollerSpeeds},
        lambda t: [("rollers/surface_speeds", rollers(t)), ("sheet/state", sheet(t))],
        {
            "NaN sheet speed": (lambda t: [("sheet/state", sheet(t, math.nan))], "nonfinite_sheet_speed"),
            "NaN sheet quality": (lambda t: [("sheet/state", sheet(t, q=math.nan))], "nonfinite_sheet_quality"),
            "inf sheet quality": (lambda t: [("sheet/state", sheet(t, q=math.inf))], "nonfinite_sheet_quality"),
            "inf roller speed": (lambda t: [("rollers/surface_speeds", rollers(t, math.inf))],
                                 "nonfinite_roller_speed"),
            "sheet time going backwards": (lambda t: [("sheet/state", sheet(t - 1.0))], "backwards_sheet_stamp"),
            "far-future sheet stamp": (lambda t: [("sheet/state", sheet(t + FAR))], "far_sheet_stamp"),
            "far-past roller stamp": (lambda t: [("rollers/surface_speeds", rollers(t - FAR))], "far_roller_stamp"),
        },
        ("sheet/slip", Slip, ("roller_speed", "sheet_speed", "slip", "slip_percent")), True,
    ),
    "fuzzy_controller": Case(
        # no unsolicited outputs during the test's windows: long stale timeout and keep-alive
        "fuzzy_controller", {"controller": "fuzzy4", "stale_timeout": 5.0, "keepalive_period": 5.0},
        {"sheet/state": SheetState, "rollers/surface_speeds": RollerSpeeds},
        lambda t: [("rollers/surface_speeds", rollers(t)), ("sheet/state", sheet(t))],
        {
            "NaN sheet velocity": (lambda t: [("sheet/state", sheet(t, math.nan))], "nonfinite_sheet_state"),
            "NaN sheet quality": (lambda t: [("sheet/state", sheet(t, q=math.nan))], "nonfinite_sheet_quality"),
            "inf sheet quality": (lambda t: [("sheet/state", sheet(t, q=-math.inf))], "nonfinite_sheet_quality"),
            "inf sheet acceleration": (lambda t: [("sheet/state", sheet(t, 0.06, -math.inf))],
                                       "nonfinite_sheet_state"),
            "NaN roller speed": (lambda t: [("rollers/surface_speeds", rollers(t, 0.06, math.nan))],
                                 "nonfinite_roller_speed"),
            "sheet time going backwards": (lambda t: [("sheet/state", sheet(t - 1.0))], "backwards_sheet_stamp"),
            "far-future sheet stamp": (lambda t: [("sheet/state", sheet(t + FAR))], "far_sheet_stamp"),
            "far-past sheet stamp": (lambda t: [("sheet/state", sheet(t - FAR))], "far_sheet_stamp"),
        },
        ("controller/state", ControllerState, ("command", "trim", "error", "feedforward")), True,
    ),
    "sim_plant": Case(
        "sim_plant", {"autofeed": True},
        {"sim/stepper": StepperOutput},
        lambda t: [("sim/stepper", stepper(t))],
        {
            "NaN step rate": (lambda t: [("sim/stepper", stepper(t, math.nan))], "stepper_not_finite"),
            "inf step rate": (lambda t: [("sim/stepper", stepper(t, -math.inf))], "stepper_not_finite"),
            "command time going backwards": (lambda t: [("sim/stepper", stepper(t - 1.0))],
                                             "stepper_stamp_backwards"),
            "far-future command stamp": (lambda t: [("sim/stepper", stepper(t + FAR))], "stepper_stamp_off_clock"),
        },
        ("sim/truth", PlantTruth, ("sheet_position", "sheet_velocity", "driving_roller_speed", "slip")), False,
        streams=True,
    ),
}  # fmt: skip


@pytest.fixture(scope="module")
def probe():
    with probe_node("bad_message_probe", namespace="") as node:
        yield node


@pytest.fixture(scope="module")
def running(tmp_path_factory) -> dict[str, Any]:
    """All nodes at once, each in its own namespace; their logs for failures."""
    logs = tmp_path_factory.mktemp("bad_messages")
    procs = {}
    for name, c in CASES.items():
        procs[name] = start_node(c.exe, c.params, ns=c.ns, log=logs / f"{name}.log")
    yield {"procs": procs, "logs": logs}
    for p in procs.values():
        stop(p)


class Watch:
    def __init__(self, probe, case: Case) -> None:
        self.probe, self.case = probe, case
        self.out: list[Any] = []
        self.diag: list[Any] = []
        self.pubs = {
            t: probe.create_publisher(ty, f"{case.ns}/{t}", SAMPLE_QOS) for t, ty in case.inputs.items()
        }
        topic, ty, _ = case.output
        if ty is None:
            from geometry_msgs.msg import WrenchStamped

            ty = WrenchStamped
        self.subs = [
            probe.create_subscription(ty, f"{case.ns}/{topic}", self.out.append, SAMPLE_QOS),
            probe.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50),
        ]
        self.t = T0

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name == f"{self.case.ns}/{self.case.exe}":
                self.diag.append(s)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.probe, timeout_sec=0.005)

    def settle(self, quiet: float = 0.3, limit: float = 10.0) -> None:
        """Spin until no output has arrived for ``quiet`` s: every answer to what was sent
        is in, however loaded the machine. (A node that streams is only spun for ``quiet``.)"""
        if self.case.streams:
            self.spin(quiet)
            return
        end = time.monotonic() + limit
        n, since = len(self.out), time.monotonic()
        while time.monotonic() < end and time.monotonic() - since < quiet:
            rclpy.spin_once(self.probe, timeout_sec=0.005)
            if len(self.out) != n:
                n, since = len(self.out), time.monotonic()

    def send(self, msgs: list[tuple[str, Any]]) -> None:
        for topic, m in msgs:
            self.pubs[topic].publish(m)

    def tick(self) -> float:
        self.t = max(self.t + DT, time.time())
        return self.t

    def good(self) -> None:
        self.send(self.case.good(self.tick()))

    def close(self) -> None:
        for p in self.pubs.values():
            self.probe.destroy_publisher(p)
        for s in self.subs:
            self.probe.destroy_subscription(s)


def finite_outputs(case: Case, msgs: list[Any]) -> list[str]:
    topic, ty, names = case.output
    bad = []
    for m in msgs:
        if ty is None:
            vals = {"force.z": m.wrench.force.z}
        else:
            vals = {n: float(getattr(m, n)) for n in names}
        bad += [f"{topic}.{k} = {v}" for k, v in vals.items() if not math.isfinite(v)]
    return bad


@pytest.mark.parametrize("name", list(CASES))
def test_bad_messages_are_dropped_counted_and_reported_as_warn(probe, running, name: str) -> None:
    case = CASES[name]
    proc = running["procs"][name]
    w = Watch(probe, case)
    try:
        # the node answers good input (discovery done)
        end = time.monotonic() + 20.0
        while len(w.out) < 3:
            assert time.monotonic() < end, f"{name} never answered good input"
            assert proc.poll() is None, f"{name} exited with {proc.returncode}"
            w.good()
            w.spin(0.02)
        for _ in range(10):
            w.good()
            w.spin(0.005)
        w.settle()
        for label, (factory, _key) in case.bad.items():
            # the node has just accepted a fresh stamp when the burst goes out: a stamp "1 s
            # back" is then older than it however long the settling took on a loaded machine
            # (stamps follow the wall clock: after a slow settle, now - 1 s was newer than the
            # last good one, and the node rightly answered it)
            w.settle()
            n0 = len(w.out)
            w.good()
            wait_for(lambda n=n0: len(w.out) > n, 5.0, spin=lambda: w.spin(0.005),
                     what=f"{name} to answer good input before {label}")  # fmt: skip
            n_out = len(w.out)
            for _ in range(3):
                w.send(factory(w.tick()))
                w.spin(0.01)
            w.spin(0.15)
            if case.one_to_one:
                assert len(w.out) == n_out, f"{name} answered a bad message ({label})"
            if case.bad_answer is not None:
                answers = w.out[n_out:]
                assert len(answers) == 3 and all(case.bad_answer(m) for m in answers), (label, answers)
            # a good message is still answered
            n_out = len(w.out)
            wait_for(lambda n=n_out: len(w.out) > n, 5.0, spin=lambda: (w.good(), w.spin(0.02)),
                     what=f"{name} to answer good input after {label}")  # fmt: skip
        assert not finite_outputs(case, w.out), finite_outputs(case, w.out)

        keys = {key for _, key in case.bad.values()}
        expected = {key: 3 * sum(1 for _, k in case.bad.values() if k == key) for key in keys}

        def counted() -> bool:
            if not w.diag:
                return False
            kv = {v.key: v.value for v in w.diag[-1].values}
            return all(int(kv.get(f"dropped.{k}", "0")) >= n for k, n in expected.items())

        try:
            wait_for(counted, 5.0, spin=lambda: w.spin(0.05), what=f"{name} diagnostics to count every drop")
        except AssertionError:
            last = w.diag[-1] if w.diag else None
            raise AssertionError(f"expected drops {expected}, last status: "
                                 f"{last and [(v.key, v.value) for v in last.values]}") from None  # fmt: skip
        last = {v.key: int(v.value) for v in w.diag[-1].values if v.key.startswith("dropped.")}
        for k, n in expected.items():
            assert last[f"dropped.{k}"] == n, f"{k}: counted {last[f'dropped.{k}']}, sent {n}"
        # the status that first carried the drops is at least WARN
        first = next(s for s in w.diag if any(v.key.startswith("dropped.") for v in s.values))
        assert first.level[0] >= 1, f"{name} reported its drops at level {first.level[0]}: {first.message}"
        assert proc.poll() is None
    except BaseException:
        print(Path(running["logs"] / f"{name}.log").read_text(errors="replace")[-3000:])
        raise
    finally:
        w.close()
