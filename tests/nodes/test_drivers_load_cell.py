"""load_cell_reader as a real process: forces, tare/span persisted, overload, bad files, IIO."""

from __future__ import annotations

import dataclasses
import shutil
import threading
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from mts_core.devices.load_cell import load_calibration  # noqa: E402
from mts_nodes.framework import LATCHED_QOS, SAMPLE_QOS  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from mts_interfaces.msg import LoadCellRaw  # noqa: E402
from mts_interfaces.srv import CalibrateSpan  # noqa: E402
from tests.graph import NODES_DATA, probe_node, start_node, stop, wait_for  # noqa: E402

pytestmark = pytest.mark.graph
SHIPPED = NODES_DATA / "load_cells.yaml"
K = 7400.0  # counts/N of the shipped calibration (= the sim plant's ADC model)
OFF = {"left": 12000, "right": -8000}


@pytest.fixture(scope="module")
def probe():
    with probe_node("load_cell_probe") as node:
        yield node


class Listen:
    def __init__(self, node) -> None:
        self.node = node
        self.left: list[WrenchStamped] = []
        self.total: list[WrenchStamped] = []
        self.overload: list[bool] = []
        self.diag: list[DiagnosticArray] = []
        self.subs = [
            node.create_subscription(WrenchStamped, "nip/left/wrench", self.left.append, SAMPLE_QOS),
            node.create_subscription(WrenchStamped, "nip/force", self.total.append, SAMPLE_QOS),
            node.create_subscription(
                Bool, "nip/overload", lambda m: self.overload.append(m.data), LATCHED_QOS
            ),
            node.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, 10),
        ]

    def spin(self, dt: float = 0.005) -> None:
        rclpy.spin_once(self.node, timeout_sec=dt)

    def close(self) -> None:
        for s in self.subs:
            self.node.destroy_subscription(s)


class Feeder:
    """Publishes sim/load_cells at 80 Hz from a thread: per-cell force in N -> counts."""

    def __init__(self, node, left: float, right: float) -> None:
        self.pub = node.create_publisher(LoadCellRaw, "sim/load_cells", SAMPLE_QOS)
        self.forces = {"left": left, "right": right}
        self.t = 50.0
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.t = max(self.t + 1 / 80, time.time())  # on this machine's clock, increasing
            m = LoadCellRaw(name=["left", "right"])
            m.adc_counts = [int(round(OFF[c] + K * self.forces[c])) for c in ("left", "right")]
            m.header.stamp = Time(sec=int(self.t), nanosec=int((self.t % 1) * 1e9))
            self.pub.publish(m)
            time.sleep(1 / 80)

    def close(self, node) -> None:
        self._stop.set()
        self._th.join()
        node.destroy_publisher(self.pub)


def call(node, srv_type, name: str, req, timeout: float = 15.0):
    cli = node.create_client(srv_type, name)
    try:
        assert cli.wait_for_service(timeout_sec=timeout), f"no service {name}"
        fut = cli.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=timeout)
        assert fut.done(), f"{name} did not answer"
        return fut.result()
    finally:
        node.destroy_client(cli)


@pytest.fixture
def cal_file(tmp_path: Path) -> Path:
    p = tmp_path / "load_cells.yaml"
    shutil.copy(SHIPPED, p)
    return p


def test_sim_counts_read_as_newtons_with_the_shipped_calibration(probe, cal_file):
    ls = Listen(probe)
    feed = Feeder(probe, 0.35, 0.35)
    proc = start_node("load_cell_reader", {"autostart": True, "calibration_file": str(cal_file)})
    try:
        wait_for(lambda: len(ls.total) > 5, 20, ls.spin, "nip/force")
        # 0.35 N per cell -> 0.70 N total; counts rounded to 1/7400 N
        assert ls.total[-1].wrench.force.z == pytest.approx(0.70, abs=1.5 / K)
        assert ls.left[-1].wrench.force.z == pytest.approx(0.35, abs=1 / K)
        assert ls.total[-1].header.frame_id == "nip"
        wait_for(lambda: ls.overload == [False], 5, ls.spin, "overload flag false")
    finally:
        stop(proc)
        feed.close(probe)
        ls.close()


