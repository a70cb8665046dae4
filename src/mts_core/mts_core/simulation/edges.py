"""Exact line-sensor edge streams for a known sheet motion: the estimator's reference.

The sheet moves with piecewise-constant acceleration (so ramps, stops and reversals are
exact parabolas). ``u0(t)`` is the sheet coordinate (distance from the sheet's leading edge,
m) under sensor 0; sensor 1, ``spacing`` across the width, sees the coordinate
``u1 = u0 - spacing * tan(skew)``. A sensor produces a rising edge when its spot centre enters
a dark line and a falling edge when it leaves: moving forward it enters at the line's
leading edge, moving backward at its trailing edge. Crossing times are the exact roots of
the motion's quadratic, then optionally jittered (normal, ``jitter`` s standard deviation).

This is the same edge model the plant's line sensors follow, written separately so
that the estimator is measured against an independent, exact reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mts_core.estimation.lut import LineTable


@dataclass(frozen=True)
class Motion:
    """Piecewise-constant-acceleration motion of the sheet coordinate under sensor 0.

    Attributes:
        u0: m, sheet coordinate under sensor 0 at ``t0`` (negative: the sheet has not arrived).
        v0: m/s, its rate at ``t0`` (positive = feeding).
        segments: (duration s, acceleration m/s^2) pairs, in order.
        t0: s, start time.
    """

    u0: float
    v0: float
    segments: tuple[tuple[float, float], ...]
    t0: float = 0.0
    _starts: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _u: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _v: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _a: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        starts, us, vs, accs = [self.t0], [self.u0], [self.v0], []
        for dur, acc in self.segments:
            if not dur > 0.0:
                raise ValueError(f"segment duration must be positive, got {dur}")
            u, v = us[-1], vs[-1]
            us.append(u + v * dur + 0.5 * acc * dur * dur)
            vs.append(v + acc * dur)
            starts.append(starts[-1] + dur)
            accs.append(acc)
        accs.append(0.0)  # after the last segment: constant velocity
        object.__setattr__(self, "_starts", np.array(starts))
        object.__setattr__(self, "_u", np.array(us))
        object.__setattr__(self, "_v", np.array(vs))
        object.__setattr__(self, "_a", np.array(accs))

    @property
    def t_end(self) -> float:
        return float(self._starts[-1])

    def _seg(self, t: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
        k = np.clip(np.searchsorted(self._starts, t, side="right") - 1, 0, len(self._starts) - 1)
        return k, t - self._starts[k]

    def position(self, t: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """m, u0 at time(s) t."""
        ta = np.atleast_1d(np.asarray(t, dtype=np.float64))
        k, tau = self._seg(ta)
        return np.asarray(self._u[k] + self._v[k] * tau + 0.5 * self._a[k] * tau * tau)

    def velocity(self, t: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """m/s, du0/dt at time(s) t."""
        ta = np.atleast_1d(np.asarray(t, dtype=np.float64))
        k, tau = self._seg(ta)
        return np.asarray(self._v[k] + self._a[k] * tau)

    def acceleration(self, t: NDArray[np.float64] | float) -> NDArray[np.float64]:
        ta = np.atleast_1d(np.asarray(t, dtype=np.float64))
        k, _ = self._seg(ta)
        return np.asarray(self._a[k])


def constant_speed(speed: float, duration: float, u0: float = -1e-3) -> Motion:
    """The sheet at a constant ``speed`` (m/s) for ``duration`` (s), starting at u0 (m)."""
    return Motion(u0=u0, v0=speed, segments=((duration, 0.0),))


@dataclass
class EdgeStream:
    """Edges in time order. t: s; sensor: 0/1; rising: spot entered a dark line.

    ``line`` and ``leading`` record which line edge produced each true edge (-1 for an
    injected one); ``injected`` marks edges added or kept by an injection."""

    t: NDArray[np.float64]
    sensor: NDArray[np.int64]
    rising: NDArray[np.bool_]
    line: NDArray[np.int64]
    leading: NDArray[np.bool_]

    def __len__(self) -> int:
        return int(self.t.size)

    def sorted(self) -> EdgeStream:
        o = np.argsort(self.t, kind="stable")
        return EdgeStream(self.t[o], self.sensor[o], self.rising[o], self.line[o], self.leading[o])

    def concat(self, other: EdgeStream) -> EdgeStream:
        return EdgeStream(
            np.concatenate((self.t, other.t)),
            np.concatenate((self.sensor, other.sensor)),
            np.concatenate((self.rising, other.rising)),
            np.concatenate((self.line, other.line)),
            np.concatenate((self.leading, other.leading)),
        ).sorted()

    def select(self, keep: NDArray[np.bool_]) -> EdgeStream:
        return EdgeStream(
            self.t[keep], self.sensor[keep], self.rising[keep], self.line[keep], self.leading[keep]
        )


def _crossings(
    motion: Motion, features: NDArray[np.float64], offset: float
) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.float64]]:
    """Times at which u0(t) - offset crosses each feature; returns (t, feature index, velocity)."""
    ts: list[NDArray[np.float64]] = []
    idx: list[NDArray[np.intp]] = []
    vel: list[NDArray[np.float64]] = []
    n_seg = len(motion.segments)
    for k in range(n_seg):
        dur, a = motion.segments[k]
        u, v, t0 = motion._u[k] - offset, motion._v[k], motion._starts[k]
        c = u - features  # 0.5 a tau^2 + v tau + c = 0
        cand: list[tuple[NDArray[np.float64], NDArray[np.intp]]] = []
        if a == 0.0:
            if v != 0.0:
                tau = -c / v
                cand.append((tau, np.arange(features.size)))
        else:
            disc = v * v - 2.0 * a * c
            ok = np.flatnonzero(disc >= 0.0)
            sq = np.sqrt(disc[ok])
            for sign in (-1.0, 1.0):
                cand.append(((-v + sign * sq) / a, ok))
        for tau, ii in cand:
            m = (tau > 0.0) & (tau <= dur)
            tau_m = tau[m]
            vv = v + a * tau_m
            nz = vv != 0.0
            ts.append(t0 + tau_m[nz])
            idx.append(ii[m][nz])
            vel.append(vv[nz])
    if not ts:
        return np.zeros(0), np.zeros(0, dtype=np.intp), np.zeros(0)
    return np.concatenate(ts), np.concatenate(idx), np.concatenate(vel)


def edges(
    table: LineTable,
    motion: Motion,
    spacing: float = 0.05,
    skew: float = 0.0,
    jitter: float = 0.0,
    seed: int = 0,
    sensors: tuple[int, ...] = (0, 1),
) -> EdgeStream:
    """The exact edge stream of both sensors for ``motion`` over the lines of ``table``.

    Args:
        spacing: m, distance between the two sensors across the sheet.
        skew: rad, sheet yaw; sensor 1 reads the coordinate u0 - spacing * tan(skew).
        jitter: s, standard deviation of the timestamp noise.
    """
    parts = []
    for s in sensors:
        offset = 0.0 if s == 0 else spacing * float(np.tan(skew))
        for lead in (True, False):
            feats = table.leading if lead else table.trailing
            t, i, v = _crossings(motion, feats, offset)
            rising = (v > 0.0) if lead else (v < 0.0)
            parts.append(
                EdgeStream(
                    t,
                    np.full(t.size, s, dtype=np.int64),
                    rising,
                    i.astype(np.int64),
                    np.full(t.size, lead, dtype=np.bool_),
                )
            )
    out = parts[0]
    for p in parts[1:]:
        out = out.concat(p)
    if jitter > 0.0:
        rng = np.random.default_rng(seed)
        out = EdgeStream(
            out.t + jitter * rng.standard_normal(out.t.size), out.sensor, out.rising, out.line, out.leading
        ).sorted()
    return out


# --- Faults -------------------------------------------------------------------------------
def drop_edges(stream: EdgeStream, which: NDArray[np.intp]) -> EdgeStream:
    """Missed edges: remove the edges at positions ``which``."""
    keep = np.ones(len(stream), dtype=np.bool_)
    keep[which] = False
    return stream.select(keep)


def add_specks(stream: EdgeStream, times: NDArray[np.float64], width: float, sensor: int = 0) -> EdgeStream:
    """Spurious edges: a dark speck seen at each time (a rising edge, then a falling one
    ``width`` s later), e.g. dust or a toner spatter in a white gap."""
    n = times.size
    t = np.concatenate((times, times + width))
    extra = EdgeStream(
        t,
        np.full(2 * n, sensor, dtype=np.int64),
        np.concatenate((np.ones(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_))),
        np.full(2 * n, -1, dtype=np.int64),
        np.zeros(2 * n, dtype=np.bool_),
    )
    return stream.concat(extra)


def add_bounce(stream: EdgeStream, which: NDArray[np.intp], chatter: float, n_pairs: int = 1) -> EdgeStream:
    """Bouncing edges: after each edge in ``which`` the comparator chatters ``n_pairs`` times
    (opposite edge, then the same edge again), spread evenly over ``chatter`` s."""
    ts, ss, rs = [], [], []
    for k in which:
        t0, s, r = stream.t[k], stream.sensor[k], stream.rising[k]
        for j in range(2 * n_pairs):
            ts.append(t0 + chatter * (j + 1) / (2 * n_pairs))
            ss.append(s)
            rs.append(bool(r) if j % 2 else not bool(r))
    m = len(ts)
    extra = EdgeStream(
        np.array(ts),
        np.array(ss, dtype=np.int64),
        np.array(rs, dtype=np.bool_),
        np.full(m, -1, dtype=np.int64),
        np.zeros(m, dtype=np.bool_),
    )
    return stream.concat(extra)


@dataclass
class Trace:
    """Estimator outputs over a stream. t s; velocity m/s; at_edge: output of an accepted edge."""

    t: NDArray[np.float64]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    acceleration: NDArray[np.float64]
    skew: NDArray[np.float64]
    present: NDArray[np.bool_]
    line_index: NDArray[np.int64]
    at_edge: NDArray[np.bool_]


def run_estimator(
    est: Any,
    stream: EdgeStream,
    period: float | None = None,
    t_end: float | None = None,
    listening: float | None = 1.0,
) -> Trace:
    """Feed a stream to an Estimator; record its output at every accepted edge and, with
    ``period`` (s), also at a fixed rate in between (``predict``) until ``t_end``.

    The estimator is first asked for the state ``listening`` s before the stream's first edge
    (not recorded): it was running when the sheet arrived, as on the rig, so it reads the
    sheet from its first line. ``listening=None`` gives it the first edge with no history (an
    estimator started with the sheet under the sensors)."""
    rows: list[tuple[float, float, float, float, float, bool, int, bool]] = []
    if listening is not None and len(stream):
        est.predict(float(stream.t[0]) - listening)

    def rec(e: Any, edge: bool) -> None:
        rows.append(
            (e.t, e.position, e.velocity, e.acceleration, e.skew, e.sheet_present, e.line_index, edge)
        )

    n = len(stream)
    t_next = float(stream.t[0]) if period and n else math.inf
    end = t_end if t_end is not None else (float(stream.t[-1]) if n else 0.0)
    for i in range(n):
        t = float(stream.t[i])
        while t_next < t:
            rec(est.predict(t_next), False)
            t_next += period or math.inf
        e = est.on_edge(t, int(stream.sensor[i]), bool(stream.rising[i]))
        if e is not None:
            rec(e, True)
    while period and t_next <= end:
        rec(est.predict(t_next), False)
        t_next += period
    if not rows:
        z = np.zeros(0)
        return Trace(
            z,
            z,
            z,
            z,
            z,
            np.zeros(0, dtype=np.bool_),
            np.zeros(0, dtype=np.int64),
            np.zeros(0, dtype=np.bool_),
        )
    c = list(zip(*rows, strict=True))
    return Trace(
        np.array(c[0]), np.array(c[1]), np.array(c[2]), np.array(c[3]), np.array(c[4]),
        np.array(c[5], dtype=np.bool_), np.array(c[6], dtype=np.int64), np.array(c[7], dtype=np.bool_),
    )  # fmt: skip
