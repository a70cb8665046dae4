"""``mts demo``: the main job on the simulated rig.

One sheet fed through at a 60 mm/s target with 0.7 N of total normal force under the 4-input
fuzzy controller, the whole graph recorded (lockstep simulation, deterministic). Writes
runs/<timestamp>-demo/ (or --out DIR): bag/ (rosbag2 MCAP), report.png (as the paper's
Fig. 13) and summary.json; prints a short summary. With --rig it runs on the hardware.
"""

from __future__ import annotations

import sys
import time

from mts_bringup.experiments.common import Progress, preload, run_recorded, verb_domain, write_timing
from mts_bringup.experiments.options import (
    Options,
    law_overrides,
    print_plant_notes,
    record_settings,
    run_arguments,
)
from mts_bringup.outputs import run_dir

ANALYSIS_MODULES = ("mts_bringup.experiments.analyze", "mts_core.analysis.series", "mts_core.analysis.report")


def _preload_analysis(_runner: object) -> None:
    preload(ANALYSIS_MODULES, plotting=True)


def run(ns: Options) -> int:
    t_verb = time.monotonic()
    out = run_dir("demo", ns.out, ns.overwrite)
    plant_file = None if ns.rig else ns.plant.record(out)
    record_settings(ns, out)
    args = run_arguments(ns, ns.controller, plant_file)
    print(
        f"mts demo: {'rig' if ns.rig else f'simulated rig ({ns.profile} profile)'}, {ns.force} N, {ns.speed * 1e3:.0f} mm/s target, "
        f"{ns.controller}; writing {out}"
    )
    print_plant_notes("demo", ns)
    with verb_domain("demo", ns.rig, out) as domain:
        result = run_recorded(
            out,
            args,
            rig=ns.rig,
            progress=Progress("feeding one sheet"),
            quiet=not ns.verbose,
            domain=domain,
            overrides=law_overrides(ns),
            # once the graph is up (not before: common.preload), the analysis and its figure
            # are imported while the lockstep run goes on
            before_run=_preload_analysis,
        )
    if not result.completed:
        print(
            f"mts demo: the sheet did not get through within the time limit (see {out}/logs)", file=sys.stderr
        )
    t_analysis = time.monotonic()
    from mts_core.bag.reader import BagError

    from mts_bringup.experiments.analyze import analyze, print_summary

    try:
        summary = analyze(
            result.bag, out, title=f"mts demo: {ns.controller}, {ns.force} N, {ns.speed * 1e3:.0f} mm/s"
        )
    except (ValueError, FileNotFoundError, BagError) as e:
        print(f"mts demo: cannot analyse the run: {e} (logs in {out}/logs)", file=sys.stderr)
        return 1
    write_timing(out, t_verb, result, analysis=time.monotonic() - t_analysis)
    print(f"simulated {result.sim_time_s:.2f} s in {result.wall_time_s:.1f} s wall")
    print_summary(summary, out)
    return 0 if result.completed else 1
