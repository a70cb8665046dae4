"""Real-time factor of the simulated plant, per sheet model, on one core.

Feeds whole sheets (feed, grip, 294 mm through the nip, exit) at 60 mm/s and 0.7 N with the
default 2 ms sample period, and prints simulated time / wall time for each sheet model next to
its goal (rigid >= 200x, flexible >= 5x), then the flexible sheet's cost against its segment
count (the same 297 mm sheet cut into --segments pieces). Run:

    python benchmarks/bench_plant.py [--sheets N] [--period S] [--segments 25,50,99,200,400]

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


def run_model(
    model: str, sheets: int, period: float, speed: float, force: float, segments: int = 0
) -> tuple[float, float, float, int]:
    """(simulated s, wall s, CPU s of this process, samples) for ``sheets`` whole sheets;
    ``segments`` > 0: the flexible sheet in that many segments of one total length."""
    from mts_core.plant import Plant, load_plant_config

    over: dict[str, float | str] = {"sheet.model": model, "contact.normal_force": force}
    if segments:
        base = load_plant_config(None).flexible
        over.update({"flexible.n_segments": segments,
                     "flexible.segment_length": base.n_segments * base.segment_length / segments})  # fmt: skip
    cfg = load_plant_config(None, over)
    plant = Plant(cfg, seed=0)
    rate = speed / (2.0 * math.pi * plant.R1) * cfg.motor.full_steps_per_rev * cfg.motor.microsteps
    sim = 0.0
    wall = 0.0
    cpu = 0.0
    samples = 0
    for _ in range(sheets):
        plant.feed_sheet()
        t_start = plant.t
        w0 = time.perf_counter()
        c0 = time.process_time()
        while plant.sheet_present and plant.s < cfg.sheet.length:
            plant.step(rate, True, period)
            samples += 1
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
        sim += plant.t - t_start
    return sim, wall, cpu, samples


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--sheets",
        type=int,
        default=2,
        help="sheets fed per run, rigid model (2; the flexible model feeds half, at least 1)",
    )
    ap.add_argument("--period", type=float, default=0.002, help="sample period, s (default 0.002)")
    ap.add_argument("--speed", type=float, default=0.06, help="roller surface speed, m/s (default 0.06)")
    ap.add_argument("--force", type=float, default=0.7, help="normal force, N (default 0.7)")
    ap.add_argument("--repeat", type=int, default=5, help="runs per model, the fastest is reported (5)")
    ap.add_argument("--segments", default="25,50,99,200,400",
                    help="flexible sheet segment counts for the cost table ('' = none; default 25,50,99,200,400)")  # fmt: skip
    args = ap.parse_args(argv)
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):
        pass
    print(
        f"plant real-time factor, one core, {args.speed * 1e3:.0f} mm/s, {args.force} N, period {args.period * 1e3:g} ms"
    )
    print("RTF = simulated time / CPU time of this process (one core; wall-clock RTF beside it,")
    print("lower when other processes share the core)")
    head = f"{'model':<10}{'sim s':>8}{'cpu s':>8}{'us/sample':>11}{'RTF':>8}{'RTF wall':>10}{'goal':>7}{'RTF/goal':>10}"
    print(head)
    ok = True
    for model in ("rigid", "flexible"):
        sheets = args.sheets if model == "rigid" else max(1, args.sheets // 2)
        # best of --repeat runs: the machine is shared, the minimum is the plant's own cost
        sim, wall, cpu, n = min(
            (run_model(model, sheets, args.period, args.speed, args.force) for _ in range(args.repeat)),
            key=lambda r: r[2] / r[0],
        )
        rtf = sim / cpu
        goal = GOALS[model]
        ok &= rtf >= goal
        print(
            f"{model:<10}{sim:>8.2f}{cpu:>8.3f}{cpu / n * 1e6:>11.1f}{rtf:>8.1f}{sim / wall:>10.1f}"
            f"{goal:>7.0f}{rtf / goal:>10.2f}"
        )
    counts = [int(x) for x in args.segments.split(",") if x.strip()]
    if counts:
        print("flexible sheet, cost against the segment count (one sheet, best of --repeat):")
        print(f"{'segments':>9}{'us/sample':>11}{'RTF':>8}")
        for n_seg in counts:
            sim, _, cpu, n = min(
                (
                    run_model("flexible", 1, args.period, args.speed, args.force, n_seg)
                    for _ in range(args.repeat)
                ),
                key=lambda r: r[2] / r[0],
            )
            print(f"{n_seg:>9}{cpu / n * 1e6:>11.1f}{sim / cpu:>8.1f}")
    print("all goals met" if ok else "GOAL MISSED")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
