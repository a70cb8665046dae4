"""What the envelope's light-force misses rest on: the adjuster's spring, an assumption
(docs/plant.md: 1000 N/m, "0.7 N at 0.7 mm"). The position adjuster holds the driven shaft
through that spring, so the rollers' run-out (38 um each) swings the nip force by up to
K (e1 + e2) about its setting, and the nip's grip mu1 N with it. The sheet needs, to move at
its target, the driven shaft's drag (its encoder's and bearing's Coulomb torque and the
bearing's viscous torque at the sheet's speed, over R2) plus the guide's friction (mu3 times
the sheet's weight, all of it upstream at the start). Where the grip at the force's low point
is below that drag no law can hold the sheet: the nip slides, and the sheet stalls on the
guide. That static force balance is this benchmark's prediction; the closed loop is the check.

For each --stiffness K (testbed.adjuster_stiffness, N/m) the test-bed plant with that spring
is designed on as a lab designs on a twin of its rig:

1. its own slip map, the open-loop sweep the shipped map was made with (``mts sweep
   --profile testbed --sim-seconds 3 --forces ... --speeds ... --set
   testbed.adjuster_stiffness=K``; the shipped map is that sweep at 1000 N/m);
2. ``mts envelope`` of --controller on --estimator over --forces x --speeds x --seeds with
   ``--set testbed.adjuster_stiffness=K --set controller.slip_map_file=<that map>``.

A --set given here goes to both verbs when it is a plant parameter (and the margins are
figured on that plant: ``--set testbed.encoder_torque=5e-5``), to the envelopes alone when it
is the estimator's or the controller's (``--set controller.runout_feedforward=false``).

Per K and point it prints the prediction (the grip's margin at the force's low point over the
drag, mN, and that margin over the grip mu1 N: below 0 the nip cannot drive the sheet) beside
the worst seed's true steady / whole-sheet RMS, the share of the sheet's time stalled, the
nip force's measured range and why the point misses (mts envelope's "why"); then per K how
many points meet the bars and how many are worse than --limit (2 %: issue 25's "no point
worse"), and how many of the points the prediction decides it got right: a negative margin
(the nip slides once a turn) predicts that the point misses its bars; a margin of a fifth of
the grip or more, that the grip does not decide it (no stall, nothing worse than --limit).
Between the two the balance says nothing: the sheet's inertia carries it through a short
slide, and mid-sheet the guide carries less than the whole sheet's weight.

Run:

    mts bench adjuster_assumption [--stiffness 0,250,500,1000] [--forces 0.1,0.2]
        [--speeds 0.03,0.06,0.09,0.12,0.15] [--seeds 0,1,2] [--controller fuzzy4]
        [--estimator fused] [--set SECTION.NAME=VALUE ...] [--out DIR]

Exit status 0 (a table of findings, not a pass mark); 1 when a verb it runs fails; 2 for a
bad option, naming it.
"""

from __future__ import annotations

import argparse
import csv
import math
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

G = 9.81  # m/s^2
COMFORTABLE = 0.2  # 1: a margin of this share of the grip or more is predicted to hold


def drag(cfg: Any, speed: float) -> float:
    """N, what the nip must pull against to move the sheet at ``speed`` (m/s) at a steady
    speed: the driven shaft's Coulomb (encoder, bearing) and viscous torque over its radius,
    the driven roller turning at the sheet's speed, plus the guide's friction under the whole
    sheet (its weight all upstream at the start, the largest it is)."""
    ro, tb, sh = cfg.rollers, cfg.testbed, cfg.sheet
    r2 = ro.radius_driven
    torque = tb.encoder_torque + ro.bearing_torque_driven + ro.bearing_viscous_driven * speed / r2
    weight = sh.length * sh.width * sh.grammage * G
    return torque / r2 + cfg.guide.mu * weight


