"""bag_player: replays a rosbag2 MCAP bag, as `ros2 bag play`.

Messages are published raw (the recorded CDR bytes) in log-time order, paced by log time
and ``rate``; ``start_offset`` (s) skips the beginning; ``loop`` starts over at the end;
``topics``, ``regex``, ``exclude_topics`` and ``exclude_regex`` select topics as rosbag2's
MCAP reader does (a listed topic or one whose whole name matches ``regex``, minus the
excluded); ``remap`` (``from:=to`` entries) renames topics; ``delay`` (s) waits before each
pass; ``playback_duration`` (s, negative: no limit) stops at that much bag time after the
start; ``clock`` publishes /clock (rosgraph_msgs/Clock) at ``clock_rate`` Hz with the
playback time, for nodes running with use_sim_time (a recorded /clock is then not replayed).
Publisher QoS comes from the recorded ``offered_qos_profiles`` (reliability and durability of
the first offer; KEEP_LAST with at least depth 100). Without ``loop`` the node exits at the
end. ``rate`` may change while playing; playback goes on from where it is.

Services, private (``~/pause`` is /<ns>/<node name>/pause), rosbag2_player's with
rosbag2_interfaces' types and semantics (jazzy's player.cpp): pause, resume, toggle_paused,
is_paused, get_rate, set_rate (success false for a rate outside the parameter's range),
play_next (publishes the next message; false unless paused), burst (that many messages, 0
for the rest of the bag; 0 unless paused), seek (jump to a bag time, clamped to the start;
false once playback has ended, as this node then exits). ``mts bag play`` names the node
``rosbag2_player``, as ``ros2 bag play`` does.

Keyboard controls (``keyboard_controls``, on in ``mts bag play`` when stdin is a terminal), as
``ros2 bag play`` has them: SPACE pauses and resumes, RIGHT plays the next message while
paused (``s`` too, mts's older key), UP and DOWN add and subtract 0.1 to the rate.

Also here, for code that reads bags with rclpy types: ``deserialize(msgtype, raw)`` and
``read_ros_messages(bag, topics)`` (mts_core.bag.reader with rclpy deserialization).
"""

from __future__ import annotations

import math
import os
import re
import select
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from typing import Any

from mts_core.bag.reader import BagError, open_bag, read_messages
from mts_core.bag.schema import normalize_type
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbag2_interfaces.srv import (
    Burst,
    GetRate,
    IsPaused,
    Pause,
    PlayNext,
    Resume,
    Seek,
    SetRate,
    TogglePaused,
)
from rosgraph_msgs.msg import Clock

from mts_nodes.framework import (
    ERROR,
    OK,
    WARN,
    Diagnostics,
    Param,
    ParameterError,
    Parameters,
    interface_class,
    ns_to_stamp,
    run,
)


def deserialize(msgtype: str, raw: bytes) -> Any:
    """Raw CDR of type 'pkg/msg/Type' (or 'pkg/Type') -> the rclpy message object."""
    return deserialize_message(raw, interface_class(normalize_type(msgtype)))


def read_ros_messages(bag: str, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, int, Any]]:
    """(topic, log_time_ns, publish_time_ns, rclpy message) for every message of a bag."""
    classes: dict[str, Any] = {}
    for topic, msgtype, log_t, pub_t, raw in read_messages(bag, topics):
        cls = classes.get(msgtype)
        if cls is None:
            cls = classes[msgtype] = interface_class(msgtype)
        yield topic, log_t, pub_t, deserialize_message(raw, cls)


def qos_from_offers(offers: list[dict[str, Any]]) -> QoSProfile:
    """Publisher QoS that matches what the original publishers offered."""
    first = offers[0] if offers else {}
    depth = int(first.get("depth", 0) or 0)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(depth, 100),
        reliability=ReliabilityPolicy.BEST_EFFORT
        if first.get("reliability") == "best_effort"
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if first.get("durability") == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )


def _parse_remaps(entries: list[str]) -> dict[str, str] | str:
    out: dict[str, str] = {}
    for e in entries:
        if not e:
            continue
        if ":=" not in e:
            return f"remap entry {e!r} is not of the form from:=to"
        a, b = e.split(":=", 1)
        if not a or not b:
            return f"remap entry {e!r} has an empty side"
        out[a] = b
    return out


