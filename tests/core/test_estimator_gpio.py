"""GPIO edge events to line-sensor edges (the pure part of the gpio backend).

The character-device path (gpiod.request_lines and the reader thread) needs GPIO hardware
or the gpio-sim kernel module and is not exercised here."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import pytest
from mts_core.estimation.gpio import ConversionState, events_to_edges


class Type(Enum):  # the names gpiod.EdgeEvent.Type uses
    RISING_EDGE = 1
    FALLING_EDGE = 2


@dataclass
class Ev:
    event_type: Type
    timestamp_ns: int
    line_offset: int
    line_seqno: int
    global_seqno: int = 0


def test_events_map_to_sensors_times_and_polarity() -> None:
    evs = [Ev(Type.RISING_EDGE, 1_000_000_123, 17, 1), Ev(Type.FALLING_EDGE, 1_005_000_000, 27, 1),
           Ev(Type.FALLING_EDGE, 1_006_000_000, 17, 2)]  # fmt: skip
    out = events_to_edges(evs, [17, 27])
    assert [(s, r) for _, s, r in out] == [(0, True), (1, False), (0, False)]
    assert [t for t, _, _ in out] == pytest.approx([1.000000123, 1.005, 1.006], abs=1e-12)


def test_active_low_sensor_inverts_polarity() -> None:
    out = events_to_edges([Ev(Type.FALLING_EDGE, 2_000_000_000, 4, 1)], [4, 5], dark_high=False)
    assert out == [(2.0, 0, True)]


def test_sequence_gaps_count_lost_events_and_other_lines_are_skipped() -> None:
    st = ConversionState(last_seqno={})
    evs = [Ev(Type.RISING_EDGE, 1, 17, 1), Ev(Type.FALLING_EDGE, 2, 17, 4), Ev(Type.RISING_EDGE, 3, 99, 1)]
    out = events_to_edges(evs, [17, 27], state=st)
    assert len(out) == 2 and st.lost == 2 and st.unknown_line == 1


def test_real_gpiod_event_objects_convert() -> None:
    gpiod = pytest.importorskip("gpiod")
    ev = gpiod.EdgeEvent(gpiod.EdgeEvent.Type.RISING_EDGE.value, 3_000_000_000, 27, 1, 1)
    assert events_to_edges([ev], [17, 27]) == [(3.0, 1, True)]
