"""Benchmark of the graph listings against a running `mts launch sim`: with the graph daemon
(the default) and with ``--no-daemon``, side by side in one run.

Printed for each: the wall time of each `mts topic list` (the whole command, as a user waits
for it), the worst, and how many distinct outputs the rounds gave on the unchanged graph; then
the ratio of the worst times. Issue 27's targets: five consecutive listings, the same output,
each within 1.5 s wall on 2 cores.

    python benchmarks/bench_listing.py [--rounds 5]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def listing(env: dict[str, str], *extra: str) -> tuple[float, str]:
    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "mts_bringup.cli", "topic", "list", *extra],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    took = time.monotonic() - t0
    if r.returncode != 0:
        raise SystemExit(f"topic list {' '.join(extra)} exited {r.returncode}: {r.stderr}")
    return took, r.stdout


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rounds", type=int, default=5, help="listings of each kind")
    p.add_argument("--settle", type=float, default=10.0, help="s to let the graph come up before listing")
    a = p.parse_args()
    from mts_bringup.isolation import claim

    dom = claim()  # a domain of its own, held while this runs
    env = {**os.environ, **dom.env()}
    log_dir = Path(tempfile.mkdtemp(prefix="bench_listing_"))
    launch = subprocess.Popen(
        [sys.executable, "-m", "mts_bringup.cli", "launch", "sim", "--domain", str(dom.domain_id)],
        stdout=open(log_dir / "launch.log", "wb"), stderr=subprocess.STDOUT, env=env, start_new_session=True,
    )  # fmt: skip
    try:
        end = time.monotonic() + 120
        while b"graph up" not in (log_dir / "launch.log").read_bytes():
            if time.monotonic() > end or launch.poll() is not None:
                raise SystemExit(f"the graph did not come up: {(log_dir / 'launch.log').read_text()[-2000:]}")
            time.sleep(0.2)
        time.sleep(a.settle)
        rows = {}
        for name, extra in (("daemon", ()), ("--no-daemon", ("--no-daemon",))):
            runs = [listing(env, *extra) for _ in range(a.rounds)]
            times = [t for t, _ in runs]
            outs = {o for _, o in runs}
            n = len(runs[0][1].splitlines())
            rows[name] = max(times)
            print(
                f"{name:>12}: {' '.join(f'{t:.2f}' for t in times)} s; worst {max(times):.2f} s; "
                f"{len(outs)} distinct output(s) of {a.rounds}, {n} topics"
            )
        print(f"worst --no-daemon / worst daemon: {rows['--no-daemon'] / rows['daemon']:.1f}x")
    finally:
        launch.send_signal(signal.SIGINT)
        try:
            launch.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(launch.pid, signal.SIGKILL)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
