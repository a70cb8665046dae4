"""sim_plant: the simulated rig at the device level (mts_core.plant.Plant behind topics).

Subscribes sim/stepper (mts_interfaces/StepperOutput: the drive's step rate and enable) and
sim/power_stage (std_msgs/Bool, latched: the power-stage supervisor's hold on the drive).
Publishes, per sample period: sim/encoders (EncoderCounts, x4 uint32 counters "driving",
"driven"), sim/line_edges (LineEdgeArray, every sample, even empty), sim/truth (PlantTruth), and
sim/load_cells (LoadCellRaw "left", "right", HX711 counts, at the ADC's 80 Hz). Service
sim/feed_sheet (std_srvs/Trigger) feeds a new sheet (refused while one is in the nip or on its
way to it). Topic semantics: docs/graph.md.

Modes:
* lockstep (``lockstep: true``): the plant publishes /clock = t_k and then its samples, all
  stamped t_k, and advances to t_{k+1} as soon as a StepperOutput with command_stamp >= t_k
  arrives (the work is done in the subscription callback: no polling). It starts when the
  first StepperOutput arrives. If none answers within ``lockstep_timeout`` wall seconds it
  advances with the last output, counts a stall and reports it on /diagnostics (WARN).
* real time (``lockstep: false``, ``realtime: true``): a wall timer at ``sample_period``
  advances the plant by exactly the wall time elapsed since the last tick, with the latest
  StepperOutput, so the plant's time stays the wall clock's: a tick that comes late (the
  process descheduled) integrates the whole interval in steps of at most two periods and
  publishes their edges together (``late_ticks`` on /diagnostics), one that comes sooner than
  a quarter period after the last waits for the next. (Clamping the step instead lost the
  late interval: every later edge stamp jumped by it, a stall the sheet never had, which the
  estimator read as a stop.) Stamps: wall clock.
* free running (``lockstep: false``, ``realtime: false``): as fast as possible on /clock with
  the latest StepperOutput (open-loop sweeps).

Loop latency: for the first StepperOutput answering each sample (its command_stamp is the
sample's stamp), the plant notes how long after the sample it arrived: in real time, the wall
time since the sample's stamp; in lockstep, the wall time since the sample was published. Its
p50, p99 and max over the last ``latency_window`` s of samples are on /diagnostics
(``loop_latency_*_ms``): the time from a device sample to the actuation it causes, measured
where the hardware would feel it.

The drive's power stage keeps its last output, as the rig's does: a drive whose driver died
or hung goes on at its last step rate (the PWM peripheral keeps pulsing). Only
sim/power_stage false (from the power_stage supervisor, when the driver's heartbeat stops or
its process exits) cuts it, until true again; ``power_stage_cuts`` on /diagnostics counts
them. (The plant used to take a drive silent for 0.5 s as disabled, which hid from every
simulated test that nothing outside the driver stopped the rig's motor.)

A sim/stepper step rate beyond ``max_full_step_rate`` is clamped and counted, a microstep
setting that is not a power of two in 1..256 dropped and counted.

Plant parameters, precedence: a node parameter set explicitly (``-p``, a params file, the
launch file's arguments) > plant.yaml (``config_file``) > the code's defaults. The node
parameters that mirror plant.yaml (FILE_PARAMS: normal_force, mu_roller, mu_guide, grammage,
sheet_model, contact_law, sheet_skew) take the file's value as their default, so what the
node reports is what the plant uses. See PARAMS for units.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

from mts_core.analysis.latency import LatencyWindow
from mts_core.data import data_file
from mts_core.devices.stepper import valid_microsteps
from mts_core.plant import Plant, PlantSample, load_plant_config
from mts_core.scenarios import SCENARIOS, PlantEvents, scenario
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from mts_interfaces.msg import EncoderCounts, LineEdge, LineEdgeArray, LoadCellRaw, PlantTruth, StepperOutput
from mts_nodes.framework import (
    LATCHED_QOS,
    OK,
    SAMPLE_QOS,
    WARN,
    Diagnostics,
    InputGate,
    Mirror,
    Param,
    ParameterError,
    Parameters,
    clock_seconds,
    run,
    sec_to_stamp,
    stamp_to_sec,
)


def default_config_file() -> str:
    """The plant.yaml mts_core ships (mts_core.data)."""
    return str(data_file("plant.yaml"))


# the core's PlantTruth mirrors the message, field by field
TRUTH = Mirror(PlantTruth)

PARAMS = [
    Param("normal_force", 0.7, "N, total nip normal force (three roller pairs)", lo=0.0, hi=100.0),
    Param("mu_roller", 0.44, "1, friction coefficient rollers on paper, driving and driven (mu1 = mu2)",
          lo=0.0, hi=2.0, read_only=True),
    Param("mu_guide", 0.20, "1, friction coefficient paper on the guide (mu3)", lo=0.0, hi=2.0, read_only=True),
    Param("grammage", 80.0, "g/m^2, sheet grammage W", lo=1.0, hi=2000.0, read_only=True),
    Param("sheet_model", "rigid", "sheet model", choices=("rigid", "flexible"), read_only=True),
    Param("scenario", "constant", "the run's scenario (mts_core.scenarios): paper grade, further sheets, force "
          "changes and a downstream pair's force, at their simulated times", choices=tuple(SCENARIOS),
          read_only=True),
    Param("profile", "ideal", "plant profile: ideal, or testbed (the paper's rig: DAQ-sampled line sensors, "
          "run-out, spring-loaded adjuster, encoder drag; plant.yaml section testbed)",
          choices=("ideal", "testbed"), read_only=True),
    Param("contact_law", "creep", "nip contact law: creep (micro-slip) or the paper's Coulomb sgn()",
          choices=("creep", "coulomb"), read_only=True),
    Param("sheet_skew", 0.0, "rad, sheet yaw seen by the two line sensors", lo=-0.5, hi=0.5, read_only=True),
    Param("seed", 0, "1, random seed: line pattern and device noise", lo=0, hi=2**31 - 1, read_only=True),
    Param("plant_backend", "python", "the plant step's build (mts_core.plant.kernel): python, the reference "
          "run by the interpreter (no start-up cost; a graph's sample costs DDS's ~1 ms, the step 25 us), "
          "numba (compiled, 5 us a step, ~0.3 s to load at start) or auto (numba when it imports)",
          choices=("auto", "numba", "python"), read_only=True),
    Param("sample_period", 0.002, "s, device sample period (= control period)", lo=1e-4, hi=0.1, read_only=True),
    Param("lockstep", False, "true: advance one period per answered sample, publish /clock", read_only=True),
    Param("clock_period", 0.0, "s of sim time between /clock messages (0 = every sample); the nodes' "
          "logic runs on the samples' stamps, /clock only drives their timers and log times", lo=0.0, hi=1.0),
    Param("start_on_request", False, "lockstep: hold the first step until sim/start is called "
          "(the runner calls it once the recorder has subscribed to every topic)", read_only=True),
    # 10 s, not less: lockstep has no real-time duty, and on a loaded machine the first sample
    # crossing a graph of a process per node took over 2 s (a stall, so a run that was no
    # longer deterministic); the timeout is only there so a hung node cannot hang the run
    Param("lockstep_timeout", 10.0, "s (wall), lockstep: advance anyway after this long, counting a stall",
          lo=0.01, hi=600.0),
    Param("realtime", True, "without lockstep: true = integrate in real time, false = as fast as possible",
          read_only=True),
    Param("config_file", "", "path of plant.yaml ('' = the one mts_core ships, mts_core/data/plant.yaml)", read_only=True),
    Param("autofeed", False, "feed a sheet at start", read_only=True),
    Param("max_full_step_rate", 7500.0, "full steps/s, fastest step rate the simulated drive follows: a faster "
          "sim/stepper rate is clamped to it and counted (step_rate_clamped); 5 x the pull-out corner, where "
          "the pull-out torque is below 1/5 of the holding torque", lo=1.0, hi=1e5),
    Param("latency_window", 10.0, "s of samples over which the loop latency on /diagnostics is taken",
          lo=0.01, hi=3600.0, read_only=True),
]  # fmt: skip


# node parameter -> (plant.yaml fields it sets, factor from the parameter's unit to the file's)
FILE_PARAMS: dict[str, tuple[tuple[str, ...], float | None]] = {
    "normal_force": (("contact.normal_force",), 1.0),
    "mu_roller": (("contact.mu_driving", "contact.mu_driven"), 1.0),
    "mu_guide": (("guide.mu",), 1.0),
    "grammage": (("sheet.grammage",), 1e-3),  # g/m^2 -> kg/m^2
    "sheet_model": (("sheet.model",), None),
    "contact_law": (("contact.law",), None),
    "sheet_skew": (("line_sensors.sheet_skew",), 1.0),
    "profile": (("profile",), None),
}


def _field(cfg: Any, dotted: str) -> Any:
    if "." not in dotted:  # a top-level key (profile)
        return getattr(cfg, dotted)
    section, key = dotted.split(".")
    return getattr(getattr(cfg, section), key)


def file_params(cfg: Any, given: dict[str, Any]) -> tuple[list[Param], dict[str, Any]]:
    """PARAMS with the plant.yaml values of FILE_PARAMS as defaults, and the overrides of
    the explicitly ``given`` ones (dotted plant config names -> SI values)."""
    params = []
    for p in PARAMS:
        if p.name in FILE_PARAMS:
            fields, scale = FILE_PARAMS[p.name]
            v = _field(cfg, fields[0])
            p = dataclasses.replace(p, default=v if scale is None else round(float(v) / scale, 12))
        params.append(p)
    overrides: dict[str, Any] = {}
    for name, (fields, scale) in FILE_PARAMS.items():
        if name in given:
            for f in fields:
                overrides[f] = given[name] if scale is None else float(given[name]) * scale
    return params, overrides


class SimPlant(Node):
    """The plant node; see the module docstring."""

    def __init__(self) -> None:
        super().__init__("sim_plant")
        # explicitly set parameters (-p, params file) win over plant.yaml, which wins over
        # the code's defaults
        given = {k: v.value for k, v in self._parameter_overrides.items()}
        path = str(given.get("config_file") or "") or default_config_file()
        try:
            base = load_plant_config(path or None)
        except ValueError as e:
            raise ParameterError(f"sim_plant: {e}") from e
        params, _ = file_params(base, {})
        self.params = Parameters(self, params, on_change=self._on_change)
        p = self.params
        _, overrides = file_params(base, {k: p[k] for k in FILE_PARAMS if k in given})
        sc = scenario(p["scenario"])
        overrides.update(sc.plant)  # the scenario's paper grade, over the file and the parameters
        try:
            cfg = base.with_overrides(overrides)
        except ValueError as e:
            raise ParameterError(f"sim_plant: {e}") from e
        self.plant = Plant(cfg, seed=p["seed"], backend=p["plant_backend"])
        self.events = PlantEvents(sc)
        self.dt = float(p["sample_period"])
        self.lockstep = bool(p["lockstep"])
        self.config_path = path
        self.diag = Diagnostics(self, hardware_id="sim_plant", refresh=self._kv)
        self.pub_enc = self.create_publisher(EncoderCounts, "sim/encoders", SAMPLE_QOS)
        self.pub_lc = self.create_publisher(LoadCellRaw, "sim/load_cells", SAMPLE_QOS)
        self.pub_edges = self.create_publisher(LineEdgeArray, "sim/line_edges", SAMPLE_QOS)
        self.pub_truth = self.create_publisher(PlantTruth, "sim/truth", SAMPLE_QOS)
        self.pub_clock = self.create_publisher(ClockMsg, "/clock", SAMPLE_QOS) if self._on_clock() else None
        self.create_subscription(StepperOutput, "sim/stepper", self._on_stepper, SAMPLE_QOS)
        self.power_stage = True  # the supervisor's hold: false cuts the drive whatever it outputs
        self.power_stage_cuts = 0
        self.create_subscription(Bool, "sim/power_stage", self._on_power_stage, LATCHED_QOS)
        self.create_service(Trigger, "sim/feed_sheet", self._on_feed)
        self.create_service(Trigger, "sim/start", self._on_start)
        self.released = not bool(p["start_on_request"])
        self._last_clock = -math.inf
        self.seen_output = False
        self.step_rate = 0.0
        self.enabled = False
        self.last_stamp = -math.inf  # command_stamp of the newest StepperOutput
        self.started = False  # lockstep: the plant advances once the loop has answered
        # not finite, off the plant's own time by more than STAMP_HORIZON (a far-future
        # command_stamp would make every later output "backwards"), going backwards
        self._gate = InputGate(self.diag, "stepper_not_finite", "stepper_stamp_backwards",
                               far="stepper_stamp_off_clock", resync="stepper_stamp_resync",
                               clock=lambda: self._now() if self.started or not self.lockstep else 0.0)  # fmt: skip
        self.stalls = 0
        self.samples = 0
        self.last_sample_stamp = 0.0  # s, the stamp of the newest sample published
        self.waiting_since = time.monotonic()
        self.latency = LatencyWindow(min(1_000_000, max(1, round(p["latency_window"] / self.dt))))
        self._latency_stamp = -math.inf  # newest sample stamp whose answer was timed
        self._wall0 = time.monotonic()
        self._ros0 = clock_seconds(self.get_clock().now())
        self._last_tick = None  # type: float | None
        self._late_ticks = 0
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.lockstep:
            self.create_timer(min(0.05, p["lockstep_timeout"] / 4.0), self._watchdog, clock=steady)
        elif p["realtime"]:
            self.create_timer(self.dt, self._tick_realtime, clock=steady)
        else:
            self.create_timer(0.0, self._tick_free, clock=steady)
        if p["autofeed"]:
            self.plant.feed_sheet()
        self.get_logger().info(
            f"plant: {cfg.profile} profile, {cfg.sheet.model} sheet, {cfg.contact.law} nip, N = {cfg.contact.normal_force} N, "
            f"period {self.dt * 1e3:g} ms, {'lockstep' if self.lockstep else 'real time' if p['realtime'] else 'free'}"
            f", config {path or '(defaults)'}"
        )

    def _on_clock(self) -> bool:
        return self.lockstep or not self.params["realtime"]

    # --- parameters / services -----------------------------------------------------------
    def _on_change(self, changes: dict[str, Any]) -> str | None:
        if "normal_force" in changes:
            try:
                self.plant.set_normal_force(float(changes["normal_force"]))
            except ValueError as e:
                return str(e)
        return None

    def _on_feed(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        pl = self.plant
        if pl.sheet_present and pl.s < pl.config.sheet.length:
            # one sheet at a time: a new one would replace the sheet the rollers are driving
            where = "in the nip" if pl.sheet_in_nip else "on its way to the nip"
            resp.success = False
            resp.message = (f"sheet {pl.sheet_id} is {where} (trailing edge {pl.config.sheet.length - pl.s:.3f} m "
                            f"before the nip line): feed the next one once it is through")  # fmt: skip
            return resp
        sid = self.plant.feed_sheet()
        resp.success = True
        resp.message = f"sheet {sid} fed at t = {self.plant.t:.3f} s"
        return resp

    def _on_start(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        already = self.released
        self.released = True
        if self.lockstep and not self.started and self.seen_output:
            self.started = True
            self._advance()
        resp.success = True
        resp.message = "already running" if already else f"released at t = {self.plant.t:.3f} s"
        return resp

    # --- inputs --------------------------------------------------------------------------
    def _now(self) -> float:
        """s, the time the samples are stamped with now (sim time on /clock, else wall)."""
        return self.plant.t if self._on_clock() else self._ros0 + (time.monotonic() - self._wall0)

    def _on_stepper(self, msg: StepperOutput) -> None:
        rate = float(msg.step_rate)
        stamp = stamp_to_sec(msg.command_stamp)
        if stamp == 0.0 and self._gate.last_t == -math.inf and math.isfinite(rate):
            pass  # the drive's output before its first command (holding): no stamp yet
        elif not self._gate.accept(stamp, rate):
            return
        # the drive counts microsteps of its own setting; the plant's field is in plant microsteps
        micro = int(msg.microsteps) or self.plant.config.motor.microsteps
        if not valid_microsteps(micro):
            self.diag.count("bad_microsteps")
            return
        rate = rate * self.plant.config.motor.microsteps / micro
        # a step rate no motor follows is clamped: the plant's cost per step grows with it
        limit = self.params["max_full_step_rate"] * self.plant.config.motor.microsteps
        if abs(rate) > limit:
            self.diag.count("step_rate_clamped")
            rate = math.copysign(limit, rate)
        self.step_rate = rate
        self.enabled = bool(msg.enabled)
        self.last_stamp = stamp
        now = time.monotonic()
        self.seen_output = True
        if stamp > self._latency_stamp and stamp > 0.0:
            # the first output answering a sample: the loop's latency, where the rig feels it
            if not self.lockstep:
                self._latency_stamp = stamp
                self.latency.add(self._ros0 + (now - self._wall0) - stamp)
            elif self.started and abs(stamp - self.plant.t) < 1e-9:
                self._latency_stamp = stamp
                self.latency.add(now - self.waiting_since)
        if not self.lockstep:
            return
        if not self.started:
            if self.released:
                self.started = True
                self._advance()
        elif stamp >= self.plant.t - 1e-9:
            self._advance()

    def _on_power_stage(self, msg: Bool) -> None:
        on = bool(msg.data)
        if self.power_stage and not on:
            self.power_stage_cuts += 1
        self.power_stage = on

    @property
    def drive_enabled(self) -> bool:
        """The drive's last output is on and the power stage lets it through."""
        return self.enabled and self.power_stage

    # --- stepping ------------------------------------------------------------------------
    def _watchdog(self) -> None:
        if not self.started:
            return
        if time.monotonic() - self.waiting_since > self.params["lockstep_timeout"]:
            self.stalls += 1
            self.diag.set(WARN, f"lockstep stall: no sim/stepper answering t = {self.plant.t:.3f} s "
                                f"within {self.params['lockstep_timeout']} s ({self.stalls} stalls)")  # fmt: skip
            self._advance()

    def _tick_realtime(self) -> None:
        now = time.monotonic()
        elapsed = self.dt if self._last_tick is None else now - self._last_tick
        if elapsed < 0.25 * self.dt:
            return  # a timer catching up: the next tick integrates this interval too
        self._last_tick = now
        enabled = self.drive_enabled
        f_sheet = self.events.apply(self.plant)
        n = max(1, math.ceil(elapsed / (2.0 * self.dt) - 1e-9))
        rate = self.step_rate if enabled else 0.0
        sample = self.plant.step(rate, enabled, elapsed / n, sheet_force=f_sheet)
        if n > 1:  # late: the rest of the interval, the edges of all of it in one sample
            edges, cells = list(sample.line_edges), (sample.load_cells, sample.load_cell_t)
            for _ in range(n - 1):
                sample = self.plant.step(rate, enabled, elapsed / n, sheet_force=f_sheet)
                edges += sample.line_edges
                if sample.load_cells is not None:
                    cells = (sample.load_cells, sample.load_cell_t)
            sample = dataclasses.replace(sample, line_edges=edges, load_cells=cells[0], load_cell_t=cells[1])
            self._late_ticks += 1
            self.diag.kv["late_ticks"] = self._late_ticks
        self._publish(sample, self._ros0 + (now - self._wall0))

    def _tick_free(self) -> None:
        self._advance()

    def _advance(self) -> None:
        f_sheet = self.events.apply(self.plant)
        sample = self.plant.step(self.step_rate, self.drive_enabled, self.dt, sheet_force=f_sheet)
        self.waiting_since = time.monotonic()
        self._publish(sample, sample.t)

    def _publish(self, sample: PlantSample, t: float) -> None:
        """Publish /clock (lockstep, free) and the sample, stamped ``t`` (s)."""
        stamp = sec_to_stamp(t)
        off = t - sample.t
        if self.pub_clock is not None and t - self._last_clock >= self.params["clock_period"] - 1e-12:
            self._last_clock = t
            self.pub_clock.publish(ClockMsg(clock=stamp))
        # what the control loop waits for goes first (edges -> estimator is its longer branch)
        edges = LineEdgeArray()
        edges.header.stamp = stamp
        edges.edges = [
            LineEdge(stamp=sec_to_stamp(te + off), sensor=i, rising=r) for te, i, r in sample.line_edges
        ]
        self.pub_edges.publish(edges)
        enc = EncoderCounts()
        enc.header.stamp = stamp
        enc.name = ["driving", "driven"]
        enc.count = list(sample.encoder_counts)
        self.pub_enc.publish(enc)
        if sample.load_cells is not None and sample.load_cell_t is not None:
            lc = LoadCellRaw()
            lc.header.stamp = sec_to_stamp(sample.load_cell_t + off)
            lc.name = ["left", "right"]
            lc.adc_counts = list(sample.load_cells)
            self.pub_lc.publish(lc)
        self.pub_truth.publish(TRUTH(sample.truth, stamp))
        self.samples += 1
        self.last_sample_stamp = t

    def _kv(self) -> dict[str, Any]:
        return {
            "sim_time": f"{self.plant.t:.4f}",
            "samples": self.samples,
            # the stamp of sample number `samples`: with it, counts of what was published
            # between two statuses can be matched exactly against what a bag holds
            "last_sample_stamp": f"{self.last_sample_stamp:.9f}",
            "mode": "lockstep" if self.lockstep else ("realtime" if self.params["realtime"] else "free"),
            "lockstep_stalls": self.stalls,
            "power_stage": "on" if self.power_stage else "off",
            "power_stage_cuts": self.power_stage_cuts,
            "sheet_id": self.plant.sheet_id,
            "lost_steps": self.plant.lost_steps,
            "real_time_factor": f"{self.plant.t / max(time.monotonic() - self._wall0, 1e-9):.2f}",
            **{f"loop_latency_{k}_ms": f"{v * 1e3:.3f}" for k, v in self.latency.stats().items()},
            "loop_latency_samples": self.latency.count,
            "config_file": self.config_path,
            "normal_force": self.plant.normal_force,
            "mu_driving": self.plant.config.contact.mu_driving,
            "grammage": self.plant.config.sheet.grammage,
        }

    def safe_stop(self) -> None:
        self.diag.set(OK, "stopped")
        self.diag.publish()


def main(args: list[str] | None = None) -> int:
    return run(SimPlant, args)


if __name__ == "__main__":
    raise SystemExit(main())
