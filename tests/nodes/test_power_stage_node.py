"""power_stage as a real process beside a real stepper_driver: a driver killed or hung has its
power stage switched off within 200 ms, on the PWM backend (a fake sysfs tree) and on the
simulated plant, whose power stage, like the rig's, otherwise keeps the last output."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from mts_core.devices.power_stage import OFF_BUDGET  # noqa: E402
from mts_nodes.framework import SAMPLE_QOS  # noqa: E402

from mts_interfaces.msg import DriveHeartbeat, PlantTruth, SpeedCommand  # noqa: E402
from tests.graph import probe_node, skip_without_sched_fifo, start_node, stop, thread_policy, wait_for  # noqa: E402
from tests.nodes.test_drivers_stepper import _fake_pwm, command  # noqa: E402

pytestmark = pytest.mark.graph


@pytest.fixture(scope="module")
def probe():
    with probe_node("power_stage_probe") as node:
        yield node


def _pwm_params(root: Path) -> dict:
    return {"backend": "pwm_sysfs", "pwm_root": str(root / "pwm")}


_LAST: dict[Path, str] = {}


def _read(f: Path) -> str:
    """The value in a fake sysfs file, as a real attribute would hold it. A writer truncates,
    then writes (``echo v > f``), so a reader can catch the file empty in between (a real
    sysfs attribute never is: its write is one syscall): read again. A writer SIGKILLed
    between the two leaves it empty for good (a clean clone's CI looped here 300 s): then the
    attribute holds what was last written, the last value read."""
    end = time.monotonic() + 0.05
    while True:
        v = f.read_text().strip()
        if v:
            _LAST[f] = v
            return v
        if time.monotonic() > end:
            return _LAST.get(f, "")
        time.sleep(0.0002)


def _drive_pwm(probe, pub, enable: Path, timeout: float = 20.0) -> None:
    """Command 60 mm/s at about 500 Hz until the PWM channel is enabled, then 0.3 s more."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and _read(enable) != "1":
        command(pub, 0.06)
        rclpy.spin_once(probe, timeout_sec=0.002)
    assert _read(enable) == "1", "the driver never enabled the PWM output"
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        command(pub, 0.06)
        rclpy.spin_once(probe, timeout_sec=0.002)


def _time_to_off(enable: Path, since: float, limit: float = 2.0) -> float | None:
    """s from ``since`` until the PWM enable file reads 0 (polled every ms), or None."""
    while time.monotonic() - since < limit:
        if _read(enable) == "0":
            return time.monotonic() - since
        time.sleep(0.001)
    return None


def _heard(probe, who: str = "/rig/stepper_driver/heartbeat", timeout: float = 20.0) -> DriveHeartbeat:
    got: list[DriveHeartbeat] = []
    sub = probe.create_subscription(DriveHeartbeat, who, got.append, SAMPLE_QOS)
    try:
        wait_for(lambda: bool(got), timeout, spin=lambda: rclpy.spin_once(probe, timeout_sec=0.02),
                 what="the driver's heartbeat")  # fmt: skip
        return got[-1]
    finally:
        probe.destroy_subscription(sub)


def _watching(log: Path, pid: int, timeout: float = 20.0) -> None:
    """Wait until the supervisor logs that it watches the driver ``pid``: before it has heard
    the driver's heartbeat nothing is supervised (a supervisor still starting on a loaded
    machine cut nothing: "the drive was cut None s after the SIGKILL")."""
    wait_for(lambda: f"watching the driver: pid {pid}".encode() in log.read_bytes(), timeout,
             what=f"the supervisor watching the driver (pid {pid})")  # fmt: skip


@pytest.mark.parametrize("supervised", [True, False], ids=["supervised", "driver_alone"])
def test_a_sigkilled_driver_on_the_pwm_backend_is_switched_off_within_200_ms(probe, tmp_path, supervised):
    ch, _ = _fake_pwm(tmp_path)
    enable = ch / "enable"
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    driver = start_node("stepper_driver", {
        **_pwm_params(tmp_path), "autostart": True, "gpio_root": str(tmp_path / "gpio"), "direction_gpio": 12,
        "command_timeout": 0.1})  # fmt: skip
    supervisor = start_node("power_stage", _pwm_params(tmp_path), log=tmp_path / "power_stage.log")
    if not supervised:
        stop(supervisor)
    try:
        beat = _heard(probe)
        assert beat.pid == driver.pid and beat.start_time > 0 and beat.boot_id
        if supervised:
            _watching(tmp_path / "power_stage.log", driver.pid)
        _drive_pwm(probe, pub, enable)
        if supervised:
            # (the supervisor has seen the driver's heartbeat: the output is still running)
            assert _read(enable) == "1"
        driver.kill()
        t_off = _time_to_off(enable, time.monotonic(), limit=1.0)
        print(f"pwm, SIGKILL, supervised={supervised}: enable 0 after {t_off} s")
        if supervised:
            assert t_off is not None and t_off <= OFF_BUDGET, f"enable still 1 {t_off} s after the SIGKILL"
            wait_for(lambda: b"exited" in (tmp_path / "power_stage.log").read_bytes(), 5, what="the log")
        else:
            # the defect, which only the supervisor closes: the PWM keeps pulsing
            assert t_off is None and _read(enable) == "1"
    finally:
        stop(driver)
        stop(supervisor)
        probe.destroy_publisher(pub)


def test_a_hung_driver_is_switched_off_within_200_ms_and_runs_again_once_it_is_back(probe, tmp_path):
    ch, _ = _fake_pwm(tmp_path)
    enable = ch / "enable"
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    driver = start_node("stepper_driver", {
        **_pwm_params(tmp_path), "autostart": True, "gpio_root": str(tmp_path / "gpio"), "direction_gpio": 12,
        "command_timeout": 0.1})  # fmt: skip
    supervisor = start_node("power_stage", _pwm_params(tmp_path), log=tmp_path / "power_stage.log")
    try:
        _heard(probe)
        _watching(tmp_path / "power_stage.log", driver.pid)
        _drive_pwm(probe, pub, enable)
        driver.send_signal(signal.SIGSTOP)  # hung: alive, silent
        t_off = _time_to_off(enable, time.monotonic(), limit=1.0)
        print(f"pwm, SIGSTOP: enable 0 after {t_off} s")
        assert t_off is not None and t_off <= OFF_BUDGET, f"enable still 1 {t_off} s after the SIGSTOP"
        driver.send_signal(signal.SIGCONT)
        # heard again and commanded again: its running output is written again
        end = time.monotonic() + 10
        while time.monotonic() < end and _read(enable) != "1":
            command(pub, 0.06)
            rclpy.spin_once(probe, timeout_sec=0.002)
        assert _read(enable) == "1"
    finally:
        driver.send_signal(signal.SIGCONT)
        stop(driver)
        stop(supervisor)
        probe.destroy_publisher(pub)


class Truth:
    def __init__(self, node) -> None:
        self.msgs: list[tuple[float, PlantTruth]] = []
        self.sub = node.create_subscription(PlantTruth, "sim/truth", lambda m: self.msgs.append((time.monotonic(), m)),
                                            SAMPLE_QOS)  # fmt: skip


@pytest.mark.parametrize("supervised", [True, False], ids=["supervised", "driver_alone"])
def test_the_simulated_power_stage_keeps_the_last_output_of_a_dead_driver_until_the_supervisor_cuts_it(
    probe, tmp_path, supervised
):
    truth = Truth(probe)
    pub = probe.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)
    plant = start_node("sim_plant", {"autofeed": False})
    driver = start_node("stepper_driver", {"autostart": True})
    supervisor = start_node("power_stage", {}, log=tmp_path / "power_stage.log") if supervised else None
    try:
        _heard(probe)
        if supervised:
            _watching(tmp_path / "power_stage.log", driver.pid)
        end = time.monotonic() + 30
        while time.monotonic() < end:
            command(pub, 0.06)
            rclpy.spin_once(probe, timeout_sec=0.002)
            if truth.msgs and truth.msgs[-1][1].driving_roller_speed > 0.059:
                break
        else:
            raise AssertionError("the driving roller never reached 60 mm/s")
        t_kill = time.monotonic()
        driver.kill()
        end = t_kill + 1.0
        while time.monotonic() < end:
            rclpy.spin_once(probe, timeout_sec=0.01)
        after = [(t - t_kill, m) for t, m in truth.msgs if t > t_kill]
        cut = next((dt for dt, m in after if m.motor_torque == 0.0), None)
        print(
            f"sim, SIGKILL, supervised={supervised}: drive cut after {cut} s, "
            f"roller at {after[-1][1].driving_roller_speed:.4f} m/s 1 s later"
        )
        if supervised:
            # samples reach the probe a little after the plant applied them: the budget holds
            assert cut is not None and cut <= OFF_BUDGET, f"the drive was cut {cut} s after the SIGKILL"
            assert after[-1][1].driving_roller_speed < 0.03  # and the roller coasts down
        else:
            # the rig's power stage keeps pulsing: the roller runs on at the last speed
            assert cut is None
            assert after[-1][1].driving_roller_speed == pytest.approx(0.06, abs=1e-3)
    finally:
        stop(driver)
        if supervisor is not None:
            stop(supervisor)
        stop(plant)
        probe.destroy_subscription(truth.sub)
        probe.destroy_publisher(pub)


