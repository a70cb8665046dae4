"""Runs as a user starts them: each on a graph of its own, never reading back an earlier
run's results, and failing loudly when the recorder cannot write.

The concurrency test runs real ``mts demo`` and ``mts launch`` processes side by side, with
no ROS_DOMAIN_ID in their environment (as a user would start them); lockstep runs are
deterministic, so a run that heard another graph would not reproduce its solo figures.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from mts_bringup.isolation import DOMAIN_MAX, DOMAIN_MIN, choose, claim

WS = Path(__file__).resolve().parents[2]


def user_env() -> dict[str, str]:
    """The environment of a user's shell: no domain chosen, no discovery range."""
    env = os.environ.copy()
    for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "MTS_TEST_DOMAIN_FIXED"):
        env.pop(k, None)
    return env


def mts(*args: str) -> list[str]:
    return [sys.executable, "-m", "mts_bringup.cli", *args]


def spawn(*args: str) -> subprocess.Popen[str]:
    """An ``mts`` verb as a user's shell starts it, its output captured."""
    return subprocess.Popen(
        mts(*args),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=user_env(),
        cwd=WS,
        start_new_session=True,
    )


def demo(out: Path, *args: str) -> subprocess.Popen[str]:
    return spawn("demo", "--out", str(out), *args)


def finish(proc: subprocess.Popen[str], timeout: float) -> str:
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        raise AssertionError(f"timed out after {timeout} s:\n{out[-3000:]}") from None
    return out


def figures(out: Path) -> dict[str, Any]:
    """summary.json without the bag path (it names the directory)."""
    s = json.loads((out / "summary.json").read_text())
    s.pop("bag")
    return s


def domain_of(text: str) -> int:
    m = re.search(r"graph on ROS domain (\d+)", text)
    assert m, text[-2000:]
    return int(m.group(1))


@pytest.fixture(scope="module")
def solo_demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], str]:
    """One demo at 60 mm/s, alone: the reference figures."""
    out = tmp_path_factory.mktemp("solo") / "demo"
    text = finish(demo(out), 200)
    return out, figures(out), text


