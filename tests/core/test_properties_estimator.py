"""Property-based: the line-sensor estimator never raises and never reports a
non-finite or out-of-range state, whatever edge stream it is fed.

The streams are a real feed (the seeded 460-line pattern crossed at 30..150 mm/s, both
sensors) mutated by hypothesis: timestamps replaced by NaN/inf/huge values, chunks reversed
(time going backwards), bursts of edges at one instant, edges dropped or duplicated, random
polarity, invalid sensor indices; and wholly arbitrary streams. ``predict`` is called between
edges at arbitrary later instants, as the node's fixed-rate output does.

Limits asserted on every returned estimate (accepted edge or prediction):
position, velocity, acceleration, skew finite; |skew| < pi/2; quality in [0, 1];
line_index in [-1, n_lines - 1]; no sheet -> quality 0; the counts never decrease and every
dropped or rejected edge is counted by reason.
"""

from __future__ import annotations

import math
import os

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mts_core.estimation import Estimate, Estimator, EstimatorConfig, LineTable
from mts_core.lines import N_LINES, generate
from mts_core.simulation import edges as syn

TABLE = LineTable.from_pattern(generate(0))
# modest and repeatable in CI; MTS_HYPOTHESIS_EXAMPLES=5000 for a long random search
EXAMPLES = int(os.environ.get("MTS_HYPOTHESIS_EXAMPLES", "60"))
SETTINGS = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=EXAMPLES <= 100,
    suppress_health_check=[HealthCheck.too_slow],
)

# A short real stream per speed (the first 40 mm of the sheet: about 100 edges per sensor).
BASE = {
    v: syn.edges(TABLE, syn.constant_speed(v, 0.04 / v), jitter=10e-6, seed=3) for v in (0.03, 0.06, 0.15)
}

BAD_TIMES = st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, -1.0])


def check(e: Estimate, est: Estimator) -> None:
    for name in ("position", "velocity", "acceleration", "skew"):
        v = getattr(e, name)
        assert math.isfinite(v), f"{name} = {v} is not finite"
    assert abs(e.skew) < math.pi / 2
    assert 0.0 <= e.quality <= 1.0, f"quality {e.quality} outside [0, 1]"
    assert -1 <= e.line_index <= N_LINES - 1
    if not e.sheet_present:
        assert e.quality == 0.0
    assert e.edges_accepted >= 0 and e.edges_rejected >= 0


@st.composite
def mutated_stream(draw: st.DrawFn) -> tuple[list[tuple[float, int, bool]], list[float]]:
    base = BASE[draw(st.sampled_from(sorted(BASE)))]
    n = len(base)
    events = [(float(t), int(s), bool(r)) for t, s, r in zip(base.t, base.sensor, base.rising, strict=True)]
    for _ in range(draw(st.integers(0, 8))):
        i = draw(st.integers(0, n - 1))
        kind = draw(st.sampled_from(["bad_time", "reverse", "burst", "drop", "dup", "polarity", "sensor"]))
        if kind == "bad_time":
            events[i] = (draw(BAD_TIMES), events[i][1], events[i][2])
        elif kind == "reverse":
            j = min(n, i + draw(st.integers(2, 40)))
            events[i:j] = events[i:j][::-1]
        elif kind == "burst":
            t = events[i][0]
            k = draw(st.integers(2, 30))
            events[i:i] = [(t, draw(st.integers(0, 1)), draw(st.booleans())) for _ in range(k)]
        elif kind == "drop":
            del events[i : i + draw(st.integers(1, 20))]
        elif kind == "dup":
            events.insert(i, events[i])
        elif kind == "polarity":
            events[i] = (events[i][0], events[i][1], not events[i][2])
        else:
            events[i] = (events[i][0], draw(st.sampled_from([-1, 2, 255])), events[i][2])
        n = len(events)
    # prediction instants: after some edges, a little or a lot later (a sheet that stops)
    gaps = draw(st.lists(st.sampled_from([1e-4, 2e-3, 0.05, 0.5, 3.0, 100.0]), min_size=1, max_size=6))
    return events, gaps


@given(mutated_stream())
@SETTINGS
def test_mutated_real_streams_never_raise_and_stay_finite_and_in_range(case) -> None:
    events, gaps = case
    est = Estimator(EstimatorConfig(table=TABLE))
    rejected_before = 0
    last_t = 0.0
    for k, (t, sensor, rising) in enumerate(events):
        e = est.on_edge(t, sensor, rising)
        if e is not None:
            check(e, est)
        if math.isfinite(t):
            last_t = max(last_t, t)
        assert est.edges_rejected >= rejected_before
        rejected_before = est.edges_rejected
        if k % 97 == 0:
            check(est.predict(last_t + gaps[k % len(gaps)]), est)
    for g in gaps:
        check(est.predict(last_t + g), est)
    # every drop is counted by reason, and the reasons add up to the rejected total
    assert sum(est.counts.values()) == est.edges_rejected


@given(
    st.lists(
        st.tuples(
            st.floats(allow_nan=True, allow_infinity=True, width=64),
            st.integers(-2, 3),
            st.booleans(),
        ),
        max_size=200,
    ),
    st.floats(min_value=-1e6, max_value=1e6),
)
@SETTINGS
def test_arbitrary_streams_never_raise_and_stay_finite_and_in_range(events, t_predict) -> None:
    est = Estimator(EstimatorConfig(table=TABLE))
    for t, sensor, rising in events:
        e = est.on_edge(t, sensor, rising)
        if e is not None:
            check(e, est)
    check(est.predict(t_predict), est)
    assert sum(est.counts.values()) == est.edges_rejected


@given(st.sampled_from(sorted(BASE)), st.integers(0, 10_000), st.sampled_from(["kalman", "alpha_beta"]))
@SETTINGS
def test_time_going_backwards_is_dropped_and_counted_never_applied(speed, seed, filt) -> None:
    """A timestamp earlier than the last on its sensor is dropped (counted backwards_stamp)
    and leaves the estimate exactly as it was."""
    base = BASE[speed]
    rng = np.random.default_rng(seed)
    est = Estimator(EstimatorConfig(table=TABLE, filter=filt))
    cut = int(rng.integers(20, len(base) - 1))
    for t, s, r in zip(base.t[:cut], base.sensor[:cut], base.rising[:cut], strict=True):
        est.on_edge(float(t), int(s), bool(r))
    t_now = float(base.t[cut - 1])
    before = est.predict(t_now)
    n_back = est.counts.get("backwards_stamp", 0)
    sensor = int(base.sensor[cut - 1])
    back = t_now - float(rng.uniform(1e-6, 1.0))
    assert est.on_edge(back, sensor, bool(rng.integers(0, 2))) is None
    assert est.counts.get("backwards_stamp", 0) == n_back + 1
    after = est.predict(t_now)
    assert (after.position, after.velocity, after.acceleration) == (
        before.position,
        before.velocity,
        before.acceleration,
    )


@given(st.sampled_from([math.nan, math.inf, -math.inf]), st.integers(0, 1), st.booleans())
@SETTINGS
def test_non_finite_timestamps_are_dropped_and_counted(t, sensor, rising) -> None:
    est = Estimator(EstimatorConfig(table=TABLE))
    base = BASE[0.06]
    for tt, s, r in zip(base.t[:50], base.sensor[:50], base.rising[:50], strict=True):
        est.on_edge(float(tt), int(s), bool(r))
    n = est.counts.get("nan_stamp", 0)
    assert est.on_edge(t, sensor, rising) is None
    assert est.counts["nan_stamp"] == n + 1
    check(est.predict(float(base.t[49])), est)
