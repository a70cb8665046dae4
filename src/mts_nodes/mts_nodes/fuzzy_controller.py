"""fuzzy_controller: sheet/state + rollers/surface_speeds (+ nip/force) -> feed/speed_command, controller/state.

A thin adapter around :class:`mts_core.control.Controller` (laws fuzzy2, fuzzy4, pi,
open_loop; feedforward = target sheet speed, trim added, saturation and rate limit, stale
input, or a sheet/state whose quality is below ``min_quality`` (a lost or blinded line sensor),
holds the feedforward). Stamps are checked by framework.InputGate (off the node's clock, going
backwards, not finite). Timing (docs/graph.md):

* lockstep (``use_sim_time`` true): computes exactly once per sample, when it holds both
  sheet/state and rollers/surface_speeds with the same stamp, and stamps the command with it;
* real time: answers each sheet/state with the newest roller speeds, stamping the command
  with the sheet's stamp (the stamp of the sample it answers: sim_plant measures the loop's
  latency by it); a keepalive timer also publishes the (stale) feedforward, stamped now,
  whenever nothing was published for ``keepalive_period``, so the stepper driver's command
  watchdog stays fed while the node runs. A command is never stamped before the last one: a
  sheet/state stamped before the last command sent (the backlog of an estimator that was
  paused while the keepalives ran) is taken as the newest sheet sample but answered by no
  command (``late_sheet_state``). Answered, its old stamp made the driver drop it as
  "backwards" and trip its watchdog with the sheet in the nip.

Service ``~/set_target_speed`` (SetTargetSpeed; private: /<ns>/fuzzy_controller/set_target_speed)
sets the target; the parameter
``target_speed`` does the same. Bad values are refused with a reason, the old value kept.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from geometry_msgs.msg import WrenchStamped
from mts_core.control import Controller, ControllerConfig, ControlStep, RollerSample, SheetSample
from mts_core.control.config import NODE_SETTINGS
from mts_core.control.stage import ControllerStage
from mts_core.scenarios import SCENARIOS, Timeline, scenario
from rclpy.node import Node

from mts_interfaces.msg import ControllerState, RollerSpeeds, SheetState, SpeedCommand
from mts_interfaces.srv import SetTargetSpeed
from mts_nodes.framework import (
    COMMAND_QOS,
    OK,
    SAMPLE_QOS,
    STATE_QOS,
    WARN,
    Diagnostics,
    InputGate,
    Mirror,
    Param,
    ParameterError,
    Parameters,
    clock_seconds,
    params_of,
    run,
    stamp_to_ns,
    stamp_to_sec,
)

# the ControllerConfig settings the node exposes, default, unit, range and meaning from the
# config's fields; the safety limits only tighten at runtime (Param.safer)
CONFIG_PARAMS = NODE_SETTINGS  # mts_core.control.config: the settings exposed, one list
SAFER = {"stale_timeout": "lower", "max_speed": "lower", "min_quality": "higher"}

PARAMS = [
    *params_of(ControllerConfig, CONFIG_PARAMS, safer=SAFER),
    Param(
        "keepalive_period",
        0.02,
        "s (real time): with no input for this long a command is still sent "
        "(the feedforward once the input is stale), keeping the stepper's command watchdog fed",
        lo=0.001,
        hi=10.0,
        read_only=True,
    ),
    Param(
        "scenario",
        "constant",
        "the run's scenario (mts_core.scenarios): its target changes are applied at "
        "their simulated times (lockstep) or times since the first sample (real time)",
        choices=tuple(SCENARIOS),
        read_only=True,
    ),
]

_CFG_FIELDS = {f.name for f in dataclasses.fields(ControllerConfig)}
# ControlStep mirrors ControllerState: every field of the message but its header
STATE = Mirror(ControllerState)


class FuzzyController(Node):
    def __init__(self) -> None:
        super().__init__("fuzzy_controller")
        self._built = False  # the controller exists (a parameter change before it is taken as given)
        self.params = Parameters(self, PARAMS, on_change=self._on_change)
        self.diag = Diagnostics(self)
        try:
            self.ctl = Controller(self._config(self.params.values))
            self._built = True
        except (ValueError, OSError) as e:
            raise ParameterError(f"fuzzy_controller: {e}") from None
        self.lockstep = bool(self.get_parameter("use_sim_time").value)
        sc = scenario(self.params["scenario"], self.params["target_speed"])
        # the per-sample job (mts_core.control.stage): scenario targets, the law, the late rule
        self.control_stage = ControllerStage(
            self.ctl, Timeline(list(sc.targets)), 0.0 if self.lockstep else None
        )
        self._sheet: SheetSample | None = None
        self._rollers: RollerSample | None = None
        self._pending_sheet: dict[int, SheetSample] = {}
        self._pending_rollers: dict[int, RollerSample] = {}
        clock = self.get_clock()
        self._sheet_gate = InputGate(self.diag, "nonfinite_sheet_state", "backwards_sheet_stamp", clock=clock)
        self._roller_gate = InputGate(
            self.diag, "nonfinite_roller_speed", "backwards_roller_stamp", clock=clock
        )
        self._force_gate = InputGate(self.diag, "nonfinite_nip_force", "backwards_force_stamp", clock=clock)
        self._last_publish_wall = 0.0
        self.cmd_pub = self.create_publisher(SpeedCommand, "feed/speed_command", COMMAND_QOS)
        self.state_pub = self.create_publisher(ControllerState, "controller/state", STATE_QOS)
        self.create_subscription(SheetState, "sheet/state", self._on_sheet, SAMPLE_QOS)
        self.create_subscription(RollerSpeeds, "rollers/surface_speeds", self._on_rollers, SAMPLE_QOS)
        # the load cells' total nip force (load_cell_reader), for force_feedforward
        self.create_subscription(WrenchStamped, "nip/force", self._on_force, SAMPLE_QOS)
        self.create_service(SetTargetSpeed, "~/set_target_speed", self._on_set_target)
        if not self.lockstep:
            self._wall = self.get_clock()
            # keep-alive: with no sheet/state for one period the controller still answers (the
            # law holds the feedforward once the input is stale_timeout old), so the stepper's
            # 100 ms command watchdog stays fed with margin even on a loaded machine
            self._keepalive = float(self.params["keepalive_period"])
            self.create_timer(min(self._keepalive, self.params["stale_timeout"] / 2.0), self._watchdog)
        self._update_diag(None)

    # ------------------------------------------------------------------ parameters
    def _config(self, values: dict[str, Any]) -> ControllerConfig:
        kw = {k: v for k, v in values.items() if k in _CFG_FIELDS}
        return ControllerConfig(**kw)

    def _on_change(self, changes: dict[str, Any]) -> str | None:
        merged = dict(self.params.values)
        if self._built:  # the target in force (a scenario's or set_target_speed's) stays
            merged["target_speed"] = float(self.ctl.config.target_speed)
        merged.update(changes)
        cfg = self._config(merged)
        reason = cfg.check()
        if reason is not None:
            return reason
        try:
            self.ctl.reconfigure(cfg)  # loads (and so validates) the rule base it needs; bumpless
        except (ValueError, OSError) as e:
            return str(e)
        return None

    def _on_set_target(
        self, req: SetTargetSpeed.Request, resp: SetTargetSpeed.Response
    ) -> SetTargetSpeed.Response:
        resp.previous = float(self.ctl.config.target_speed)
        lo, hi = self.ctl.config.min_speed, self.ctl.config.max_speed
        if not (math.isfinite(req.speed) and lo <= req.speed <= hi):
            resp.success = False
            resp.message = f"target speed {req.speed} m/s is outside [{lo}, {hi}] m/s (min_speed, max_speed)"
            return resp
        from rclpy.parameter import Parameter

        res = self.set_parameters([Parameter("target_speed", Parameter.Type.DOUBLE, float(req.speed))])[0]
        resp.success = bool(res.successful)
        resp.message = "" if res.successful else res.reason
        return resp

    # ------------------------------------------------------------------ inputs
    def _on_sheet(self, msg: SheetState) -> None:
        if not math.isfinite(msg.quality):  # NaN < min_quality is False: it would pass as good
            self.diag.count("nonfinite_sheet_quality")
            return
        t = stamp_to_sec(msg.header.stamp)
        if not self._sheet_gate.accept(t, msg.velocity, msg.acceleration):
            return
        s = SheetSample(
            t, float(msg.velocity), float(msg.acceleration), bool(msg.sheet_present), float(msg.quality)
        )
        if self.lockstep:
            self._try_lockstep(self._pending_sheet, msg.header.stamp, s)
        else:
            self._sheet = s
            if self.control_stage.late(t):
                # older than a command already sent (a keepalive while this input was late):
                # the moment it answers has passed; the next keepalive or sample uses it
                self.diag.count("late_sheet_state")
                return
            self._compute(t, msg.header.stamp)

    def _on_rollers(self, msg: RollerSpeeds) -> None:
        t = stamp_to_sec(msg.header.stamp)
        if not self._roller_gate.accept(t, msg.driving, msg.driven):
            return
        r = RollerSample(
            t, float(msg.driving), float(msg.driven), float(msg.driving_angle), float(msg.driven_angle)
        )
        if self.lockstep:
            self._try_lockstep(self._pending_rollers, msg.header.stamp, r)
        else:
            self._rollers = r

    def _on_force(self, msg: WrenchStamped) -> None:
        """The nip force (N, force.z) at its stamp: the controller reads the newest one stamped
        before its previous step (Controller.observe_force), so in lockstep a reading needs no
        pairing: one that came with the sample being answered is never read by it."""
        t = stamp_to_sec(msg.header.stamp)
        if not self._force_gate.accept(t, msg.wrench.force.z):
            return
        self.ctl.observe_force(t, float(msg.wrench.force.z))

    def _try_lockstep(self, pending: dict[int, Any], stamp: Any, sample: Any) -> None:
        """Lockstep: hold ``sample`` under its stamp (ns) in ``pending``; once the sheet and
        the rollers sample of one stamp are both in, the law runs on the pair."""
        key = stamp_to_ns(stamp)
        pending[key] = sample
        if key in self._pending_sheet and key in self._pending_rollers:
            self._sheet = self._pending_sheet.pop(key)
            self._rollers = self._pending_rollers.pop(key)
            # anything older than this sample can never pair any more
            for d in (self._pending_sheet, self._pending_rollers):
                for k in [k for k in d if k < key]:
                    del d[k]
                    self.diag.count("unpaired_sample")
            self._compute(self._sheet.t, stamp)  # the pair's own stamp, passed on exactly

    def _watchdog(self) -> None:
        now = clock_seconds(self._wall.now())
        if now - self._last_publish_wall < self._keepalive:
            return
        self._compute(now, self._wall.now().to_msg())

    # ------------------------------------------------------------------ output
    def _compute(self, t: float, stamp: Any) -> None:
        cmd, st = self.control_stage.on_sample(t, self._sheet, self._rollers)
        out = SpeedCommand()
        out.header.stamp = stamp
        out.speed = float(cmd)
        self.cmd_pub.publish(out)
        self.state_pub.publish(STATE(st, stamp))
        if not self.lockstep:
            self._last_publish_wall = clock_seconds(self._wall.now())
        self._update_diag(st)

    def _update_diag(self, st: ControlStep | None) -> None:
        c = self.ctl
        ripple = c.force_fit.amplitudes
        self.diag.kv.update(
            controller=c.config.controller,
            target_speed=c.config.target_speed,
            trim=round(c.trim, 6),
            stale_steps=c.stale_count,
            no_rule_fired_steps=c.no_fire_count,
            invalid_inputs=c.invalid_inputs,
            tracking_holds=c.tracking_holds,
            nip_force=round(c.nip_force, 6),  # N the slip map was read at (nan: slip_map_force)
            force_clamped_steps=c.force_clamped,
            force_missing_steps=c.force_missing,
            # force_by_angle: the fitted ripple of the nip force by each shaft's angle (N: the
            # adjuster's stiffness times each roller's run-out) and the level's steps it took
            force_ripple_driving=round(ripple[0], 6),
            force_ripple_driven=round(ripple[1], 6),
            force_level_steps=c.force_fit.steps,
            mode="lockstep" if self.lockstep else "real-time",
        )
        if st is not None and st.stale_input:
            self.diag.set(WARN, f"stale input ({st.stale_reason}): holding the feedforward")
        elif st is not None and st.no_rule_fired:
            self.diag.set(WARN, "no fuzzy rule fired: trim held")
        elif (
            st is not None
            and c.config.slip_feedforward
            and c.config.force_feedforward
            and math.isnan(c.nip_force)
        ):
            # the load cells are down or not publishing: the law still runs, on the setting
            self.diag.set(WARN, f"force_feedforward: no nip/force reading within force_timeout "
                                f"({c.config.force_timeout:g} s): the slip map is read at slip_map_force "
                                f"({c.config.slip_map_force:g} N)")  # fmt: skip
        elif st is not None and math.isfinite(c.nip_force_beyond):
            # an untared or miscalibrated cell, or an open nip: bounded, and said
            self.diag.set(WARN, f"force_feedforward: nip/force reads {c.nip_force_beyond:.4g} N, beyond half and "
                                f"twice slip_map_force ({c.config.slip_map_force:g} N): the slip map is read at "
                                f"{c.nip_force:.4g} N (tare or calibrate the load cells)")  # fmt: skip
        else:
            self.diag.set(OK, "ok")

    def safe_stop(self) -> None:
        """On shutdown, leave the feedforward as the last command (never a stale trim)."""
        out = SpeedCommand()
        out.header.stamp = self.get_clock().now().to_msg()
        out.speed = float(self.ctl.config.target_speed)
        try:
            self.cmd_pub.publish(out)
        except Exception:
            pass


def main(args: list[str] | None = None) -> int:
    return run(FuzzyController, args)


if __name__ == "__main__":
    raise SystemExit(main())
