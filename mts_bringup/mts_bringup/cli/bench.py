"""``mts bench``: run a benchmark script of benchmarks/ with the workspace environment (the
venv, the colcon install, the ament index), so that its imports of mts_bringup, mts_nodes and
the tests' helpers resolve as they do under ``./mts test``.

  mts bench                 the benchmarks, one line each
  mts bench NAME [ARGS...]  run benchmarks/NAME.py (``plant`` = bench_plant.py) with ARGS

Benchmarks print measured figures and ratios; they are not tests.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

from mts_bringup.errors import UsageError, guarded
from mts_bringup.graph.files import workspace_root


def benchmarks(ws: Path) -> dict[str, Path]:
    """name (file stem) -> script, for every benchmarks/*.py."""
    return {p.stem: p for p in sorted((ws / "benchmarks").glob("*.py"))}


def find(name: str, scripts: dict[str, Path]) -> Path | None:
    stem = name[:-3] if name.endswith(".py") else name
    return scripts.get(stem) or scripts.get(f"bench_{stem}")


def summary(script: Path) -> str:
    """The first sentence of a script's docstring."""
    doc = " ".join(
        (ast.get_docstring(ast.parse(script.read_text(encoding="utf-8"))) or "").split("\n\n")[0].split()
    )
    return doc.split(". ")[0].split(": ")[0].rstrip(".")


def main(argv: list[str]) -> int:
    return guarded("bench", lambda: _bench(argv))


def _bench(argv: list[str]) -> int:
    ws = workspace_root()
    if ws is None:
        raise UsageError("no mts workspace here (run ./mts bench from the repository)")
    scripts = benchmarks(ws)
    if not argv or argv[0] in ("-h", "--help", "--list"):
        print(__doc__ if argv[:1] in (["-h"], ["--help"]) else "benchmarks (mts bench NAME [ARGS...]):")
        width = max(len(n) for n in scripts)
        try:
            for n, p in scripts.items():
                print(f"  {n:<{width}}  {summary(p)}")
        except BrokenPipeError:  # `mts bench | head`
            sys.stderr.close()
        return 0
    script = find(argv[0], scripts)
    if script is None:
        raise UsageError(f"no benchmark {argv[0]!r} (one of {', '.join(scripts)})")
    env = dict(os.environ)
    # the benchmarks import the tests' helpers (tests.graph) from the workspace root
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ws), env.get("PYTHONPATH", "")) if p)
    return subprocess.call([sys.executable, str(script), *argv[1:]], cwd=ws, env=env)
