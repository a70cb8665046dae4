"""``python -m mts_core.compiled [status|build [--force]|start]``: which build the core runs,
build it, or start a build in the background (mts_core.compiled)."""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

from mts_core import compiled


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mts_core.compiled [status|build|start]``."""
    args = list(sys.argv[1:] if argv is None else argv)
    what = args[0] if args else "status"
    if what == "status":
        print(f"{compiled.status()}; this source's build: {compiled.build_path()}")
        return 0
    if what == "build":
        if "--background" in args:  # started by ./mts: behind whatever the user runs
            os.nice(10)
        try:
            print(f"built: {compiled.build(force='--force' in args)}")
        except (RuntimeError, OSError) as e:
            print(f"mts_core.compiled: {e}", file=sys.stderr)
            return 1
        return 0
    if what == "start":
        print(compiled.start_background())
        return 0
    print(f"mts_core.compiled: unknown command {what!r} (status, build, start)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
