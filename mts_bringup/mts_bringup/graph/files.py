"""Where the configuration lives (config/, the workspace) and how a configuration file is read:
a regular file of UTF-8 text, bounded in size and nesting, its errors naming file and line."""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml

from mts_bringup.graph.model import GraphError

MAX_YAML_DEPTH = 64  # nesting levels a graph or parameter file may have (ROS parameter files: a few)
MAX_YAML_BYTES = 16 * 1024 * 1024  # a graph or parameter file is kilobytes; more is not one


def default_graph_file() -> Path:
    """config/graph.yaml: from the source tree when importable from it, else the install."""
    here = Path(__file__).resolve().parents[2] / "config" / "graph.yaml"
    if here.is_file():
        return here
    from mts_bringup.ament import package_share

    return package_share("mts_bringup") / "config" / "graph.yaml"


def config_dir() -> Path:
    """mts_bringup's config/ directory (graph.yaml, line_lut.csv, the Foxglove layout).

    Two steps, on purpose: config/ lies beside the Python package, not in it (setup.py installs
    it as data_files to share/mts_bringup/config), so importlib.resources (mts_core.data's
    lookup) cannot see it, and the source tree comes before the ament share so that a
    symlink install or a checkout reads the files as edited, a config file added since the
    last colcon build included."""
    return default_graph_file().parent


def _is_workspace(path: Path) -> bool:
    return (path / "mts").is_file() and (path / "mts_bringup" / "setup.py").is_file()


def workspace_root() -> Path | None:
    """The mts workspace, the checkout holding ``./mts`` (tests/, benchmarks/, .cache/):
    MTS_WORKSPACE, which ``./mts`` sets; else the checkout this package is imported from (a
    source or symlink install); else the nearest parent of the working directory that is one.
    None outside any workspace (a copied install run from elsewhere)."""
    env = os.environ.get("MTS_WORKSPACE")
    if env:
        return Path(env)
    try:
        cwd = Path.cwd().resolve()
    except OSError:  # the working directory was removed
        cwd = None
    candidates = [Path(__file__).resolve().parents[3]]
    if cwd is not None:
        candidates += [cwd, *cwd.parents]
    return next((p for p in candidates if _is_workspace(p)), None)


def _file_kind(mode: int) -> str:
    kinds = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
             (stat.S_ISSOCK, "a socket"), (stat.S_ISDIR, "a directory"))  # fmt: skip
    return next((name for test, name in kinds if test(mode)), "not a regular file")


def read_text_file(path: Path) -> str:
    """A configuration file's text: a regular file of UTF-8 text at most MAX_YAML_BYTES long.
    A FIFO or a device (``/dev/zero``) is refused before it is opened, so reading never
    blocks or runs on; binary content is refused naming the line and byte."""
    try:
        st = os.stat(path)
    except OSError as e:
        raise GraphError(f"{path}: cannot read: {e.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise GraphError(f"{path}: {_file_kind(st.st_mode)}, not a regular file: give a YAML file on disk")
    if st.st_size > MAX_YAML_BYTES:
        raise GraphError(
            f"{path}: {st.st_size} bytes, more than the {MAX_YAML_BYTES} a YAML file here may have"
        )
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_YAML_BYTES + 1)
    except OSError as e:
        raise GraphError(f"{path}: cannot read: {e.strerror}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise GraphError(
            f"{path}:{line}: not UTF-8 text (a binary file?): byte 0x{data[e.start]:02x} at offset {e.start}"
        ) from None


def _check_depth(path: Path, text: str) -> None:
    """Refuse YAML nested deeper than MAX_YAML_DEPTH, naming the line, before it is built:
    PyYAML builds nested collections recursively (5000 levels: RecursionError), while its
    parser, which this walks, does not recurse."""
    depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                line = event.start_mark.line + 1 if event.start_mark is not None else 1
                raise GraphError(f"{path}:{line}: nested deeper than {MAX_YAML_DEPTH} levels")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def read_yaml(path: Path) -> Any:
    """YAML from a file; a file that cannot be read is named, a syntax error with its line,
    a FIFO, device, binary or too deeply nested file with the reason (read_text_file)."""
    text = read_text_file(path)
    try:
        _check_depth(path, text)
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(e, "problem", None) or str(e)
        raise GraphError(f"{path}{line}: malformed YAML: {problem}") from None


def line_of(path: Path, key: str) -> str:
    try:
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if re.match(rf"\s*{re.escape(key)}\s*:", line):
                return f"{path}:{i}"
    except OSError:
        pass
    return str(path)
