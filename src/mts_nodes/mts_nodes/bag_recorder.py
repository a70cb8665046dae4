"""bag_recorder: records topics (raw CDR) into a rosbag2 MCAP bag, as `ros2 bag record -s mcap`.

Topics are discovered every ``discovery_period`` seconds, so topics that appear later are
picked up. Selection: ``topics`` (names, relative ones resolved in the node's namespace)
and/or ``regex`` (full match on the absolute name); when both are empty, ``all`` records
every topic. ``exclude`` (regex) removes topics from any selection; hidden topics are never
recorded. Subscription QoS follows what the publishers offer (rosbag2's rule): RELIABLE only
if every publisher is reliable, TRANSIENT_LOCAL only if every publisher is; KEEP_LAST 10000 (half a second at 20 kHz, so a
scheduling hiccup of the recorder does not overwrite unread samples).

The recording subscriptions are polled (``framework.PolledReaders``): they live on a companion
node, ``bag_recorder_readers``, that no executor spins, and a thread takes every waiting
message (``take_message`` until None) every ``poll_period``, so the recorder wakes a few
hundred times a second whatever the message rate, instead of once per message; the readers'
histories (KEEP_LAST 10000) hold what arrives in between. The messages go onto a queue that
a writer thread drains into mts_core.bag.BagWriter. The executor (services, discovery,
diagnostics) never does file I/O. log_time is the receive time (rmw's received_timestamp, or the node's clock when
use_sim_time is set), publish_time the source timestamp.

Services, private (~/start: /<ns>/<node name>/start): bag_recorder/start, bag_recorder/stop (std_srvs/Trigger; stop closes the bag,
start opens a new one, ``<output>_<n>`` after the first), bag_recorder/pause
(std_srvs/SetBool; true pauses: messages are dropped until resumed). On SIGINT/SIGTERM the
bag is closed cleanly (summary + metadata.yaml).
"""

from __future__ import annotations

import collections
import errno
import re
import threading
from datetime import datetime
from pathlib import Path
from typing import Any

from mts_core.bag.mcap_writer import COMPRESSIONS
from mts_core.bag.metadata import DURABILITY, HISTORY, LIVELINESS, RELIABILITY, default_qos
from mts_core.bag.schema import type_description_hash
from mts_core.bag.writer import MIN_SPLIT_SIZE, BagWriter
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_srvs.srv import SetBool, Trigger

from mts_nodes.framework import (
    ERROR,
    OK,
    WARN,
    Diagnostics,
    Param,
    ParameterError,
    Parameters,
    PolledReaders,
    adapted_qos,
    exit_process,
    interface_class,
    name_os_thread,
    regex_check,
    run,
    uninterruptible,
)


def write_failure(e: BaseException) -> str:
    """What went wrong writing, in the OS's words (disk full named as such)."""
    if isinstance(e, OSError) and not e.strerror:
        return str(e)
    if isinstance(e, OSError):
        reason = str(e.strerror) + (" (disk full)" if e.errno == errno.ENOSPC else "")
        return f"{reason}: {e.filename}" if e.filename else reason
    return f"{type(e).__name__}: {e}"


def _duration(d: Any) -> dict[str, int]:
    ns = int(d.nanoseconds)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_to_dict(q: QoSProfile) -> dict[str, Any]:
    """An rclpy QoSProfile (as discovery reports it) -> the bag's QoS dict (policy names)."""
    d = default_qos()
    d.update(
        history=HISTORY.get(int(q.history), "unknown"),
        depth=int(q.depth),
        reliability=RELIABILITY.get(int(q.reliability), "unknown"),
        durability=DURABILITY.get(int(q.durability), "unknown"),
        deadline=_duration(q.deadline),
        lifespan=_duration(q.lifespan),
        liveliness=LIVELINESS.get(int(q.liveliness), "unknown"),
        liveliness_lease_duration=_duration(q.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions),
    )
    return d


