"""``mts analyze BAG``: summary, step metrics and the report figure from any recorded bag.

Works on bags from the simulated rig and from the hardware (it needs sheet/state; it uses
sheet/slip, rollers/surface_speeds, feed/speed_command, controller/state, nip/force and
sim/truth when present). Writes summary.json and report.png next to the bag (or to --out).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mts_bringup.errors import UsageError
from mts_bringup.experiments.common import write_json
from mts_bringup.experiments.options import Options

if TYPE_CHECKING:
    from mts_core.analysis.series import Run


def analyze(
    bag: Path,
    out: Path,
    title: str | None = None,
    target: float | None = None,
    *,
    run: Run | None = None,
) -> dict[str, Any]:
    """summary.json and report.png of ``bag`` in ``out``; the summary. ``run``: the bag
    already read (``load_run(bag)``), so a caller that needs it too reads the bag once."""
    from mts_core.analysis.report import plot_report, summarize
    from mts_core.analysis.series import load_run

    if run is None:
        run = load_run(bag)
    if not run.has("sheet"):
        raise ValueError(f"{bag}: no sheet/state messages: nothing to analyse")
    summary = summarize(run, bag, target=target)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "summary.json", summary)
    plot_report(
        run,
        out / "report.png",
        title or f"{summary['controller']}, {bag}",
        target=summary["target_speed_mps"],
    )
    return summary


def print_summary(summary: dict[str, Any], out: Path) -> None:
    def f(key: str, scale: float = 1.0, fmt: str = ".3f") -> str:
        v = summary.get(key)
        return "n/a" if v is None else format(v * scale, fmt)

    print(
        f"controller {summary['controller']}, normal force {f('normal_force_n', fmt='.2f')} N, "
        f"target {f('target_speed_mps', 1e3, '.1f')} mm/s\n"
        f"  sheet speed (steady, measured) {f('sheet_speed_mean_mps', 1e3, '.3f')} mm/s, "
        f"steady-state error {f('steady_state_error_pct', fmt='+.3f')} %\n"
        f"  slip {f('slip_mps', 1e3, '.3f')} mm/s = {f('slip_pct', fmt='.2f')} % of roller speed, "
        f"rise {f('rise_time_s', fmt='.3f')} s, overshoot {f('overshoot_pct', fmt='.2f')} %, IAE {f('iae_m', 1e3, '.4f')} mm\n"
        + (
            f"  true sheet speed (the simulator's truth): steady RMS {f('true_steady_rms_pct')} %, mean "
            f"{f('true_steady_mean_pct', fmt='+.3f')} %; whole sheet (0.5 s after the first line until the "
            f"tail leaves the nip) RMS {f('true_whole_rms_pct')} %\n"
            if summary.get("true_steady_rms_pct") is not None
            else ""
        )
        + (f"  line table: {summary['line_table']}\n" if summary.get("line_table") else "")
        + f"  files: {out}/summary.json, {out}/report.png, bag {summary['bag']}"
    )
    if str(summary.get("line_table", "")).startswith("does not match"):
        print(f"  WARNING: the line table {summary['line_table']}", file=sys.stderr)
    stalls = summary.get("lockstep_stalls")
    if stalls:
        print(
            f"  WARNING: the plant stalled {stalls} time(s) (lockstep_timeout passed without the "
            "loop's answer, so it stepped on with the last output): this run is not the "
            "deterministic one its seed names; the machine was overloaded or a node hung",
            file=sys.stderr,
        )


def run(ns: Options) -> int:
    if not ns.bag.exists():
        raise UsageError(f"{ns.bag}: no such bag")
    out = ns.out or (ns.bag.parent if ns.bag.is_dir() else ns.bag.parent)
    summary = analyze(ns.bag, out, target=ns.target)
    if ns.json:
        print(json.dumps(summary, indent=2))
    else:
        print_summary(summary, out)
    return 0
