"""What an identification fit reads: the rig's own signals, from a bag or from the twin.

Only topics a rig's bag holds are read: the encoders' shaft angles (``rollers/joint_states``),
the load cells' total force (``nip/force``), the line sensors' sheet state (``sheet/state``),
the speed command (``feed/speed_command``) and the protocol's segment markers
(``identify/segment``). The simulator's own topics (``sim/*``), logs, parameter events and
any plant file a simulated recording used are never read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mts_core.identification.protocol import KINDS, Segment

F64 = NDArray[np.float64]

TOPICS = {
    "joints": "rollers/joint_states",
    "force": "nip/force",
    "sheet": "sheet/state",
    "command": "feed/speed_command",
    "segment": "identify/segment",
}
REQUIRED = ("joints", "force", "sheet", "command", "segment")


class RecordingError(ValueError):
    """A bag that does not hold what a fit needs; the message names what is missing."""


@dataclass(frozen=True)
class Marker:
    """One segment of a recording: when it started (s, the graph's clock), its protocol
    segment, its index in the protocol, and the nip force the load cells read when it started
    (N; nan when not read)."""

    t: float
    segment: Segment
    index: int
    force_read: float = float("nan")


@dataclass
class Recording:
    """Time series of one identification run (SI; times in s on the graph's clock).

    ``theta``: (n, 2) shaft angles (driving, driven) from the encoder counts, rad;
    ``force``: total nip normal force from the load cells, N; ``sheet_*``: the line sensors'
    estimate (``sheet_x`` the look-up-table position of the last line edge read, m); ``command``: the speed command, m/s; ``markers``: the segments, in order;
    ``end``: s, the last sample. ``meta``: what the recording says of itself (namespace, source).
    """

    enc_t: F64
    theta: F64
    force_t: F64
    force: F64
    sheet_t: F64
    sheet_v: F64
    sheet_x: F64
    sheet_present: NDArray[np.bool_]
    sheet_quality: F64
    cmd_t: F64
    command: F64
    markers: list[Marker]
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def end(self) -> float:
        return float(self.enc_t[-1]) if self.enc_t.size else 0.0

    def segment_spans(self) -> list[tuple[Marker, float, float]]:
        """(marker, t_start, t_end) of every segment; the last ends with the recording."""
        out = []
        for i, m in enumerate(self.markers):
            t1 = self.markers[i + 1].t if i + 1 < len(self.markers) else self.end
            out.append((m, m.t, t1))
        return out


def marker_from_msg(t: float, msg: Any, where: str) -> Marker:
    """A Marker from an mts_interfaces/Segment message stamped ``t``."""
    try:
        seg = Segment(str(msg.kind), float(msg.normal_force), float(msg.speed), float(msg.seconds),
                      float(msg.speed_from))  # fmt: skip
    except (ValueError, TypeError, AttributeError) as e:
        raise RecordingError(f"{where}: a segment marker that is not one ({e})") from None
    return Marker(t, seg, int(msg.index), float(msg.force_read))


def _stamp(msg: Any) -> float:
    s = msg.header.stamp
    return float(s.sec) + 1e-9 * float(s.nanosec)


def from_bag(bag: str | Path) -> Recording:
    """Read one identification bag (a rosbag2 directory or .mcap file).

    Raises RecordingError naming the bag and what is missing: a topic of REQUIRED, the
    markers of the protocol, or an encoder message without the two shafts.
    """
    from mts_core.bag.reader import BagError, decode_messages, open_bag

    path = Path(bag)
    try:
        types = open_bag(path).topic_types()
    except (BagError, OSError, ValueError) as e:
        raise RecordingError(f"{path}: not a readable bag: {e}") from None
    ns = None
    for topic in types:
        if topic.endswith("/" + TOPICS["joints"]):
            ns = topic[: -len(TOPICS["joints"]) - 1]
            break
    if ns is None:
        raise RecordingError(f"{path}: no {TOPICS['joints']} topic: not a recording of an mts rig (topics: "
                             f"{', '.join(sorted(types)) or 'none'})")  # fmt: skip
    names = {k: f"{ns}/{rel}" for k, rel in TOPICS.items()}
    missing = [names[k] for k in REQUIRED if names[k] not in types]
    if missing:
        hint = " (record it with `mts identify record`)" if names["segment"] in missing else ""
        raise RecordingError(f"{path}: the bag has no {', '.join(missing)}{hint}")
    key_of = {v: k for k, v in names.items()}
    enc_t: list[float] = []
    theta: list[tuple[float, float]] = []
    f_t: list[float] = []
    f_v: list[float] = []
    s_rows: list[tuple[float, float, float, bool, float]] = []
    c_rows: list[tuple[float, float]] = []
    markers: list[Marker] = []
    try:
        for topic, _type, _log, _pub, msg in decode_messages(path, list(key_of)):
            k = key_of[topic]
            if k == "joints":
                if len(msg.position) < 2:
                    raise RecordingError(
                        f"{path}: {topic} without the two shafts (driving_roller, driven_roller)"
                    )
                enc_t.append(_stamp(msg))
                theta.append((float(msg.position[0]), float(msg.position[1])))
            elif k == "force":
                f_t.append(_stamp(msg))
                f_v.append(float(msg.wrench.force.z))
            elif k == "sheet":
                s_rows.append((_stamp(msg), float(msg.velocity), float(msg.position), bool(msg.sheet_present),
                               float(msg.quality)))  # fmt: skip
            elif k == "command":
                c_rows.append((_stamp(msg), float(msg.speed)))
            else:
                markers.append(marker_from_msg(_stamp(msg), msg, f"{path}: {topic}"))
    except BagError as e:
        raise RecordingError(f"{path}: {e}") from None
    if not markers:
        raise RecordingError(f"{path}: {names['segment']} holds no segment marker")
    if len(enc_t) < 100:
        raise RecordingError(f"{path}: {names['joints']} holds {len(enc_t)} messages: too few to fit")
    order = np.argsort(np.asarray(enc_t), kind="stable")
    s_rows.sort(key=lambda r: r[0])
    c_rows.sort(key=lambda r: r[0])
    markers.sort(key=lambda m: m.t)
    fo = np.argsort(np.asarray(f_t), kind="stable")
    return Recording(
        enc_t=np.asarray(enc_t)[order],
        theta=np.asarray(theta).reshape(-1, 2)[order],
        force_t=np.asarray(f_t)[fo],
        force=np.asarray(f_v)[fo],
        sheet_t=np.array([r[0] for r in s_rows]),
        sheet_v=np.array([r[1] for r in s_rows]),
        sheet_x=np.array([r[2] for r in s_rows]),
        sheet_present=np.array([r[3] for r in s_rows], dtype=bool),
        sheet_quality=np.array([r[4] for r in s_rows]),
        cmd_t=np.array([r[0] for r in c_rows]),
        command=np.array([r[1] for r in c_rows]),
        markers=markers,
        meta={
            "namespace": ns,
            "source": str(path),
            "kinds": sorted({m.segment.kind for m in markers} & set(KINDS)),
        },
    )


def merge(recs: list[Recording], gap: float = 10.0) -> Recording:
    """Several recordings as one, each later one shifted in time to begin ``gap`` s after the
    one before ends, and its markers renumbered after the earlier ones' (the fit treats every
    segment on its own: shafts' angles may jump between recordings)."""
    if len(recs) == 1:
        return recs[0]
    parts = []
    offset = 0.0
    n_markers = 0
    for r in recs:
        shift = offset - (float(r.enc_t[0]) if r.enc_t.size else 0.0)
        markers = [Marker(m.t + shift, m.segment, m.index + n_markers, m.force_read) for m in r.markers]
        parts.append((r, shift, markers))
        offset = r.end + shift + gap
        n_markers += max((m.index for m in r.markers), default=-1) + 1

    def cat(attr: str, shift_it: bool = False) -> np.ndarray:
        return np.concatenate([getattr(r, attr) + s if shift_it else getattr(r, attr) for r, s, _ in parts])

    return Recording(
        enc_t=cat("enc_t", True), theta=np.vstack([r.theta for r, _, _ in parts]),
        force_t=cat("force_t", True), force=cat("force"),
        sheet_t=cat("sheet_t", True), sheet_v=cat("sheet_v"), sheet_x=cat("sheet_x"),
        sheet_present=cat("sheet_present"), sheet_quality=cat("sheet_quality"),
        cmd_t=cat("cmd_t", True), command=cat("command"),
        markers=[m for _, _, ms in parts for m in ms],
        meta={"source": ", ".join(str(r.meta.get("source", "")) for r in recs), "namespace": recs[0].meta.get("namespace", "")},
    )  # fmt: skip


def holdout_indices(rec: Recording, every: int = 4) -> set[int]:
    """Marker indices kept out of the fit for validation: every ``every``-th sheet segment
    (from the third on) with the rollers segment just before it (0: none)."""
    if every <= 0:
        return set()
    out: set[int] = set()
    n_sheet = 0
    prev = None
    for m in rec.markers:
        if m.segment.kind == "sheet":
            if n_sheet % every == every // 2:
                out.add(m.index)
                if prev is not None and prev.segment.kind == "rollers":
                    out.add(prev.index)
            n_sheet += 1
        prev = m
    return out