def _check_remap(value: Any) -> str | None:
    r = _parse_remaps(list(value))
    return r if isinstance(r, str) else None


def _check_regex(value: Any) -> str | None:
    try:
        re.compile(str(value))
    except re.error as e:
        return f"{value!r} is not a regular expression ({e})"
    return None


def select_topics(
    names: Iterable[str],
    topics: Iterable[str] = (),
    regex: str = "",
    exclude_topics: Iterable[str] = (),
    exclude_regex: str = "",
) -> list[str]:
    """The topics rosbag2's MCAP reader plays (jazzy's mcap_storage.cpp): all when neither
    ``topics`` nor ``regex`` is given, else those listed or whose whole name matches ``regex``
    (std::regex_match); then those listed in ``exclude_topics`` or matching ``exclude_regex``
    dropped."""
    keep, drop = set(topics) - {""}, set(exclude_topics) - {""}
    inc, exc = (re.compile(regex) if regex else None), (re.compile(exclude_regex) if exclude_regex else None)
    out = []
    for n in names:
        if (keep or inc) and n not in keep and not (inc and inc.fullmatch(n)):
            continue
        if n in drop or (exc and exc.fullmatch(n)):
            continue
        out.append(n)
    return out


PARAMS = [
    Param("bag", "", "bag directory or .mcap file to play", read_only=True),
    Param("rate", 1.0, "playback speed factor (2.0 = twice as fast)", lo=0.001, hi=1000.0),
    Param("loop", False, "start over at the end instead of exiting"),
    Param("start_offset", 0.0, "skip this much of the bag's beginning, s", lo=0.0, read_only=True),
    Param("topics", [""], "play only these topics (absolute names as recorded; [''] = all)", read_only=True),
    Param(
        "regex",
        "",
        "also play topics whose whole name matches this regex ('' = none)",
        check=_check_regex,
        read_only=True,
    ),
    Param("exclude_topics", [""], "do not play these topics", read_only=True),
    Param(
        "exclude_regex",
        "",
        "do not play topics whose whole name matches this regex",
        check=_check_regex,
        read_only=True,
    ),
    Param("delay", 0.0, "s, wait this long before playing (each loop)", lo=0.0, hi=3600.0, read_only=True),
    Param(
        "playback_duration",
        -1.0,
        "s of bag time to play from the start (negative: all)",
        lo=-1.0,
        read_only=True,
    ),
    Param("remap", [""], "topic renames as from:=to entries", check=_check_remap, read_only=True),
    Param("clock", False, "publish /clock with the playback time"),
    Param(
        "clock_rate",
        40.0,
        "/clock publication rate, Hz (rosbag2's default for --clock)",
        lo=1.0,
        hi=10000.0,
        read_only=True,
    ),
    Param("start_paused", False, "wait for ~/resume (or ~/play_next) before the first message"),
    Param(
        "keyboard_controls",
        False,
        "read SPACE (pause/resume), RIGHT or s (play next), UP/DOWN (rate +0.1, -0.1) from stdin "
        "when it is a terminal",
        read_only=True,
    ),
]
RATE_STEP = 0.1  # UP adds this to the rate, DOWN subtracts it (rosbag2's "Increase Rate 10%")
STEP_WAIT = 2.0  # s, the longest play_next waits for the playback thread to publish
KEYS = {
    b" ": "toggle",
    b"\x1b[C": "step",  # RIGHT, rosbag2's play-next key
    b"\x1bOC": "step",
    b"s": "step",  # mts's own, kept
    b"\x1b[A": "faster",
    b"\x1b[B": "slower",
    b"\x1bOA": "faster",
    b"\x1bOB": "slower",
}


