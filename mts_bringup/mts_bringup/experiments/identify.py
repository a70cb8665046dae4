"""``mts identify record|fit``: fit the simulator to a rig from the rig's own bags.

``record`` runs the identification protocol (mts_core.identification.protocol: the rollers
alone, open-loop sheets over a force x speed grid, speed steps, coast-downs) and writes it as
one rosbag2 MCAP bag, each segment marked on ``identify/segment`` (mts_interfaces/Segment).
On the simulated rig (``--plant FILE``, default the shipped test-bed profile) it runs
unattended, lockstep; with ``--rig`` the operator sets each force with the position adjuster
(the load cells' reading shown, confirmed within ``--force-tolerance``) and feeds each sheet.

``fit`` reads one or more such bags (only the rig's topics: encoders, load cells, line
sensors, the speed command and the markers) and writes DIR/plant.yaml (a complete test-bed
plant config, each fitted value with its 95 % interval and source in a comment, the intervals
also in its ``uncertainty:`` section), DIR/fit.csv, DIR/report.html and DIR/validation.csv
(the twin replaying each bag's own commands, NRMSE on held-out segments). docs/identification.md.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from mts_bringup.errors import RunFailed, UsageError
from mts_bringup.experiments.common import Progress, sheet_table, started_graph, verb_domain
from mts_bringup.experiments.options import (
    Options,
)
from mts_bringup.outputs import run_dir

FORCE_LIMITS = (0.05, 5.0)  # N, a protocol's force levels
SPEED_LIMITS = (0.005, 0.25)  # m/s, a protocol's roller speeds (the driver's max_speed is 0.3)
MARKER_TOPIC = "identify/segment"
TAIL_TRAVEL = (
    0.02  # m of travel from the line sensors losing the sheet to its tail past the nip (14 mm + margin)
)


# -- record ---------------------------------------------------------------------------------
class Operator:
    """The person at the rig: sets a force with the position adjuster until the load cells
    read it (confirmed at the terminal) and feeds a sheet when asked. A test stands a scripted
    one in (the simulated plant's parameters and services as the hands)."""

    def __init__(self, ask: Any = input) -> None:
        self.ask = ask

    def set_force(self, runner: Any, force: float, tolerance: float) -> float:
        """N, the load cells' reading once it holds within ``tolerance`` of ``force``."""
        from mts_bringup.experiments.rigio import confirm_force

        return confirm_force(runner, force, tolerance, ask=self.ask)

    def feed(self, index: int, total: int, seg: Any) -> None:
        print(f"  segment {index + 1}/{total}: feed a sheet now ({seg.speed * 1e3:.0f} mm/s, {seg.force:.2f} N)",
              flush=True)  # fmt: skip


class Orchestrator:
    """Runs a protocol on a started graph from the runner's node: sets each segment's force
    (sim: sim_plant's normal_force; rig: the operator, with the load cells' reading) and speed
    (the open-loop controller's target), feeds the sheets (sim: sim/feed_sheet; rig: the
    operator), cuts the drive for a coast-down (the driver's e-stop, then enable), and marks
    each segment's start on identify/segment, stamped on the graph's clock."""

    def __init__(self, runner: Any, protocol: list[Any], rig: bool, force_tolerance: float = 0.02,
                 operator: Operator | None = None, progress: Progress | None = None) -> None:  # fmt: skip
        from mts_nodes.framework import SAMPLE_QOS, stamp_to_sec
        from rcl_interfaces.srv import SetParameters
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_srvs.srv import SetBool, Trigger

        from mts_interfaces.msg import Segment, SheetState
        from mts_interfaces.srv import SetTargetSpeed

        self.runner, self.protocol, self.rig = runner, protocol, rig
        self.tolerance, self.operator, self.progress = force_tolerance, operator or Operator(), progress
        node = runner.node
        ns = f"/{runner.graph.namespace}"
        self.ns = ns
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(100, 2 * len(protocol)),
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)  # fmt: skip
        self.pub = node.create_publisher(Segment, f"{ns}/{MARKER_TOPIC}", qos)
        self._Segment = Segment
        self.now = math.nan  # s, the graph's clock: /clock in simulation, the sheet state's stamps on the rig
        self.present = False
        self.seen_sheet = False
        self.gone_at: float | None = None
        self.last_msg = time.monotonic()
        if rig:
            # the graph's clock and the sheet's passage from the line sensors' state
            node.create_subscription(SheetState, f"{ns}/sheet/state", self._on_sheet, SAMPLE_QOS)
        else:
            # simulated: /clock (the sheet segments are timed: the simulated sheet is through
            # within its nominal length)
            from rosgraph_msgs.msg import Clock

            node.create_subscription(Clock, "/clock", self._on_clock, 10)
        self._stamp_to_sec = stamp_to_sec
        self.target = node.create_client(SetTargetSpeed, f"{ns}/fuzzy_controller/set_target_speed")
        self.estop = node.create_client(Trigger, f"{ns}/stepper_driver/emergency_stop")
        self.enable = node.create_client(SetBool, f"{ns}/stepper_driver/enable")
        self.feed = node.create_client(Trigger, f"{ns}/sim/feed_sheet") if not rig else None
        self.params = node.create_client(SetParameters, f"{ns}/sim_plant/set_parameters") if not rig else None
        self._types = (SetTargetSpeed, Trigger, SetBool, SetParameters)
        self.index = -1
        self.t_start = math.nan
        self.pending: list[tuple[str, Any]] = []
        self.force_now = math.nan
        self.cut = False
        self.finished = False
        self.log: list[dict[str, Any]] = []

    # graph inputs
    def _on_clock(self, msg: Any) -> None:
        self.now = self._stamp_to_sec(msg.clock)
        self.last_msg = time.monotonic()

    def _on_sheet(self, msg: Any) -> None:
        t = self._stamp_to_sec(msg.header.stamp)
        if self.rig:
            self.now = t
            self.last_msg = time.monotonic()
        if msg.sheet_present:
            self.present, self.seen_sheet, self.gone_at = True, True, None
        elif self.present:
            self.present = False
            self.gone_at = t

    # actions
    def _call(self, what: str, client: Any, request: Any) -> None:
        if not client.wait_for_service(timeout_sec=10.0):
            raise RunFailed(f"{client.srv_name} is not available: is the graph up?")
        self.pending.append((what, client.call_async(request)))

    def _check_pending(self) -> None:
        keep = []
        for what, fut in self.pending:
            if not fut.done():
                keep.append((what, fut))
                continue
            res = fut.result()
            ok = getattr(res, "success", True)
            if hasattr(res, "results"):
                ok = all(r.successful for r in res.results)
            if not ok:
                reason = getattr(res, "message", "") or "; ".join(
                    r.reason for r in getattr(res, "results", [])
                )
                raise RunFailed(f"{what} was refused: {reason}")
        self.pending = keep

    def _set_force(self, force: float) -> float:
        if self.rig:
            return self.operator.set_force(self.runner, force, self.tolerance)
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue

        req = self._types[3].Request()
        req.parameters = [Parameter(name="normal_force",
                                    value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=force))]  # fmt: skip
        self._call(f"sim_plant normal_force = {force} N", self.params, req)
        return math.nan

    def _set_speed(self, speed: float) -> None:
        req = self._types[0].Request()
        req.speed = float(speed)
        self._call(f"target speed {speed} m/s", self.target, req)

    def _begin(self, i: int) -> None:
        seg = self.protocol[i]
        prev = self.protocol[i - 1] if i > 0 else None
        force_read = math.nan
        if prev is None or seg.force != prev.force:
            force_read = self._set_force(seg.force)
        if self.cut:
            req = self._types[2].Request()
            req.data = True
            self._call("enable the drive after the coast-down", self.enable, req)
            self.cut = False
        msg = self._Segment()
        msg.header.stamp = self._stamp(self.now)
        msg.kind, msg.index = seg.kind, i
        msg.normal_force, msg.force_read = float(seg.force), float(force_read)
        msg.speed, msg.speed_from, msg.seconds = float(seg.speed), float(seg.speed_from), float(seg.seconds)
        self.pub.publish(msg)
        if seg.kind == "coast":
            self._call("cut the drive (e-stop) for the coast-down", self.estop, self._types[1].Request())
            self.cut = True
        else:
            self._set_speed(seg.speed)
        if seg.kind == "sheet":
            self.seen_sheet, self.gone_at = False, None
            if self.rig:
                self.operator.feed(i, len(self.protocol), seg)
            else:
                assert self.feed is not None
                self._call("feed a sheet", self.feed, self._types[1].Request())
        self.index, self.t_start = i, self.now
        self.log.append({"index": i, "t": self.now, **asdict(seg), "force_read": force_read})

    def _stamp(self, t: float) -> Any:
        from mts_nodes.framework import ns_to_stamp

        return ns_to_stamp(int(round(t * 1e9)))

    def _segment_over(self) -> bool:
        seg = self.protocol[self.index]
        elapsed = self.now - self.t_start
        if seg.kind == "sheet":
            from mts_core.identification.protocol import SHEET_MARGIN_S

            # the line sensors lose the sheet at its last line, some 14 mm of travel before its
            # tail leaves the nip: wait for that at the segment's speed, then the margin
            if (
                self.gone_at is not None
                and self.now - self.gone_at >= SHEET_MARGIN_S + TAIL_TRAVEL / seg.speed
            ):
                return True
            # the simulated sheet is through within its nominal time; the operator may take longer
            return not self.rig and elapsed >= seg.seconds
        return elapsed >= seg.seconds

    def done(self) -> bool:
        """The runner's ``until``: advance the protocol; True when it has run (or failed)."""
        if self.runner.failed:
            return True
        self._check_pending()
        if not math.isfinite(self.now):
            return False
        if self.index < 0:
            # the first marker only once the recorder has its subscription (it is latched too)
            if self.pub.get_subscription_count() == 0:
                return False
            self._begin(0)
            return False
        if self._segment_over():
            if self.index + 1 >= len(self.protocol):
                self.finished = True
                return True
            self._begin(self.index + 1)
            if self.progress is not None:
                self.progress.update((self.index + 1) / len(self.protocol),
                                     f"{self.protocol[self.index].kind} t = {self.now:6.1f} s")  # fmt: skip
        return False