def margin(cfg: Any, force: float, stiffness: float, speed: float) -> tuple[float, float]:
    """(N, 1): the grip at the nip force's low point, mu1 (N - K (e1 + e2)) (0 where the nip
    opens), less :func:`drag`; and that margin over the grip at the setting, mu1 N."""
    tb = cfg.testbed
    low = max(0.0, force - stiffness * (tb.runout_driving + tb.runout_driven))
    m = cfg.contact.mu_driving * low - drag(cfg, speed)
    return m, m / (cfg.contact.mu_driving * force)


def mts(*args: str) -> None:
    """Run one mts verb; its output is kept out of the table, and a failure ends the benchmark."""
    r = subprocess.run([sys.executable, "-m", "mts_bringup.cli", *args], capture_output=True, text=True)
    if r.returncode != 0:
        sys.stderr.write(r.stdout[-2000:] + r.stderr[-2000:])
        raise SystemExit(f"adjuster_assumption: mts {' '.join(args[:1])} exited {r.returncode}")


def rows_of(path: Path) -> list[dict[str, Any]]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def main(argv: list[str] | None = None) -> int:
    from mts_bringup.cli.options import number, number_list, seed_list
    from mts_bringup.experiments.envelope import over_bars, why
    from mts_bringup.experiments.options import FORCE_RANGE, LAW_SECTIONS, TARGET_SPEED_RANGE, parse_plant_set
    from mts_core.control.laws import CONTROLLERS
    from mts_core.data import data_file
    from mts_core.estimation.counting import METHODS
    from mts_core.plant import load_plant_config

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stiffness", type=number_list("stiffness (N/m)", 0.0, 1e5), default="0,250,500,1000",
                    help="adjuster stiffnesses, N/m (default 0,250,500,1000)")  # fmt: skip
    ap.add_argument("--forces", type=number_list("forces (N)", *FORCE_RANGE), default="0.1,0.2")
    ap.add_argument("--speeds", type=number_list("speeds (m/s)", *TARGET_SPEED_RANGE),
                    default="0.03,0.06,0.09,0.12,0.15")  # fmt: skip
    ap.add_argument("--seeds", type=seed_list, default="0,1,2")
    ap.add_argument("--controller", default="fuzzy4", choices=CONTROLLERS)
    ap.add_argument("--estimator", default="fused", choices=METHODS)
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.NAME=VALUE",
                    help="a plant parameter for every sweep and envelope (and the margins), an estimator or "
                         "controller setting for every envelope (not testbed.adjuster_stiffness, not the slip map)")  # fmt: skip
    ap.add_argument("--steady-bar", type=number("steady bar (%)", 0.0, 100.0), default=0.3)
    ap.add_argument("--whole-bar", type=number("whole bar (%)", 0.0, 100.0), default=0.5)
    ap.add_argument("--limit", type=number("limit (%)", 0.0, 1000.0), default=2.0,
                    help="%%: a point worse than this (steady or whole) is counted (default 2)")  # fmt: skip
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="where the sweeps and envelopes go (default: a temporary directory)",
    )
    ns = ap.parse_args(argv)
    for item in ns.sets:
        if item.split("=", 1)[0].strip() in ("testbed.adjuster_stiffness", "controller.slip_map_file"):
            ap.error(f"--set {item}: this benchmark sets it itself")
    plant_sets = [i for i in ns.sets if not i.strip().startswith(LAW_SECTIONS)]
    try:  # the plant the margins are figured on: the one the sweeps and envelopes run
        cfg = load_plant_config(None, {"profile": "testbed", **parse_plant_set(plant_sets)})
    except ValueError as e:
        ap.error(f"--set: {e}")
    out = ns.out or Path(tempfile.mkdtemp(prefix="mts-adjuster-"))
    out.mkdir(parents=True, exist_ok=True)
    csv_list = lambda xs: ",".join(f"{x:g}" for x in xs)  # noqa: E731
    # the sweep of the shipped map's forces and speeds (and those asked): the gain schedule reads
    # the map at the rule bases' point (0.7 N, 60 mm/s) too, so a map of fewer rows is another law
    with open(data_file("slip_map.csv"), encoding="utf-8") as fh:
        shipped = list(csv.DictReader(ln for ln in fh if not ln.lstrip().startswith("#")))
    sweep_forces = sorted(set(ns.forces) | {float(r["normal_force_n"]) for r in shipped})
    sweep_speeds = sorted(set(ns.speeds) | {float(r["roller_speed_mps"]) for r in shipped})
    print(f"{ns.controller} on the {ns.estimator} estimate, test-bed profile, seeds {csv_list(ns.seeds)}, each "
          f"stiffness with its own slip map; bars {ns.steady_bar} / {ns.whole_bar} %; out {out}")  # fmt: skip
    print(f"{'K N/m':>6}{'N':>5}{'mm/s':>6}  {'margin mN':>9} {'of grip':>7}  {'steady / whole %':>17}  "
          f"{'stall':>5}  {'nip force N':>11}  why")  # fmt: skip
    summary = []
    for k in ns.stiffness:
        d = out / f"k{k:g}"
        spring = f"testbed.adjuster_stiffness={k:g}"
        mts("sweep", "--profile", "testbed", "--sim-seconds", "3", "--forces", csv_list(sweep_forces),
            "--speeds", csv_list(sweep_speeds), "--set", spring, *(a for i in plant_sets for a in ("--set", i)),
            "--out", str(d / "sweep"), "--overwrite")  # fmt: skip
        sets = ["--set", spring, "--set", f"controller.slip_map_file={d / 'sweep' / 'results.csv'}"]
        for item in ns.sets:
            sets += ["--set", item]
        mts("envelope", "--controllers", ns.controller, "--estimators", ns.estimator, "--forces", csv_list(ns.forces),
            "--speeds", csv_list(ns.speeds), "--seeds", csv_list(ns.seeds), *sets, "--out", str(d / "envelope"),
            "--overwrite")  # fmt: skip
        runs = rows_of(d / "envelope" / "envelope.csv")
        for r in runs:  # the csv's text as the envelope's rows carry it
            for key, v in list(r.items()):
                try:
                    r[key] = float(v)
                except (TypeError, ValueError):
                    r[key] = v == "True" if v in ("True", "False") else v
        met = worse = held = judged = 0
        for f in ns.forces:
            for v in ns.speeds:
                sel = [
                    r
                    for r in runs
                    if math.isclose(r["normal_force_n"], f) and math.isclose(r["target_speed_mps"], v)
                ]
                worst = max(sel, key=lambda r: over_bars(r, ns.steady_bar, ns.whole_bar))
                steady, whole = worst["true_steady_rms_pct"], worst["true_whole_rms_pct"]
                stall = max(r["true_stall_fraction"] for r in sel)
                lo = min(r["true_nip_force_min_n"] for r in sel)
                hi = max(r["true_nip_force_max_n"] for r in sel)
                m, share = margin(cfg, f, k, v)
                meets = all(
                    r["true_steady_rms_pct"] <= ns.steady_bar and r["true_whole_rms_pct"] <= ns.whole_bar
                    for r in sel
                )
                bad = max(max(r["true_steady_rms_pct"], r["true_whole_rms_pct"]) for r in sel) > ns.limit
                met += meets
                worse += bad
                if m < 0.0 or share >= COMFORTABLE:  # a prediction either way
                    judged += 1
                    held += (not meets) if m < 0.0 else (stall < 0.01 and not bad)
                print(f"{k:>6g}{f:>5g}{v * 1e3:>6.0f}  {1e3 * m:>9.1f} {100 * share:>6.0f}%  {steady:>7.2f} / {whole:<7.2f}  "
                      f"{100 * stall:>4.0f}%  {lo:.3f}-{hi:.3f}  {why(worst, ns.steady_bar, ns.whole_bar) or 'meets'}")  # fmt: skip
        summary.append((k, met, worse, held, judged))
    n = len(ns.forces) * len(ns.speeds)
    for k, met, worse, held, judged in summary:
        print(f"K {k:g} N/m: {met} of {n} points meet, {worse} worse than {ns.limit:g} %; the force balance "
              f"predicted {held} of the {judged} points it decides (margin < 0: the point misses its bars; "
              f">= {100 * COMFORTABLE:.0f} % of the grip: no stall and within {ns.limit:g} %)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
