"""bag_player: replays a rosbag2 MCAP bag, as `ros2 bag play`.

Messages are published raw (the recorded CDR bytes) in log-time order, paced by log time
and ``rate``; ``start_offset`` (s) skips the beginning; ``loop`` starts over at the end;
``topics`` filters; ``remap`` (``from:=to`` entries) renames topics; ``clock`` publishes
/clock (rosgraph_msgs/Clock) at ``clock_rate`` Hz with the playback time, for nodes running
with use_sim_time. Publisher QoS comes from the recorded ``offered_qos_profiles``
(reliability and durability of the first offer; KEEP_LAST with at least depth 100).
Services, private (``~/pause`` is /<ns>/<node name>/pause): bag_player/pause, resume and step
(std_srvs/Trigger; step publishes the next message while paused). Without ``loop`` the node
exits at the end. ``rate`` may change while playing; playback goes on from where it is.

Keyboard controls (``keyboard_controls``, on in ``mts bag play`` when stdin is a terminal), as
``ros2 bag play`` has them: SPACE pauses and resumes, RIGHT plays the next message while
paused (``s`` too, mts's older key), UP and DOWN multiply and divide the rate by 1.1.

Also here, for code that reads bags with rclpy types: ``deserialize(msgtype, raw)`` and
``read_ros_messages(bag, topics)`` (mts_core.bag.reader with rclpy deserialization).
"""

from __future__ import annotations

import os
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
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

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


PARAMS = [
    Param("bag", "", "bag directory or .mcap file to play", read_only=True),
    Param("rate", 1.0, "playback speed factor (2.0 = twice as fast)", lo=0.001, hi=1000.0),
    Param("loop", False, "start over at the end instead of exiting"),
    Param("start_offset", 0.0, "skip this much of the bag's beginning, s", lo=0.0, read_only=True),
    Param("topics", [""], "play only these topics (absolute names as recorded; [''] = all)", read_only=True),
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
    Param("start_paused", False, "wait for bag_player/resume (or step) before the first message"),
    Param(
        "keyboard_controls",
        False,
        "read SPACE (pause/resume), s (step), UP/DOWN (rate x1.1, /1.1) from stdin when it is a terminal",
        read_only=True,
    ),
]
RATE_STEP = 1.1  # UP multiplies the rate by this, DOWN divides it (as ros2 bag play)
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
        wanted = [t for t in self.params["topics"] if t]
        self._pubs: dict[str, Any] = {}
        for t in info.topics:
            if wanted and t.name not in wanted:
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
        self._clock_pub = self.create_publisher(Clock, "/clock", 10) if self.params["clock"] else None
        self._paused = bool(self.params["start_paused"])
        self._steps = 0
        self._bag_now = self._start_ns  # playback time while paused / at the base
        self._base_wall = time.monotonic()
        self._published = 0
        self._loops = 0
        self._done = False
        self.create_service(Trigger, "~/pause", self._srv_pause)
        self.create_service(Trigger, "~/resume", self._srv_resume)
        self.create_service(Trigger, "~/step", self._srv_step)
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
            while not self._stop:
                with self._cv:
                    self._rebase(self._start_ns)
                for topic, _, log_t, _, raw in self._bag.messages(self._topics, start_ns=self._start_ns):
                    if not self._wait_until(log_t):
                        return
                    pub = self._pubs.get(topic)
                    if pub is not None:
                        pub.publish(raw)
                        self._published += 1
                if not self.params["loop"]:
                    break
                self._loops += 1
        except BagError as e:
            self.get_logger().error(str(e))
            self.diag.set(ERROR, str(e))
        except Exception as e:  # the context went away under us at shutdown
            if not self._stop:
                self.get_logger().error(f"playback stopped: {type(e).__name__}: {e}")
        self._done = True
        self.get_logger().info(f"played {self._published} messages")
        if not self.params["loop"] and not self._stop:
            time.sleep(0.3)  # let the last messages leave before the process ends
            self.context.try_shutdown()

    def _wait_until(self, log_t: int) -> bool:
        """Block until the message at log_t is due; False when stopping."""
        with self._cv:
            while not self._stop:
                if self._paused:
                    if self._steps > 0:
                        self._steps -= 1
                        self._bag_now = max(self._bag_now, log_t)
                        return True
                    self._cv.wait(0.1)
                    continue
                now = self._now_locked()
                if now >= log_t:
                    return True
                rate = float(self.params["rate"])
                self._cv.wait(min(0.1, (log_t - now) / 1e9 / rate))
            return False

    # -- pause, resume, step (services and keys) --------------------------------------------------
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

    def step(self) -> str | None:
        """One message while paused; None (refused) when playing."""
        with self._cv:
            if not self._paused:
                return None
            self._steps += 1
            self._cv.notify_all()
        return "stepped one message"

    def _srv_pause(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.success, res.message = True, self.pause()
        return res

    def _srv_resume(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.success, res.message = True, self.resume()
        return res

    def _srv_step(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        said = self.step()
        res.success = said is not None
        res.message = said or "step needs the player paused (bag_player/pause)"
        return res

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
            f"UP/DOWN to change the rate (x{RATE_STEP:g})",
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
            return self.step() or "RIGHT (or s) steps only while paused (press SPACE first)"
        if action in ("faster", "slower"):
            rate = float(self.params["rate"])
            new = rate * RATE_STEP if action == "faster" else rate / RATE_STEP
            result = self.set_parameters([Parameter("rate", value=new)])[0]
            return (
                f"rate {float(self.params['rate']):.3f}"
                if result.successful
                else f"rate kept: {result.reason}"
            )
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
