"""``mts calibrate lut``: build the line-sensor look-up table.

Sources (one of):
  --from-bag BAG        sim/line_edges (LineEdgeArray) of a recorded constant-speed run
  --from-edges CSV      edges as t_s,sensor,rising (s, 0|1, 0|1)
  --from-profile CSV    a profile-machine export (Werth-style; see docs/estimator.md)
  --from-sim            run the plant core open loop at --speed with --seed and use its edges
Runs: dx_i = L T_i / sum T, with L = --length (m). With --from-sim (or --validate-seed N)
the table is compared with the plant's true line positions and the RMS/max errors printed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mts_core.estimation.calibration import (
    NOMINAL_LENGTH,
    CalibrationError,
    read_edges_bag,
    read_edges_csv,
    table_from_edges,
    validate,
)
from mts_core.estimation.lut import LineTable, LutError, load_profile_csv, save_lut
from mts_core.lines import FIRST_LINE, N_LINES, generate
from mts_core.simulation.calibration_run import simulate_run


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mts calibrate",
        description="Build line-sensor look-up tables (line index -> measured position, m).",
    )
    sub = p.add_subparsers(dest="what", required=True)
    lut = sub.add_parser(
        "lut",
        help="build a look-up table from a constant-speed run or convert a profile-machine export",
        description=(
            "Build the project look-up table (CSV line_index,position_m,trailing_m; metres from the sheet's "
            "leading edge). From a run at constant speed: dx_i = L * T_i / sum(T), T_i the rising-edge "
            "periods of one sensor, L the first-to-last line distance."
        ),
    )
    src = lut.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--from-bag", metavar="BAG", help="rosbag2 MCAP bag (directory or .mcap) with sim/line_edges"
    )
    src.add_argument(
        "--from-edges", metavar="CSV", help="edge CSV with header t_s,sensor,rising (s, 0|1, 0|1)"
    )
    src.add_argument(
        "--from-profile", metavar="CSV", help="profile-machine export (semicolon CSV, mm), converted"
    )
    src.add_argument("--from-sim", action="store_true", help="run the plant core open loop and use its edges")
    lut.add_argument("--out", required=True, metavar="LUT.csv", help="output table (project format)")
    lut.add_argument("--overwrite", action="store_true", help="replace --out if it exists (else refused)")
    lut.add_argument(
        "--length",
        type=float,
        default=None,
        metavar="M",
        help="L, m: distance from the first line's leading edge to the last line's, measured once "
        f"(default: the design value {NOMINAL_LENGTH:.4f} m; with --from-sim the plant's true span)",
    )
    lut.add_argument(
        "--first",
        type=float,
        default=FIRST_LINE,
        metavar="M",
        help=f"m, first line's leading edge from the sheet's leading edge (default {FIRST_LINE})",
    )
    lut.add_argument(
        "--sensor", type=int, default=0, choices=(0, 1), help="which sensor's edges to use (default 0)"
    )
    lut.add_argument(
        "--lines",
        type=int,
        default=N_LINES,
        metavar="N",
        help=f"expected number of lines; 0 = as many as the run shows (default {N_LINES})",
    )
    lut.add_argument(
        "--spot-size", type=float, default=0.2e-3, metavar="M", help="m, laser spot (default 0.0002)"
    )
    lut.add_argument("--topic", default="sim/line_edges", help="bag topic suffix (default sim/line_edges)")
    lut.add_argument(
        "--speed",
        type=float,
        default=0.06,
        metavar="M/S",
        help="--from-sim: roller surface speed, m/s (default 0.06)",
    )
    lut.add_argument(
        "--seed", type=int, default=0, help="--from-sim: plant seed (line pattern and noise), default 0"
    )
    lut.add_argument(
        "--validate-seed",
        type=int,
        default=None,
        metavar="N",
        help="compare the table with the true pattern of plant seed N (lines.generate(N))",
    )
    return p


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    from mts_bringup.errors import guarded

    # the input or the options refused (file:line, the limit): 2, with nothing written
    return guarded("calibrate lut", lambda: _lut(args), usage=(CalibrationError, LutError))


def _lut(args: argparse.Namespace) -> int:
    from mts_bringup.outputs import fresh_output

    fresh_output(Path(args.out), args.overwrite)  # before any work: a table is never silently replaced
    truth: LineTable | None = None
    if args.validate_seed is not None:
        truth = LineTable.from_pattern(generate(args.validate_seed))
    n_lines = args.lines or None
    if args.from_profile:
        table = load_profile_csv(args.from_profile)
        source = f"profile export {args.from_profile}"
    else:
        if args.from_sim:
            edges, sim_truth = simulate_run(args.speed, args.seed)
            truth = truth or sim_truth
            source = f"plant core, open loop at {args.speed} m/s, seed {args.seed}"
            length = (
                args.length
                if args.length is not None
                else float(sim_truth.leading[-1] - sim_truth.leading[0])
            )
        else:
            edges = (
                read_edges_bag(args.from_bag, args.topic)
                if args.from_bag
                else read_edges_csv(args.from_edges)
            )
            source = f"bag {args.from_bag}" if args.from_bag else f"edges {args.from_edges}"
            length = args.length if args.length is not None else NOMINAL_LENGTH
            if args.length is None:
                print(
                    f"warning: --length not given, using the design value {NOMINAL_LENGTH} m; the table's scale "
                    "is then only as good as the printer's (about 0.1 %)",
                    file=sys.stderr,
                )
        table = table_from_edges(
            edges, length, first=args.first, sensor=args.sensor, n_lines=n_lines, spot_size=args.spot_size
        )
        source += f", L = {length:.6f} m, sensor {args.sensor}"
    # validated before the table is written: a table that cannot be compared with the
    # pattern asked for is refused with nothing written
    report = validate(table, truth).report() if truth is not None else None
    out = Path(args.out)
    save_lut(table, out, comment=f"mts line look-up table: {table.n_lines} lines\nsource: {source}")
    print(f"wrote {out}: {table.n_lines} lines, mean pitch {table.pitch * 1e3:.4f} mm ({source})")
    if report is not None:
        print("validation against the true line positions: " + report)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