def run_protocol(out: Path, protocol: list[Any], graph: Any, rig: bool, domain: Any = None,
                 force_tolerance: float = 0.02, operator: Operator | None = None,
                 verbose: bool = False) -> Orchestrator:  # fmt: skip
    """Start ``graph`` recorded into ``out``, run ``protocol`` on it (the orchestrator in the
    runner's node), stop it motor first. ``rig``: forces and sheets are the ``operator``'s
    and the segments follow the line sensors (on a simulated graph too, for a scripted
    operator). RunFailed when a node dies, a call is refused, or the protocol stalls."""
    from mts_core.identification.protocol import protocol_seconds

    t_wall = time.monotonic()
    wall_limit = 600.0 + 4.0 * protocol_seconds(protocol) if operator is not None or not rig else math.inf
    bar = Progress("identify record")
    with started_graph(out, graph, domain, quiet=not verbose) as runner:
        orch = Orchestrator(runner, protocol, rig, force_tolerance, operator=operator, progress=bar)

        def until() -> bool:
            if time.monotonic() - t_wall > wall_limit:
                raise RunFailed(f"the protocol did not finish within {wall_limit:.0f} s of wall time "
                                f"(segment {orch.index + 1} of {len(protocol)})")  # fmt: skip
            if not rig and time.monotonic() - orch.last_msg > 30.0:
                raise RunFailed("the simulated graph stopped advancing (no /clock for 30 s)")
            return orch.done()

        runner.run(until, period=0.01)
    bar.done()
    return orch


