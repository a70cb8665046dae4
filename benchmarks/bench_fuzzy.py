"""Fuzzy engine speed and the closed-loop controller comparison (one process, core only).

  python benchmarks/bench_fuzzy.py engine        # engine vs skfuzzy compute(): us/call, ratio, max |diff|
  python benchmarks/bench_fuzzy.py closed-loop   # plant + encoders + estimator + each law, 0.7 N, 60 mm/s

The closed loop: the rollers are spun up open loop to the target, then a sheet is fed; every
2 ms the plant is stepped with the commanded microstep rate, the encoder counts become
surface speeds (EncoderChannel), the line edges go through the estimator, and the controller
steps on the estimate (the same Controller the node runs). Metrics (mts_core.analysis.metrics)
use the true sheet speed from the feed until the last printed line passes the line sensors
(after that the estimator reports the sheet absent and every law holds the feedforward);
steady state is the last 40 % of that span; rise time is to 90 % of the target.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

WS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(WS / "src" / "mts_core"))


def engine() -> None:
    from mts_bringup.cli_fuzzy import main

    for name in ("fuzzy2", "fuzzy4"):
        main(["bench", name])
        print()


def closed_loop(force: float, target: float, seconds: float, seed: int) -> None:
    import numpy as np
    from mts_core.analysis.metrics import step_metrics
    from mts_core.control.closed_loop import run_closed_loop

    rows = []
    for kind in ("open_loop", "pi", "fuzzy2", "fuzzy4"):
        t0 = time.perf_counter()
        r = run_closed_loop(kind, force, target, seconds, seed)
        wall = time.perf_counter() - t0
        m = step_metrics(np.array(r.t), np.array(r.sheet_speed), target)
        rows.append((kind, m, float(np.mean(r.command[-len(r.command) // 3 :])), wall, r.tail_on_feedforward))
    print(
        f"closed loop: N = {force} N, target {target * 1e3:.0f} mm/s, seed {seed}; from rest, metrics on the "
        f"true sheet speed over {rows[0][1].duration_s:.2f} s from the feed until the last line passes the "
        f"sensors (then {rows[0][4]:.2f} s more in the nip on the feedforward)"
    )
    print(
        "| controller | steady-state error (%) | rise time (s) | overshoot (%) | IAE (mm) | mean command (mm/s) |"
    )
    print("|---|---|---|---|---|---|")
    for kind, m, c, _, _ in rows:
        print(
            f"| {kind} | {m.steady_state_error_pct:+.3f} | {m.rise_time_s:.3f} | {m.overshoot_pct:.2f} | "
            f"{m.iae_m * 1e3:.3f} | {c * 1e3:.2f} |"
        )
    print(f"(wall time per run: {', '.join(f'{r[0]} {r[3]:.1f} s' for r in rows)})")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=("engine", "closed-loop", "all"), nargs="?", default="all")
    p.add_argument("--force", type=float, default=0.7, help="nip normal force, N (default 0.7)")
    p.add_argument("--target", type=float, default=0.060, help="target sheet speed, m/s (default 0.060)")
    p.add_argument(
        "--seconds", type=float, default=5.5, help="simulated seconds after the feed (default 5.5)"
    )
    p.add_argument("--seed", type=int, default=0, help="plant seed (default 0)")
    a = p.parse_args()
    if a.what in ("engine", "all"):
        engine()
    if a.what in ("closed-loop", "all"):
        closed_loop(a.force, a.target, a.seconds, a.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
