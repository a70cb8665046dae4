"""Benchmark of a graph run's fixed costs (issue 29): where `mts demo`'s wall time goes.

Runs `mts demo --out DIR --overwrite` ``--runs`` times (a process each, as a user runs it) and
prints, per run and worst of all, the phases its timing.json records: the interpreter and the
verb's imports (``process``, measured here around the command), the verb before the graph
(``verb_to_graph``), the graph's start (processes, discovery, the recorder listening:
``start``), from there to the first simulated sample (``first_sample``), the lockstep run
(``run``), its end to every process stopped and the bag closed (``stop``), the analysis and
its figures (``analysis``). Then `mts step --compare fuzzy2,fuzzy4` as a whole. Issue 29's
targets, printed beside: demo <= 8 s, start-up to the first sample <= 2 s, last sample to the
summary <= 2 s, step --compare <= 15 s.

    python benchmarks/bench_graph_run.py [--runs 3] [--no-step]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PHASES = ("process", "verb_to_graph", "start", "first_sample", "run", "stop", "analysis")


def timed(cmd: list[str]) -> float:
    t0 = time.monotonic()
    r = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy(), timeout=900)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} exited {r.returncode}:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")
    return time.monotonic() - t0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=3, help="demo runs (the worst is reported)")
    p.add_argument("--no-step", action="store_true", help="skip mts step --compare")
    a = p.parse_args()
    mts = [sys.executable, "-m", "mts_bringup.cli"]
    tmp = Path(tempfile.mkdtemp(prefix="bench_graph_run_"))
    rows = []
    for i in range(a.runs):
        out = tmp / f"demo{i}"
        wall = timed([*mts, "demo", "--out", str(out), "--overwrite"])
        t = json.loads((out / "timing.json").read_text())
        t["process"] = round(wall - t["total"], 3)
        t["wall"] = round(wall, 3)
        rows.append(t)
    print(f"mts demo, {a.runs} runs (s of wall time; cores: {os.cpu_count()}, load {os.getloadavg()[0]:.1f})")
    print("| run | " + " | ".join(PHASES) + " | wall |")
    print("|---" * (len(PHASES) + 2) + "|")
    for i, t in enumerate(rows):
        print(
            f"| {i + 1} | "
            + " | ".join(f"{t.get(k, float('nan')):.2f}" for k in PHASES)
            + f" | {t['wall']:.2f} |"
        )
    worst = {k: max(t.get(k, 0.0) for t in rows) for k in (*PHASES, "wall")}
    print("| worst | " + " | ".join(f"{worst[k]:.2f}" for k in PHASES) + f" | {worst['wall']:.2f} |")
    to_first = max(t["process"] + t["verb_to_graph"] + t["start"] + t["first_sample"] for t in rows)
    to_summary = max(t["stop"] + t["analysis"] for t in rows)
    print(f"start-up to the first sample: worst {to_first:.2f} s (target 2 s)")
    print(f"last sample to the summary: worst {to_summary:.2f} s (target 2 s)")
    print(f"demo wall: worst {worst['wall']:.2f} s (target 8 s)")
    if not a.no_step:
        step = timed([*mts, "step", "--compare", "fuzzy2,fuzzy4", "--out", str(tmp / "step"), "--overwrite"])
        print(f"mts step --compare fuzzy2,fuzzy4: {step:.2f} s (target 15 s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
