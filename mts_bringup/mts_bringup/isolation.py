"""Which DDS graph a run joins: by default a ROS domain of its own.

Two graphs on one machine in the same ROS domain hear each other: both use the namespace
``rig`` and ``/clock``, so a second experiment would feed on the first one's samples. Every
experiment run, ``mts launch`` and every test session therefore claims a domain of its own
(:func:`choose`):

* a free domain id in ``DOMAIN_MIN``..``DOMAIN_MAX`` (1-101: 0 is the ROS default that
  unisolated graphs share; above 101 Fast DDS's ports for a domain can collide with the
  ephemeral range on Linux). "Free" means nobody holds its lock file: an exclusive
  ``fcntl.flock`` on ``<lock dir>/<id>.lock``, held for the life of the run and released by
  the kernel when the process ends (a crash leaves no stale claim). Two runs started at the
  same instant cannot both get one id's lock;
* localhost-only discovery for simulated runs (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
  as Jazzy spells it), so a graph on this machine is not seen from the lab network.

An explicit choice overrides the claim: ``mts launch --domain N``, or ``ROS_DOMAIN_ID`` set
in the environment (to join a graph, or by a test session that has claimed its domain). A
domain chosen that way is still locked when free, so automatic claims keep off it. The rig
profile keeps the network settings the user configured (its nodes talk to the lab's
machines): it uses ``ROS_DOMAIN_ID`` and the discovery range as the environment gives them.

The lock directory is shared by every user of the machine (``/tmp/mts-ros-domains``, sticky
and world-writable like /tmp; lock files world-readable, and a read-only descriptor is
enough for flock), so two students on one lab PC do not pick the same domain. Where it cannot
be used, each user falls back to a directory of their own (``$XDG_RUNTIME_DIR``), which still
keeps one user's runs apart. ``MTS_DOMAIN_LOCK_DIR`` names another directory.
"""

from __future__ import annotations

import fcntl
import os
import random
import stat
from collections.abc import MutableMapping
from dataclasses import dataclass, field
from pathlib import Path

DOMAIN_MIN, DOMAIN_MAX = 1, 101
SHARED_LOCK_DIR = Path("/tmp/mts-ros-domains")
ENV_FILE = "ros_env"  # what a run directory holds: the settings to join its graph


class DomainError(RuntimeError):
    """No domain could be chosen (all taken, or an id out of range)."""


def _usable_dir(path: Path, mode: int) -> bool:
    try:
        path.mkdir(mode=mode, parents=True, exist_ok=True)
        st = path.lstat()
    except OSError:
        return False
    if not stat.S_ISDIR(st.st_mode):
        return False
    if st.st_uid == os.getuid() and stat.S_IMODE(st.st_mode) != mode:
        try:
            os.chmod(path, mode)  # mkdir's mode is masked by the umask
        except OSError:
            return False
    return os.access(path, os.W_OK | os.X_OK)


def lock_dirs() -> list[Path]:
    """Where domain locks live, in order of preference."""
    explicit = os.environ.get("MTS_DOMAIN_LOCK_DIR")
    if explicit:
        return [Path(explicit)]
    runtime = os.environ.get("XDG_RUNTIME_DIR") or f"/tmp/mts-{os.getuid()}"
    return [SHARED_LOCK_DIR, Path(runtime) / "mts-ros-domains"]


def _lock_dir() -> Path:
    for i, path in enumerate(lock_dirs()):
        if _usable_dir(path, 0o1777 if path == SHARED_LOCK_DIR else 0o700):
            return path
        if i == len(lock_dirs()) - 1:
            raise DomainError(f"cannot create the domain lock directory {path}")
    raise AssertionError("unreachable")


def _try_lock(directory: Path, domain_id: int) -> int | None:
    """An fd holding the exclusive lock of ``domain_id``, or None when someone holds it."""
    path = directory / f"{domain_id}.lock"
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except PermissionError:
        # another user's lock file: reading is enough to lock it
        try:
            fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
        except OSError:
            return None
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    try:  # who holds it, for a curious user (best effort: another user's file is read-only)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
    except OSError:
        pass
    return fd