def test_tare_and_span_persist_to_the_calibration_file(probe, cal_file):
    ls = Listen(probe)
    feed = Feeder(probe, 0.0, 0.0)
    feed.forces = {"left": 0.1, "right": -0.05}  # the cells drifted: they read this at no load
    proc = start_node("load_cell_reader", {"autostart": True, "calibration_file": str(cal_file),
                                           "tare_samples": 16})  # fmt: skip
    try:
        wait_for(lambda: len(ls.total) > 3, 20, ls.spin, "nip/force")
        r = call(probe, Trigger, "load_cell_reader/tare", Trigger.Request())
        assert r.success, r.message
        cal = load_calibration(cal_file)
        assert cal["left"].offset == pytest.approx(OFF["left"] + 0.1 * K, abs=0.5)
        assert cal["right"].offset == pytest.approx(OFF["right"] - 0.05 * K, abs=0.5)
        # readings already on the wire carry the old offsets: the new ones must take over
        wait_for(lambda: abs(ls.total[-1].wrench.force.z) <= 2 / K, 5, ls.spin, "tared reading of 0 N")
        n = len(ls.total)
        wait_for(lambda: len(ls.total) > n + 3, 5, ls.spin, "samples after tare")
        assert ls.total[-1].wrench.force.z == pytest.approx(0.0, abs=2 / K)
        # span: 0.5 N on the left cell reads 0.4 N with the present scale -> scale x 1.25
        feed.forces["left"] = 0.1 + 0.4
        # as an operator does: wait until the reading has settled on the new load, then calibrate
        wait_for(
            lambda: abs(ls.left[-1].wrench.force.z - 0.4) < 0.01,
            10,
            ls.spin,
            "left cell reading the new load",
        )
        time.sleep(0.1)
        r = call(
            probe,
            CalibrateSpan,
            "load_cell_reader/calibrate_span",
            CalibrateSpan.Request(cell="left", known_force=0.5),
        )
        assert r.success, r.message
        assert r.scale == pytest.approx(1.25 / K, rel=1e-3)
        assert load_calibration(cal_file)["left"].scale == pytest.approx(r.scale, rel=1e-12)
        wait_for(
            lambda: abs(ls.left[-1].wrench.force.z - 0.5) <= 1e-3, 5, ls.spin, "spanned reading of 0.5 N"
        )
        n = len(ls.left)
        wait_for(lambda: len(ls.left) > n + 3, 5, ls.spin, "samples after span")
        assert ls.left[-1].wrench.force.z == pytest.approx(0.5, rel=2e-3)
        r = call(
            probe,
            CalibrateSpan,
            "load_cell_reader/calibrate_span",
            CalibrateSpan.Request(cell="middle", known_force=0.5),
        )
        assert not r.success and "unknown cell 'middle'" in r.message
    finally:
        stop(proc)
        feed.close(probe)
        ls.close()


def test_without_a_calibration_file_a_sim_span_is_bounded_and_writes_the_run_not_the_user_or_share(
    probe, tmp_path, monkeypatch
):
    """The shipped file is the source tree in a symlink install: a span (or tare) without
    calibration_file on the sim backend writes calibration_dir/load_cells.yaml (the run's),
    neither the user's $XDG_CONFIG_HOME/mts/load_cells.yaml nor the share; a known force beyond
    the cell's rated range (1e308 N was once accepted and saved) is refused."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    run = tmp_path / "run"
    run.mkdir()
    shipped = SHIPPED.read_bytes()
    ls = Listen(probe)
    feed = Feeder(probe, 0.5, 0.0)
    proc = start_node("load_cell_reader", {"autostart": True, "tare_samples": 8, "calibration_dir": str(run)})
    try:
        wait_for(lambda: len(ls.left) > 3 and abs(ls.left[-1].wrench.force.z - 0.5) < 0.01, 20, ls.spin,
                 "left cell reading 0.5 N")  # fmt: skip
        for bad in (1e308, float("nan"), 491.0):
            r = call(probe, CalibrateSpan, "load_cell_reader/calibrate_span",
                     CalibrateSpan.Request(cell="left", known_force=bad))  # fmt: skip
            assert not r.success and "(0, 490.0] N (the cell's rated_force)" in r.message, r.message
        r = call(probe, CalibrateSpan, "load_cell_reader/calibrate_span",
                 CalibrateSpan.Request(cell="left", known_force=0.6))  # fmt: skip
        assert r.success, r.message
        assert load_calibration(run / "load_cells.yaml")["left"].scale == pytest.approx(r.scale, rel=1e-12)
        assert not (tmp_path / "config").exists(), "a simulated span wrote the user's rig calibration"
        assert SHIPPED.read_bytes() == shipped, "the span wrote the shipped (source-tree) calibration"
    finally:
        stop(proc)
        feed.close(probe)
        ls.close()


def _tared_user_calibration(config: Path, loaded: float) -> Path:
    """The user's rig calibration as a tare with ``loaded`` N on each cell left it."""
    from mts_core.devices.load_cell import save_calibration

    cal = load_calibration(SHIPPED)
    user = config / "mts" / "load_cells.yaml"
    user.parent.mkdir(parents=True)
    save_calibration(user, {c: dataclasses.replace(cal[c], offset=OFF[c] + loaded * K) for c in cal})
    return user


