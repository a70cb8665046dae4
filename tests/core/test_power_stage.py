"""The power-stage supervisor's decision and its naming of processes (mts_core.devices.power_stage)."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
from mts_core.devices.power_stage import (
    EnableLine,
    PowerStageLogic,
    ProcessIdentity,
    PwmCut,
    open_pidfd,
    process_identity,
    start_time,
)

ME = ProcessIdentity(4242, 1000, "boot-a")
NEXT = ProcessIdentity(4243, 2000, "boot-a")


def test_a_silent_driver_is_cut_after_the_timeout_and_a_live_one_brings_it_back():
    lg = PowerStageLogic(timeout=0.15)
    assert lg.on and not lg.check(100.0).changed  # nothing supervised before a heartbeat
    assert not lg.heartbeat(0.0, ME, "active").changed
    assert lg.check(0.149).on
    d = lg.check(0.151)
    assert d.changed and not d.on and not d.clean and "151 ms" in d.reason
    assert lg.cuts == 1
    assert not lg.check(0.2).changed  # cut once, counted once
    d = lg.heartbeat(0.3, ME, "active")  # the same process, heard again after a stall
    assert d.changed and d.on


def test_a_heartbeat_older_than_the_timeout_when_it_arrives_does_not_switch_a_cut_stage_back_on():
    lg = PowerStageLogic(timeout=0.15)
    lg.heartbeat(0.0, ME, "active", age=0.001)
    assert not lg.check(0.2).on  # silent: cut
    # heartbeats the supervisor's process took from its queue only now (it was descheduled),
    # sent before the driver went silent: no sign of life
    for k in range(5):
        d = lg.heartbeat(0.21 + k * 0.001, ME, "active", age=0.2 + k * 0.02)
        assert not d.changed and not d.on
    assert lg.stale == 5 and lg.cuts == 1
    assert lg.heartbeat(0.4, ME, "active", age=0.149).on  # fresh enough: alive
    assert lg.heartbeat(0.5, ME, "active", age=None).on  # another machine's: age not known


def test_a_death_cuts_at_once_and_a_late_heartbeat_of_the_dead_process_does_not_revive_it():
    lg = PowerStageLogic()
    lg.heartbeat(0.0, ME, "active")
    d = lg.died(ME)
    assert d.changed and not d.on and not d.clean and "exited" in d.reason
    # a heartbeat it sent before dying, taken from the queue only now
    assert not lg.heartbeat(0.01, ME, "active").on
    assert not lg.check(0.02).changed
    d = lg.heartbeat(0.5, NEXT, "unconfigured")  # its respawn
    assert d.changed and d.on and lg.driver == NEXT
    assert lg.cuts == 1


def test_a_driver_that_said_it_stopped_is_a_clean_stop_not_a_fault():
    lg = PowerStageLogic()
    lg.heartbeat(0.0, ME, "active")
    lg.heartbeat(0.01, ME, "shutdown")
    d = lg.died(ME)
    assert not d.on and d.clean and lg.cuts == 0
    assert not lg.died(NEXT).changed  # a process it never watched
    # a composed driver's process lives on a moment after its stop, silent: also clean
    lg = PowerStageLogic(timeout=0.15)
    lg.heartbeat(0.0, ME, "shutdown")
    d = lg.check(0.2)
    assert not d.on and d.clean and lg.cuts == 0


def test_timeout_must_be_positive():
    with pytest.raises(ValueError, match="timeout"):
        PowerStageLogic(timeout=0.0)


def test_a_process_is_watched_by_pidfd_and_a_recycled_or_remote_pid_is_not_taken_for_it():
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        who = process_identity(child.pid)
        assert who.start_time == start_time(child.pid) and who.start_time > 0
        fd = open_pidfd(who)
        assert fd is not None
        try:
            import select

            p = select.poll()
            p.register(fd, select.POLLIN)
            assert p.poll(0) == []  # alive
            child.kill()
            t0 = time.monotonic()
            assert p.poll(2000), "the pidfd did not report the exit"
            assert time.monotonic() - t0 < 0.5
        finally:
            os.close(fd)
        # same pid, another start time (a recycled pid), or another machine: not watched
        assert open_pidfd(ProcessIdentity(os.getpid(), who.start_time + 1, who.boot_id)) is None
        assert open_pidfd(ProcessIdentity(os.getpid(), start_time(os.getpid()) or 0, "another-boot")) is None
        assert open_pidfd(process_identity()) is not None
    finally:
        child.kill()
        child.wait()


def test_pwm_cut_writes_enable_zero_and_the_enable_line_holds_its_level(tmp_path):
    ch = tmp_path / "pwm" / "pwmchip0" / "pwm1"
    ch.mkdir(parents=True)
    (ch / "enable").write_text("1\n")
    assert PwmCut(tmp_path / "pwm", 0, 1).off()
    assert (ch / "enable").read_text().strip() == "0"
    assert not PwmCut(tmp_path / "pwm", 0, 2).off()  # not exported: nothing pulses
    g = tmp_path / "gpio" / "gpio7"
    g.mkdir(parents=True)
    (g / "direction").write_text("in\n")
    (g / "value").write_text("0\n")
    line = EnableLine(tmp_path / "gpio", 7, active_low=True)
    line.open()
    assert (g / "direction").read_text().strip() == "out"
    line.set(True)
    assert (g / "value").read_text().strip() == "0"  # active low: enabled is low
    line.set(False)
    assert (g / "value").read_text().strip() == "1"
