"""Small helpers for Linux sysfs attribute files (one value per file, text)."""

from __future__ import annotations

import time
from pathlib import Path


class DeviceError(RuntimeError):
    """A device file is missing, unreadable or holds something that is not a value."""


def read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="ascii").strip()
    except OSError as e:
        raise DeviceError(f"cannot read {path}: {e.strerror or e}") from e
    except UnicodeDecodeError as e:
        raise DeviceError(f"{path} does not hold ASCII text") from e


def read_int(path: Path) -> int:
    text = read_text(path)
    try:
        return int(text, 10)
    except ValueError as e:
        raise DeviceError(f"{path} holds {text!r}, not an integer") from e


def read_float(path: Path) -> float:
    text = read_text(path)
    try:
        return float(text)
    except ValueError as e:
        raise DeviceError(f"{path} holds {text!r}, not a number") from e


def write_text(path: Path, value: str | int) -> None:
    """Write one attribute the way ``echo value > path`` does (no truncation games)."""
    try:
        with open(path, "w", encoding="ascii") as f:
            f.write(f"{value}\n")
    except OSError as e:
        raise DeviceError(f"cannot write {value!r} to {path}: {e.strerror or e}") from e


def wait_for_path(path: Path, timeout: float) -> bool:
    """Wait until ``path`` exists (sysfs nodes appear asynchronously after an export)."""
    end = time.monotonic() + timeout
    while True:
        if path.exists():
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.005)
