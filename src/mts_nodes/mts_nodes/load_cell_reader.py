"""load_cell_reader: the two nip load cells to per-cell and total normal force.

A lifecycle node with one backend (parameter ``backend``):

* ``sim``: subscribes sim/load_cells (mts_interfaces/LoadCellRaw, names left/right, 24-bit
  ADC counts) and answers every sample at once, stamped with the sample's stamp.
* ``iio_sysfs``: polls two HX711 IIO devices at ``rate`` (in_voltage<C>_raw and the scale).

Counts become force with the calibration file (``calibration_file``; empty: on the rig's
backend the user's calibration, $XDG_CONFIG_HOME/mts/load_cells.yaml (~/.config/mts/...), when
it exists, else the datasheet calibration mts_nodes ships, mts_nodes/data/load_cells.yaml; on
the sim backend the run's own calibration, ``calibration_dir``/load_cells.yaml, when a tare or
span there wrote one, else the datasheet's, never the user's: a simulated run is hermetic):
F = (counts - offset) * scale (mts_core.devices.load_cell). Publishes nip/left/wrench, nip/right/wrench and nip/force
(geometry_msgs/WrenchStamped, force.z = normal force in N), and nip/overload (std_msgs/Bool,
latched, on change). Services (private, ~/): load_cell_reader/tare (std_srvs/Trigger: averages the next
``tare_samples`` readings and sets the offsets) and load_cell_reader/calibrate_span
(mts_interfaces/CalibrateSpan: the same for one cell under a known force, setting its scale;
the force must be within the cell's ``rated_force``); both persist atomically to
``calibration_file`` or, when that is empty, to the user's calibration on the rig and to
``calibration_dir`` (the run's directory; '' = a temporary directory of the process) in
simulation: never into the installed package data, which is the source tree in a symlink
install. On the rig a tare whose reading is more than TARE_LIMIT (0.05 N) per cell from the
calibration's zero (the nip is loaded) is refused unless ``force_tare`` is set; on every
backend a span whose scale is more than SPAN_RATIO (2) times the datasheet's, or less than half
of it, is refused.

Frames: the wrenches are stamped in ``left_load_cell``, ``right_load_cell`` and ``nip``; the
node publishes the first two as static transforms from ``nip`` on /tf_static
(tf2_msgs/TFMessage, latched, as tf2's static broadcaster does), each ``cell_offset`` m along
the driven shaft's axis (y) from the nip's centre, so Foxglove's 3D panel and tf2 resolve them.
"""

from __future__ import annotations

import os
import tempfile
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from geometry_msgs.msg import TransformStamped, WrenchStamped
from mts_core.data import package_data
from mts_core.devices.iio_sysfs import IioAdc
from mts_core.devices.load_cell import (
    CELL_NAMES,
    Averager,
    CalibrationFileError,
    CellCalibration,
    load_calibration,
    saturated,
    save_calibration,
    span,
    span_refusal,
    tare,
    tare_refusal,
    valid_adc,
)
from mts_core.devices.sysfs import DeviceError
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage

from mts_interfaces.msg import LoadCellRaw
from mts_interfaces.srv import CalibrateSpan
from mts_nodes.framework import (
    ERROR,
    LATCHED_QOS,
    OK,
    SAMPLE_QOS,
    Param,
    ParameterError,
    SensorDriver,
    WaitingServices,
    autostart_param,
    clock_seconds,
    close_all,
    open_all,
    poll_rate_param,
    run,
    stamp_to_sec,
)

BACKENDS = ("sim", "iio_sysfs")
NIP_FRAME = "nip"
DEVICE_PARAMS = {
    "backend",
    "calibration_file",
    "iio_root",
    "left_device",
    "right_device",
    "iio_channel",
    "rate",
}

