"""Line-sensor edges from the GPIO character device (libgpiod v2 Python bindings).

On the rig the two sensor outputs go to two GPIO lines; the kernel timestamps every edge
(``event_clock`` REALTIME, so the stamps are on the same clock as ROS wall time). A reader
thread waits on the request's file descriptor and queues the converted edges; the node drains
the queue. The conversion (``events_to_edges``) is a pure function and is what the tests
cover: the character-device path itself cannot be exercised without GPIO hardware (or the
gpio-sim kernel module) and is untested here.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

Edge = tuple[float, int, bool]  # (t s, sensor, rising)


class GpioEvent(Protocol):
    """What gpiod.EdgeEvent provides (and the tests' stand-in)."""

    @property
    def event_type(self) -> Any: ...
    @property
    def timestamp_ns(self) -> int: ...
    @property
    def line_offset(self) -> int: ...
    @property
    def line_seqno(self) -> int: ...


@dataclass
class ConversionState:
    """Per-line last sequence numbers, to notice events the kernel buffer dropped."""

    last_seqno: dict[int, int]
    lost: int = 0
    unknown_line: int = 0


def _is_rising(event_type: Any) -> bool:
    name = getattr(event_type, "name", str(event_type))
    if name.endswith("RISING_EDGE"):
        return True
    if name.endswith("FALLING_EDGE"):
        return False
    raise ValueError(f"unknown GPIO edge event type {event_type!r}")


def events_to_edges(
    events: Iterable[GpioEvent],
    lines: Sequence[int],
    dark_high: bool = True,
    state: ConversionState | None = None,
) -> list[Edge]:
    """Convert GPIO edge events to (t s, sensor, rising) edges.

    Args:
        events: gpiod EdgeEvents (event_type, timestamp_ns, line_offset, line_seqno).
        lines: line offsets of sensor 0 and sensor 1, in that order.
        dark_high: True if the sensor output goes high over a dark line (a rising GPIO edge is
            then the spot entering a line); False for an output that goes low.
        state: carries sequence numbers across calls; ``lost`` counts events the kernel
            dropped (gaps in line_seqno), ``unknown_line`` events on other lines.
    """
    index = {off: i for i, off in enumerate(lines)}
    out: list[Edge] = []
    for ev in events:
        sensor = index.get(int(ev.line_offset))
        if sensor is None:
            if state is not None:
                state.unknown_line += 1
            continue
        if state is not None:
            prev = state.last_seqno.get(sensor)
            seq = int(ev.line_seqno)
            if prev is not None and seq > prev + 1:
                state.lost += seq - prev - 1
            state.last_seqno[sensor] = seq
        rising = _is_rising(ev.event_type) == dark_high
        out.append((int(ev.timestamp_ns) * 1e-9, sensor, rising))
    return out


class GpioEdgeSource:
    """Reader thread on a gpiod line request; ``drain()`` returns the queued edges in order."""

    def __init__(
        self, chip: str, lines: Sequence[int], dark_high: bool = True, consumer: str = "mts_line_sensors"
    ) -> None:
        if len(lines) != 2:
            raise ValueError(f"gpio_lines must name exactly two line offsets, got {list(lines)}")
        import gpiod  # the libgpiod v2 bindings, only needed on the rig
        from gpiod.line import Clock, Direction
        from gpiod.line import Edge as GpioEdge

        self.lines = [int(x) for x in lines]
        self.dark_high = dark_high
        self.state = ConversionState(last_seqno={})
        settings = gpiod.LineSettings(
            direction=Direction.INPUT, edge_detection=GpioEdge.BOTH, event_clock=Clock.REALTIME
        )
        self._request = gpiod.request_lines(chip, consumer=consumer, config={tuple(self.lines): settings})
        self._queue: queue.SimpleQueue[Edge] = queue.SimpleQueue()
        self._stop = threading.Event()
        self.error: str | None = None
        self._thread = threading.Thread(target=self._run, name="gpio-edges", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                if self._request.wait_edge_events(0.1):
                    for e in events_to_edges(
                        self._request.read_edge_events(), self.lines, self.dark_high, self.state
                    ):
                        self._queue.put(e)
        except Exception as e:  # the chip went away: reported by the node
            self.error = f"{type(e).__name__}: {e}"

    def drain(self) -> list[Edge]:
        out: list[Edge] = []
        while True:
            try:
                out.append(self._queue.get_nowait())
            except queue.Empty:
                return out

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        try:
            self._request.release()
        except Exception:
            pass
