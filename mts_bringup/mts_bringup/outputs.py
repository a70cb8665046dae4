"""Where a command writes: a run's directory (``run_dir``: ``--out`` or runs/<stamp>-<verb>) and
the refusal of an output that would replace an earlier one unless ``--overwrite`` is given
(``fresh_output``), so no stale result is ever read back as this one's. A leaf module: the
experiments and the CLI's verbs (calibrate, bag) share it without importing each other.
"""

from __future__ import annotations

import datetime as _dt
import shutil
from pathlib import Path

from mts_bringup.errors import UsageError

# what a run directory holds (any of them marks one; ros_env is written first)
RUN_ENTRIES = (
    "ros_env", "bag", "logs", "logs.txt", "summary.json", "results.csv", "metrics.csv", "runs", "batch.json",
)  # fmt: skip


def fresh_output(
    path: Path,
    overwrite: bool,
    option: str = "--out",
    entries: tuple[str, ...] = RUN_ENTRIES,
    what: str = "a run",
) -> None:
    """Make sure ``path`` holds nothing from an earlier run, so no stale result is ever
    read back as this one's: a file, or a directory holding ``what`` (any of the glob
    patterns ``entries`` in it), is refused (UsageError naming it) unless ``overwrite``,
    which removes it first. An empty directory is fine; a non-empty one that does not hold
    ``what`` is never removed."""
    if not path.exists() and not path.is_symlink():
        return
    is_dir = path.is_dir() and not path.is_symlink()
    if is_dir and not any(path.iterdir()):
        return  # an empty directory holds nothing stale
    ours = not is_dir or any(any(path.glob(e)) for e in entries)
    if not overwrite:
        held = f"already holds {what}" if is_dir and ours else "already exists"
        raise UsageError(f"{option} {path} {held}: choose another, or give --overwrite to replace it")
    if not ours:
        raise UsageError(f"{option} {path} is a directory that does not hold {what}: not replacing it")
    if is_dir:
        shutil.rmtree(path)
    else:
        path.unlink()


def run_dir(kind: str, out: Path | None, overwrite: bool = False) -> Path:
    """The verb's output directory, new or emptied (``fresh_output``): ``out``, or
    runs/<timestamp>-<kind>."""
    if out is not None:
        path = Path(out)
    else:
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        path = Path.cwd() / "runs" / f"{stamp}-{kind}"
    fresh_output(path, overwrite)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"--out {path}: cannot create it: {e.strerror}") from None
    return path
