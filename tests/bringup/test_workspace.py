"""The workspace layout: every node is where `ros2 run` looks, and custom messages cross DDS."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

WS = Path(__file__).resolve().parents[2]


def declared_nodes() -> dict[str, str]:
    """The console_scripts of mts_nodes, read from its setup.py without running it."""
    tree = ast.parse((WS / "src/mts_nodes/setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "NODES" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError("NODES not found in src/mts_nodes/setup.py")


def ros2_run_lookup(pkg: str, exe: str) -> Path:
    """What ros2cli's get_executable_path does: the ament 'packages' resource on
    AMENT_PREFIX_PATH (first prefix wins), then an executable file under <prefix>/lib/<pkg>/."""
    for prefix in os.environ["AMENT_PREFIX_PATH"].split(os.pathsep):
        marker = Path(prefix, "share/ament_index/resource_index/packages", pkg)
        if marker.is_file():
            path = Path(prefix, "lib", pkg, exe)
            assert path.is_file() and os.access(path, os.X_OK), f"{path} is not an executable file"
            return path
    raise AssertionError(f"{pkg} is not in the ament index")


def test_every_package_is_in_the_ament_index() -> None:
    for pkg in ("mts_interfaces", "mts_core", "mts_nodes", "mts_bringup"):
        prefix = next(
            (
                p
                for p in os.environ["AMENT_PREFIX_PATH"].split(os.pathsep)
                if Path(p, "share/ament_index/resource_index/packages", pkg).is_file()
            ),
            None,
        )
        assert prefix is not None, pkg
        assert Path(prefix, "share", pkg, "package.xml").is_file()


@pytest.mark.parametrize("exe", sorted(declared_nodes()))
def test_node_executable_is_where_ros2_run_looks(exe: str) -> None:
    path = ros2_run_lookup("mts_nodes", exe)
    assert path == WS / "install/mts_nodes/lib/mts_nodes" / exe
    module = declared_nodes()[exe].split(":")[0]
    assert (WS / "src/mts_nodes" / (module.replace(".", "/") + ".py")).is_file(), f"{module} missing"


def test_mts_console_script_is_installed() -> None:
    assert ros2_run_lookup("mts_bringup", "mts").is_file()
    venv_mts = WS / ".venv/bin/mts"
    out = subprocess.run([str(venv_mts), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "verbs:" in out.stdout


def test_custom_message_crosses_dds_between_processes() -> None:
    import rclpy
    from rclpy.node import Node

    from mts_interfaces.msg import SheetState

    publisher = textwrap.dedent(
        """
        import time, rclpy
        from mts_interfaces.msg import SheetState
        rclpy.init()
        node = rclpy.create_node('dds_probe_pub')
        pub = node.create_publisher(SheetState, 'probe/sheet_state', 10)
        end = time.monotonic() + 20
        i = 0
        while time.monotonic() < end:
            m = SheetState(velocity=0.06 + i * 1e-6, line_index=i, sheet_present=True, quality=0.5)
            pub.publish(m); i += 1
            rclpy.spin_once(node, timeout_sec=0.02)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", publisher])
    rclpy.init()
    try:
        node = Node("dds_probe_sub")
        got: list[SheetState] = []
        node.create_subscription(SheetState, "probe/sheet_state", got.append, 10)
        end = time.monotonic() + 15
        while time.monotonic() < end and len(got) < 5:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert len(got) >= 5, "no SheetState arrived from the other process"
        m = got[-1]
        assert m.sheet_present and m.quality == pytest.approx(0.5)
        assert m.velocity == pytest.approx(0.06 + m.line_index * 1e-6, abs=1e-12)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        proc.kill()
        proc.wait()


CACHES = ("__pycache__", ".pyc", "node_modules", ".hypothesis", ".pytest_cache", ".mypy_cache", ".ruff_cache")


def test_no_source_file_is_ignored_by_git() -> None:
    """A source file that .gitignore hides is missing from every clone, and the working copy it
    was made in hides that (vendor/rosbag2_interfaces was ignored as a `rosbag2_*` bag
    directory; the clean-clone check caught it)."""
    if not (WS / ".git").exists():
        pytest.skip("not a git checkout")
    r = subprocess.run(
        ["git", "ls-files", "--others", "--ignored", "--exclude-standard", "--", "vendor", "src", "mts_bringup",
         "mts_interfaces", "tests", "benchmarks", "docs", "docker"],
        cwd=WS, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    hidden = [f for f in r.stdout.splitlines() if not any(c in f for c in CACHES)]
    assert not hidden, "ignored by git, so missing from a clone:\n" + "\n".join(hidden[:20])