def run(ns: Options) -> int:
    from mts_core.identification.protocol import default_protocol, protocol_seconds

    from mts_bringup.graph import load_graph

    try:
        protocol = default_protocol(ns.forces, ns.speeds)
    except ValueError as e:
        raise UsageError(str(e)) from None
    out = run_dir("identify", ns.out, ns.overwrite)
    first = protocol[0]
    args = {
        "controller": "open_loop",
        "target_speed": str(first.speed),
        "record": "true",
        "bag": str(out / "bag"),
    }
    overrides: dict[str, dict[str, Any]] = {}
    if not ns.rig:
        plant_file = ns.plant.record(out)
        args.update(normal_force=str(first.force), profile=ns.profile, seed=str(ns.seed),
                    plant_file=str(plant_file), lockstep="true", run_dir=str(out))  # fmt: skip
        # no sheet at start; /clock every 5 ms of simulated time (the nodes run on the
        # samples' stamps; the orchestrator's segment times need no finer clock)
        overrides["sim_plant"] = {"autofeed": False, "clock_period": 0.005}
        # the sheet's own line table, as a lab measures its sheets (graph.yaml's is seed 0's:
        # another seed's sheet read through it is mis-measured by a few tenths of a per cent,
        # which the slip, a few per cent, cannot afford)
        overrides["line_velocity_estimator"] = {"lut_file": str(sheet_table(out, ns.seed))}
    nominal = protocol_seconds(protocol)
    where = "the rig" if ns.rig else f"the simulated rig ({ns.profile} profile)"
    print(
        f"mts identify record: {len(protocol)} segments, {nominal:.0f} s nominal, on {where}; writing {out}"
    )
    (out / "protocol.json").write_text(
        json.dumps([asdict(s) for s in protocol], indent=1) + "\n", encoding="utf-8"
    )
    graph = load_graph("rig" if ns.rig else "sim", args, overrides)
    t_wall = time.monotonic()
    with verb_domain("identify record", ns.rig, out) as domain:
        orch = run_protocol(out, protocol, graph, ns.rig, domain, ns.force_tolerance, verbose=ns.verbose)
    (out / "segments.json").write_text(json.dumps(orch.log, indent=1) + "\n", encoding="utf-8")
    wall = time.monotonic() - t_wall
    print(
        f"recorded {len(orch.log)} segments, {orch.now:.1f} s of graph time in {wall:.1f} s wall: {out / 'bag'}"
    )
    print(f"next: mts identify fit {out} --out DIR")
    return 0
