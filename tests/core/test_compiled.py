"""The core loop's modules compiled by mypyc (mts_core.compiled): the same source gives the
same numbers to the last bit, refuses bad input as the interpreted source does, and a build
of another source is never imported. Each side runs in a process of its own (which modules
a process imports compiled is decided once, at its first import of mts_core)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mts_core import compiled

CHILD = r"""
import json, sys
from mts_core import compiled
from mts_core.devices.encoder import EncoderChannel
from mts_core.estimation.lut import LineTable
from mts_core.lines import generate
from mts_core.simulation.closed_loop import run_closed_loop

SERIES = ("t", "sheet_speed", "estimated_speed", "command", "estimated_all", "truth_all", "roller_all",
          "target_all", "estimated_pos", "true_slip_pct_all", "normal_force_all", "meas", "present_all")
cases = [
    dict(controller="fuzzy4", profile="testbed", estimator="fused", normal_force=0.3, target=0.12, seed=3,
         controller_overrides={"runout_feedforward": True, "slip_feedforward": True, "driven_creep_time": 1.0}),
    dict(controller="pi", profile="ideal", estimator="kalman", normal_force=0.7, target=0.06, seed=1),
    # another sheet's table: the counting window and the table check's mismatch path
    dict(controller="fuzzy2", profile="testbed", estimator="counting", normal_force=0.5, target=0.09, seed=4,
         table=LineTable.from_pattern(generate(seed=0))),
    dict(controller="fuzzy4", profile="testbed", estimator="counting", normal_force=0.7, target=0.06, seed=2,
         scenario="force_step"),
]
runs = []
for c in cases:
    r = run_closed_loop(seconds=3.0, **c)
    runs.append({k: list(getattr(r, k)) for k in SERIES} | {"tail": r.tail_on_feedforward,
                "table": [r.line_table.verdict, r.line_table.r, r.line_table.expected]})
ch = EncoderChannel()
refused = []
for raw in (True, 1.5, None, -1, "7"):
    refused.append([repr(raw), ch.update(raw, 0.1) is None, ch.last_rejection])
import copy, importlib, pickle
from mts_core.devices.stepper import StepperGeometry
from mts_core.estimation.counting import CountingConfig
from mts_core.estimation.estimator import EstimatorConfig
from mts_core.estimation.fused import FusedConfig
from mts_core.estimation.tablecheck import TableCheckConfig, TableVerdict
from mts_core.scenarios import scenario
# the frozen settings and verdicts: pickled (a batch's results, a Dask worker's) and copied
frozen = [StepperGeometry(), CountingConfig(), EstimatorConfig(table=LineTable.from_pattern(generate(seed=0))),
          FusedConfig(), TableCheckConfig(), TableVerdict("match", 0.5, 0.6, 200)]
copies = [repr(pickle.loads(pickle.dumps(x))) == repr(copy.deepcopy(x)) == repr(copy.copy(x)) == repr(x)
          and type(copy.deepcopy(x)) is type(x) for x in frozen]
