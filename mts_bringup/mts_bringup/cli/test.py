"""``mts test``: ruff (lint and format check), mypy on every Python package, then pytest.

The whole suite runs in two passes: every test not marked ``realtime`` on ``--workers``
pytest-xdist workers (default: one per core, at most 2; each worker's graphs on a DDS domain
of its own, tests of one module on one worker), then the ``realtime`` tests (their assertions
are wall-clock figures: stop times, rates, latency) one at a time on an otherwise idle
machine. A realtime test that fails is run once more (pytest-rerunfailures, ``R`` in the
summary), as ROS 2's CI retests (``colcon test --retest-until-pass``): on a 2-core machine a
wall-clock figure can miss its budget once because of the scheduler; a regression misses it
twice. Its module's graph is kept for the rerun, so a graph that has gone wrong fails again.
In the first pass a test marked ``graph`` (real processes over DDS) that fails is run once
more too (tests/conftest.py): once in a few hundred new participants Fast DDS matches a reader
that then hears nothing, or a command's participant never comes up (docs/reliability.md,
"Known limits"); pure tests are never retried. The summary lists every rerun (``-rR``).
Extra arguments replace all that with one pytest call of their own (``mts test -k plant
-x``). ``--fast`` skips ruff and mypy.

A third pass runs the core, the analysis and the experiment plots against the numerical
libraries the docker image brings (IMAGE_VERSIONS: ros:jazzy's Ubuntu noble packages, which
the image keeps because the distribution's ROS packages are built against its numpy 1.x;
docker/Dockerfile says why): in ``.venv-image``, a venv holding only those three at those versions,
every other package taken from the main venv (a .pth after its own site-packages).
``--no-image`` skips it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

from mts_bringup.errors import refused
from mts_bringup.graph.files import workspace_root


def _run(title: str, cmd: list[str], cwd: Path, env: dict[str, str] | None = None) -> int:
    print(f"== {title}: {' '.join(cmd)}", flush=True)
    return subprocess.call(cmd, cwd=cwd, env=None if env is None else {**os.environ, **env})


# What ros:jazzy (Ubuntu noble) installs as python3-numpy, python3-scipy, python3-matplotlib
# and the pyarrow the image pins: the newest that runs on numpy 1.x (26 requires numpy 2)
IMAGE_VERSIONS = ("numpy==1.26.4", "scipy==1.11.4", "matplotlib==3.6.3", "pyarrow==25.0.0")
# the core, the analysis and the experiments' plots (tests that need no graph)
IMAGE_TESTS = (
    "tests/core",
    "tests/bringup/test_step_table.py",
    "tests/bringup/test_progress.py",
    "tests/bringup/test_batch.py::test_robust_writes_distributions_per_controller",
)


def image_python(ws: Path) -> Path:
    """The interpreter of ``ws/.venv-image`` (made, or remade when IMAGE_VERSIONS changed):
    IMAGE_VERSIONS installed in it, every other package from this interpreter's venv."""
    import sysconfig

    venv = ws / ".venv-image"
    py = venv / "bin" / "python"
    stamp = venv / "mts-image-versions"
    want = "\n".join(IMAGE_VERSIONS) + "\n"
    if py.exists() and stamp.is_file() and stamp.read_text() == want:
        return py
    subprocess.check_call([sys.executable, "-m", "venv", "--clear", str(venv)])
    subprocess.check_call([str(py), "-m", "pip", "install", "--quiet", "--no-deps", *IMAGE_VERSIONS])
    own = subprocess.check_output(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], text=True
    )
    main = sysconfig.get_paths()["purelib"]
    # after its own site-packages: numpy, scipy and matplotlib resolve to the image's versions
    # (a site directory, so that its own .pth files run too: the ROS wheels set themselves up there)
    (Path(own.strip()) / "zz-main-venv.pth").write_text(f"import site; site.addsitedir({main!r})\n")
    stamp.write_text(want)
    return py


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="mts test", description=__doc__)
    parser.add_argument("--fast", action="store_true", help="skip ruff and mypy; pytest only")
    parser.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        metavar="N",
        help="xdist workers for the tests not marked realtime (1: no workers; default %(default)s)",
    )
    parser.add_argument(
        "--no-image", action="store_true", help="skip the pass against the image's library versions"
    )
    args, pytest_args = parser.parse_known_args(argv)
    if args.workers < 1:  # refused before ruff, mypy or pytest runs
        parser.error(f"--workers {args.workers}: must be >= 1")
    ws = workspace_root()
    if ws is None:
        return refused("test", "no mts workspace here (run ./mts test from the repository)")
    py = sys.executable
    if not args.fast:
        paths = ["src", "mts_bringup", "tests", "benchmarks"]
        if _run("ruff check", [py, "-m", "ruff", "check", *paths], ws) != 0:
            return 1
        if _run("ruff format", [py, "-m", "ruff", "format", "--check", *paths], ws) != 0:
            return 1
        packages = ["src/mts_core/mts_core", "src/mts_nodes/mts_nodes", "mts_bringup/mts_bringup"]
        if _run("mypy", [py, "-m", "mypy", *packages], ws) != 0:
            return 1
    # compile (or load from numba's cache) the fuzzy kernels and the plant's step once, so
    # that no node started by a test pays the first-compile cost against its start-up
    # timeout, and parallel workers do not compile them side by side
    warm = (
        "from mts_core.control import Controller, ControllerConfig\n"
        "from mts_core.plant import Plant, load_plant_config\n"
        "for c in ('fuzzy2', 'fuzzy4'): Controller(ControllerConfig(controller=c))\n"
        "Plant(load_plant_config(None), backend='auto')"
    )
    _run("numba kernels", [py, "-c", warm], ws)
    # the whole suite runs the core loop's modules compiled, as batches run them (built now
    # when this source has no build: about a minute); --fast takes what is built
    if not args.fast:
        _run("compiled core (mypyc)", [py, "-m", "mts_core.compiled", "build"], ws)
    _run("compiled core", [py, "-m", "mts_core.compiled", "status"], ws)
    if pytest_args:
        return _run("pytest", [py, "-m", "pytest", *pytest_args], ws)
    workers = ["-n", str(args.workers), "--dist", "loadfile"] if args.workers > 1 else []
    # -rfER: the summary names the failures, the errors and the graph tests run once more
    rc = _run("pytest (all but realtime)", [py, "-m", "pytest", "-m", "not realtime", "-rfER", *workers], ws)
    realtime = [py, "-m", "pytest", "-m", "realtime", "-rfER", "--reruns", "1", "--reruns-delay", "2"]
    rc_rt = _run("pytest (realtime, alone; a failure run once more)", realtime, ws)
    rc_image = 0
    if not args.no_image:
        image = str(image_python(ws))
        versions = "import numpy, scipy, matplotlib; print(numpy.__version__, scipy.__version__, matplotlib.__version__)"
        _run("the image's library versions", [image, "-c", versions], ws)
        # interpreted, as the image runs the core (its install is no workspace to keep a
        # build in): the one pass of the core's source itself, beside test_compiled's runs
        rc_image = _run(
            "pytest (the image's numpy, scipy, matplotlib; the core interpreted)",
            [image, "-m", "pytest", *workers, *IMAGE_TESTS],
            ws,
            env={"MTS_COMPILED": "0"},
        )
    return rc or rc_rt or rc_image