def test_the_thread_that_cuts_runs_at_the_supervisors_real_time_priority(tmp_path):
    """On the rig the loop runs under SCHED_FIFO (40-45) and the supervisor at 46, above the
    driver it watches. The watch thread, which times the heartbeat out and cuts, started
    before the executor's thread went real-time and kept the normal scheduler: the loop's
    real-time threads could starve it (up to 0.95 s a second) exactly when the rig is
    busiest. It must run at 46 too."""
    import os

    skip_without_sched_fifo(46)
    log = tmp_path / "power_stage.log"
    supervisor = start_node("power_stage", _pwm_params(tmp_path), log=log, env={"MTS_SCHED_FIFO": "46"})
    try:
        wait_for(lambda: b"watch thread: tid" in log.read_bytes(), 30, what="the watch thread's start")
        line = next(x for x in log.read_text().splitlines() if "watch thread: tid" in x)
        tid = int(line.split("watch thread: tid ")[1].split(",")[0])
        assert "SCHED_FIFO 46" in line, line
        assert thread_policy(supervisor.pid, tid) == (os.SCHED_FIFO, 46), line
        # and the executor's thread (the main one), once it spins
        wait_for(lambda: thread_policy(supervisor.pid, supervisor.pid)[0] == os.SCHED_FIFO, 30,
                 what="the executor's thread under SCHED_FIFO")  # fmt: skip
    finally:
        stop(supervisor)
