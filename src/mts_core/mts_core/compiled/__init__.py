"""The core loop's modules compiled by mypyc from their own source, used when the build
matches that source.

What a closed-loop core run spends its time on is Python: the encoders' windowed velocity,
the estimator, the controller, the driver's ramp and the loop that wires them (the plant's
step is numba's already). mypyc compiles exactly these modules, unchanged, to C extensions:
a Monte Carlo run takes about 60 % of its interpreted time, with the same metrics to the
last bit (``tests/core/test_compiled.py``). There is no second implementation: the source
is the reference, and runs as it is wherever there is no build for it.

A build lives in ``<workspace>/.cache/compiled/<key>/`` (``MTS_COMPILED_DIR`` to put it
elsewhere), ``key`` the hash of the Python ABI and of every module of the package (compiled
or not: mypyc compiles against what the others declare), so an edited module makes the
build of the old source unused at once (the interpreted source runs until a build of the
new one exists), and a build whose files are not the size it wrote is not used either. ``mts test`` builds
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
    """The build's key: the Python ABI (its extension suffix: version, free-threading, libc)
    and the text of every module of the package, compiled or not. mypyc compiles against
    what mypy infers from the modules a compiled one imports (their annotations, a
    ``Final`` constant inlined), so an edit to any of them needs a new build; this very
    module's text (the mypy settings, the list) is in it too. About 3 ms."""
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or importlib.machinery.EXTENSION_SUFFIXES[0]
    h = hashlib.sha256(f"{sys.implementation.cache_tag} {sysconfig.get_platform()} {suffix}\n".encode())
    for f in sorted(package_dir.rglob("*.py")):
        if "__pycache__" in f.parts:
            continue
        h.update(f.relative_to(package_dir).as_posix().encode() + b"\0")
        h.update(f.read_bytes())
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


OFF = ("0", "false", "no", "off")  # MTS_COMPILED values that run the interpreted source


def _off() -> bool:
    """MTS_COMPILED says to run the interpreted source (and to start no build)."""
    return os.environ.get("MTS_COMPILED", "1").strip().lower() in OFF


def _interpreted(why: str) -> str:
    _state["status"] = f"interpreted ({why})"
    return str(_state["status"])


def install() -> str:
    """Use the build of the current source, if there is one, it is whole and MTS_COMPILED is
    not 0, for the compiled modules not imported yet. Returns (and :func:`status` says)
    which. Whole: every file the manifest lists is there at the size it was built, and the
    group's shared library loads now, so a damaged build falls back to the source here
    rather than failing an import later; the process then holds the build's use lock
    (shared), so no prune or rebuild removes it while the process runs."""
    if _state.get("finder") is not None:
        return str(_state["status"])
    if _off():
        return _interpreted("MTS_COMPILED=0")
    try:
        path = build_path()
    except OSError as e:  # a module's source unreadable: nothing to match
        return _interpreted(f"source unreadable: {e}")
    if path is None:
        return _interpreted("no workspace to keep a build in")
    if not (path / MANIFEST).is_file():
        return _interpreted(f"no build of this source: {path.name}")
    build = _whole(path)
    if build is None:
        return _interpreted(f"build {path.name} incomplete: python -m mts_core.compiled build --force")
    files, group = build
    already = [m for m in MODULES if m in sys.modules]
    if already:  # imported interpreted before the build could be used: keep them all so
        return _interpreted(f"{', '.join(already)} imported first")
    in_use = _use_lock(path, exclusive=False)
    if in_use is None:
        return _interpreted(f"build {path.name} being replaced")
    finder = _Finder(files)
    sys.meta_path.insert(0, finder)
    try:
        importlib.import_module(group)  # all the compiled code: it loads, or none is used
    except Exception as e:  # noqa: BLE001 - a damaged library: ImportError, OSError, ...
        sys.meta_path.remove(finder)
        sys.modules.pop(group, None)
        in_use.close()
        return _interpreted(f"build {path.name} does not load ({type(e).__name__}: {e}): "
                            "python -m mts_core.compiled build --force")  # fmt: skip
    _state.update(finder=finder, in_use=in_use, status=f"compiled (build {path.name})")
    return str(_state["status"])