PARAMS = [
    Param("backend", "sim", "device backend", choices=BACKENDS),
    Param("calibration_file", "", "calibration YAML (offset counts, scale N/count per cell); empty = "
          "on the rig $XDG_CONFIG_HOME/mts/load_cells.yaml if it exists (tare and span then write it), in "
          "simulation calibration_dir/load_cells.yaml if a tare or span wrote it; else the one mts_nodes "
          "ships (mts_nodes/data/load_cells.yaml)"),
    Param("calibration_dir", "", "sim backend, calibration_file empty: the directory tare and span write "
          "load_cells.yaml into (the run's; graph.yaml passes $(run_dir)); '' = a temporary directory of "
          "this process. A simulated graph never reads or writes the user's rig calibration"),
    Param("force_tare", False, "rig backends: tare even when a cell reads more than 0.05 N from the "
          "calibration's zero (a tare with the nip loaded is refused without it)"),
    Param("rated_force", 490.0, "N, rated capacity of each cell (50 kg): calibrate_span refuses a known "
          "force above it", lo=0.01, hi=1e5),
    Param("overload_force", 10.0, "N, per-cell force above which the reading is an overload", lo=0.01, hi=1e4),
    Param("tare_samples", 40, "readings averaged by tare and calibrate_span (80 Hz: 40 = 0.5 s)",
          lo=1, hi=100000),
    Param("calibration_timeout", 10.0, "s (wall clock), give up a tare/span that gets no samples",
          lo=0.1, hi=600.0),
    Param("iio_root", "/sys/bus/iio/devices", "iio_sysfs: IIO bus directory"),
    Param("left_device", 0, "iio_sysfs: iio:device index of the left cell's HX711", lo=0, hi=1023),
    Param("right_device", 1, "iio_sysfs: iio:device index of the right cell's HX711", lo=0, hi=1023),
    Param("iio_channel", 0, "iio_sysfs: voltage channel (HX711: 0 = input A, 1 = input B)", lo=0, hi=15),
    poll_rate_param(80.0, 1000.0, "iio_sysfs", " (HX711: 10 or 80 samples/s)", lo=0.1),
    autostart_param(),
    Param("cell_offset", 0.05, "m, each cell's distance from the nip's centre along the driven shaft "
          "(the static transforms nip -> left/right_load_cell); measure it on the rig", lo=0.0, hi=2.0,
          read_only=True),
]  # fmt: skip


def default_calibration_file() -> Path:
    """The datasheet calibration mts_nodes ships (mts_nodes/data/load_cells.yaml)."""
    return package_data("mts_nodes", "load_cells.yaml")


def user_calibration_file() -> Path:
    """Where tare and span write without a calibration_file: the user's config directory."""
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "mts" / "load_cells.yaml"


class _Pending:
    """A tare or span waiting for its samples (set from the sample callback's thread)."""

    def __init__(self, kind: str, cells: list[str], n: int) -> None:
        self.kind = kind
        self.avg = Averager(n, cells)
        self.done = threading.Event()
        self.cancelled = False


