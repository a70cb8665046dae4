"""encoder_reader: the two shaft encoders to rollers/joint_states and rollers/surface_speeds.

A lifecycle node with one backend (parameter ``backend``):

* ``sim``: subscribes sim/encoders (mts_interfaces/EncoderCounts, names driving/driven) and
  answers every sample at once, stamped with the sample's stamp (lockstep, docs/graph.md).
* ``counter_sysfs``: polls the Linux counter subsystem at ``rate`` (two counter devices,
  quadrature x4), stamping with the node clock at the read.

Counts become angle, angular velocity (M method over an adaptive window, see
mts_core.devices.encoder and docs/drivers.md) and surface speed R * omega, positive when
feeding. Invalid samples (negative or out-of-range counts, time not moving forward, unknown
names) are dropped, counted and reported as WARN on /diagnostics.
"""

from __future__ import annotations

from typing import Any

from mts_core.devices.counter_sysfs import CounterEncoder
from mts_core.devices.encoder import (
    COUNTS_PER_REV,
    MAX_WINDOW,
    MIN_COUNTS,
    ROLLER_RADIUS,
    EncoderChannel,
    EncoderSample,
)
from sensor_msgs.msg import JointState

from mts_interfaces.msg import EncoderCounts, RollerSpeeds
from mts_nodes.framework import (
    OK,
    SAMPLE_QOS,
    Param,
    SensorDriver,
    autostart_param,
    clock_seconds,
    close_all,
    open_all,
    poll_rate_param,
    run,
    stamp_to_sec,
)

BACKENDS = ("sim", "counter_sysfs")
SHAFTS = ("driving", "driven")  # EncoderCounts names
JOINTS = ("driving_roller", "driven_roller")  # JointState names
DEVICE_PARAMS = {
    "backend", "roller_radius", "driven_roller_radius", "counts_per_rev", "driving_direction",
    "driven_direction", "velocity_min_counts", "velocity_max_window", "counter_root",
    "driving_counter", "driven_counter", "count_index", "rate",
}  # fmt: skip


def _direction(v: Any) -> str | None:
    return None if v in (1, -1) else f"direction must be 1 or -1, got {v}"


PARAMS = [
    Param("backend", "sim", "device backend", choices=BACKENDS),
    Param("roller_radius", ROLLER_RADIUS, "m, driving-roller radius R1", lo=1e-4, hi=0.5),
    Param("driven_roller_radius", ROLLER_RADIUS, "m, driven-roller radius R2", lo=1e-4, hi=0.5),
    Param("counts_per_rev", COUNTS_PER_REV, "counts per shaft revolution (pulses x 4)", lo=4, hi=2**30),
    Param("driving_direction", 1, "+1 or -1: sign that makes the driving shaft positive when feeding",
          lo=-1, hi=1, check=_direction),
    Param("driven_direction", 1, "+1 or -1: sign that makes the driven shaft positive when feeding",
          lo=-1, hi=1, check=_direction),
    Param("velocity_min_counts", MIN_COUNTS, "counts the velocity window must hold (resolution 1/N)",
          lo=1, hi=10**7),
    Param("velocity_max_window", MAX_WINDOW, "s, longest velocity window (sets the slow-speed lag)",
          lo=0.001, hi=10.0),
    Param("counter_root", "/sys/bus/counter/devices", "counter_sysfs: counter bus directory"),
    Param("driving_counter", 0, "counter_sysfs: counter device index of the driving shaft", lo=0, hi=1023),
    Param("driven_counter", 1, "counter_sysfs: counter device index of the driven shaft", lo=0, hi=1023),
    Param("count_index", 0, "counter_sysfs: count<K> within each device", lo=0, hi=63),
    poll_rate_param(500.0, 10000.0, "counter_sysfs"),
    autostart_param(),
]  # fmt: skip


class EncoderReader(SensorDriver):
    device_params = frozenset(DEVICE_PARAMS)

    def __init__(self) -> None:
        super().__init__("encoder_reader", PARAMS, hardware_id="encoders")
        self.channels: dict[str, EncoderChannel] = {}
        self.counters: dict[str, CounterEncoder] = {}
        self._joint_pub = self.create_lifecycle_publisher(JointState, "rollers/joint_states", SAMPLE_QOS)
        self._speed_pub = self.create_lifecycle_publisher(RollerSpeeds, "rollers/surface_speeds", SAMPLE_QOS)
        self.diag.set(OK, "unconfigured")

    # -- lifecycle ---------------------------------------------------------------------
    sim_input = (EncoderCounts, "sim/encoders")

    def _open(self) -> str:
        p = self.params.values
        if p["backend"] == "counter_sysfs":
            self.counters = open_all({
                s: CounterEncoder(p["counter_root"], p[f"{s}_counter"], p["count_index"]) for s in SHAFTS
            })  # fmt: skip
        mod = {k: c.modulus for k, c in self.counters.items()}
        radius = {"driving": p["roller_radius"], "driven": p["driven_roller_radius"]}
        self.channels = {
            s: EncoderChannel(p["counts_per_rev"], radius[s], p[f"{s}_direction"], mod.get(s, 2**32),
                              p["velocity_min_counts"], p["velocity_max_window"])
            for s in SHAFTS
        }  # fmt: skip
        return f"encoders/{p['backend']}"

    def _on_activate(self) -> None:
        for ch in self.channels.values():
            ch.reset()

    def _close_devices(self) -> None:
        close_all(self.counters.values())
        self.counters = {}
        self.channels = {}

    # -- samples -----------------------------------------------------------------------
    def _on_sim(self, msg: EncoderCounts) -> None:
        if len(msg.name) != len(msg.count) or any(s not in msg.name for s in SHAFTS):
            self.diag.count("bad_names")
            return
        raw = {n: int(c) for n, c in zip(msg.name, msg.count, strict=True)}
        t = stamp_to_sec(msg.header.stamp)
        if self._on_clock(t):
            self._process(raw, t, msg.header.stamp)

    def _on_poll(self) -> None:
        now = self.get_clock().now()
        raw = self._read(lambda: {s: c.read() for s, c in self.counters.items()}, "counter read", 500)
        if raw is not None:
            self._process(raw, clock_seconds(now), now.to_msg())

    def _process(self, raw: dict[str, int], t: float, stamp: Any) -> None:
        out: dict[str, EncoderSample] = {}
        for s in SHAFTS:
            ch = self.channels[s]
            sample = ch.update(raw[s], t)
            if sample is None:
                self.diag.count(f"{s}.{ch.last_rejection}")
                return
            out[s] = sample
        # the controller waits for the speeds: they go first
        rs = RollerSpeeds()
        rs.header.stamp = stamp
        rs.driving = out["driving"].surface_speed
        rs.driven = out["driven"].surface_speed
        rs.driving_angle = out["driving"].position
        rs.driven_angle = out["driven"].position
        self._speed_pub.publish(rs)
        js = JointState()
        js.header.stamp = stamp
        js.name = list(JOINTS)
        js.position = [out[s].position for s in SHAFTS]
        js.velocity = [out[s].velocity for s in SHAFTS]
        self._joint_pub.publish(js)
        self.diag.kv.update(driving_speed=f"{rs.driving:.6f}", driven_speed=f"{rs.driven:.6f}",
                            velocity_window=f"{out['driving'].window:.4f}")  # fmt: skip


def main(args: list[str] | None = None) -> int:
    return run(EncoderReader, args)


if __name__ == "__main__":
    raise SystemExit(main())
