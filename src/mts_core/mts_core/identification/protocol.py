"""The identification protocol: the segments a bag must hold, each chosen for what it identifies.

A protocol is a list of :class:`Segment`, run in order at one normal force at a time (the
adjuster is moved by hand on the rig, so forces are the outer loop):

* ``rollers``: the rollers turning with no sheet at a constant speed. The encoders' angles
  carry each roller's run-out (the driven roller's speed ripples at both shafts' rates), the
  load cells carry the adjuster's spring times the run-out, and the driven roller's lag
  behind the driving one carries its drag through the roller-on-roller creep.
* ``sheet``: one sheet fed open loop at a constant roller speed. Slip against force and
  speed carries the creep law; the driven roller's slip against the driving one's the share
  of the driven shaft's drag; the force step when the sheet enters the nip the adjuster's
  stiffness times the sheet's thickness.
* ``step``: a step of the commanded speed with no sheet: the drive's speed response.
* ``coast``: the drive's output cut at speed with no sheet (the driver's emergency stop),
  the rollers coasting to rest together: the shafts' Coulomb and viscous drag over their
  inertia.

Times are nominal: on the simulated rig the protocol runs unattended; on the rig the operator
sets each force and feeds each sheet, and a segment lasts until its condition is met (a sheet
segment until the sheet has left the line sensors). The segment marker (topic
``identify/segment``, mts_interfaces/Segment) is stamped when a segment starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

KINDS = ("rollers", "sheet", "step", "coast")

# N: where the nip holds the sheet in micro-slip. At 0.1 N the shipped test-bed's run-out
# (+-0.076 N through the adjuster) takes the nip into gross sliding every revolution: the
# sheet stalls, and no steady slip exists to read the creep law from
DEFAULT_FORCES = (0.3, 0.5, 0.7, 1.0)
DEFAULT_SPEEDS = (0.03, 0.06, 0.12, 0.15)  # m/s
ROLLER_CIRCUMFERENCE = 2.0 * math.pi * 0.010  # m, of the 10 mm rollers: sets segment lengths
ROLLER_REVS = 1.5  # revolutions of a rollers segment, at least ROLLER_MIN_S
ROLLER_MIN_S = 2.0  # s
SHEET_MARGIN_S = 0.6  # s after the sheet's nominal exit (it coasts clear of the sensors)
SHEET_LENGTH = 0.294  # m, the paper's sheet (A4 along its length)
START_GAP = 0.002  # m, the feed puts the leading edge this far upstream of the nip
STEP_S = 1.5  # s, each level of a speed step
COAST_S = 2.0  # s, the drive cut: long enough to stop from 0.15 m/s with the shipped drag
SPIN_UP_S = 1.5  # s at speed before a coast-down (the rollers at a steady speed)


@dataclass(frozen=True)
class Segment:
    """One segment: ``kind`` (KINDS), the total normal force ``force`` (N) it runs at, the
    commanded roller surface speed ``speed`` (m/s; a step's new level, a coast's speed
    before the cut), ``speed_from`` (a step's level before it), ``seconds`` its nominal length.
    A coast segment cuts the drive at its start; the drive is enabled again at the next
    segment's start (which then spins the rollers up from rest)."""

    kind: str
    force: float
    speed: float
    seconds: float
    speed_from: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"segment kind {self.kind!r} is not one of {', '.join(KINDS)}")
        for name in ("force", "speed", "seconds", "speed_from"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"segment {name} = {v} must be finite and >= 0")


def rollers_seconds(speed: float) -> float:
    return max(ROLLER_MIN_S, ROLLER_REVS * ROLLER_CIRCUMFERENCE / speed)


SHEET_SLIP_ALLOWANCE = 0.2  # the sheet may run this much slower than the rollers (0.1 N, fast)


def sheet_seconds(speed: float, length: float = SHEET_LENGTH) -> float:
    """s of a sheet segment at roller speed ``speed``: the sheet through the nip at up to
    SHEET_SLIP_ALLOWANCE of slip, then SHEET_MARGIN_S (on the rig: until the sheet has gone)."""
    return (length + START_GAP) / (speed * (1.0 - SHEET_SLIP_ALLOWANCE)) + SHEET_MARGIN_S


def default_protocol(
    forces: tuple[float, ...] | list[float] = DEFAULT_FORCES,
    speeds: tuple[float, ...] | list[float] = DEFAULT_SPEEDS,
    sheet_length: float = SHEET_LENGTH,
) -> list[Segment]:
    """The protocol over ``forces`` x ``speeds``: at each force, for each speed, the rollers
    turning alone and then one sheet; at the force nearest 0.7 N (the paper's) a speed step
    up and back between the slowest and fastest speeds, and two coast-downs, from the
    fastest and the slowest speed (two initial speeds tell Coulomb from viscous drag)."""
    forces = sorted(float(f) for f in forces)
    speeds = sorted(float(v) for v in speeds)
    if not forces or not speeds:
        raise ValueError("the protocol needs at least one force and one speed")
    for f in forces:
        if not (math.isfinite(f) and f > 0.0):
            raise ValueError(f"force {f} N must be finite and > 0")
    for v in speeds:
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"speed {v} m/s must be finite and > 0")
    nominal = min(forces, key=lambda f: abs(f - 0.7))
    out: list[Segment] = []
    for f in forces:
        for v in speeds:
            out.append(Segment("rollers", f, v, rollers_seconds(v)))
            out.append(Segment("sheet", f, v, sheet_seconds(v, sheet_length)))
        if f == nominal:
            lo, hi = speeds[0], speeds[-1]
            # the last sheet ran at hi: step down and back up, then cut the drive at hi and at lo
            if hi > lo:
                out.append(Segment("step", f, lo, STEP_S, speed_from=hi))
                out.append(Segment("step", f, hi, STEP_S, speed_from=lo))
            out.append(Segment("coast", f, hi, COAST_S))
            if hi > lo:
                out.append(Segment("rollers", f, lo, SPIN_UP_S))
                out.append(Segment("coast", f, lo, COAST_S))
    return out


def protocol_seconds(protocol: list[Segment]) -> float:
    """s, the protocol's nominal length."""
    return sum(s.seconds for s in protocol)