@dataclass
class Domain:
    """The DDS graph a run is on; hold it (``with`` or ``release()``) for the run's life."""

    domain_id: int
    localhost: bool
    source: str  # how it was chosen, for the message
    _fd: int | None = field(default=None, repr=False)

    def env(self) -> dict[str, str]:
        """The environment variables that put a process on this graph."""
        out = {"ROS_DOMAIN_ID": str(self.domain_id)}
        if self.localhost:
            out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        return out

    def apply(self, environ: MutableMapping[str, str] | None = None) -> None:
        (os.environ if environ is None else environ).update(self.env())

    def describe(self) -> str:
        where = "localhost only" if self.localhost else "network discovery as configured"
        return f"ROS domain {self.domain_id} ({self.source}; {where})"

    def shell(self) -> str:
        """A file to ``source`` so ``ros2 topic echo`` or a Foxglove bridge join the graph."""
        lines = [f"# {self.describe()}"]
        lines += [f"export {k}={v}" for k, v in self.env().items()]
        return "\n".join(lines) + "\n"

    def write(self, directory: Path) -> Path:
        path = Path(directory) / ENV_FILE
        path.write_text(self.shell(), encoding="utf-8")
        if self._fd is not None:  # the lock file names it, for running_graphs()
            try:
                os.ftruncate(self._fd, 0)
                os.lseek(self._fd, 0, os.SEEK_SET)
                os.write(self._fd, f"{os.getpid()}\n{path.resolve()}\n".encode())
            except OSError:
                pass
        return path

    @property
    def locked(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None

    def __enter__(self) -> Domain:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


@dataclass(frozen=True)
class RunningGraph:
    """A domain some run on this machine holds now: its id, the holder's pid, and the
    ros_env file that joins it ('' when the run wrote none)."""

    domain_id: int
    pid: int | None
    env_file: str

    def join(self) -> str:
        if self.env_file:
            return f"source {self.env_file}"
        return f"ROS_DOMAIN_ID={self.domain_id} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST mts ..."


def running_graphs() -> list[RunningGraph]:
    """The domains held now by runs of this machine (their lock is taken), newest first."""
    found: dict[int, tuple[float, RunningGraph]] = {}
    for directory in lock_dirs():
        try:
            entries = list(directory.glob("*.lock"))
        except OSError:
            continue
        for path in entries:
            try:
                domain_id = int(path.stem)
                fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
            except (ValueError, OSError):
                continue
            try:
                try:
                    fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
                    continue  # nobody holds it
                except OSError:
                    pass
                lines = os.read(fd, 4096).decode("utf-8", "replace").split("\n")
                mtime = os.fstat(fd).st_mtime
            finally:
                os.close(fd)
            pid = int(lines[0]) if lines and lines[0].strip().isdigit() else None
            env = lines[1].strip() if len(lines) > 1 else ""
            if domain_id not in found:
                found[domain_id] = (mtime, RunningGraph(domain_id, pid, env))
    return [g for _, g in sorted(found.values(), key=lambda x: -x[0])]


def claim(localhost: bool = True, rng: random.Random | None = None) -> Domain:
    """A domain nobody else on this machine holds, locked until released. Ids are tried in
    a random order, so runs started together rarely even contend for one lock."""
    directory = _lock_dir()
    ids = list(range(DOMAIN_MIN, DOMAIN_MAX + 1))
    (rng or random.SystemRandom()).shuffle(ids)
    for domain_id in ids:
        fd = _try_lock(directory, domain_id)
        if fd is not None:
            return Domain(domain_id, localhost, "a domain of its own", fd)
    raise DomainError(
        f"every ROS domain {DOMAIN_MIN}-{DOMAIN_MAX} is held by another run on this machine "
        f"(locks in {directory}): stop one, or join one with --domain N"
    )


def parse_domain(text: str, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise DomainError(f"{what}={text!r}: a ROS domain id is an integer 0-232") from None
    if not 0 <= value <= 232:
        raise DomainError(f"{what}={value}: a ROS domain id is 0-232")
    return value


def choose(
    simulated: bool, requested: int | None = None, environ: MutableMapping[str, str] | None = None
) -> Domain:
    """The graph a run goes on: ``requested`` (``--domain N``) if given, else
    ``ROS_DOMAIN_ID`` from the environment if set, else (simulated runs) a claimed domain
    of its own; the rig profile keeps the environment's settings (domain 0 when unset)."""
    env = os.environ if environ is None else environ
    configured = env.get("ROS_DOMAIN_ID", "").strip()
    localhost = simulated and env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip() in ("", "LOCALHOST")
    if not simulated and requested is None:
        domain_id = parse_domain(configured, "ROS_DOMAIN_ID") if configured else 0
        return Domain(domain_id, False, "the rig's network settings")
    if requested is None and not configured:
        return claim(localhost=localhost)
    if requested is not None:
        domain_id, source = parse_domain(str(requested), "--domain"), "--domain"
    else:
        domain_id, source = parse_domain(configured, "ROS_DOMAIN_ID"), "ROS_DOMAIN_ID from the environment"
    fd = _try_lock(_lock_dir(), domain_id) if DOMAIN_MIN <= domain_id <= DOMAIN_MAX else None
    return Domain(domain_id, localhost, source, fd)


# the variables Fast DDS reads its XML profiles from (2.x, as Jazzy ships it; 3.x)
DDS_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
DDS_PROFILE_FILE = "fastdds.xml"  # in mts_bringup's config/


def dds_profile_env(environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """The DDS profile a graph's processes get: ``config/fastdds.xml`` (reliable writers
    heartbeat every 100 ms, so a stopping process learns in 0.1 s, not Fast DDS's 3 s, that
    its last samples arrived), unless the environment names a profile file of its own, which
    is then the user's choice and kept (empty result)."""
    env = os.environ if environ is None else environ
    if any(env.get(name, "").strip() for name in DDS_PROFILE_VARIABLES):
        return {}
    from mts_bringup.graph.files import config_dir

    return {DDS_PROFILE_VARIABLES[0]: str(config_dir() / DDS_PROFILE_FILE)}