def test_a_sim_reader_beside_a_tared_user_calibration_reads_the_set_force_and_its_tare_leaves_it_alone(
    probe, tmp_path, monkeypatch
):
    """A tare on the rig with the nip loaded at 0.70 N, saved in ~/.config/mts/load_cells.yaml,
    once made every later simulated run read 0.0 N at 0.7 N. The sim backend reads the datasheet
    calibration, and its tare writes the run's file, never the user's."""
    config = tmp_path / "config"
    monkeypatch.setenv("XDG_CONFIG_HOME", str(config))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    user = _tared_user_calibration(config, 0.35)
    before = user.read_bytes()
    run = tmp_path / "run"
    run.mkdir()
    ls = Listen(probe)
    feed = Feeder(probe, 0.35, 0.35)  # 0.70 N set on the nip
    proc = start_node("load_cell_reader", {"autostart": True, "tare_samples": 8, "calibration_dir": str(run)})
    try:
        wait_for(lambda: len(ls.total) > 5, 20, ls.spin, "nip/force")
        got = ls.total[-1].wrench.force.z
        print(f"simulated nip force beside a user calibration tared at 0.70 N: {got:.4f} N (set 0.70 N)")
        assert got == pytest.approx(0.70, abs=0.02)
        feed.forces = {"left": 0.0, "right": 0.0}
        wait_for(lambda: abs(ls.total[-1].wrench.force.z) < 0.01, 10, ls.spin, "unloaded nip")
        r = call(probe, Trigger, "load_cell_reader/tare", Trigger.Request())
        assert r.success, r.message
        assert user.read_bytes() == before, "a simulated tare wrote the user's rig calibration"
        assert set(load_calibration(run / "load_cells.yaml")) == {"left", "right"}
    finally:
        stop(proc)
        feed.close(probe)
        ls.close()
    # a respawned reader of the same run reads the run's tare, still not the user's
    assert user.read_bytes() == before


def _iio_tree(root: Path, left_n: float, right_n: float) -> None:
    """Two fake HX711 IIO devices reading ``left_n``, ``right_n`` N with the shipped calibration."""
    for dev, cell, force in ((0, "left", left_n), (1, "right", right_n)):
        d = root / f"iio:device{dev}"
        d.mkdir(exist_ok=True)
        (d / "in_voltage0_raw").write_text(f"{int(round(OFF[cell] + K * force))}\n")
        (d / "in_voltage_scale").write_text("0.000152590\n")


def _set_param(probe, node: str, name: str, value: bool) -> None:
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    req = SetParameters.Request(parameters=[
        Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value))
    ])  # fmt: skip
    r = call(probe, SetParameters, f"{node}/set_parameters", req)
    assert r.results[0].successful, r.results[0].reason


