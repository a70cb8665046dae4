"""The core loop's modules compiled by mypyc from their own source, used when the build
matches that source.

What a closed-loop core run spends its time on is Python: the encoders' windowed velocity,
the estimator, the controller, the driver's ramp and the loop that wires them (the plant's
step is numba's already). mypyc compiles exactly these modules, unchanged, to C extensions:
a Monte Carlo run takes about 60 % of its interpreted time, with the same metrics to the
last bit (``tests/core/test_compiled.py``). There is no second implementation: the source
is the reference, and runs as it is wherever there is no build for it.

A build lives in ``<workspace>/.cache/compiled/<key>/`` (``MTS_COMPILED_DIR`` to put it
elsewhere), ``key`` the hash of the Python ABI and of every compiled module's source, so an
edited module makes the build of the old source unused at once (the interpreted source runs
until a build of the new one exists): a stale build is never imported. ``mts test`` builds
before the suite runs, ``./mts`` starts a build in the background when there is none for the
current source (about a minute on one core), ``python -m mts_core.compiled`` reports or
builds. ``MTS_COMPILED=0`` runs the interpreted source whatever is built.

Loading: :func:`install` (run when ``mts_core`` is imported) puts a finder at the head of
``sys.meta_path`` that maps each compiled module's name to its extension file; the other
modules, and every module when no build matches, import as usual. A compiled module is
checked against its annotations where it is called from interpreted code, which the
interpreted source is not: the test suite runs compiled.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
import sys
import sysconfig
import time
from pathlib import Path
from typing import Any

# the modules of one core-loop sample, in the package (each compiled with all of them, as one
# group: their calls to one another are direct C calls)
MODULES = (
    "mts_core.values",
    "mts_core.plant.plant",
    "mts_core.plant.devices",
    "mts_core.scenarios",
    "mts_core.devices.encoder",
    "mts_core.devices.stepper",
    "mts_core.control.controller",
    "mts_core.control.runout",
    "mts_core.control.stage",
    "mts_core.estimation.counting",
    "mts_core.estimation.estimator",
    "mts_core.estimation.fused",
    "mts_core.estimation.stage",
    "mts_core.estimation.tablecheck",
    "mts_core.simulation.closed_loop",
)
MANIFEST = "manifest.json"
PACKAGE_DIR = Path(__file__).resolve().parents[1]  # .../mts_core

_state: dict[str, Any] = {"status": "not installed"}


def source_key(package_dir: Path = PACKAGE_DIR) -> str:
    """The build's key: the Python ABI and every compiled module's source, by content."""
    h = hashlib.sha256(f"{sys.implementation.cache_tag} {sysconfig.get_platform()}\n".encode())
    for name in MODULES:
        rel = name.split(".", 1)[1].replace(".", "/") + ".py"
        h.update(rel.encode() + b"\0")
        h.update((package_dir / rel).read_bytes())
    return h.hexdigest()[:20]


def builds_dir() -> Path | None:
    """Where builds are kept: MTS_COMPILED_DIR, else the workspace's .cache/compiled (the
    workspace: MTS_WORKSPACE, or the checkout this package is imported from), else None."""
    env = os.environ.get("MTS_COMPILED_DIR")
    if env:
        return Path(env)
    ws = os.environ.get("MTS_WORKSPACE")
    if ws:
        return Path(ws) / ".cache" / "compiled"
    root = PACKAGE_DIR.parents[2] if len(PACKAGE_DIR.parents) > 2 else None
    if root is not None and (root / "mts").is_file() and (root / "src" / "mts_core").is_dir():
        return root / ".cache" / "compiled"
    return None


def build_path(key: str | None = None) -> Path | None:
    d = builds_dir()
    return None if d is None else d / (key or source_key())


class _Finder:
    """Import the compiled modules (and their group's shared library) from a build."""

    def __init__(self, files: dict[str, Path]) -> None:
        self.files = files

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        f = self.files.get(fullname)
        if f is None:
            return None
        loader = importlib.machinery.ExtensionFileLoader(fullname, str(f))
        return importlib.util.spec_from_file_location(fullname, f, loader=loader)


def install() -> str:
    """Use the build of the current source, if there is one and MTS_COMPILED is not 0, for
    the compiled modules not imported yet. Returns (and :func:`status` says) which."""
    if _state.get("finder") is not None:
        return str(_state["status"])
    if os.environ.get("MTS_COMPILED", "1") == "0":
        _state["status"] = "interpreted (MTS_COMPILED=0)"
        return str(_state["status"])
    try:
        path = build_path()
    except OSError as e:  # a module's source unreadable: nothing to match
        path = None
        _state["status"] = f"interpreted (source unreadable: {e})"
        return str(_state["status"])
    if path is None:
        _state["status"] = "interpreted (no workspace to keep a build in)"
        return str(_state["status"])
    try:
        manifest = json.loads((path / MANIFEST).read_text(encoding="utf-8"))
        files = {name: path / rel for name, rel in manifest["files"].items()}
    except (OSError, ValueError, KeyError, TypeError):
        _state["status"] = f"interpreted (no build of this source: {path.name})"
        return str(_state["status"])
    if set(manifest.get("modules", ())) != set(MODULES) or not all(f.is_file() for f in files.values()):
        _state["status"] = f"interpreted (build {path.name} incomplete)"
        return str(_state["status"])
    already = [m for m in MODULES if m in sys.modules]
    if already:  # imported interpreted before the build could be used: keep them all so
        _state["status"] = f"interpreted ({', '.join(already)} imported first)"
        return str(_state["status"])
    finder = _Finder(files)
    sys.meta_path.insert(0, finder)
    _state["finder"] = finder
    _state["status"] = f"compiled (build {path.name})"
    _state["path"] = str(path)
    return str(_state["status"])


def status() -> str:
    """'compiled (build KEY)' or 'interpreted (why)'; and whether the modules imported are
    the build's (a module imported before install is interpreted)."""
    s = str(_state["status"])
    if s.startswith("compiled"):
        loaded = [m for m in MODULES if m in sys.modules]
        interp = [m for m in loaded if not str(getattr(sys.modules[m], "__file__", "")).endswith(".so")]
        if interp:
            return f"mixed: {', '.join(interp)} interpreted"
    return s


def is_compiled(module: str) -> bool:
    mod = sys.modules.get(module)
    return mod is not None and str(getattr(mod, "__file__", "")).endswith(".so")


# --- building ---------------------------------------------------------------------------
def _lock(blocking: bool) -> Any:
    """The builds' lock (flock: released when its process ends, however), or None when
    ``blocking`` is False and another process holds it. One lock for every source: a module
    edited five times in a minute starts one build at a time, not five side by side."""
    import fcntl

    d = builds_dir()
    assert d is not None
    d.mkdir(parents=True, exist_ok=True)
    f = open(d / "build.lock", "w")  # noqa: SIM115 - held until released
    try:
        fcntl.flock(f, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
    except BlockingIOError:
        f.close()
        return None
    return f


def build(force: bool = False, log: Path | None = None) -> Path:
    """Compile MODULES with mypyc into the build of the current source (if there is none, or
    ``force``); one build of a source at a time (a second caller waits for the first, then
    uses its build). The package is copied to a scratch directory and compiled there, so
    nothing is written beside the source; the build is moved into place whole (a reader never
    sees half of one). Raises RuntimeError naming the log when mypyc fails."""
    key = source_key()
    dest = build_path(key)
    if dest is None:
        raise RuntimeError("no workspace to keep a build in (set MTS_COMPILED_DIR)")
    if (dest / MANIFEST).is_file() and not force:
        return dest
    held = _lock(blocking=True)
    try:
        if (dest / MANIFEST).is_file() and not force:
            return dest  # built by the process this one waited for
        return _build(key, dest, force, log or dest.parent / f"build-{key}.log")
    finally:
        held.close()


def _build(key: str, dest: Path, force: bool, log: Path) -> Path:
    import shutil
    import subprocess
    import tempfile

    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix=f"mts-compiled-{key}-", dir=dest.parent) as tmp:
        work = Path(tmp)
        shutil.copytree(PACKAGE_DIR, work / "mts_core", ignore=shutil.ignore_patterns("__pycache__", "*.so"))
        if source_key(work / "mts_core") != key:  # edited since the key was taken: not this build
            raise RuntimeError("the source changed while its build started: build again")
        sources = [name.replace(".", "/") + ".py" for name in MODULES]
        # its own mypy settings: mypy would otherwise look up from here for the workspace's
        # pyproject.toml, whose mypy_path names the source this is a copy of
        (work / "mypy.ini").write_text("[mypy]\npython_version = 3.11\nignore_missing_imports = True\n")
        env = {**os.environ, "MTS_COMPILED": "0", "MYPYC_OPT_LEVEL": os.environ.get("MYPYC_OPT_LEVEL", "3")}
        env.pop("PYTHONPATH", None)  # mypy must see the copy, not the source it was made from
        with open(log, "w", encoding="utf-8") as out:
            rc = subprocess.call(
                [sys.executable, "-m", "mypyc", *sources],
                cwd=work,
                stdout=out,
                stderr=subprocess.STDOUT,
                env=env,
            )
        if rc != 0:
            raise RuntimeError(f"mypyc failed (exit {rc}): see {log}")
        files: dict[str, str] = {}
        staged = work / "build-out"
        staged.mkdir()
        suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
        for name in MODULES:
            rel = name.replace(".", "/") + suffix
            (staged / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(work / rel, staged / rel)
            files[name] = rel
        groups = [p for p in work.glob(f"*__mypyc{suffix}")]
        if len(groups) != 1:
            raise RuntimeError(f"mypyc left {len(groups)} group libraries, expected 1: see {log}")
        group = groups[0]
        shutil.copy2(group, staged / group.name)
        files[group.name[: -len(suffix)]] = group.name
        (staged / MANIFEST).write_text(
            json.dumps({"key": key, "modules": list(MODULES), "files": files,
                        "python": sys.version.split()[0], "seconds": round(time.monotonic() - t0, 1)},
                       indent=1) + "\n",
            encoding="utf-8",
        )  # fmt: skip
        if force and dest.exists():
            shutil.rmtree(dest)  # a process using it keeps its mapped files
        try:
            staged.rename(dest)
        except OSError:
            if not (dest / MANIFEST).is_file():  # not another build of the same source meanwhile
                raise
    _prune(dest.parent, keep=KEEP)
    return dest


KEEP = 4  # builds kept (the newest): a checkout switched back and forth finds its own


def _prune(d: Path, keep: int) -> None:
    """Remove all but the ``keep`` newest builds in ``d`` with their logs (a process still
    running one keeps its mapped files)."""
    import shutil

    builds = sorted((p for p in d.iterdir() if (p / MANIFEST).is_file()), key=lambda p: p.stat().st_mtime)
    for old in builds[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
        (d / f"build-{old.name}.log").unlink(missing_ok=True)


def start_background() -> str:
    """Start a build of the current source in a process of its own unless one exists or is
    under way; returns what it did. ``./mts`` calls this at every start."""
    import subprocess

    try:
        key = source_key()
        dest = build_path(key)
    except OSError as e:
        return f"not built: {e}"
    if dest is None:
        return "not built: no workspace"
    if (dest / MANIFEST).is_file():
        return f"built: {dest}"
    held = _lock(blocking=False)
    if held is None:
        return f"not started: a build is under way (this source: {dest.name})"
    held.close()  # the build takes it again (and finds the build if another made it meanwhile)
    subprocess.Popen(
        [sys.executable, "-m", "mts_core.compiled", "build"],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True, env={**os.environ, "MTS_COMPILED": "0"},
    )  # fmt: skip
    return f"building in the background: {dest}"