class LoadCellReader(SensorDriver):
    device_params = frozenset(DEVICE_PARAMS)

    def __init__(self) -> None:
        super().__init__("load_cell_reader", PARAMS, hardware_id="load_cells")
        self.cells = list(CELL_NAMES)
        self.cal: dict[str, CellCalibration] = {}
        self._sim_dir: tempfile.TemporaryDirectory[str] | None = None  # calibration_dir '' in sim
        try:
            self.datasheet = load_calibration(default_calibration_file(), self.cells)
        except CalibrationFileError as e:
            raise ParameterError(str(e)) from e
        self.cal_path = self._calibration_path()
        try:  # a bad calibration file stops the start, naming file and line
            load_calibration(self.cal_path, self.cells)
        except CalibrationFileError as e:
            raise ParameterError(str(e)) from e
        self.adcs: dict[str, IioAdc] = {}
        self._pubs = {
            "left": self.create_lifecycle_publisher(WrenchStamped, "nip/left/wrench", SAMPLE_QOS),
            "right": self.create_lifecycle_publisher(WrenchStamped, "nip/right/wrench", SAMPLE_QOS),
            "total": self.create_lifecycle_publisher(WrenchStamped, "nip/force", SAMPLE_QOS),
        }
        self._overload_pub = self.create_lifecycle_publisher(Bool, "nip/overload", LATCHED_QOS)
        self._tf_static = self.create_publisher(TFMessage, "/tf_static", LATCHED_QOS)
        self._tf_static.publish(self.static_transforms())
        self.overload: bool | None = None
        self._last_t: float | None = None
        self._pending: _Pending | None = None
        # the calibration services wait for samples: they run on their own thread
        # (WaitingServices), so samples keep arriving on this node's executor while they wait
        self._lock = threading.Lock()
        self._waiting = WaitingServices(self)
        self._waiting.create_service(Trigger, "~/tare", self._on_tare)
        self._waiting.create_service(CalibrateSpan, "~/calibrate_span", self._on_span)
        self.diag.set(OK, "unconfigured")

    def static_transforms(self) -> TFMessage:
        """nip -> left_load_cell (+y) and nip -> right_load_cell (-y), ``cell_offset`` m each."""
        d = float(self.params["cell_offset"])
        out = TFMessage()
        for cell, y in (("left", d), ("right", -d)):
            t = TransformStamped()
            t.header.stamp = self.get_clock().now().to_msg()
            t.header.frame_id = NIP_FRAME
            t.child_frame_id = f"{cell}_load_cell"
            t.transform.translation.y = y
            t.transform.rotation.w = 1.0
            out.transforms.append(t)
        return out

    def _simulated(self) -> bool:
        return bool(self.params["backend"] == "sim")

    def _run_calibration_file(self, create: bool) -> Path | None:
        """Simulation's own calibration file: in calibration_dir, else in a temporary directory
        of this process (made when ``create``; None before a tare or span made it)."""
        d = self.params["calibration_dir"]
        if d:
            return Path(d) / "load_cells.yaml"
        if self._sim_dir is None:
            if not create:
                return None
            self._sim_dir = tempfile.TemporaryDirectory(prefix="mts-load-cells-")
        return Path(self._sim_dir.name) / "load_cells.yaml"

    def _calibration_path(self) -> Path:
        """The file read: calibration_file; else on the rig the user's calibration, in simulation
        the run's own (never the user's); else the shipped one."""
        p = self.params["calibration_file"]
        if p:
            return Path(p)
        own = self._run_calibration_file(create=False) if self._simulated() else user_calibration_file()
        return own if own is not None and own.exists() else default_calibration_file()

    def _write_path(self) -> Path:
        p = self.params["calibration_file"]
        if p:
            return Path(p)
        own = self._run_calibration_file(create=True) if self._simulated() else user_calibration_file()
        assert own is not None
        return own

    # -- lifecycle ---------------------------------------------------------------------
    sim_input = (LoadCellRaw, "sim/load_cells")
    open_errors = (CalibrationFileError, DeviceError)

    def _open(self) -> str:
        p = self.params.values
        self.cal_path = self._calibration_path()
        self.cal = load_calibration(self.cal_path, self.cells)
        if p["backend"] == "iio_sysfs":
            self.adcs = open_all({
                c: IioAdc(p["iio_root"], p[f"{c}_device"], p["iio_channel"]) for c in self.cells
            })  # fmt: skip
        self.diag.kv["calibration_file"] = str(self.cal_path)
        return f"load_cells/{p['backend']}"

    def _on_activate(self) -> None:
        self._last_t = None

    def _stop(self, reason: str = "inactive") -> None:
        super()._stop(reason)
        with self._lock:
            if self._pending is not None:
                self._pending.cancelled = True
                self._pending.done.set()

    def _close_devices(self) -> None:
        close_all(self.adcs.values())
        self.adcs = {}

    def destroy_node(self) -> None:
        self._stop()  # a waiting tare/span returns "cancelled" before its thread is stopped
        self._waiting.destroy()
        if self._sim_dir is not None:
            self._sim_dir.cleanup()
        super().destroy_node()

    # -- samples -----------------------------------------------------------------------
    def _on_sim(self, msg: LoadCellRaw) -> None:
        if len(msg.name) != len(msg.adc_counts) or any(c not in msg.name for c in self.cells):
            self.diag.count("bad_names")
            return
        raw: dict[str, tuple[int, float | None]] = {
            n: (int(c), None) for n, c in zip(msg.name, msg.adc_counts, strict=True)
        }
        t = stamp_to_sec(msg.header.stamp)
        if self._on_clock(t):
            self._process(raw, t, msg.header.stamp)

    def _on_poll(self) -> None:
        raw = self._read(lambda: {c: a.read() for c, a in self.adcs.items()}, "ADC read", 100)
        if raw is None:
            return
        now = self.get_clock().now()
        self._process(raw, clock_seconds(now), now.to_msg())

    def _process(self, raw: Mapping[str, tuple[int, float | None]], t: float, stamp: Any) -> None:
        if self._last_t is not None and t <= self._last_t:
            self.diag.count("time_backwards")
            return
        for c in self.cells:
            if not valid_adc(raw[c][0]):
                self.diag.count(f"{c}.out_of_range")
                return
        self._last_t = t
        forces = {c: self.cal[c].force(raw[c][0], raw[c][1]) for c in self.cells}
        total = sum(forces.values())
        for c in self.cells:
            self._publish(self._pubs[c], stamp, f"{c}_load_cell", forces[c])
        self._publish(self._pubs["total"], stamp, NIP_FRAME, total)
        with self._lock:
            pending = self._pending
            if pending is not None and not pending.done.is_set():
                for c in self.cells:
                    pending.avg.add(c, raw[c][0], raw[c][1])
                if pending.avg.done:
                    pending.done.set()
        limit = self.params["overload_force"]
        over = [c for c in self.cells if abs(forces[c]) > limit or saturated(raw[c][0])]
        self._set_overload(over, forces, limit)
        self.diag.kv.update(
            left=f"{forces['left']:.5f}", right=f"{forces['right']:.5f}", total=f"{total:.5f}"
        )

    def _publish(self, pub: Any, stamp: Any, frame: str, force: float) -> None:
        msg = WrenchStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = frame
        msg.wrench.force.z = float(force)
        pub.publish(msg)

    def _set_overload(self, over: list[str], forces: dict[str, float], limit: float) -> None:
        now = bool(over)
        if now:
            what = ", ".join(f"{c} {forces[c]:.3f} N" for c in over)
            self.diag.set(ERROR, f"overload: {what} (limit {limit} N per cell, or ADC saturated)")
        elif self.overload:
            self.diag.set(OK, "active")
        if now != self.overload:
            self.overload = now
            self.diag.kv["overload"] = str(now)
            self._overload_pub.publish(Bool(data=now))
            if now:
                self.get_logger().error(self.diag.message)

    # -- calibration services ------------------------------------------------------------
    def _collect(self, kind: str, cells: list[str]) -> tuple[_Pending | None, str]:
        """Average the next tare_samples readings of ``cells``; blocks this service thread."""
        with self._lock:
            if self.stage != "active":
                return None, f"load_cell_reader is {self.stage}, not active"
            if self._pending is not None:
                return None, f"a {self._pending.kind} is already in progress"
            pending = _Pending(kind, cells, self.params["tare_samples"])
            self._pending = pending
        timeout = self.params["calibration_timeout"]
        ok = pending.done.wait(timeout) and not pending.cancelled
        with self._lock:
            self._pending = None
        if not ok:
            got = min(pending.avg.counts.values())
            why = "the node was deactivated" if pending.cancelled else f"gave up after {timeout} s"
            return None, f"{kind}: {why} with {got} of {pending.avg.n} samples"
        return pending, ""

    def _persist(self, new: dict[str, CellCalibration]) -> str | None:
        path = self._write_path()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            written = save_calibration(path, new)
        except OSError as e:
            return f"could not write {path}: {e.strerror or e}"
        self.cal = new
        self.cal_path = path
        self.diag.kv["calibration_file"] = str(path)
        self.get_logger().info(f"calibration written to {written}")
        return None

    def _on_tare(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        pending, reason = self._collect("tare", list(self.cells))
        if pending is None:
            resp.success, resp.message = False, reason
            return resp
        if not self._simulated() and not self.params["force_tare"]:
            loaded = [
                tare_refusal(c, self.cal[c], pending.avg.mean(c), pending.avg.adc_scale[c])
                for c in self.cells
            ]
            if any(loaded):
                resp.success = False
                resp.message = (
                    "tare refused: " + "; ".join(r for r in loaded if r)
                    + " Unload the nip and tare again, or set force_tare to true to tare as it is"
                )  # fmt: skip
                self.get_logger().warning(resp.message)
                return resp
        new = dict(self.cal)
        for c in self.cells:
            new[c] = tare(self.cal[c], pending.avg.mean(c), pending.avg.adc_scale[c])
        err = self._persist(new)
        resp.success = err is None
        resp.message = (
            err or "offsets " + ", ".join(f"{c} {new[c].offset:.1f}" for c in self.cells) + " counts"
        )
        return resp

    def _on_span(self, req: CalibrateSpan.Request, resp: CalibrateSpan.Response) -> CalibrateSpan.Response:
        resp.scale = 0.0
        if req.cell not in self.cells:
            resp.success, resp.message = False, f"unknown cell {req.cell!r} (cells: {', '.join(self.cells)})"
            return resp
        rated = self.params["rated_force"]
        if not 0.0 < req.known_force <= rated:
            resp.success, resp.message = (
                False,
                f"known_force = {req.known_force} N is outside (0, {rated}] N (the cell's rated_force)",
            )
            return resp
        pending, reason = self._collect("span", [req.cell])
        if pending is None:
            resp.success, resp.message = False, reason
            return resp
        try:
            cell = span(self.cal[req.cell], pending.avg.mean(req.cell), req.known_force,
                        pending.avg.adc_scale[req.cell])  # fmt: skip
        except ValueError as e:
            resp.success, resp.message = False, str(e)
            return resp
        far = span_refusal(req.cell, cell, self.datasheet[req.cell])
        if far:
            resp.success, resp.message = False, f"span refused: {far}"
            self.get_logger().warning(resp.message)
            return resp
        new = dict(self.cal)
        new[req.cell] = cell
        err = self._persist(new)
        resp.success = err is None
        resp.scale = cell.scale if err is None else 0.0
        resp.message = err or f"{req.cell} scale {cell.scale:.6e} N/count"
        return resp


def main(args: list[str] | None = None) -> int:
    return run(LoadCellReader, args)


if __name__ == "__main__":
    raise SystemExit(main())