class BagPlayer(Node):
    def __init__(self) -> None:
        super().__init__("bag_player")
        self._cv = threading.Condition()
        self._paused = False
        self.params = Parameters(self, PARAMS, on_change=self._on_change)
        self.diag = Diagnostics(self)
        self.diag.set(OK, "starting")
        path = self.params["bag"]
        if not path:
            raise ParameterError("bag_player: parameter bag (directory or .mcap file) is required")
        try:
            self._bag = open_bag(path)
            info = self._bag.info()
        except BagError as e:
            raise ParameterError(f"bag_player: {e}") from e
        remaps = _parse_remaps(list(self.params["remap"]))
        assert isinstance(remaps, dict)
        chosen = set(
            select_topics(
                [t.name for t in info.topics],
                self.params["topics"],
                self.params["regex"],
                [*self.params["exclude_topics"], *(["/clock"] if self.params["clock"] else [])],
                self.params["exclude_regex"],
            )
        )
        self._pubs: dict[str, Any] = {}
        for t in info.topics:
            if t.name not in chosen:
                continue
            try:
                cls = interface_class(normalize_type(t.type))
            except (ImportError, AttributeError, ValueError):
                self.get_logger().warning(f"skipping {t.name}: type {t.type} is not installed")
                self.diag.count(f"uninstalled type {t.type}")
                continue
            out = remaps.get(t.name, t.name)
            self._pubs[t.name] = self.create_publisher(cls, out, qos_from_offers(t.offered_qos_profiles))
        self._topics = sorted(self._pubs)
        self._start_ns = info.starting_time_ns + int(float(self.params["start_offset"]) * 1e9)
        self._end_ns = info.end_time_ns
        duration = float(self.params["playback_duration"])
        self._until = self._start_ns + int(duration * 1e9) if duration >= 0 else None
        self._clock_pub = self.create_publisher(Clock, "/clock", 10) if self.params["clock"] else None
        self._paused = bool(self.params["start_paused"])
        self._steps = 0  # play_next requests the playback thread has not served yet
        self._stepped = 0  # messages published by play_next
        self._seek_ns: int | None = None  # a seek the playback thread has not served yet
        self._bag_now = self._start_ns  # playback time while paused / at the base
        self._base_wall = time.monotonic()
        self._published = 0
        self._loops = 0
        self._done = False
        self._create_control_services()
        if self._clock_pub is not None:
            self.create_timer(1.0 / float(self.params["clock_rate"]), self._publish_clock)
        self.create_timer(1.0, self._update_diag)
        self._stop = False
        self._thread = threading.Thread(target=self._play, name="bag_play", daemon=True)
        self._thread.start()
        if self.params["keyboard_controls"] and sys.stdin.isatty():
            threading.Thread(target=self._keyboard, name="bag_play_keys", daemon=True).start()

    def _on_change(self, changes: dict[str, Any]) -> str | None:
        if "rate" in changes:
            with self._cv:  # go on from where playback is, at the new rate
                if not self._paused:
                    self._rebase(self._now_locked())
                self._cv.notify_all()
        return None

    # -- time -------------------------------------------------------------------------------
    def playback_time(self) -> int:
        """The bag time (ns) playback is at now."""
        with self._cv:
            return self._now_locked()

    def _now_locked(self) -> int:
        if self._paused:
            return self._bag_now
        rate = float(self.params["rate"])
        return self._bag_now + int((time.monotonic() - self._base_wall) * rate * 1e9)

    def _rebase(self, bag_ns: int) -> None:
        self._bag_now = bag_ns
        self._base_wall = time.monotonic()

    def _publish_clock(self) -> None:
        if self._clock_pub is None or self._done:
            return
        t = min(self.playback_time(), self._end_ns)
        msg = Clock()
        msg.clock = ns_to_stamp(t)
        self._clock_pub.publish(msg)

    # -- playback thread ------------------------------------------------------------------------
    def _play(self) -> None:
        try:
            start, sought = self._start_ns, False
            while not self._stop:
                if not sought and not self._sleep(float(self.params["delay"])):
                    return
                with self._cv:
                    self._rebase(start)
                sought = False
                for topic, _, log_t, _, raw in self._bag.messages(self._topics, start_ns=start):
                    if self._until is not None and log_t > self._until:
                        break
                    due = self._wait_until(log_t)
                    if due == "stop":
                        return
                    if due == "seek":
                        break
                    pub = self._pubs.get(topic)
                    if pub is not None:
                        pub.publish(raw)
                        self._published += 1
                    if due == "step":
                        with self._cv:
                            self._stepped += 1
                            self._cv.notify_all()
                with self._cv:
                    if self._seek_ns is not None:
                        start, sought, self._seek_ns = self._seek_ns, True, None
                        continue
                if not self.params["loop"]:
                    break
                self._loops += 1
                start = self._start_ns
        except BagError as e:
            self.get_logger().error(str(e))
            self.diag.set(ERROR, str(e))
        except Exception as e:  # the context went away under us at shutdown
            if not self._stop:
                self.get_logger().error(f"playback stopped: {type(e).__name__}: {e}")
        with self._cv:
            self._done = True
            self._cv.notify_all()
        self.get_logger().info(f"played {self._published} messages")
        if not self.params["loop"] and not self._stop:
            time.sleep(0.3)  # let the last messages leave before the process ends
            self.context.try_shutdown()

    def _sleep(self, seconds: float) -> bool:
        """rosbag2's --delay: wait ``seconds`` of wall time; False when stopping."""
        end = time.monotonic() + seconds
        with self._cv:
            while not self._stop and (left := end - time.monotonic()) > 0:
                self._cv.wait(min(0.1, left))
            return not self._stop

    def _wait_until(self, log_t: int) -> str:
        """Block until the message at log_t is due: "due", "step" (due as play_next's), "seek"
        (a seek came: restart from it) or "stop"."""
        with self._cv:
            while not self._stop:
                if self._seek_ns is not None:
                    return "seek"
                if self._paused:
                    if self._steps > 0:
                        self._steps -= 1
                        self._bag_now = max(self._bag_now, log_t)
                        return "step"
                    self._cv.wait(0.1)
                    continue
                now = self._now_locked()
                if now >= log_t:
                    return "due"
                rate = float(self.params["rate"])
                self._cv.wait(min(0.1, (log_t - now) / 1e9 / rate))
            return "stop"

    # -- rosbag2_player's controls (services and keys) --------------------------------------------
    def pause(self) -> str:
        with self._cv:
            if not self._paused:
                self._bag_now = self._now_locked()
                self._paused = True
            self._cv.notify_all()
            return f"paused at {self._bag_now / 1e9:.9f} s"

    def resume(self) -> str:
        with self._cv:
            if self._paused:
                self._paused = False
                self._rebase(self._bag_now)
            self._cv.notify_all()
        return "playing"

    def toggle_paused(self) -> str:
        with self._cv:
            paused = self._paused
        return self.resume() if paused else self.pause()

    def is_paused(self) -> bool:
        with self._cv:
            return self._paused

    def set_rate(self, rate: float) -> str | None:
        """rosbag2's set_rate; why a rate is refused (not finite, outside the parameter's
        range), None when it is set."""
        if not math.isfinite(rate):
            return f"rate {rate} is not a number"
        result = self.set_parameters([Parameter("rate", value=float(rate))])[0]
        return None if result.successful else result.reason

    def play_next(self) -> bool:
        """Publish the next message while paused (rosbag2's play_next): True once it is out;
        False when playing, at the end of the bag, or when it did not go within STEP_WAIT."""
        with self._cv:
            if not self._paused or self._done:
                return False
            want = self._stepped + self._steps + 1
            self._steps += 1
            self._cv.notify_all()
            end = time.monotonic() + STEP_WAIT
            while self._stepped < want and not (self._done or self._stop) and time.monotonic() < end:
                self._cv.wait(0.05)
            if self._stepped < want:
                self._steps = max(0, self._steps - 1)  # not served: withdrawn
                return False
            return True

    def burst(self, count: int) -> int:
        """rosbag2's burst: play_next ``count`` times (0: to the end); how many went out."""
        if not self.is_paused():
            return 0
        n = 0
        while count == 0 or n < count:
            if not self.play_next():
                break
            n += 1
        return n

    def seek(self, bag_ns: int) -> bool:
        """Jump to bag time ``bag_ns`` (clamped to the start), paused or playing; False once
        playback has ended (the node is on its way out)."""
        with self._cv:
            if self._done:
                return False
            self._seek_ns = max(int(bag_ns), self._start_ns)
            self._rebase(self._seek_ns)
            self._cv.notify_all()
            return True

    def _create_control_services(self) -> None:
        def srv(kind: Any, name: str, answer: Any) -> None:
            def cb(req: Any, res: Any) -> Any:
                answer(req, res)
                return res

            self.create_service(kind, f"~/{name}", cb)

        srv(Pause, "pause", lambda q, r: self.pause())
        srv(Resume, "resume", lambda q, r: self.resume())
        srv(TogglePaused, "toggle_paused", lambda q, r: self.toggle_paused())
        srv(IsPaused, "is_paused", lambda q, r: setattr(r, "paused", self.is_paused()))
        srv(GetRate, "get_rate", lambda q, r: setattr(r, "rate", float(self.params["rate"])))
        srv(SetRate, "set_rate", lambda q, r: setattr(r, "success", self.set_rate(q.rate) is None))
        srv(PlayNext, "play_next", lambda q, r: setattr(r, "success", self.play_next()))
        srv(Burst, "burst", lambda q, r: setattr(r, "actually_burst", self.burst(int(q.num_messages))))
        srv(Seek, "seek", lambda q, r: setattr(r, "success", self.seek(q.time.sec * 10**9 + q.time.nanosec)))

    # -- keyboard ---------------------------------------------------------------------------------
    def _keyboard(self) -> None:
        """Keys from the terminal on stdin (cbreak mode, restored when playback ends)."""
        import termios
        import tty

        fd = sys.stdin.fileno()
        saved = termios.tcgetattr(fd)
        say = sys.stderr
        print(
            "Press SPACE to pause/resume, RIGHT (or s) to play the next message while paused, "
            f"UP/DOWN to change the rate (+/-{RATE_STEP:g})",
            file=say,
            flush=True,
        )
        try:
            tty.setcbreak(fd)
            while not self._stop and not self._done:
                ready, _, _ = select.select([fd], [], [], 0.1)
                if not ready:
                    continue
                data = os.read(fd, 16)
                if not data:
                    return
                for key in _split_keys(data):
                    said = self.key(KEYS.get(key, ""))
                    if said:
                        print(said, file=say, flush=True)
        except (OSError, termios.error):
            return
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, saved)

    def key(self, action: str) -> str:
        """Apply one key's action; what to tell the operator ('' for an unknown key)."""
        if action == "toggle":
            with self._cv:
                paused = self._paused
            return self.resume().capitalize() if paused else self.pause().capitalize()
        if action == "step":
            if not self.is_paused():
                return "RIGHT (or s) plays the next message only while paused (press SPACE first)"
            return "played the next message" if self.play_next() else "no next message"
        if action in ("faster", "slower"):
            rate = float(self.params["rate"])
            new = rate + RATE_STEP if action == "faster" else rate - RATE_STEP
            refused = self.set_rate(new)
            return f"rate {float(self.params['rate']):.3f}" if refused is None else f"rate kept: {refused}"
        return ""

    def _update_diag(self) -> None:
        self.diag.kv.update(
            published=self._published,
            loops=self._loops,
            paused=self._paused,
            time=f"{self.playback_time() / 1e9:.3f}",
        )
        if self.diag.level != ERROR:
            self.diag.set(
                WARN if self._paused else OK,
                "paused" if self._paused else ("done" if self._done else "playing"),
            )

    def safe_stop(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        self._thread.join(timeout=2.0)

    def destroy_node(self) -> None:
        if not self._stop:
            self.safe_stop()
        super().destroy_node()


def _split_keys(data: bytes) -> list[bytes]:
    """Bytes read from a terminal -> keys (an arrow is one 3-byte escape sequence)."""
    keys, i = [], 0
    while i < len(data):
        if data[i : i + 1] == b"\x1b" and i + 2 < len(data) and data[i + 1 : i + 2] in (b"[", b"O"):
            keys.append(data[i : i + 3])
            i += 3
        else:
            keys.append(data[i : i + 1])
            i += 1
    return keys


def main(args: list[str] | None = None) -> int:
    return run(BagPlayer, args)


if __name__ == "__main__":
    raise SystemExit(main())
