"""line_velocity_estimator: line-sensor edges to sheet/state (mts_interfaces/SheetState).

Backends (parameter ``backend``):

* ``sim``: subscribes sim/line_edges (LineEdgeArray, one per plant sample, possibly empty),
  feeds its edges in order to the core estimator and answers each array with exactly one
  sheet/state stamped with the array's header stamp: the state at that instant,
  extrapolated=false if an edge of the array was accepted. This is the fixed-rate output the
  lockstep controller syncs on (docs/graph.md).
* ``gpio``: GPIO character-device edge events with kernel timestamps (libgpiod v2 bindings,
  reader thread); publishes a sheet/state at every accepted edge (stamped with the edge's
  kernel time) and, at ``rate``, an extrapolated one stamped with the node clock.

The core is mts_core.estimation (``method``: a Kalman filter on LUT positions, the paper's
counted lines, or ``fused``: the driven roller's encoder, rollers/surface_speeds' driven_angle,
fitted to the line edges; see docs/estimator.md).
Dropped edges (non-finite or backwards timestamps, bounces, spurious edges) are counted and
reported as WARN on /diagnostics. Before the core sees them, stamps are checked against the
node's clock (framework.InputGate: STAMP_HORIZON behind, AHEAD_HORIZON ahead on the wall clock):
an edge array stamped off the clock is dropped unanswered (``far_edge_array_stamp``), an edge
off the clock or off its array's stamp by more than those is dropped (``far_edge_stamp``), so one far-future edge cannot make every
later edge of its sensor look "backwards" (the core's lost_timeout then ends a sheet whose
edges stop).

A lifecycle node (framework.SensorDriver): configure reads the table, builds the core and, on
the rig, opens the GPIO lines; activate subscribes (or starts the reader timer); deactivate
stops answering; cleanup closes the lines. ``autostart`` (default true: the node runs as soon
as it starts, as it always has; a failed configure stops start-up with exit status 2 and the
reason) does the first two.

The line table is checked against the sheet it reads (mts_core.estimation.tablecheck: the
spacing irregularity of the lines read, a fingerprint, against the table's): /diagnostics
``line_table`` says whether it matches; a table that does not match the sheet is a WARN and a
logged warning naming the table (a sheet read through another sheet's table is off by a few
tenths of a per cent of speed, which nothing else would show).

An estimator started (or respawned) with a sheet already under the sensors cannot know which
line it sees: it reports the sheet present at quality 0.1 (no measurement for the
controller, which holds its command) until the next sheet, and says so on /diagnostics (WARN,
``joined_sheets``).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from mts_core.estimation.counting import (
    COUNTING_SETTINGS,
    FILTER_FIELDS,
    FUSED_FIELDS,
    METHODS,
    CountingConfig,
    make_estimator,
)
from mts_core.estimation.estimator import Estimate, EstimatorConfig, uncalibrated
from mts_core.estimation.fused import FusedConfig
from mts_core.estimation.lut import LineTable, LutError, load_lut
from mts_core.estimation.stage import EstimatorStage
from mts_core.estimation.tablecheck import MATCH, MISMATCH
from mts_core.lines import FIRST_LINE, LINE_THICKNESS, N_LINES, NOMINAL_PITCH

from mts_interfaces.msg import LineEdgeArray, RollerSpeeds, SheetState
from mts_nodes.framework import (
    AHEAD_HORIZON,
    ERROR,
    OK,
    SAMPLE_QOS,
    STAMP_HORIZON,
    STATE_QOS,
    WARN,
    InputGate,
    Param,
    ParameterError,
    SensorDriver,
    autostart_param,
    clock_seconds,
    params_of,
    run,
    sec_to_stamp,
    stamp_to_sec,
)

BACKENDS = ("sim", "gpio")
# the estimator's settings the node exposes as parameters (FILTER_FIELDS, COUNTING_SETTINGS,
# FUSED_FIELDS) are the core's (mts_core.estimation.counting.estimator_settings), their
# defaults, units, ranges and meanings from its fields (changeable while running)

HELD_MAX = 50  # roller samples held for their edges at most (then edges are not coming)
# a method or fused setting changed: a new core (it reads the next sheet from its first edge)
CORE_PARAMS = frozenset({"method", "count_window", "count_filter", *FUSED_FIELDS})

PARAMS = [
    Param("lut_file", "", "look-up table CSV (line_index,position_m[,trailing_m]); empty = nominal uniform pitch",
          read_only=True),
    Param("line_thickness", LINE_THICKNESS, "m, line thickness for a table without trailing_m", lo=1e-6, hi=0.01,
          read_only=True),
    Param("backend", "sim", "edge source", choices=BACKENDS, read_only=True),
    autostart_param(True),
    Param("gpio_chip", "/dev/gpiochip0", "gpio: GPIO character device", read_only=True),
    Param("gpio_lines", [17, 27], "gpio: line offsets of sensor 0 and sensor 1", read_only=True),
    Param("gpio_dark_high", True, "gpio: sensor output is high over a dark line", read_only=True),
    Param("rate", 500.0, "Hz, fixed-rate sheet/state output (gpio backend)", lo=1.0, hi=10000.0, read_only=True),
    Param("method", "kalman", "velocity computation: kalman (edge timestamps into a Kalman filter), counting "
          "(the paper's: lines counted over count_window, low-passed) or fused (the driven roller's encoder, "
          "rollers/surface_speeds' driven_angle, fitted to the line edges; docs/estimator.md)", choices=METHODS),
    *[Param(d.name, d.default, d.description, lo=d.lo, hi=d.hi) for d in COUNTING_SETTINGS],
    *params_of(EstimatorConfig, FILTER_FIELDS),
    *params_of(FusedConfig, FUSED_FIELDS),
    Param("direction_from_rollers", True, "the driving roller's direction (rollers/surface_speeds) decides "
          "whether an overdue edge is the sheet turning back (Estimator.set_direction)"),
]  # fmt: skip


class LineVelocityEstimator(SensorDriver):
    def __init__(self) -> None:
        super().__init__("line_velocity_estimator", PARAMS, hardware_id="line_sensors")
        self.estimator_stage: EstimatorStage | None = None  # the core's per-sample job around the estimator
        self._nominal = False
        self._reported: dict[str, int] = {}
        self._joined_seen = 0  # the current core's joined_sheets already reported
        self._joined_total = 0  # those of the cores replaced (time reset, method change)
        self._joined_open = False
        self._table_seen: Any = None  # the table check's verdict last reported
        self._table_warned = False  # a mismatch is reported (WARN) until a sheet matches
        self._table_text = ""
        self._table_mismatches = 0  # those of the cores replaced
        # the sim path's pairing of a sample's edges with the encoders before it (method fused)
        self._edges_t = -float("inf")  # s, the last sample answered
        self._encoder_t = -float("inf")  # s, the latest encoder sample read
        self._pending: tuple[float, list[tuple[float, int, bool]], Any] | None = None
        self._held: list[RollerSpeeds] = []  # roller samples waiting for their sample's edges
        self._last_header = -float("inf")
        self._clock_gate = InputGate(self.diag, "nonfinite_edge_stamp", "backwards_edge_array",
                                     far="far_edge_array_stamp", clock=self.get_clock())  # fmt: skip
        self.pub = self.create_lifecycle_publisher(SheetState, "sheet/state", STATE_QOS)
        self.gpio: Any = None
        self._rollers: Any = None  # the rollers/surface_speeds subscription while active
        self.diag.set(OK, "unconfigured")

    # --- lifecycle -------------------------------------------------------------------------
    sim_input = (LineEdgeArray, "sim/line_edges")
    open_errors = (ParameterError, ValueError)

    def _open(self) -> str:
        p = self.params
        self._reset_pairing()
        table, source = self._load_table(p["lut_file"], p["line_thickness"])
        self._nominal = not p["lut_file"]
        # a table loaded again: its check starts over
        self._table_warned, self._table_seen, self._table_mismatches = False, None, 0
        self.est = self._make(self._config(table, p.values), p.values)
        if p["backend"] == "gpio":
            from mts_core.estimation.gpio import GpioEdgeSource

            lines = [int(x) for x in p["gpio_lines"]]
            try:
                self.gpio = GpioEdgeSource(p["gpio_chip"], lines, dark_high=p["gpio_dark_high"])
            except Exception as e:  # no chip, no permission, no gpiod
                raise ParameterError(f"cannot open {p['gpio_chip']} lines {lines}: {e}") from e
        self.diag.kv["lut"] = source
        self._reported = {}
        self.get_logger().info(f"estimating from {p['backend']} edges, table: {source}")
        return "line_sensors"

    def _on_activate(self) -> None:
        """sim/line_edges (sim) or the GPIO reader's timer at ``rate`` (gpio), and the rollers."""
        self._rollers = self.create_subscription(RollerSpeeds, "rollers/surface_speeds", self._on_rollers,
                                                 SAMPLE_QOS)  # fmt: skip
        self._status()

    def _status(self) -> None:
        """The node's level and message from its conditions, the worst first: the GPIO
        reader stopped (ERROR); the table does not match the sheet, a sheet joined part-way,
        no table (WARN); else OK. One place, so that one condition's end does not clear
        another's report."""
        gpio_error = self.gpio.error if self.gpio is not None else None
        if gpio_error is not None:
            self.diag.set(ERROR, f"GPIO reader stopped: {gpio_error}")
        elif self._table_warned:
            self.diag.set(WARN, self._table_text)
        elif self._joined_open:
            self.diag.set(WARN, "joined a sheet already under the sensors: line index unknown, "
                                "quality 0.1 until the next sheet")  # fmt: skip
        elif self._nominal:
            self.diag.set(WARN, "no look-up table: nominal pitch")
        else:
            self.diag.set(OK, "ok")

    def _stop(self, reason: str = "inactive") -> None:
        super()._stop(reason)
        if self._rollers is not None:
            self.destroy_subscription(self._rollers)
            self._rollers = None

    def _close_devices(self) -> None:
        self._reset_pairing()
        self.safe_stop()
        self.est = None

    # --- configuration -------------------------------------------------------------------
    def _load_table(self, path: str, thickness: float) -> tuple[LineTable, str]:
        if not path:
            self.get_logger().warning(
                "lut_file is empty: using the nominal uniform pitch; velocity errors of a few % follow "
                "the printer's uneven spacing (build a table with `mts calibrate lut`)"
            )
            return LineTable.uniform(N_LINES, NOMINAL_PITCH, FIRST_LINE, thickness), "nominal uniform pitch"
        try:
            return load_lut(path, thickness=thickness), str(Path(path).resolve())
        except LutError as e:
            raise ParameterError(f"lut_file: {e}") from e

    def _config(self, table: LineTable, values: dict[str, Any]) -> EstimatorConfig:
        return self._floor(EstimatorConfig(table=table, **{f: values[f] for f in FILTER_FIELDS}))

    def _floor(self, config: EstimatorConfig) -> EstimatorConfig:
        """Without a table (nominal pitch): the core's ``uncalibrated`` position noise."""
        return uncalibrated(config) if self._nominal else config

    @staticmethod
    def _make(config: EstimatorConfig, values: dict[str, Any]) -> Any:
        counting = CountingConfig(window=values["count_window"], filter_time=values["count_filter"])
        fused = FusedConfig(**{f: values[f] for f in FUSED_FIELDS})
        return make_estimator(config, values["method"], counting, fused)

    def _on_change(self, changes: dict[str, Any]) -> str | None:
        if self.est is None:  # unconfigured: configure reads the parameters
            return None
        fields = {k: v for k, v in changes.items() if k in FILTER_FIELDS}
        try:
            config = self._floor(replace(self.est.config, **fields))
            if changes.keys() & CORE_PARAMS:
                # a new method starts from no sheet: it reads the next sheet from its first edge
                self._replace_core(self._make(config, {**self.params.values, **changes}))
            elif fields:
                self.est.config = config
        except ValueError as e:
            return str(e)
        return None

    # --- edges ---------------------------------------------------------------------------
    @property
    def est(self) -> Any:
        """The estimator (None unconfigured), inside its stage (mts_core.estimation.stage)."""
        return None if self.estimator_stage is None else self.estimator_stage.est

    @est.setter
    def est(self, value: Any) -> None:
        self.estimator_stage = None if value is None else EstimatorStage(value)

    def _on_rollers(self, msg: RollerSpeeds) -> None:
        """On the sim backend a roller sample newer than the last sample answered waits for
        that sample's edges (the core loop reads a sample's edges, then its encoders; on two
        topics they may come the other way round); then :meth:`_take_rollers`."""
        t = stamp_to_sec(msg.header.stamp)
        if self._pending is not None and t > self._edges_t:
            # the encoder sample the pending edges waited for was skipped (this one is newer):
            # answer them with what has come, then this sample in its turn
            self.diag.count("encoder_sample_late")
            pending, self._pending = self._pending, None
            self._answer(*pending)
        if self.params["backend"] == "sim" and t > self._edges_t:
            self._held.append(msg)
            if len(self._held) > HELD_MAX:  # no edges are coming: do not wait for them
                self.diag.count("roller_sample_unpaired")
                self._take_rollers(self._held.pop(0))
            return
        self._take_rollers(msg)

    def _take_rollers(self, msg: RollerSpeeds) -> None:
        """The direction hint (the stage's on_rollers) and the driven shaft's angle, the fused
        method's fast channel (on_encoder; the line-only methods ignore it). An angle that is
        not finite is dropped and counted."""
        stage = self.estimator_stage
        if stage is None:
            return
        stage.direction_from_rollers = bool(self.params["direction_from_rollers"])
        stage.on_rollers(msg.driving)
        angle = float(msg.driven_angle)
        t = stamp_to_sec(msg.header.stamp)
        self._encoder_t = max(self._encoder_t, t)  # read, even when its angle is not usable
        if not math.isfinite(angle):
            self.diag.count("nonfinite_driven_angle")
        else:
            driving = float(msg.driving_angle)
            if not math.isfinite(driving):  # (the fused fit leaves its harmonic out)
                self.diag.count("nonfinite_driving_angle")
            stage.on_encoder(t, angle, float(msg.driven) / self.params["roller_radius"], driving)
        if self._pending is not None and self._encoder_t >= self._edges_t:
            pending, self._pending = self._pending, None
            self._answer(*pending)

    def _reset_pairing(self) -> None:
        """Forget the sim path's pairing: nothing held, no sample answered (a new core, a
        cleanup: an old run's held sample must not reach the next run's core)."""
        self._edges_t = self._encoder_t = -float("inf")
        self._pending = None
        self._held = []

    def _replace_core(self, est: Any) -> None:
        self._reset_pairing()
        self._joined_total += self._joined_seen
        self._joined_seen = 0
        check = self.estimator_stage.table_check if self.estimator_stage is not None else None
        if check is not None:
            self._table_mismatches += check.mismatches
        self._table_seen = None
        self.est = est
        self._reported = {}

    def _count_drops(self) -> None:
        for k, v in self.est.counts.items():
            d = v - self._reported.get(k, 0)
            if d > 0:
                self.diag.count(k, d)
        self._reported = dict(self.est.counts)
        self.diag.kv["edges_accepted"] = self.est.edges_accepted
        self.diag.kv["edges_rejected"] = self.est.edges_rejected
        self.diag.kv["sheet_present"] = self.est.present
        joined = getattr(self.est, "joined_sheets", 0)
        if joined > self._joined_seen:
            self._joined_open = True
            self._status()
        elif self._joined_open and not self.est.present:
            self._joined_open = False
            self._status()
        self._joined_seen = joined
        self.diag.kv["joined_sheets"] = self._joined_total + joined
        self._report_table()

    def _report_table(self) -> None:
        """The line table's check (the stage's table_check) on /diagnostics, at once when its
        verdict changes (a few times a sheet): ``line_table``; a mismatch once as a WARN and a
        logged warning, cleared by a sheet that matches."""
        stage = self.estimator_stage
        if stage is None or stage.table_check is None:
            return
        check = stage.table_check
        v = check.verdict
        if v is self._table_seen:
            return
        self._table_seen = v
        self.diag.kv["line_table"] = v.describe()  # this sheet's
        self.diag.kv["line_table_run"] = check.summary().describe()  # every sheet's: a mismatch stays
        self.diag.kv["line_table_mismatches"] = self._table_mismatches + check.mismatches
        if v.verdict == MISMATCH and not self._table_warned:
            self._table_warned = True
            self._table_text = f"line table {self.diag.kv.get('lut', '')} {v.describe()}"
            self.get_logger().warning(self._table_text)
            self._status()
        elif v.verdict == MATCH and self._table_warned:
            self._table_warned = False
            self._status()
        # published now, not at the next period: a lockstep run is over in a few wall seconds,
        # and its bag (the run's summary) must hold the verdict the sheet gave
        self.diag.publish()

    def _on_sim(self, msg: LineEdgeArray) -> None:
        t_k = stamp_to_sec(msg.header.stamp)
        if self._clock_gate.off_clock(t_k):
            self.diag.count(self._clock_gate.far)
            return
        if t_k < self._last_header - 1.0:
            # the simulation restarted (or a bag looped): start over
            self.diag.count("time_reset")
            self._replace_core(self._make(self.est.config, self.params.values))
        self._last_header = t_k
        edges = []
        for e in msg.edges:
            te = stamp_to_sec(e.stamp)
            # an edge lies within its array's sample (one sender, one clock, on sim time as in
            # real time): not ahead of the array's stamp by more than AHEAD_HORIZON, nor
            # behind it by more than the horizon, nor off the node's clock
            if te - t_k > AHEAD_HORIZON or t_k - te > STAMP_HORIZON or self._clock_gate.off_clock(te):
                self.diag.count("far_edge_stamp")
                continue
            edges.append((te, int(e.sensor), bool(e.rising)))
        if self.estimator_stage is None:  # cleaned up under a message in flight
            return
        if self._pending is not None:  # the encoder sample it waited for never came
            self.diag.count("encoder_sample_late")
            pending, self._pending = self._pending, None
            self._answer(*pending)
        if self.params["method"] == "fused" and self._encoder_t < self._edges_t:
            # the fused estimate of sample k reads the encoders of sample k - 1, in the graph as
            # in the core loop: held until their message (it comes after the plant's edges of
            # k - 1, on another topic, so it may come after these) has been read
            self._pending = (t_k, edges, msg.header.stamp)
            return
        self._answer(t_k, edges, msg.header.stamp)

    def _answer(self, t_k: float, edges: list[tuple[float, int, bool]], stamp: Any) -> None:
        """One sample's edges through the stage, and its sheet/state."""
        if self.estimator_stage is None:
            return
        self._edges_t = t_k
        self.pub.publish(self._msg(self.estimator_stage.on_sample(t_k, edges), stamp))
        self._count_drops()
        while self._held and stamp_to_sec(self._held[0].header.stamp) <= t_k:
            self._take_rollers(self._held.pop(0))

    def _on_poll(self) -> None:
        if self.gpio.error is not None or self.diag.level == ERROR:
            self._status()
        lost = self.gpio.state.lost - self._reported.get("_gpio_lost", 0)
        if lost > 0:
            self.diag.count("kernel_buffer_overflow", lost)
            self._reported["_gpio_lost"] = self.gpio.state.lost
        stage = self.estimator_stage
        if stage is None:  # cleaned up under a poll in flight
            return
        for t, sensor, rising in self.gpio.drain():
            if self._clock_gate.off_clock(t):
                self.diag.count("far_edge_stamp")
                continue
            e = stage.on_edge(t, sensor, rising)
            if e is not None:
                self.pub.publish(self._msg(e, sec_to_stamp(e.t)))
        now = self.get_clock().now()
        self.pub.publish(self._msg(stage.predict(clock_seconds(now)), now.to_msg()))
        lost_key = self._reported.get("_gpio_lost", 0)
        self._count_drops()
        self._reported["_gpio_lost"] = lost_key

    @staticmethod
    def _msg(e: Estimate, stamp: Any) -> SheetState:
        m = SheetState()
        m.header.stamp = stamp
        m.position = float(e.position)
        m.velocity = float(e.velocity)
        m.acceleration = float(e.acceleration)
        m.skew = float(e.skew)
        m.sheet_present = bool(e.sheet_present)
        m.quality = float(e.quality)
        m.extrapolated = bool(e.extrapolated)
        m.line_index = int(e.line_index)
        m.edges_accepted = int(e.edges_accepted)
        m.edges_rejected = int(e.edges_rejected)
        return m

    def safe_stop(self) -> None:
        if self.gpio is not None:
            self.gpio.close()
            self.gpio = None


def main(args: list[str] | None = None) -> int:
    return run(LineVelocityEstimator, args)


if __name__ == "__main__":
    raise SystemExit(main())
