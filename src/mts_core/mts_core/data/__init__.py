"""The data files a package ships beside its code, and the one way every package finds them.

Each package owns the data its own code reads by default, in ``<package>/data/``:

* mts_core: ``plant.yaml`` (the simulated plant), ``fuzzy2.yaml`` and ``fuzzy4.yaml`` (the
  controllers' rule bases), ``slip_map.csv`` (the slip-map law's measured map);
* mts_nodes: ``load_cells.yaml`` (the load-cell reader's datasheet calibration).

The rig's own configuration (``graph.yaml``, the line-sensor table ``line_lut.csv``, the
Foxglove layout) belongs to the bringup package, in its ``config/`` share directory, and
reaches a node as a parameter that ``graph.yaml`` sets; the core never reads it.

The files are package data (``importlib.resources``), so the same lookup works from the
source tree, from a pip install and from a colcon install (symlinked or copied).
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

__all__ = ["data_dir", "data_file", "package_data"]


def package_data(package: str, name: str = "") -> Path:
    """``<package>/data/<name>`` (the directory itself for ``name=''``).

    Raises:
        FileNotFoundError: the package ships no such file, naming the package, the file and
            the directory looked in.
    """
    root = Path(str(files(package) / "data"))
    path = root / name if name else root
    if not path.exists():
        raise FileNotFoundError(f"{package} ships no data file {name!r} (looked in {root})")
    return path


def data_dir() -> Path:
    """mts_core's data directory (the default ``rule_base_dir`` of the controllers)."""
    return package_data("mts_core")


def data_file(name: str) -> Path:
    """One of mts_core's data files, e.g. ``data_file("plant.yaml")``."""
    return package_data("mts_core", name)