def test_on_the_rig_a_tare_with_the_nip_loaded_is_refused_unless_forced(probe, tmp_path, cal_file):
    """IIO backend: a tare reading 0.35 N per cell (the nip loaded) is refused with the reason and
    the file kept; near zero (0.01 N of drift) it is accepted; with force_tare it is accepted."""
    iio = tmp_path / "iio"
    iio.mkdir()
    _iio_tree(iio, 0.35, 0.35)
    ls = Listen(probe)
    proc = start_node("load_cell_reader", {"autostart": True, "backend": "iio_sysfs", "iio_root": str(iio),
                                           "calibration_file": str(cal_file), "rate": 50.0,
                                           "tare_samples": 4})  # fmt: skip
    try:
        wait_for(lambda: len(ls.total) > 3, 20, ls.spin, "nip/force from IIO")
        before = cal_file.read_bytes()
        r = call(probe, Trigger, "load_cell_reader/tare", Trigger.Request())
        assert not r.success
        assert r.message.startswith("tare refused: the left cell reads +0.350 N with the present calibration, "
                                    "more than 0.05 N from its zero: is the nip loaded?"), r.message  # fmt: skip
        assert "force_tare" in r.message
        assert cal_file.read_bytes() == before
        _iio_tree(iio, 0.01, -0.01)  # drift within the bound
        time.sleep(0.3)
        r = call(probe, Trigger, "load_cell_reader/tare", Trigger.Request())
        assert r.success, r.message
        assert load_calibration(cal_file)["left"].offset == pytest.approx(OFF["left"] + 0.01 * K, abs=1)
        _iio_tree(iio, 0.7, 0.0)
        time.sleep(0.3)
        _set_param(probe, "load_cell_reader", "force_tare", True)
        r = call(probe, Trigger, "load_cell_reader/tare", Trigger.Request())
        assert r.success, r.message
        assert load_calibration(cal_file)["left"].offset == pytest.approx(OFF["left"] + 0.7 * K, abs=1)
    finally:
        stop(proc)
        ls.close()


def test_a_span_far_from_the_datasheet_is_refused(probe, tmp_path, cal_file):
    """calibrate_span left 490 under a real 0.35 N was accepted (a scale 1400 x the datasheet's,
    nip/force then 489 N) and saved: a scale outside 0.5 x - 2 x the datasheet's is refused."""
    iio = tmp_path / "iio"
    iio.mkdir()
    _iio_tree(iio, 0.35, 0.0)
    ls = Listen(probe)
    proc = start_node("load_cell_reader", {"autostart": True, "backend": "iio_sysfs", "iio_root": str(iio),
                                           "calibration_file": str(cal_file), "rate": 50.0,
                                           "tare_samples": 4})  # fmt: skip
    try:
        wait_for(lambda: len(ls.total) > 3, 20, ls.spin, "nip/force from IIO")
        before = cal_file.read_bytes()
        for known, ratio in ((490.0, "1.4e+03 x"), (0.1, "0.286 x")):
            r = call(probe, CalibrateSpan, "load_cell_reader/calibrate_span",
                     CalibrateSpan.Request(cell="left", known_force=known))  # fmt: skip
            assert not r.success and r.message.startswith("span refused: the left scale "), r.message
            assert f"is {ratio} the datasheet's" in r.message and "(allowed 0.5 x to 2 x)" in r.message, (
                r.message
            )
            assert cal_file.read_bytes() == before
        r = call(probe, CalibrateSpan, "load_cell_reader/calibrate_span",
                 CalibrateSpan.Request(cell="left", known_force=0.4))  # fmt: skip
        assert r.success and r.scale == pytest.approx(0.4 / 0.35 / K, rel=1e-3), r.message
    finally:
        stop(proc)
        ls.close()


def test_overload_raises_the_flag_and_a_diagnostics_error(probe, cal_file):
    ls = Listen(probe)
    feed = Feeder(probe, 0.3, 0.3)
    proc = start_node("load_cell_reader", {"autostart": True, "calibration_file": str(cal_file),
                                           "overload_force": 1.0})  # fmt: skip
    try:
        wait_for(lambda: ls.overload[-1:] == [False], 20, ls.spin, "no overload")
        feed.forces["right"] = 1.5
        wait_for(lambda: ls.overload[-1:] == [True], 5, ls.spin, "overload")
        wait_for(lambda: any(s.level == b"\x02" and "overload: right" in s.message for d in ls.diag for s in d.status),
                 5, ls.spin, "diagnostics ERROR naming the cell")  # fmt: skip
        feed.forces["right"] = 0.3
        wait_for(lambda: ls.overload[-1:] == [False], 5, ls.spin, "overload cleared")
    finally:
        stop(proc)
        feed.close(probe)
        ls.close()


def test_malformed_calibration_file_stops_the_start_naming_file_and_line(tmp_path):
    bad = tmp_path / "lc.yaml"
    bad.write_text(
        "cells:\n  left:\n    offset: 12000\n    scale: lots\n  right:\n    offset: 0\n    scale: 1\n"
    )
    log = tmp_path / "log.txt"
    proc = start_node("load_cell_reader", {"calibration_file": str(bad)}, log=log)
    assert proc.wait(20) == 2
    assert f"{bad}:4: left.scale (N/count) must be a number, got 'lots'" in log.read_text()


