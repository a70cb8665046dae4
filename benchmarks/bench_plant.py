"""Real-time factor of the simulated plant, per sheet model, profile and step build, on one core.

Feeds whole sheets (feed, grip, 294 mm through the nip, exit) at 60 mm/s and 0.7 N with the
default 2 ms sample period, and prints simulated time / CPU time for each sheet model on the
ideal and the test-bed profile, the compiled step (numba, mts_core.plant.kernel) beside its
reference (the same source interpreted: the speed-up in one run), against issue 29's goals
(rigid >= 1000x, flexible at 99 segments >= 100x, the test-bed profile included); then the
flexible sheet's cost against its segment count (the same 297 mm sheet cut into --segments
pieces). Run:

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

GOALS = {"rigid": 1000.0, "flexible": 100.0}  # issue 29


def run_model(
    model: str, sheets: int, period: float, speed: float, force: float, segments: int = 0,
    profile: str = "ideal", backend: str = "auto",
) -> tuple[float, float, float, int]:  # fmt: skip
    """(simulated s, wall s, CPU s of this process, samples) for ``sheets`` whole sheets;
    ``segments`` > 0: the flexible sheet in that many segments of one total length."""
    from mts_core.plant import Plant, load_plant_config

    over: dict[str, float | str] = {"sheet.model": model, "contact.normal_force": force, "profile": profile}
    if segments:
        base = load_plant_config(None).flexible
        over.update({"flexible.n_segments": segments,
                     "flexible.segment_length": base.n_segments * base.segment_length / segments})  # fmt: skip
    cfg = load_plant_config(None, over)
    plant = Plant(cfg, seed=0, backend=backend)
    rate = speed / (2.0 * math.pi * plant.R1) * cfg.motor.full_steps_per_rev * cfg.motor.microsteps
    sim = 0.0
    wall = 0.0
    cpu = 0.0
    samples = 0
    length = cfg.sheet.length
    for _ in range(sheets):
        plant.feed_sheet()
        t_start = plant.t
        w0 = time.perf_counter()
        c0 = time.process_time()
        # the sheet's position from each sample's truth, as the core loop reads it (the
        # plant's ``s`` property is a numpy read, 0.1 us: a twentieth of a sample)
        s = plant.s
        while s < length:
            s = plant.step(rate, True, period).truth.sheet_position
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
    from mts_core import compiled

    print(f"the plant's wrapper: {compiled.status()} (mts_core.compiled; MTS_COMPILED=0: interpreted)")
    head = (f"{'model':<10}{'profile':<9}{'step':<8}{'sim s':>7}{'cpu s':>8}{'us/sample':>11}{'RTF':>8}"
            f"{'RTF wall':>10}{'goal':>7}{'RTF/goal':>10}{'x python':>10}")  # fmt: skip
    print(head)
    ok = True
    for model in ("rigid", "flexible"):
        sheets = args.sheets if model == "rigid" else max(1, args.sheets // 2)
        for profile in ("ideal", "testbed"):
            cost = {}
            for backend in ("python", "numba"):
                # best of --repeat runs: the machine is shared, the minimum is the plant's own cost
                runs = [run_model(model, sheets, args.period, args.speed, args.force, 0, profile, backend)
                        for _ in range(args.repeat)]  # fmt: skip
                sim, wall, cpu, n = min(runs, key=lambda r: r[2] / r[0])
                cost[backend] = cpu / n
                rtf = sim / cpu
                goal = GOALS[model]
                if backend == "numba":
                    ok &= rtf >= goal
                ratio = f"{cost['python'] / cost[backend]:>10.2f}" if backend == "numba" else f"{'':>10}"
                print(
                    f"{model:<10}{profile:<9}{backend:<8}{sim:>7.2f}{cpu:>8.3f}{cpu / n * 1e6:>11.1f}{rtf:>8.1f}"
                    f"{sim / wall:>10.1f}{goal:>7.0f}{rtf / goal:>10.2f}{ratio}"
                )
    counts = [int(x) for x in args.segments.split(",") if x.strip()]
    if counts:
        print(
            "flexible sheet, ideal profile, compiled step: cost against the segment count (one sheet, best of --repeat):"
        )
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
    print("all goals met (compiled step)" if ok else "GOAL MISSED (compiled step; RTF/goal < 1 above)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
