"""The twin: a plant config driven by a recording's own inputs, giving the signals a rig's
bag would hold (encoder angles, load-cell force, the line sensors' sheet state).

A :class:`Drive` is what the operator and the graph did to the rig: the speed commands (as
recorded on ``feed/speed_command``), the drive cuts of the coast-downs (cut at a coast
segment's start, enabled again at the next segment's), the sheets fed and the normal force
set. :func:`drive_of` takes it from a recording's markers and commands, :func:`planned_drive`
from a protocol (what the simulated rig is asked to do). :func:`simulate` runs the core
plant, the stepper driver's logic, the encoder channels, the load-cell conversion and the
sheet-state estimator over it, as the graph's nodes do per sample.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np

from mts_core.identification.protocol import Segment
from mts_core.identification.recording import Marker, Recording
from mts_core.plant.config import PlantConfig

PERIOD = 0.002  # s, the graph's sample and control period
FEED_DELAY = 0.05  # s after a sheet segment starts: the feed (the rollers are at speed)


@dataclass
class Drive:
    """The inputs of one identification run (s, m/s, N)."""

    cmd_t: np.ndarray
    command: np.ndarray
    cuts: list[tuple[float, float]] = field(default_factory=list)  # (t_cut, t_enable)
    feeds: list[float] = field(default_factory=list)
    forces: list[tuple[float, float]] = field(default_factory=list)  # (t, N)
    end: float = 0.0
    markers: list[Marker] = field(default_factory=list)

    def command_at(self, t: float) -> float:
        i = bisect_right(self.cmd_t, t + 1e-9) - 1
        return float(self.command[i]) if i >= 0 else 0.0


def planned_drive(protocol: list[Segment], period: float = PERIOD) -> Drive:
    """The drive the protocol asks for: each segment's speed from its start, a sheet fed
    FEED_DELAY after a sheet segment starts, the drive cut for a coast segment, the force
    set at each segment whose force differs from the last."""
    t = 0.0
    cmd_t: list[float] = []
    cmd: list[float] = []
    drive = Drive(np.zeros(0), np.zeros(0))
    force = math.nan
    for i, seg in enumerate(protocol):
        drive.markers.append(Marker(t, seg, i, seg.force))
        if seg.force != force:
            drive.forces.append((t, seg.force))
            force = seg.force
        cmd_t.append(t)
        cmd.append(seg.speed)
        if seg.kind == "sheet":
            drive.feeds.append(t + FEED_DELAY)
        if seg.kind == "coast":
            drive.cuts.append((t, t + seg.seconds))
        t += seg.seconds
    drive.cmd_t, drive.command, drive.end = np.asarray(cmd_t), np.asarray(cmd), t
    return drive


def drive_of(rec: Recording, feeds: list[float] | None = None) -> Drive:
    """The drive a recording holds: its commands, its markers' cuts and forces (the force the
    load cells read at the segment's start where the marker carries it, else the force set),
    and its feeds (``feeds``, else FEED_DELAY after each sheet segment's marker)."""
    drive = Drive(rec.cmd_t, rec.command, end=rec.end, markers=list(rec.markers))
    force = math.nan
    spans = rec.segment_spans()
    for m, t0, t1 in spans:
        f = m.segment.force
        if f != force:
            drive.forces.append((t0, f))
            force = f
        if m.segment.kind == "coast":
            drive.cuts.append((t0, t1))
    drive.feeds = (
        list(feeds)
        if feeds is not None
        else [t0 + FEED_DELAY for m, t0, _ in spans if m.segment.kind == "sheet"]
    )
    return drive


def simulate(cfg: PlantConfig, drive: Drive, seed: int = 0, period: float = PERIOD,
             estimator: str | None = None, truth: bool = False) -> Recording:  # fmt: skip
    """Run ``cfg`` over ``drive``; the signals as a Recording (``meta['truth']`` holds the
    plant's true sheet speed, roller speeds and nip force per sample when ``truth``)."""
    from mts_core.devices.encoder import EncoderChannel
    from mts_core.devices.stepper import StepperGeometry, StepperLogic
    from mts_core.estimation.counting import make_estimator
    from mts_core.estimation.estimator import EstimatorConfig, direction_hint
    from mts_core.estimation.lut import LineTable
    from mts_core.plant import Plant

    plant = Plant(cfg, seed=seed)
    ro = cfg.rollers
    geom = StepperGeometry(roller_radius=ro.radius_driving, full_steps_per_rev=cfg.motor.full_steps_per_rev,
                           microsteps=cfg.motor.microsteps)  # fmt: skip
    logic = StepperLogic(geom)
    logic.reset(0.0)
    enc = [EncoderChannel(radius=ro.radius_driving), EncoderChannel(radius=ro.radius_driven)]
    method = estimator or ("counting" if cfg.profile == "testbed" else "kalman")
    est = make_estimator(EstimatorConfig(table=LineTable.from_pattern(plant.lines)), method)
    lc = cfg.load_cells
    n = int(math.floor(drive.end / period + 1e-9))
    enc_t = np.empty(n)
    theta = np.empty((n, 2))
    f_t: list[float] = []
    f_v: list[float] = []
    sh = np.empty((n, 4))
    tr = np.empty((n, 4)) if truth else None
    feeds = sorted(drive.feeds)
    forces = sorted(drive.forces)
    cuts = sorted(drive.cuts)
    i_feed = i_force = i_cut = 0
    cut_until: float | None = None
    for k in range(n):
        t0 = k * period
        while i_force < len(forces) and forces[i_force][0] <= t0 + 1e-9:
            plant.set_normal_force(forces[i_force][1])
            i_force += 1
        while i_feed < len(feeds) and feeds[i_feed] <= t0 + 1e-9:
            if not plant.sheet_in_nip:
                plant.feed_sheet()
            i_feed += 1
        while i_cut < len(cuts) and cuts[i_cut][0] <= t0 + 1e-9:
            logic.estop()
            cut_until = cuts[i_cut][1]
            i_cut += 1
        if cut_until is not None and t0 + 1e-9 >= cut_until:
            logic.set_enabled(True, t0)
            cut_until = None
        logic.command(drive.command_at(t0), t0)
        out = logic.update(t0)
        s = plant.step(out.step_rate, out.enabled, period)
        e = [ch.update(c, s.t) for ch, c in zip(enc, s.encoder_counts, strict=True)]
        for te, sensor, rising in s.line_edges:
            est.on_edge(te, sensor, rising)
        if e[0] is not None:
            est.set_direction(direction_hint(e[0].surface_speed))
        st = est.predict(s.t)
        enc_t[k] = s.t
        theta[k] = (e[0].position if e[0] is not None else 0.0, e[1].position if e[1] is not None else 0.0)
        sh[k] = (st.velocity, float(st.sheet_present), st.quality, st.position)
        if s.load_cells is not None:
            f_t.append(s.t)
            f_v.append(lc.force(s.load_cells))  # as the graph's load_cell_reader publishes it
        if tr is not None:
            q = s.truth
            tr[k] = (q.sheet_velocity if q.sheet_in_nip else math.nan, q.driving_roller_speed,
                     q.driven_roller_speed, q.normal_force)  # fmt: skip
    meta: dict[str, object] = {"source": "twin", "namespace": ""}
    if tr is not None:
        meta["truth"] = tr
    return Recording(
        enc_t=enc_t, theta=theta, force_t=np.asarray(f_t), force=np.asarray(f_v),
        sheet_t=enc_t.copy(), sheet_v=sh[:, 0], sheet_x=sh[:, 3], sheet_present=sh[:, 1] > 0.5, sheet_quality=sh[:, 2],
        cmd_t=np.asarray(drive.cmd_t, dtype=float), command=np.asarray(drive.command, dtype=float),
        markers=list(drive.markers), meta=meta,
    )  # fmt: skip
