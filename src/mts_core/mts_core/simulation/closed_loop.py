"""One-process closed loop through the core only: plant, encoders, estimator, one law, driver.

Used by the experiments (mts_core.experiment), benchmarks/bench_fuzzy.py and the closed-loop
tests. A sheet is fed with the rollers at rest and the law runs from t = 0: every period T
the plant is stepped at the stepper driver's microstep rate, the encoder counts become
surface speeds (EncoderChannel), the line edges go through the estimator's stage
(mts_core.estimation.stage, the object the line_velocity_estimator node runs),
:class:`~mts_core.control.Controller` steps on the estimate (the object the fuzzy_controller
node runs) and the driver's StepperLogic (the stepper_driver node's) turns the command into
the next rate. One wiring: the lockstep graph runs the same objects in the same order. Samples are kept from the feed until the last
printed line has passed the line sensors (from then on the estimator reports the sheet absent
and every law holds the feedforward, by design).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mts_core.control import Controller, RollerSample, SheetSample
from mts_core.control.config import config_for
from mts_core.estimation.fused import FusedConfig
from mts_core.estimation.lut import LineTable
from mts_core.estimation.tablecheck import TRUE_TABLE, TableVerdict

# what the law can read as the sheet's state (run_closed_loop's sheet_source)
SHEET_SOURCES = ("estimate", "truth")


@dataclass
class ClosedLoopRun:
    controller: str
    t: list[float] = field(default_factory=list)  # s
    sheet_speed: list[float] = field(default_factory=list)  # m/s, true
    estimated_speed: list[float] = field(default_factory=list)  # m/s
    command: list[float] = field(default_factory=list)  # m/s
    tail_on_feedforward: float = 0.0  # s in the nip after the last line passed the sensors
    estimated_t: list[float] = field(default_factory=list)  # s, every sample
    estimated_all: list[float] = field(default_factory=list)  # m/s, sheet/state velocity, every sample
    truth_all: list[float] = field(default_factory=list)  # m/s, true sheet speed, every sample
    truth_pos: list[float] = field(default_factory=list)  # m, true sheet position, every sample
    truth_in_nip: list[bool] = field(default_factory=list)  # sheet in the nip, every sample
    meas: list[bool] = field(default_factory=list)  # estimate a measurement, every sample
    present_all: list[bool] = field(default_factory=list)  # sheet reported present, every sample
    target_all: list[float] = field(default_factory=list)  # m/s, the controller's target, every sample
    estimated_pos: list[float] = field(default_factory=list)  # m, sheet/state position, every sample
    roller_all: list[float] = field(default_factory=list)  # m/s, driving roller (encoder), every sample
    true_slip_all: list[float] = field(default_factory=list)  # m/s, true slip, every sample
    true_slip_pct_all: list[float] = field(default_factory=list)  # %, true slip, every sample
    normal_force_all: list[float] = field(default_factory=list)  # N, true nip normal force, every sample
    line_table: TableVerdict = field(default_factory=TableVerdict)  # the table's check (tablecheck)
    estimator: Any = None  # the estimator at the run's end: what it learned (fused: its fit)


def run_closed_loop(
    controller: str,
    normal_force: float = 0.7,
    target: float = 0.060,
    seconds: float = 5.5,
    seed: int = 0,
    period: float = 0.002,
    table: LineTable | None = None,
    config_file: str | None = None,
    profile: str = "ideal",
    estimator: str = "kalman",
    plant_overrides: dict[str, float | str] | None = None,
    controller_overrides: dict[str, Any] | None = None,
    scenario: str = "constant",
    estimator_params: dict[str, Any] | None = None,
    sheet_source: str = "estimate",
) -> ClosedLoopRun:
    """Run one sheet through the core-only loop, wired as the lockstep graph is: the same
    stage objects in the same order each sample (plant, encoders, the estimator's stage, the
    controller, the stepper driver's StepperLogic with its ramp and limits), so the two
    compare sample by sample. Every sample is kept until ``seconds`` (``estimated_t``,
    ``*_all``); ``t``, ``sheet_speed``, ``estimated_speed`` and ``command`` hold the
    measured span (from the feed until the sheet, its last line past the sensors, leaves
    the nip).

    ``config_file``: plant.yaml to load (default: the plant's built-in defaults).
    ``table``: the estimator's look-up table (default: the plant's true line positions).
    ``profile``: the plant's profile (ideal | testbed); ``estimator``: the sheet-state method
    (kalman | counting | fused), ``estimator_params`` its settings by the node's parameter
    names (mts_core.estimation.counting.estimator_from_params); ``plant_overrides`` / ``controller_overrides``: dotted plant
    parameters and ControllerConfig fields (over the estimator's defaults,
    mts_core.control.config.estimator_defaults); ``scenario``: a name of
    :data:`mts_core.scenarios.SCENARIOS` (its plant parameters, feeds, force and target
    changes, downstream force), applied as the graph's nodes apply it.

    ``sheet_source``: what the law reads as the sheet's speed and acceleration: ``estimate``
    (the estimator's, as the graph runs) or ``truth``, an ablation the graph has no twin of
    (a rig has no truth): the plant's true speed and acceleration, with the estimator's
    presence and quality still gating the law, so the law acts on the same samples and the
    run's windows are the same as with its estimate (``run.estimated_all`` stays the
    estimate). What a point misses with the truth too is the control's, not the estimate's
    (benchmarks/estimate_or_control.py).
    """
    if sheet_source not in SHEET_SOURCES:
        raise ValueError(f"sheet_source {sheet_source!r} must be one of {', '.join(SHEET_SOURCES)}")
    oracle = sheet_source == "truth"
    from mts_core.control.stage import ControllerStage
    from mts_core.devices.encoder import EncoderChannel
    from mts_core.devices.stepper import StepperGeometry, StepperLogic
    from mts_core.estimation.counting import estimator_from_params
    from mts_core.estimation.estimator import MEASUREMENT_QUALITY, EstimatorConfig
    from mts_core.estimation.stage import EstimatorStage
    from mts_core.plant import Plant, load_plant_config

    T = period
    geom = StepperGeometry()
    overrides: dict[str, float | str] = {"contact.normal_force": normal_force, "profile": profile}
    from mts_core.scenarios import PlantEvents, Timeline
    from mts_core.scenarios import scenario as get_scenario

    sc = get_scenario(scenario, target)
    overrides.update(sc.plant)
    overrides.update(plant_overrides or {})
    plant = Plant(load_plant_config(config_file, overrides), seed=seed)
    enc = [EncoderChannel(), EncoderChannel()]
    stage = EstimatorStage(
        estimator_from_params(
            EstimatorConfig(table=table if table is not None else LineTable.from_pattern(plant.lines)),
            estimator,
            estimator_params,
        ),
        # the plant's own line positions cannot fail the table's check: it runs on a table given
        check_table=table is not None,
    )
    fused_cfg = getattr(stage.est, "fused", None)
    driven_radius = float(fused_cfg.roller_radius) if fused_cfg is not None else FusedConfig().roller_radius
    logic = StepperLogic(geom)  # the driver's idle output (enabled, rate 0) for the first period
    logic.reset(0.0)
    rate = 0.0
    # the slip map is read at the adjuster's setting: the run's force, as the graph's
    # normal_force launch argument sets the controller's slip_map_force; the settings that
    # depend on the estimate take the estimator's defaults under the overrides, as the graph
    # gives the fuzzy_controller node (mts_core.control.config.ESTIMATOR_DEFAULTS)
    ctl = Controller(
        config_for(
            estimator,
            controller=controller,
            target_speed=target,
            control_period=T,
            **{"slip_map_force": normal_force, **(controller_overrides or {})},
        ),
        last_command=0.0,  # the rollers start at rest: the first command is rate-limited from 0
    )
    control = ControllerStage(ctl, Timeline(list(sc.targets)), origin=0.0)  # sim time, as in lockstep
    cells = plant.config.load_cells  # counts to force as the load_cell_reader reads them
    plant.feed_sheet()
    events = PlantEvents(sc)
    run = ClosedLoopRun(controller)
    seen = gone = False
    for _ in range(int(round(seconds / T))):
        f_sheet = events.apply(plant)
        s = plant.step(rate, True, T, sheet_force=f_sheet)
        e0, e1 = (ch.update(c, s.t) for ch, c in zip(enc, s.encoder_counts, strict=True))
        st = stage.on_sample(s.t, s.line_edges)
        if s.load_cells is not None and s.load_cell_t is not None:  # nip/force, stamped with the conversion
            ctl.observe_force(s.load_cell_t, cells.force(s.load_cells))
        if (
            e0 is not None and e1 is not None
        ):  # the encoder reader's message reaches the estimator after the edges
            stage.on_rollers(e0.surface_speed)
            # the rate as the node takes it: RollerSpeeds' driven surface speed over the
            # estimator's roller_radius (the fused fit's inertia term reads it: the last bit
            # of (R omega) / R made the graph's run differ)
            stage.on_encoder(s.t, e1.position, e1.surface_speed / driven_radius, e0.position)
        v_law, a_law = (
            (s.truth.sheet_velocity, s.truth.sheet_acceleration) if oracle else (st.velocity, st.acceleration)
        )
        sheet = SheetSample(s.t, v_law, a_law, st.sheet_present, st.quality)
        rollers = (
            None
            if e0 is None or e1 is None
            else RollerSample(s.t, e0.surface_speed, e1.surface_speed, e0.position, e1.position)
        )
        cmd, _ = control.on_sample(s.t, sheet, rollers)
        logic.command(cmd, s.t)
        rate = logic.update(s.t).step_rate
        run.estimated_t.append(s.t)
        run.estimated_all.append(st.velocity)
        run.truth_all.append(s.truth.sheet_velocity)
        run.truth_pos.append(s.truth.sheet_position)
        run.truth_in_nip.append(s.truth.sheet_in_nip)
        run.meas.append(st.sheet_present and st.quality >= MEASUREMENT_QUALITY)
        run.present_all.append(st.sheet_present)
        run.target_all.append(ctl.config.target_speed)
        run.roller_all.append(e0.surface_speed if e0 is not None else float("nan"))
        run.true_slip_all.append(s.truth.slip)
        run.estimated_pos.append(st.position)
        run.true_slip_pct_all.append(s.truth.slip_percent)
        run.normal_force_all.append(s.truth.normal_force)
        # the measured span: from the feed until the sheet, its last line read, leaves the nip
        if gone:
            continue
        seen = seen or st.sheet_present
        if seen and not st.sheet_present:
            if not s.truth.sheet_in_nip:
                gone = True
                continue
            run.tail_on_feedforward += T
            continue
        run.t.append(s.t)
        run.sheet_speed.append(s.truth.sheet_velocity)
        run.estimated_speed.append(st.velocity)
        run.command.append(cmd)
    run.line_table = stage.table_check.result() if stage.table_check else TableVerdict(TRUE_TABLE)
    run.estimator = stage.est
    return run
