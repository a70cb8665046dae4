"""Finding installed packages and executables the way `ros2 run` does, without ros2cli.

`ros2 run PKG EXE` looks PKG up in the ament resource index (``share/ament_index/
resource_index/packages/PKG`` under each prefix of AMENT_PREFIX_PATH, first match wins) and
then runs the executable file ``<prefix>/lib/PKG/EXE``.
"""

from __future__ import annotations

import os
from pathlib import Path


class NotFound(LookupError):
    pass


def prefixes() -> list[Path]:
    return [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def package_prefix(pkg: str) -> Path:
    """The install prefix that registers ``pkg`` in the ament index."""
    for prefix in prefixes():
        if (prefix / "share" / "ament_index" / "resource_index" / "packages" / pkg).is_file():
            return prefix
    raise NotFound(
        f"package {pkg!r} not found in the ament index (AMENT_PREFIX_PATH={os.environ.get('AMENT_PREFIX_PATH', '')!r})"
    )


def package_share(pkg: str) -> Path:
    return package_prefix(pkg) / "share" / pkg


def executable(pkg: str, exe: str) -> Path:
    """``<prefix>/lib/<pkg>/<exe>`` if it is an executable file, as ros2 run requires."""
    path = package_prefix(pkg) / "lib" / pkg / exe
    if not (path.is_file() and os.access(path, os.X_OK)):
        lib = package_prefix(pkg) / "lib" / pkg
        found = sorted(p.name for p in lib.iterdir()) if lib.is_dir() else []
        raise NotFound(f"no executable {exe!r} in package {pkg!r} (found: {', '.join(found) or 'none'})")
    return path
