"""``--params-file`` that is no parameter file: a FIFO or a device (``/dev/zero``) used to hang
`mts launch` and `mts run` (a FIFO blocks the open, /dev/zero reads forever); a file nested
5000 deep or binary was a RecursionError or UnicodeDecodeError traceback, exit 1. Each is
refused at once with the file and the reason, exit 2, no traceback."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from mts_bringup.graph.files import MAX_YAML_DEPTH
from mts_bringup.graph.model import GraphError
from mts_bringup.graph.params import read_params_file

from tests.graph import mts

GOOD = "fuzzy_controller:\n  ros__parameters:\n    target_speed: 0.05\n"


def _bad_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """label -> (file, what the refusal says)."""
    fifo = tmp_path / "params.fifo"
    os.mkfifo(fifo)
    deep = tmp_path / "deep.yaml"
    deep.write_text("fuzzy_controller:\n  ros__parameters:\n    x: " + "[" * 5000 + "]" * 5000 + "\n")
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(GOOD.encode() + bytes(range(128, 256)) * 8)
    return {
        "FIFO": (fifo, f"{fifo}: a FIFO, not a regular file"),
        "/dev/zero": (Path("/dev/zero"), "/dev/zero: a character device, not a regular file"),
        "nested 5000 deep": (deep, f"{deep}:3: nested deeper than {MAX_YAML_DEPTH} levels"),
        "binary": (binary, f"{binary}:4: not UTF-8 text (a binary file?): byte 0x80"),
    }


def test_read_params_file_refuses_fifo_device_deep_and_binary_files_naming_file_and_reason(
    tmp_path: Path,
) -> None:
    for label, (path, message) in _bad_files(tmp_path).items():
        t0 = time.monotonic()
        with pytest.raises(GraphError) as err:
            read_params_file(path)
        assert str(err.value).startswith(message), (label, str(err.value))
        assert time.monotonic() - t0 < 2.0, label
    good = tmp_path / "good.yaml"
    good.write_text(GOOD)
    assert read_params_file(good) == {"fuzzy_controller": {"target_speed": 0.05}}


@pytest.mark.parametrize("verb", ["launch", "run"])
def test_launch_and_run_refuse_a_bad_params_file_at_once_with_exit_2(tmp_path: Path, verb: str) -> None:
    for label, (path, message) in _bad_files(tmp_path).items():
        if verb == "launch":
            args = ["launch", "sim", "--params-file", str(path), "--dry-run"]
        else:
            args = ["run", "mts_nodes", "fuzzy_controller", "--ros-args", "--params-file", str(path)]
        t0 = time.monotonic()
        r = mts(*args, timeout=30.0)  # before: a FIFO or /dev/zero never returned
        took = time.monotonic() - t0
        assert r.returncode == 2, (label, r.returncode, r.stderr)
        assert message in r.stderr and "Traceback" not in r.stderr, (label, r.stderr)
        assert r.stderr.startswith(f"mts {verb}: "), (label, r.stderr)
        assert took < 15.0, (label, took)