def test_iio_sysfs_node_reads_raw_and_scale_as_newtons(probe, tmp_path, cal_file):
    for dev, raw in ((0, 12000 + 3700), (1, -8000 + 7400)):
        d = tmp_path / f"iio:device{dev}"
        d.mkdir()
        (d / "in_voltage0_raw").write_text(f"{raw}\n")
        (d / "in_voltage_scale").write_text("0.000152590\n")
    ls = Listen(probe)
    proc = start_node("load_cell_reader", {"autostart": True, "backend": "iio_sysfs", "iio_root": str(tmp_path),
                                           "calibration_file": str(cal_file), "rate": 50.0})  # fmt: skip
    try:
        wait_for(lambda: len(ls.total) > 3, 20, ls.spin, "nip/force from IIO")
        assert ls.left[-1].wrench.force.z == pytest.approx(0.5, rel=1e-9)
        assert ls.total[-1].wrench.force.z == pytest.approx(1.5, rel=1e-9)
    finally:
        stop(proc)
        ls.close()


def test_a_second_reader_under_another_name_has_services_of_its_own(probe):
    """Node services are private names (~/tare): a second load-cell reader and a second
    stepper driver started beside the first under other names get services of their own
    instead of colliding, also where the services live on a companion node."""
    procs = [
        start_node("load_cell_reader", {"autostart": False}),
        start_node("load_cell_reader", {"autostart": False}, name="load_cell_reader_b"),
        start_node("stepper_driver", {"autostart": False}, name="stepper_driver_b"),
    ]
    want = {
        "/rig/load_cell_reader/tare",
        "/rig/load_cell_reader/calibrate_span",
        "/rig/load_cell_reader_b/tare",
        "/rig/load_cell_reader_b/calibrate_span",
        "/rig/stepper_driver_b/enable",
        "/rig/stepper_driver_b/emergency_stop",
    }
    try:
        names: set[str] = set()

        def listed() -> bool:
            names.clear()
            names.update(n for n, _ in probe.get_service_names_and_types())
            return want <= names

        wait_for(listed, 20, what="the services of both readers and the second driver")
        assert not any(n.startswith("/rig/load_cell_reader_services/") and n.endswith("tare") for n in names)
    finally:
        for p in procs:
            stop(p)


def test_the_wrench_frames_are_static_transforms_from_the_nip(probe):
    """The frames the wrenches are stamped in exist for tf2 and Foxglove: /tf_static (latched,
    so a late listener gets it) holds nip -> left_load_cell and nip -> right_load_cell, as a
    TFMessage whose type hash is ROS 2 Jazzy's (the vendored tf2_msgs interoperates)."""
    from mts_core.bag.schema import type_description_hash
    from tf2_msgs.msg import TFMessage

    proc = start_node("load_cell_reader", {"cell_offset": 0.04})
    got: list[TFMessage] = []
    try:
        wait_for(lambda: probe.count_publishers("/tf_static") > 0, 20, what="the /tf_static publisher")
        time.sleep(0.5)  # subscribe late: the latched message must still come
        sub = probe.create_subscription(TFMessage, "/tf_static", got.append, LATCHED_QOS)
        executor = rclpy.executors.SingleThreadedExecutor(context=probe.context)
        executor.add_node(probe)
        try:
            wait_for(lambda: bool(got), 10, lambda: executor.spin_once(timeout_sec=0.05), "/tf_static")
        finally:
            executor.remove_node(probe)
            probe.destroy_subscription(sub)
        (info,) = probe.get_publishers_info_by_topic("/tf_static")
    finally:
        stop(proc)
    frames = {t.child_frame_id: t for t in got[0].transforms}
    assert set(frames) == {"left_load_cell", "right_load_cell"}
    assert all(t.header.frame_id == "nip" and t.transform.rotation.w == 1.0 for t in frames.values())
    assert frames["left_load_cell"].transform.translation.y == pytest.approx(0.04)
    assert frames["right_load_cell"].transform.translation.y == pytest.approx(-0.04)
    jazzy = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"  # tf2_msgs 0.36
    assert type_description_hash("tf2_msgs/msg/TFMessage") == jazzy
    assert str(info.topic_type_hash) == jazzy
