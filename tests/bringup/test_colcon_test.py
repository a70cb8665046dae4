"""`colcon test` as in any ROS workspace: each Python package runs its share of the repository's
one suite (its setup.cfg's [tool:pytest]), and `colcon test-result` reports it."""

from __future__ import annotations

import configparser
import os
import re
import shlex
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

WS = Path(__file__).resolve().parents[2]
PACKAGES = {
    "mts_core": WS / "src/mts_core",
    "mts_nodes": WS / "src/mts_nodes",
    "mts_bringup": WS / "mts_bringup",
}


def _pytest_section(pkg: Path) -> dict[str, str]:
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(pkg / "setup.cfg")
    assert cfg.has_section("tool:pytest"), (
        f"{pkg / 'setup.cfg'}: no [tool:pytest]: colcon test would find no tests"
    )
    return dict(cfg["tool:pytest"])


def test_every_test_directory_belongs_to_exactly_one_package_with_the_suites_options() -> None:
    # pyproject.toml's [tool.pytest.ini_options] addopts (tomllib is 3.11+; 3.10 is supported)
    root_addopts = re.search(r'^addopts = "(.*)"$', (WS / "pyproject.toml").read_text(), re.M)
    assert root_addopts, "pyproject.toml: no pytest addopts line"
    owners: dict[Path, list[str]] = {}
    for name, pkg in PACKAGES.items():
        sec = _pytest_section(pkg)
        up = os.path.relpath(WS, pkg)
        opts = shlex.split(sec["addopts"])
        assert opts[:2] == [f"--rootdir={up}", f"--confcutdir={up}"], (name, opts)
        assert opts[2:] == shlex.split(root_addopts.group(1)), f"{name}: addopts differ from pyproject.toml's"
        for p in sec["testpaths"].split():
            owners.setdefault((pkg / p).resolve(), []).append(name)
    suites = {d.resolve() for d in (WS / "tests").iterdir() if d.is_dir() and any(d.glob("test_*.py"))}
    assert suites == set(owners), f"unowned: {sorted(map(str, suites - set(owners)))}"
    assert all(len(v) == 1 for v in owners.values()), owners


@pytest.mark.slow
def test_colcon_test_runs_the_packages_tests_and_test_result_reports_them(tmp_path: Path) -> None:
    colcon = Path(sys.executable).with_name("colcon")
    if not colcon.exists():
        pytest.skip(f"no colcon next to {sys.executable}")
    run = [str(colcon), "--log-base", str(tmp_path / "log")]
    test = [
        *run, "test", "--base-paths", "src", "mts_bringup", "--packages-select", "mts_core",
        "--build-base", str(tmp_path / "build"), "--install-base", str(WS / "install"),
        "--event-handlers", "console_direct-", "--pytest-args", "-k", "test_package_data or nonexistent_on_purpose",
    ]  # fmt: skip
    p = subprocess.run(test, cwd=WS, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stdout + p.stderr
    xml = tmp_path / "build" / "mts_core" / "pytest.xml"
    cases = ET.parse(xml).getroot().iter("testcase")
    names = {(c.get("classname") or "").split(".")[:2][-1] for c in cases}
    assert names == {"test_package_data"}, names  # tests/core's, and only those -k chose
    res = subprocess.run(
        [*run, "test-result", "--test-result-base", str(tmp_path / "build")],
        cwd=WS, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert res.returncode == 0, res.stdout + res.stderr
    assert ", 0 errors, 0 failures" in res.stdout and not res.stdout.startswith("Summary: 0 tests"), (
        res.stdout
    )