copies.append(copy.copy(scenario("force_step")) == scenario("force_step"))
# a plant sample and its truth (written-out __init__): pickled, copied and compared by field
from mts_core.plant import Plant, load_plant_config
_plant = Plant(load_plant_config(None))
_plant.feed_sheet()
_smp = _plant.step(1000.0, True, 0.002)
copies.append(pickle.loads(pickle.dumps(_smp)) == copy.deepcopy(_smp) == _smp and _smp.truth == copy.copy(_smp.truth))
mods = {m: importlib.import_module(m).__file__ for m in compiled.MODULES}
print(json.dumps({"status": compiled.status(), "runs": runs, "refused": refused, "files": mods, "copies": copies}))
"""


def _child(env: dict[str, str], code: str = CHILD) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", code], env={**os.environ, **env}, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def built() -> Path:
    if compiled.builds_dir() is None:
        pytest.skip("no workspace to keep a build in")
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the core runs interpreted")
    return compiled.build()  # a failure names mypyc's log


def test_the_compiled_modules_give_the_interpreted_sources_numbers_to_the_last_bit(built: Path) -> None:
    fast = _child({"MTS_COMPILED": "1"})
    ref = _child({"MTS_COMPILED": "0"})
    assert fast["status"].startswith("compiled"), fast["status"]
    assert ref["status"].startswith("interpreted"), ref["status"]
    assert set(fast["files"]) == set(compiled.MODULES)
    assert all(f.startswith(str(built)) and f.endswith(".so") for f in fast["files"].values()), fast["files"]
    assert not any(f.endswith(".so") for f in ref["files"].values())
    assert fast["copies"] == ref["copies"] == [True] * 8  # pickled and copied alike
    assert len(fast["runs"]) == len(ref["runs"]) == 4
    for i, (a, b) in enumerate(zip(fast["runs"], ref["runs"], strict=True)):
        for key in a:
            assert a[key] == b[key], f"case {i}: {key} differs compiled vs interpreted"
    # the cases reach what they are there for: a mismatched table, a run with a sheet in it
    assert ref["runs"][2]["table"][0] == "mismatch"
    assert max(ref["runs"][0]["truth_all"]) > 0.1


def test_bad_encoder_counts_are_refused_compiled_as_interpreted(built: Path) -> None:
    fast = _child({"MTS_COMPILED": "1"})
    ref = _child({"MTS_COMPILED": "0"})
    assert fast["refused"] == ref["refused"]
    assert all(dropped for _, dropped, _ in ref["refused"])
    assert [why for _, _, why in ref["refused"]] == [
        "bad_count", "bad_count", "bad_count", "negative_count", "bad_count"
    ]  # fmt: skip


STATUS = "from mts_core import compiled; import mts_core.devices.encoder as e; print(compiled.status() + '|' + e.__file__)"


def test_a_build_of_another_source_is_never_imported(built: Path, tmp_path: Path) -> None:
    """A copy of the package: unchanged, it finds its build (the key is the source, not the
    place); with one compiled module edited, it runs that module's source, interpreted."""
    copy = tmp_path / "mts_core"
    shutil.copytree(compiled.PACKAGE_DIR, copy, ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    env = {
        "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
        "MTS_COMPILED_DIR": str(built.parent),
        "MTS_COMPILED": "1",  # whatever the suite runs (its image pass: 0)
    }

    def status() -> tuple[str, str]:
        out = subprocess.run([sys.executable, "-c", STATUS], env={**os.environ, **env}, capture_output=True,
                             text=True, timeout=60)  # fmt: skip
        assert out.returncode == 0, out.stderr
        s, f = out.stdout.strip().rsplit("|", 1)
        return s, f

    s, f = status()
    assert s.startswith("compiled") and f.startswith(str(built)), (s, f)
    # an edit to a module that is not compiled but that compiled ones are typed against
    # (mypyc bakes in its annotations): a build of the old text must not run
    cfg = copy / "plant" / "config.py"
    cfg.write_text(cfg.read_text().replace("n_pairs: int = 3", "n_pairs: float = 3.0"))
    s, f = status()
    assert s.startswith("interpreted (no build of this source") and f == str(
        copy / "devices" / "encoder.py"
    ), (s, f)
    assert compiled.source_key(copy) != compiled.source_key()


def _copy_of(built: Path, tmp_path: Path) -> Path:
    dest = tmp_path / "builds" / built.name
    shutil.copytree(built, dest)
    return dest


def test_a_damaged_build_runs_the_source_and_says_how_to_rebuild(built: Path, tmp_path: Path) -> None:
    """A build whose files are not what it wrote (a power cut after the rename, a file
    removed by hand) falls back at start-up, not at an import half-way through a run."""
    copy = _copy_of(built, tmp_path)
    env = {**os.environ, "MTS_COMPILED_DIR": str(copy.parent), "MTS_COMPILED": "1"}
    code = "from mts_core import compiled; print(compiled.status())"

    def status() -> str:
        out = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
        )
        assert out.returncode == 0, out.stderr
        return out.stdout.strip()

    assert status().startswith("compiled")
    manifest = json.loads((copy / compiled.MANIFEST).read_text())
    group = copy / manifest["files"][manifest["group"]]
    group.write_bytes(group.read_bytes()[:100_000])  # truncated
    assert status().startswith(
        f"interpreted (build {copy.name} incomplete: python -m mts_core.compiled build --force"
    )
    shutil.copy2(built / group.name, group)
    (copy / manifest["files"]["mts_core.devices.encoder"]).unlink()
    assert "incomplete" in status()


def test_a_build_a_process_runs_is_not_removed_under_it(built: Path, tmp_path: Path) -> None:
    """A prune or a forced rebuild leaves a build alone while a process (a long tune, a node,
    a Dask worker) has it loaded: removing it made that process's next import fail."""
    copy = _copy_of(built, tmp_path)
    env = {**os.environ, "MTS_COMPILED_DIR": str(copy.parent), "MTS_COMPILED": "1"}
    user = subprocess.Popen(
        [sys.executable, "-c", "from mts_core import compiled; print(compiled.status(), flush=True); input()"],
        env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert user.stdout is not None and user.stdout.readline().startswith("compiled")
        assert not compiled._remove(copy) and (copy / compiled.MANIFEST).is_file()
    finally:
        user.communicate("\n", timeout=30)
    assert compiled._remove(copy) and not copy.exists()


def test_no_build_is_used_when_asked_and_the_status_says_why(built: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "mts_core.compiled", "status"], capture_output=True, text=True,
                         env={**os.environ, "MTS_COMPILED": "0"}, timeout=60)  # fmt: skip
    assert out.returncode == 0 and out.stdout.startswith("interpreted (MTS_COMPILED=0)"), out
    bad = subprocess.run([sys.executable, "-m", "mts_core.compiled", "frobnicate"], capture_output=True, text=True,
                         timeout=60)  # fmt: skip
    assert bad.returncode == 2 and "unknown command 'frobnicate'" in bad.stderr


def test_a_background_build_is_not_started_while_one_is_under_way_nor_when_built(
    built: Path, tmp_path: Path
) -> None:
    """`./mts` asks for a build at every start: one at a time (a module edited five times
    in a minute starts one build, not five), none when this source's exists whole, none
    again after this source's build failed (retried by hand), none with MTS_COMPILED=0."""
    import fcntl

    def start(**extra: str) -> str:
        env = {**os.environ, "MTS_COMPILED_DIR": str(tmp_path), "MTS_COMPILED": "1", **extra}
        out = subprocess.run([sys.executable, "-m", "mts_core.compiled", "start"], env=env, capture_output=True,
                             text=True, timeout=60)  # fmt: skip
        assert out.returncode == 0, out.stderr
        return out.stdout.strip()

    assert start(MTS_COMPILED="0") == "not started: MTS_COMPILED=0"
    key = compiled.source_key()
    (tmp_path / f"build-{key}.failed").write_text("mypyc failed (exit 1)")
    assert start().startswith("not started: this source's build failed")
    (tmp_path / f"build-{key}.failed").unlink()
    with open(tmp_path / "build.lock", "w") as held:  # another build holds the lock
        fcntl.flock(held, fcntl.LOCK_EX)
        assert start().startswith("not started: a build is under way")
    shutil.copytree(built, tmp_path / key)
    assert start() == f"built: {tmp_path / key}"
