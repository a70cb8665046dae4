"""Real-time factor of the simulated plant, per sheet model, on one core.

Feeds whole sheets (feed, grip, 294 mm through the nip, exit) at 60 mm/s and 0.7 N with the
default 2 ms sample period, and prints simulated time / wall time for each sheet model next to
its goal (rigid >= 200x, flexible >= 5x). Run:

    python benchmarks/bench_plant.py [--sheets N] [--period S]

The process pins itself to one CPU and limits BLAS to one thread before numpy loads.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

GOALS = {"rigid": 200.0, "flexible": 5.0}


def run_model(model: str, sheets: int, period: float, speed: float, force: float) -> tuple[float, float, int]:
    from mts_core.plant import Plant, load_plant_config

    cfg = load_plant_config(None, {"sheet.model": model, "contact.normal_force": force})
    plant = Plant(cfg, seed=0)
    rate = speed / (2.0 * math.pi * plant.R1) * cfg.motor.full_steps_per_rev * cfg.motor.microsteps
    sim = 0.0
    wall = 0.0
    samples = 0
    for _ in range(sheets):
        plant.feed_sheet()
        t_start = plant.t
        w0 = time.perf_counter()
        while plant.sheet_present and plant.s < cfg.sheet.length:
            plant.step(rate, True, period)
            samples += 1
        wall += time.perf_counter() - w0
        sim += plant.t - t_start
    return sim, wall, samples


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sheets", type=int, default=2, help="sheets fed per model (1)")
    ap.add_argument("--period", type=float, default=0.002, help="sample period, s (default 0.002)")
    ap.add_argument("--speed", type=float, default=0.06, help="roller surface speed, m/s (default 0.06)")
    ap.add_argument("--force", type=float, default=0.7, help="normal force, N (default 0.7)")
    args = ap.parse_args(argv)
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):
        pass
    print(f"plant real-time factor, one core, {args.speed * 1e3:.0f} mm/s, {args.force} N, period {args.period * 1e3:g} ms")
    print(f"{'model':<10}{'sim s':>8}{'wall s':>9}{'us/sample':>11}{'RTF':>9}{'goal':>7}{'RTF/goal':>10}")
    ok = True
    for model in ("rigid", "flexible"):
        sheets = args.sheets if model == "rigid" else max(1, args.sheets // 2)
        sim, wall, n = run_model(model, sheets, args.period, args.speed, args.force)
        rtf = sim / wall
        goal = GOALS[model]
        ok &= rtf >= goal
        print(f"{model:<10}{sim:>8.2f}{wall:>9.3f}{wall / n * 1e6:>11.1f}{rtf:>9.1f}{goal:>7.0f}{rtf / goal:>10.2f}")
    print("all goals met" if ok else "GOAL MISSED")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
