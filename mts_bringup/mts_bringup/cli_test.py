"""``mts test``: ruff (lint and format check), mypy on the ROS-free core, then pytest.

Extra arguments go to pytest (``mts test -k plant -x``). ``--fast`` skips ruff and mypy.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path


def workspace() -> Path:
    return Path(os.environ.get("MTS_WORKSPACE", Path(__file__).resolve().parents[2]))


def _run(title: str, cmd: list[str], cwd: Path) -> int:
    print(f"== {title}: {' '.join(cmd)}", flush=True)
    return subprocess.call(cmd, cwd=cwd)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="mts test", description=__doc__)
    parser.add_argument("--fast", action="store_true", help="skip ruff and mypy; pytest only")
    args, pytest_args = parser.parse_known_args(argv)
    ws = workspace()
    py = sys.executable
    if not args.fast:
        paths = ["src", "mts_bringup", "tests", "benchmarks"]
        if _run("ruff check", [py, "-m", "ruff", "check", *paths], ws) != 0:
            return 1
        if _run("ruff format", [py, "-m", "ruff", "format", "--check", *paths], ws) != 0:
            return 1
        if _run("mypy (core)", [py, "-m", "mypy", "src/mts_core/mts_core"], ws) != 0:
            return 1
    # compile (or load from numba's cache) the fuzzy kernels once, so that no node started by
    # a test pays the first-compile cost against its start-up timeout
    warm = (
        "from mts_core.control import Controller, ControllerConfig\n"
        "for c in ('fuzzy2', 'fuzzy4'): Controller(ControllerConfig(controller=c))"
    )
    _run("fuzzy kernels", [py, "-c", warm], ws)
    rc = _run("pytest", [py, "-m", "pytest", *pytest_args], ws)
    return rc