# --- isolation ---------------------------------------------------------------------------------
def test_domain_claims_never_collide_and_free_on_release() -> None:
    held = [claim() for _ in range(5)]
    ids = {d.domain_id for d in held}
    assert len(ids) == 5 and all(DOMAIN_MIN <= i <= DOMAIN_MAX for i in ids)
    assert all(d.locked and d.localhost for d in held)
    # a domain named in the environment is joined, and an automatic claim keeps off it
    joined = choose(True, environ={"ROS_DOMAIN_ID": str(held[0].domain_id)})
    assert joined.domain_id == held[0].domain_id and not joined.locked
    assert choose(True, requested=7).domain_id == 7
    # the rig keeps the user's network settings
    rig = choose(False, environ={"ROS_DOMAIN_ID": "42", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert (rig.domain_id, rig.localhost) == (42, False) and "ROS_AUTOMATIC_DISCOVERY_RANGE" not in rig.env()
    first = held[0].domain_id
    for d in held:
        d.release()
    again = choose(True, requested=first)
    assert again.locked, "a released domain is free again"
    again.release()


@pytest.mark.graph
@pytest.mark.slow
def test_two_demos_and_a_launch_at_once_each_keep_their_own_graph(
    solo_demo: tuple[Path, dict[str, Any], str], tmp_path: Path
) -> None:
    """``mts launch sim`` running; a demo at 60 mm/s, and one second later one at 30 mm/s
    (0.3 N, with --overwrite into the solo run's directory): the 60 mm/s demo gives exactly
    its solo figures, the 30 mm/s one its own target and force, each on a domain of its own,
    and the launched graph hears neither (one plant, one controller, no lockstep /clock)."""
    import rclpy
    from rclpy.context import Context

    solo_out, solo, solo_text = solo_demo
    launch_dir = tmp_path / "launch"
    launch = spawn("launch", "sim", "--log-dir", str(launch_dir))
    counts: dict[str, list[int]] = {"/rig/sim/truth": [], "/rig/feed/speed_command": [], "/clock": []}
    try:
        # join the launched graph through its ros_env; the demos start once it runs
        end = time.monotonic() + 30
        while not (launch_dir / "ros_env").exists() and time.monotonic() < end:
            time.sleep(0.1)
        env_text = (launch_dir / "ros_env").read_text()
        m = re.search(r"ROS_DOMAIN_ID=(\d+)", env_text)
        assert m and "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in env_text, env_text
        launch_domain = int(m.group(1))
        ctx = Context()
        rclpy.init(context=ctx, domain_id=launch_domain)
        try:
            node = rclpy.create_node("isolation_probe", context=ctx)
            end = time.monotonic() + 90
            while node.count_publishers("/rig/feed/speed_command") == 0 and time.monotonic() < end:
                time.sleep(0.2)
            a = demo(tmp_path / "a")
            time.sleep(1.0)
            b = demo(solo_out, "--speed", "0.03", "--force", "0.3", "--overwrite")
            while a.poll() is None or b.poll() is None:
                time.sleep(1.0)
                for topic, seen in counts.items():
                    seen.append(node.count_publishers(topic))
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
        text_a, text_b = finish(a, 240), finish(b, 240)
    finally:
        launch.send_signal(signal.SIGINT)
        text_launch = finish(launch, 60)
    assert a.returncode == 0, text_a[-3000:]
    assert b.returncode == 0, text_b[-3000:]
    # the launched graph: its own plant and controller once discovered, never a /clock
    assert set(counts["/rig/sim/truth"][-5:]) == {1}, counts
    assert max(counts["/rig/sim/truth"]) == 1 and max(counts["/rig/feed/speed_command"]) == 1, counts
    assert max(counts["/clock"]) == 0, counts
    assert launch.returncode == 0 and "all nodes stopped cleanly" in text_launch, text_launch[-3000:]
    domains = [domain_of(text_a), domain_of(text_b), launch_domain]
    assert len(set(domains)) == 3, domains
    assert figures(tmp_path / "a") == solo, "the 60 mm/s demo did not reproduce its solo figures"
    fb = figures(solo_out)  # --overwrite: the new run, not the solo one
    # the load cells' median over the measured window: on the demo's test-bed profile the force
    # follows the rollers' run-out (+-0.076 N at the adjuster's 1000 N/m), so 0.3 N within 0.02 N
    # (the old run said 0.7 N)
    assert fb["target_speed_mps"] == 0.03 and fb["normal_force_n"] == pytest.approx(0.3, abs=0.02), fb
    assert abs(fb["sheet_speed_mean_mps"] - 0.03) < 0.03 * 0.005, fb


# --- no stale results -----------------------------------------------------------------------------
def test_a_second_demo_into_the_same_out_is_refused(solo_demo: tuple[Path, dict[str, Any], str]) -> None:
    out = solo_demo[0]
    before = (out / "summary.json").read_text()
    r = subprocess.run(
        mts("demo", "--out", str(out), "--force", "0.3"),
        capture_output=True,
        text=True,
        env=user_env(),
        cwd=WS,
        timeout=60,
    )
    assert r.returncode == 2, r.stdout + r.stderr
    assert str(out) in r.stderr and "--overwrite" in r.stderr and "Traceback" not in r.stderr
    assert (out / "summary.json").read_text() == before


def test_run_dir_refuses_a_run_and_never_replaces_what_is_not_one(tmp_path: Path) -> None:
    from mts_bringup.errors import UsageError
    from mts_bringup.outputs import run_dir

    out = tmp_path / "d"
    (out / "bag").mkdir(parents=True)
    (out / "summary.json").write_text("{}")
    with pytest.raises(UsageError, match=re.escape(str(out)) + " already holds a run"):
        run_dir("demo", out)
    assert run_dir("demo", out, overwrite=True) == out and not any(out.iterdir())
    assert run_dir("demo", out) == out  # empty: nothing stale in it
    other = tmp_path / "notes"
    other.mkdir()
    (other / "thesis.tex").write_text("x")
    with pytest.raises(UsageError, match="does not hold a run: not replacing it"):
        run_dir("demo", other, overwrite=True)
    assert (other / "thesis.tex").exists()


# --- loud failures: the recorder cannot write ------------------------------------------------------
@pytest.fixture
def small_fs(tmp_path: Path) -> Any:
    """A 1 MiB tmpfs mounted for the test (root only; skipped with the reason otherwise)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], capture_output=True, text=True
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {(r.stderr or r.stdout).strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


@pytest.mark.graph
def test_a_run_whose_bag_directory_exists_fails_at_once_naming_it(tmp_path: Path) -> None:
    from mts_bringup.errors import RunFailed
    from mts_bringup.experiments.common import run_recorded

    (tmp_path / "bag").mkdir()
    t0 = time.monotonic()
    with pytest.raises(RunFailed, match=r"bag_recorder exited with 2: .*bag directory .*bag already exists"):
        run_recorded(tmp_path, {"controller": "open_loop"}, sim_seconds=0.5)
    assert time.monotonic() - t0 < 60
    assert not any((tmp_path / "bag").iterdir()), "nothing was written into the old bag directory"


@pytest.mark.graph
def test_disk_full_stops_the_run_loudly_and_the_bag_is_recoverable_elsewhere(
    tmp_path: Path, small_fs: Path
) -> None:
    """The recorder's disk fills mid-run: the run fails at once saying so, the motor is
    stopped first, every message on disk before the failure is recovered with `-o`
    elsewhere, and recovering in place on the full disk fails cleanly."""
    from mts_bringup.errors import RunFailed
    from mts_bringup.experiments.common import run_recorded

    out = tmp_path / "run"
    out.mkdir()
    bag = small_fs / "bag"
    with pytest.raises(RunFailed) as failed:
        run_recorded(
            out, {"controller": "fuzzy4"}, overrides={"bag_recorder": {"output": str(bag)}}, sim_seconds=6.0
        )
    reason = str(failed.value)
    assert "No space left on device (disk full)" in reason and str(bag) in reason, reason
    m = re.search(r"(\d+) messages recorded before the failure are on disk", reason)
    assert m and int(m.group(1)) > 1000, reason
    log = (out / "logs.txt").read_text()
    lines = [line for line in log.splitlines() if line.startswith("[mts launch] ")]
    died = next(i for i, line in enumerate(lines) if "bag_recorder exited with 1" in line)
    off = next(i for i, line in enumerate(lines) if "stepper_driver: deactivated (motor stopped)" in line)
    first_stop = next(i for i, line in enumerate(lines) if line.startswith("[mts launch] stopped "))
    assert died < off < first_stop, lines
    # recovered elsewhere: every message that was on disk
    r = subprocess.run(
        mts("bag", "recover", str(bag), "-o", str(tmp_path / "rec")),
        capture_output=True,
        text=True,
        cwd=WS,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    # (the run counts the messages of whole chunks; the chunk the full disk cut holds more)
    got = re.search(r"recovered (\d+) messages", r.stdout)
    assert got and int(got.group(1)) >= int(m.group(1)), r.stdout
    # in place, on the full disk: a clean refusal, nothing left behind
    r = subprocess.run(mts("bag", "recover", str(bag)), capture_output=True, text=True, cwd=WS, timeout=120)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert "No space left on device" in r.stderr and "-o DIR" in r.stderr, r.stderr
    assert not (small_fs / "bag_recovered").exists()


@pytest.mark.graph
def test_a_bag_place_the_recorder_cannot_write_fails_the_run_with_the_reason(
    tmp_path: Path, small_fs: Path
) -> None:
    """The recorder cannot create its bag (a read-only filesystem: root ignores permission
    bits, so a read-only mount stands in for "permission denied"): the run fails with the
    OS's reason; and a demo whose --out cannot be created exits 2 naming it."""
    from mts_bringup.errors import RunFailed
    from mts_bringup.experiments.common import run_recorded

    subprocess.run(["mount", "-o", "remount,ro", str(small_fs)], check=True)
    with pytest.raises(RunFailed, match=r"bag_recorder exited with 2: .*Read-only file system"):
        run_recorded(
            tmp_path,
            {"controller": "open_loop"},
            overrides={"bag_recorder": {"output": str(small_fs / "bag")}},
        )
    out = small_fs / "d"
    r = subprocess.run(
        mts("demo", "--out", str(out)), capture_output=True, text=True, env=user_env(), cwd=WS, timeout=60
    )
    assert r.returncode == 2 and "Read-only file system" in r.stderr and str(out) in r.stderr, r.stderr


def test_export_and_calibrate_refuse_an_earlier_output(tmp_path: Path) -> None:
    """The same habit for the other verbs that write: an earlier export's CSVs (which could
    outlive this export's topics) and an existing table are refused unless --overwrite."""
    import struct

    from mts_core.bag.writer import BagWriter

    bag = tmp_path / "bag"
    with BagWriter(bag) as w:
        for topic in ("/a", "/b"):
            w.add_topic(topic, "std_msgs/msg/String")
            text = b"hello\x00"
            w.write(topic, 1_000, 1_000, b"\x00\x01\x00\x00" + struct.pack("<I", len(text)) + text)
    csv_dir = tmp_path / "csv"

    def export(*extra: str) -> subprocess.CompletedProcess[str]:
        cmd = mts("bag", "export", str(bag), "--csv", str(csv_dir), *extra)
        return subprocess.run(cmd, capture_output=True, text=True, cwd=WS, timeout=60)

    assert export().returncode == 0 and len(list(csv_dir.glob("*.csv"))) == 2
    r = export("--topics", "/a")
    assert r.returncode == 2 and str(csv_dir) in r.stderr and "--overwrite" in r.stderr, r.stderr
    assert export("--topics", "/a", "--overwrite").returncode == 0
    assert [p.name for p in csv_dir.glob("*.csv")] == ["a.csv"], "the earlier export's b.csv is gone"
    table = tmp_path / "lut.csv"
    table.write_text("old")
    r = subprocess.run(
        mts("calibrate", "lut", "--from-sim", "--out", str(table)),
        capture_output=True,
        text=True,
        cwd=WS,
        timeout=60,
    )
    assert r.returncode == 2 and str(table) in r.stderr and table.read_text() == "old", r.stderr