def _check_size(value: Any) -> str | None:
    if value != 0 and value < MIN_SPLIT_SIZE:
        return f"max_bag_size = {value} B: must be 0 (no split) or at least {MIN_SPLIT_SIZE} B"
    return None


CACHE_DEFAULT = 768 * 1024  # B: the writer's chunk size, a chunk written once it holds this much
CACHE_MIN = 1024  # B: the smallest chunk the MCAP writer takes
CACHE_MAX = 1 << 30  # B: a chunk is built in memory; more than 1 GiB of it is a mistake

PARAMS = [
    Param(
        "output", "", "bag directory to create (empty: rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory)"
    ),
    Param("topics", [""], "topics to record (relative names resolve in the node's namespace; [''] = none)"),
    Param(
        "regex",
        "",
        "record topics whose absolute name fully matches this regular expression",
        check=regex_check("regex"),
    ),
    Param(
        "exclude",
        "",
        "never record topics whose absolute name fully matches this regular expression",
        check=regex_check("exclude"),
    ),
    Param("all", True, "record every topic when topics and regex are empty"),
    Param(
        "poll_period",
        0.005,
        "s between two passes of the reader thread over the topics' readers",
        lo=0.0005,
        hi=0.5,
    ),
    Param("compression", "none", "MCAP chunk compression", choices=COMPRESSIONS),
    Param(
        "max_bag_size",
        0,
        "split to a new .mcap file after this many bytes (0 = never)",
        lo=0,
        check=_check_size,
    ),
    Param(
        "max_bag_duration", 0.0, "split to a new .mcap file after this much log time, s (0 = never)", lo=0.0
    ),
    Param(
        "flush_interval",
        0.5,
        "an open chunk is written and flushed at most this long after its first message, "
        "s (the most a crash can lose)",
        lo=0.01,
        hi=60.0,
    ),
    Param(
        "max_cache_size",
        CACHE_DEFAULT,
        "bytes of messages an open chunk holds in memory before it is written (rosbag2's "
        f"--max-cache-size; 0 = the smallest chunk the writer takes, {CACHE_MIN} B)",
        lo=0,
        hi=CACHE_MAX,
    ),
    Param("discovery_period", 0.5, "how often new topics are looked for, s", lo=0.05, hi=60.0),
    Param("start_paused", False, "open the bag but drop messages until bag_recorder/pause false"),
]


# Discovery runs on the wall clock: under use_sim_time the sim clock stands still until
# the lockstep plant is released, which waits for this recorder to subscribe.
_STEADY = Clock(clock_type=ClockType.STEADY_TIME)