def _use_lock(build: Path, exclusive: bool) -> Any:
    """The build's use lock (``<build>/in-use``, flock): shared by every process running the
    build, exclusive for whoever removes it. None when it cannot be had now."""
    import fcntl

    try:
        f = open(build / "in-use")  # noqa: SIM115 - held for the process's life (made by the build)
    except OSError:
        return None
    try:
        fcntl.flock(f, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
    except OSError:
        f.close()
        return None
    return f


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


# --- building ---------------------------------------------------------------------------
def _whole(dest: Path) -> tuple[dict[str, Path], str] | None:
    """The build at ``dest`` if it is whole (its manifest is this list of modules, and every
    file it lists is there at the size it was built): (module name -> extension file, the
    group library's module name, itself a key of the map); None when not."""
    try:
        manifest = json.loads((dest / MANIFEST).read_text(encoding="utf-8"))
        files = {str(name): dest / str(rel) for name, rel in manifest["files"].items()}
        group = str(manifest["group"])
        sizes = {str(rel): int(n) for rel, n in manifest["sizes"].items()}
        whole = (
            set(manifest["modules"]) == set(MODULES)
            and group in files
            and all(f.stat().st_size == sizes.get(f.relative_to(dest).as_posix(), -1) for f in files.values())
        )
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return (files, group) if whole else None


LOCK_WAIT = 900.0  # s a build waits for another one to finish, at most


def _lock(blocking: bool) -> Any:
    """The builds' lock (flock: released when its process ends, however), holding the pid of
    its holder; None when ``blocking`` is False and another process holds it. One lock for
    every source: a module edited five times in a minute starts one build at a time, not
    five side by side. Waiting, it gives up after LOCK_WAIT s naming the holder."""
    import fcntl

    d = builds_dir()
    assert d is not None
    d.mkdir(parents=True, exist_ok=True)
    f = open(d / "build.lock", "a+")  # noqa: SIM115 - held until released
    end = time.monotonic() + (LOCK_WAIT if blocking else 0.0)
    while True:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            if time.monotonic() >= end:
                f.seek(0)
                holder = f.read().strip() or "unknown"
                f.close()
                if not blocking:
                    return None
                raise RuntimeError(f"another build (pid {holder}) still holds {d / 'build.lock'}") from None
            time.sleep(0.5)
    f.seek(0)
    f.truncate()
    f.write(str(os.getpid()))
    f.flush()
    return f


def build(force: bool = False, log: Path | None = None) -> Path:
    """Compile MODULES with mypyc into the build of the current source (if there is none
    whole, or ``force``); one build at a time (a second caller waits for the first, then uses
    its build). The package is copied to a scratch directory and compiled there, so nothing
    is written beside the source; the build is written to disk (fsync) and moved into place
    whole. Raises RuntimeError naming the log when mypyc fails (and marks the source's build
    failed: ./mts does not start it again by itself), or when a build to be replaced is in
    use by a running process."""
    key = source_key()
    dest = build_path(key)
    if dest is None:
        raise RuntimeError("no workspace to keep a build in (set MTS_COMPILED_DIR)")
    if _whole(dest) is not None and not force:
        return dest
    held = _lock(blocking=True)
    try:
        if _whole(dest) is not None and not force:
            return dest  # built by the process this one waited for
        failed = dest.parent / f"build-{key}.failed"
        failed.unlink(missing_ok=True)
        log = log or dest.parent / f"build-{key}.log"
        try:
            return _build(key, dest, log)
        except RuntimeError as e:
            if "mypyc failed" in str(e):
                failed.write_text(f"{e}\n")
            raise
    finally:
        held.close()


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _build(key: str, dest: Path, log: Path) -> Path:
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
        # its own mypy settings (part of the key: this module's text): mypy would otherwise
        # look up from here for the workspace's pyproject.toml, whose mypy_path names the
        # source this is a copy of
        (work / "mypy.ini").write_text("[mypy]\npython_version = 3.11\nignore_missing_imports = True\n")
        env = {**os.environ, "MTS_COMPILED": "0", "MYPYC_OPT_LEVEL": "3"}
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
        group_name = group.name[: -len(suffix)]
        files[group_name] = group.name
        (staged / "in-use").touch()
        sizes = {rel: (staged / rel).stat().st_size for rel in files.values()}
        for rel in files.values():
            _fsync(staged / rel)
        (staged / MANIFEST).write_text(
            json.dumps({"key": key, "modules": list(MODULES), "group": group_name, "files": files,
                        "sizes": sizes, "python": sys.version.split()[0],
                        "seconds": round(time.monotonic() - t0, 1)}, indent=1) + "\n",
            encoding="utf-8",
        )  # fmt: skip
        _fsync(staged / MANIFEST)
        if dest.exists():  # incomplete, or replaced (force): never under a process running it
            if not _remove(dest):
                raise RuntimeError(f"{dest} is in use by a running process: stop it, then build again")
        staged.rename(dest)
        _fsync(dest.parent)
    _prune(dest.parent, keep=KEEP)
    return dest


def _remove(build: Path) -> bool:
    """Remove a build no process is running (its use lock taken exclusively); False when one
    is."""
    import shutil

    if (build / "in-use").exists():
        lock = _use_lock(build, exclusive=True)
        if lock is None:
            return False
        lock.close()
    shutil.rmtree(build, ignore_errors=True)
    return not build.exists()


KEEP = 4  # builds kept (the newest): a checkout switched back and forth finds its own


def _prune(d: Path, keep: int) -> None:
    """Remove all but the ``keep`` newest builds in ``d`` with their logs, except a build a
    running process uses (a long tune, a node, a Dask worker)."""
    builds = sorted((p for p in d.iterdir() if (p / MANIFEST).is_file()), key=lambda p: p.stat().st_mtime)
    for old in builds[:-keep]:
        if _remove(old):
            for extra in (f"build-{old.name}.log", f"build-{old.name}.failed"):
                (d / extra).unlink(missing_ok=True)


def start_background() -> str:
    """Start a build of the current source in a process of its own (at a low priority)
    unless MTS_COMPILED says not to, one exists whole, one is under way, or this source's
    build failed (retried only by ``python -m mts_core.compiled build``); returns what it
    did. ``./mts`` calls this at every start."""
    import subprocess

    if _off():
        return "not started: MTS_COMPILED=0"
    try:
        key = source_key()
        dest = build_path(key)
        if dest is None:
            return "not built: no workspace"
        if _whole(dest) is not None:
            return f"built: {dest}"
        if (dest.parent / f"build-{key}.failed").exists():
            return f"not started: this source's build failed (see {dest.parent / f'build-{key}.log'}; retry: python -m mts_core.compiled build)"
        held = _lock(blocking=False)
    except OSError as e:
        return f"not started: {e}"
    if held is None:
        return f"not started: a build is under way (this source: {dest.name})"
    held.close()  # the build takes it again (and finds the build if another made it meanwhile)
    subprocess.Popen(
        [sys.executable, "-m", "mts_core.compiled", "build", "--background"],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True, env={**os.environ, "MTS_COMPILED": "0"},
    )  # fmt: skip
    return f"building in the background: {dest}"