class BagRecorder(Node):
    def __init__(self) -> None:
        super().__init__("bag_recorder")
        self.params = Parameters(self, PARAMS, on_change=self._on_change)
        self.diag = Diagnostics(self)
        self.diag.set(OK, "starting")
        self._queue: collections.deque[tuple[Any, ...]] = collections.deque()
        self._wake = threading.Event()
        self._lock = threading.Lock()
        self._subs: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self._recording = False
        self._paused = bool(self.params["start_paused"])
        self._bags_opened = 0
        self._received = 0
        self._writer: BagWriter | None = None
        self._writer_error = ""
        self._bag_dir: Path | None = None
        self._use_sim_time = bool(self.get_parameter("use_sim_time").value)
        self._thread = threading.Thread(target=self._write_loop, name="bag_writer", daemon=True)
        self._running = True
        self._thread.start()
        self._readers = PolledReaders(self, lambda: float(self.params["poll_period"]), after_pass=self._taken)
        self.create_service(Trigger, "~/start", self._srv_start)
        self.create_service(Trigger, "~/stop", self._srv_stop)
        self.create_service(SetBool, "~/pause", self._srv_pause)
        # from the bag's opening on, a stop signal waits until the node is built, so that its
        # safe stop closes the bag whole
        with uninterruptible():
            reason = self._start()
            if reason:
                self._running = False
                raise ParameterError(f"bag_recorder: {reason}")
            self._discover()
            self._timer = self.create_timer(
                float(self.params["discovery_period"]), self._discover, clock=_STEADY
            )
            self.create_timer(1.0, self._update_diag, clock=_STEADY)

    # -- parameters ------------------------------------------------------------------------
    def _on_change(self, changes: dict[str, Any]) -> str | None:
        if "discovery_period" in changes:
            self._timer.cancel()
            self._timer = self.create_timer(float(changes["discovery_period"]), self._discover, clock=_STEADY)
        return None

    def _selected(self, name: str) -> bool:
        if any(part.startswith("_") for part in name.split("/")):
            return False
        exclude = self.params["exclude"]
        if exclude and re.fullmatch(exclude, name):
            return False
        listed = [t for t in self.params["topics"] if t]
        regex = self.params["regex"]
        if listed or regex:
            wanted = {self.resolve_topic_name(t) for t in listed}
            return name in wanted or bool(regex and re.fullmatch(regex, name))
        return bool(self.params["all"])

    # -- discovery and subscriptions -----------------------------------------------------------
    def _discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name in self._subs or not types or not self._selected(name):
                continue
            type_name = types[0]
            infos = [i for i in self.get_publishers_info_by_topic(name) if i.topic_type == type_name]
            if not infos:
                continue  # no publisher discovered yet: its QoS decides ours, so wait for it
            try:
                msg_type = interface_class(type_name)
            except (ImportError, AttributeError, ValueError):
                self.diag.count(f"unknown type {type_name}")
                self._subs[name] = None
                continue
            offered = [i.qos_profile for i in infos]
            hashes = [str(i.topic_type_hash) for i in infos]
            type_hash = next((h for h in hashes if h.startswith("RIHS")), "") or type_description_hash(
                type_name
            )
            self._queue.append(("topic", name, type_name, [qos_to_dict(q) for q in offered], type_hash))
            self._types[name] = type_name
            self._subs[name] = self._subscribe(name, msg_type, adapted_qos(offered))
            self.get_logger().info(f"recording {name} [{type_name}]")

    def _subscribe(self, name: str, msg_type: Any, qos: QoSProfile) -> Any:
        queue = self._queue
        clock = self.get_clock()
        sim = self._use_sim_time

        def sink(data: bytes, info: dict[str, int]) -> None:  # on the readers' thread
            if self._recording and not self._paused:
                log = clock.now().nanoseconds if sim else info["received_timestamp"]
                queue.append((name, log, info["source_timestamp"], data))

        return self._readers.add(msg_type, name, qos, sink)

    def _taken(self, n: int) -> None:
        self._received += n
        self._wake.set()

    # -- writer thread ----------------------------------------------------------------------------
    def _write_loop(self) -> None:
        # named for ps -L; it keeps the normal scheduler: at the recorder's priority,
        # compressing a backlog without a pause, it could starve the DDS threads (normal) that
        # receive the samples the poll thread takes (which does run at it)
        name_os_thread()
        topics: dict[str, tuple[Any, ...]] = {}
        while self._running or self._queue:
            self._wake.wait(timeout=0.05)
            self._wake.clear()
            w = self._writer
            try:
                while self._queue:
                    item = self._queue.popleft()
                    if item[0] == "topic":
                        topics[item[1]] = item
                        if w is not None:
                            w.add_topic(item[1], item[2], item[3], item[4])
                    elif item[0] == "open":
                        w = self._writer = item[1]
                        for t in topics.values():
                            w.add_topic(t[1], t[2], t[3], t[4])
                        item[2].set()
                    elif item[0] == "close":
                        if w is not None:
                            w.close()
                        w = self._writer = None
                        item[1].set()
                    elif w is not None:
                        w.write(item[0], item[1], item[2], item[3])
                if w is not None:
                    w.tick()
            except Exception as e:  # disk full, I/O error: the recording is over
                self._recording = False
                on_disk = w.messages_on_disk if w is not None else 0
                if w is not None:
                    w.abandon()  # no summary attempted on a disk that refuses writes
                w = self._writer = None
                self._writer_error = write_failure(e)
                exit_process(
                    1,
                    f"bag_recorder: cannot write the bag {self._bag_dir}: {self._writer_error}; "
                    f"at least {on_disk} messages recorded before the failure are on disk (in whole "
                    f"chunks; `mts bag recover {self._bag_dir} -o DIR` reads them, and what the cut "
                    f"chunk holds)",
                )

    def _next_dir(self) -> Path:
        out = self.params["output"] or datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
        path = Path(out) if self._bags_opened == 0 else Path(f"{out}_{self._bags_opened}")
        return path.expanduser().resolve()

    def _start(self) -> str:
        with self._lock:
            if self._recording:
                return ""
            path = self._next_dir()
            try:
                w = BagWriter(
                    path,
                    compression=self.params["compression"],
                    max_bag_size=int(self.params["max_bag_size"]),
                    max_bag_duration=float(self.params["max_bag_duration"]),
                    flush_interval=float(self.params["flush_interval"]),
                    chunk_size=max(CACHE_MIN, int(self.params["max_cache_size"])),
                )
            except (OSError, ValueError) as e:
                return f"cannot create bag {path}: {write_failure(e)}"
            done = threading.Event()
            self._queue.append(("open", w, done))
            self._wake.set()
            done.wait(5.0)
            self._bags_opened += 1
            self._bag_dir = path
            self._writer_error = ""
            self._recording = True
            self.get_logger().info(f"recording into {path}")
            return ""

    def _stop(self, timeout: float = 30.0) -> bool:
        with self._lock:
            if not self._recording and self._writer is None:
                return False
            self._recording = False
            done = threading.Event()
            self._queue.append(("close", done))
            self._wake.set()
            ok = done.wait(timeout)
            self.get_logger().info(f"closed bag {self._bag_dir} ({self._received} messages received so far)")
            return ok

    # -- services -----------------------------------------------------------------------------------
    def _srv_start(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self._recording:
            res.success, res.message = False, f"already recording into {self._bag_dir}"
            return res
        reason = self._start()
        res.success = not reason
        res.message = reason or f"recording into {self._bag_dir}"
        return res

    def _srv_stop(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if not self._recording:
            res.success, res.message = False, "not recording"
            return res
        ok = self._stop()
        res.success = ok
        res.message = f"closed {self._bag_dir}" if ok else f"timed out closing {self._bag_dir}"
        return res

    def _srv_pause(self, req: SetBool.Request, res: SetBool.Response) -> SetBool.Response:
        self._paused = bool(req.data)
        res.success = True
        res.message = "paused" if self._paused else "recording"
        return res

    def _update_diag(self) -> None:
        w = self._writer
        self.diag.kv.update(
            bag=str(self._bag_dir or ""),
            topics=len([s for s in self._subs.values() if s is not None]),
            received=self._received,
            written=w.message_count if w is not None else 0,
            queued=len(self._queue),
            paused=self._paused,
        )
        if self._writer_error:
            self.diag.set(ERROR, f"writing failed: {self._writer_error}")
        elif self._paused:
            self.diag.set(WARN, "paused")
        elif self._recording:
            self.diag.set(OK, "recording")
        else:
            self.diag.set(OK, "stopped")

    # -- shutdown ---------------------------------------------------------------------------------------
    def safe_stop(self) -> None:
        """Close the bag cleanly (summary + metadata.yaml) before the context shuts down:
        what the readers still hold is taken first."""
        self._readers.drain()
        self._stop()
        self._running = False
        self._wake.set()
        self._thread.join(timeout=30.0)

    def destroy_node(self) -> None:
        if self._running:
            self.safe_stop()
        self._readers.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run(BagRecorder, args)


if __name__ == "__main__":
    raise SystemExit(main())
