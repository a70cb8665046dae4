"""``mts paper``: everything the seed paper reports, reproduced, in one report.

Runs the paper's experiments on the simulated rig through the core engine (the core-only
loop that the lockstep graph agrees with to 1e-6 m/s, tests/bringup/test_bringup.py) on every core,
and writes DIR/report.html (each of the paper's Figs. 5, 7, 9, 10, 11, 12, 13 beside its
reproduction: the paper's own words for what its figure shows, our figure, the measured
figure and whether the claim holds), DIR/claims.csv (claim, paper, measured, holds),
DIR/controllers.csv (every controller on the ideal plant, on the test-bed with the paper's
sensing, and on the test-bed with edge-timestamped sensing and the Kalman estimator), and
the figures under DIR/fig*.png, and every run's metrics under DIR/runs_*.csv. Profiles and scenarios: docs/plant.md, docs/scenarios.md.
"""

from __future__ import annotations

import csv
import html
import math
import time
from pathlib import Path
from typing import Any

from mts_core.control import CONTROLLERS

from mts_bringup.errors import UsageError
from mts_bringup.experiments import paper_attribution as attribution
from mts_bringup.experiments.batch.tables import write_table
from mts_bringup.experiments.common import Progress, write_json
from mts_bringup.experiments.envelope import why
from mts_bringup.experiments.options import Options
from mts_bringup.outputs import run_dir

FORCES = (0.1, 0.3, 0.7, 1.0)  # N (paper, sec. 3.3 and 4.2)
SPEEDS = (0.03, 0.06, 0.12, 0.15)  # m/s
SENSING = {
    "ideal": ("ideal", "", ()),
    "testbed (paper's sensing)": ("testbed", "counting", ()),
    "testbed (edge timestamps, Kalman)": ("testbed", "kalman", (("testbed.daq_rate", 0.0),)),
}
# the paper's own words for what each figure shows (seed paper, sections 3.3-5.2, 6)
PAPER = {
    "5": "Fig. 5 (simulation): 'the slippage decreases as the normal force between rollers increases. Also "
    "the slippage increases as the velocity of the driving roller increases.'",
    "7": "Fig. 7 (test-bed): 'slippage decreases along with the increment of the normal force ... and ... "
    "increases as of the velocity of the driving roller increases.' Conclusions: 'The measured slippages "
    "from experiments show larger magnitudes than the slippages calculated in simulations', blamed on "
    "'the relatively coarse resolution of the laser on/off sensor'.",
    "9": "Fig. 9 (simulation, 0.7 N, 60 mm/s): 'the velocity of the paper is different from the velocity of "
    "the driving rollers'.",
    "10": "Fig. 10 (simulation): 2 inputs (velocity error, acceleration of the paper), 7 rules: 'the fuzzy "
    "logic drives the velocity of the paper toward the desired velocity.'",
    "11": "Fig. 11 (test-bed, the same fuzzy logic): 'the paper velocity does not converge to the target "
    "transport speed.'",
    "12": "Fig. 12: 'output of fuzzy inference system' (the 4-input, 12-rule design).",
    "13": "Fig. 13 (test-bed, 4 inputs: adding the driven roller's velocity and acceleration, 12 rules): "
    "'the improved paper transport speed response obtained from experiments.'",
}


def _experiments(model_seconds: float, testbed_seconds: float, table: str) -> dict[str, list[Any]]:
    from mts_core.experiment import Experiment

    def sweep(profile: str, model: str, seconds: float) -> list[Any]:
        return [
            Experiment(controller="open_loop", normal_force=f, target=v, profile=profile, sheet_model=model,
                       seconds=seconds, period=0.005, table=table,
                       extra={"normal_force_n": f, "roller_speed_mps": v, "profile": profile, "model": model})
            for f in FORCES for v in SPEEDS
        ]  # fmt: skip

    closed = [
        Experiment(controller=c, profile=prof, estimator=est, plant=plant, table=table,
                   extra={"controller": c, "sensing": name})
        for name, (prof, est, plant) in SENSING.items() for c in CONTROLLERS
    ]  # fmt: skip
    return {
        "fig5_rigid": sweep("ideal", "rigid", model_seconds),
        "fig5_flexible": sweep("ideal", "flexible", model_seconds),
        "fig7": sweep("testbed", "rigid", testbed_seconds),
        "controllers": closed,
    }


def _trend(rows: list[dict[str, Any]], key: str) -> tuple[bool, bool, str]:
    """(falls with force at every speed, rises with speed at every force, the grid as text)."""
    grid = {(r["normal_force_n"], r["roller_speed_mps"]): r[key] for r in rows}
    falls = all(
        grid[(FORCES[i + 1], v)] < grid[(FORCES[i], v)] for v in SPEEDS for i in range(len(FORCES) - 1)
    )
    rises = all(
        grid[(f, SPEEDS[j + 1])] > grid[(f, SPEEDS[j])] for f in FORCES for j in range(len(SPEEDS) - 1)
    )
    text = "; ".join(f"{f} N: " + ", ".join(f"{1e3 * grid[(f, v)]:.2f}" for v in SPEEDS) for f in FORCES)
    return falls, rises, text + " mm/s at " + ", ".join(f"{1e3 * v:.0f}" for v in SPEEDS) + " mm/s"


def _plot_sweep(ax: Any, rows: list[dict[str, Any]], key: str, title: str, ls: str = "-") -> None:
    for v in SPEEDS:
        pts = sorted((r["normal_force_n"], r[key]) for r in rows if r["roller_speed_mps"] == v)
        ax.plot([p[0] for p in pts], [1e3 * p[1] for p in pts], "o" + ls, label=f"{1e3 * v:.0f} mm/s")
    ax.set_xlabel("normal force (N)")
    ax.set_ylabel("slip (mm/s)")
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


def _plot_run(path: Path, run: Any, title: str, roller: bool = False) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    t = np.asarray(run.estimated_t)
    nip = np.asarray(run.truth_in_nip, dtype=bool)
    meas = np.asarray(run.meas, dtype=bool)
    fig, ax = plt.subplots(figsize=(7.5, 3.6), constrained_layout=True)
    ax.plot(t[nip], 1e3 * np.asarray(run.truth_all)[nip], lw=1.0, label="sheet (true)")
    v_est = np.where(meas, np.asarray(run.estimated_all), np.nan)
    ax.plot(t, 1e3 * v_est, lw=0.9, label="sheet (line sensors)")
    if roller:
        ax.plot(t, 1e3 * np.asarray(run.roller_all), lw=0.9, label="driving roller (encoder)")
    ax.plot(t, 1e3 * np.asarray(run.target_all), "k--", lw=0.8, label="target")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("speed (mm/s)")
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(ns: Options) -> int:
    if ns.workers is not None and ns.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {ns.workers}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mts_core.data import data_file

    from mts_bringup.experiments.batch import run_batch
    from mts_bringup.graph.files import config_dir

    out = run_dir("paper", ns.out, ns.overwrite)
    cfg = str(ns.plant.record(out))  # every run's plant
    if ns.plant.given:
        print(f"mts paper: on the plant of {ns.plant.source} (recorded as {cfg})")
    table = str(config_dir() / "line_lut.csv")
    t_wall = time.monotonic()
    groups = _experiments(1.0, 3.0, table)
    groups.update(attribution.experiments(table, out / "attribution", groups["fig7"]))
    total = sum(len(g) for g in groups.values())
    bar = Progress(f"mts paper ({total} runs, core engine)")
    done_before = 0
    results: dict[str, list[dict[str, Any]]] = {}
    for name, exps in groups.items():

        def prog(done: int, n: int, base: int = done_before, label: str = name) -> None:
            bar.update((base + done) / total, label)

        results[name] = run_batch(exps, cfg, workers=ns.workers, progress=prog)
        done_before += len(exps)
    # a run that did not complete has no figures: nan in each (its claims and tables say so),
    # not a KeyError that loses the whole report
    for rows in results.values():
        figures = {k for r in rows if r.get("completed") for k in r}
        for r in rows:
            for k in figures:
                r.setdefault(k, math.nan)
    bar.done(f"{total} runs in {time.monotonic() - t_wall:.0f} s")

    claims: list[dict[str, Any]] = []

    def claim(
        fig: str, text: str, measured: str, holds: bool | None, kind: str = "", fails: str = ""
    ) -> None:
        """``kind``: a reproduction (it could have failed on this plant: ``fails`` says where
        it does) or a model-consistency check (it holds by construction of the model)."""
        claims.append(
            {"figure": fig, "claim": text, "kind": kind, "paper": PAPER[fig], "measured": measured,
             "holds": "n/a" if holds is None else ("yes" if holds else "no"), "fails_when": fails}
        )  # fmt: skip

    att = {name: attribution.by_row(results[name]) for name in ("effects", "window", "rules")}
    creep = ("model-consistency check", "cannot fail under the creep law: the plant's true slip falls with the normal force and "
             "rises with speed for any positive creep coefficient and exponent; it checks the plant's "
             "implementation, not the rig")  # fmt: skip

    # Fig. 5: both sheet models, the plant's true slip
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    for ax, model in zip(axes, ("rigid", "flexible"), strict=True):
        rows = results[f"fig5_{model}"]
        _plot_sweep(ax, rows, "true_slip_mps", f"simulated slip, {model} sheet (ideal profile)")
        falls, rises, text = _trend(rows, "true_slip_mps")
        claim("5", f"slip falls with normal force ({model} sheet)", text, falls, *creep)
        claim("5", f"slip rises with roller speed ({model} sheet)", text, rises, *creep)
    fig.savefig(out / "fig5.png", dpi=110)
    plt.close(fig)

    # Fig. 7: the test-bed, measured (line sensors, counting) and true; against Fig. 5
    tb = results["fig7"]
    ideal = {(r["normal_force_n"], r["roller_speed_mps"]): r for r in results["fig5_rigid"]}
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    _plot_sweep(axes[0], tb, "slip_mps", "test-bed: measured slip (encoder - line sensors)")
    _plot_sweep(axes[1], tb, "true_slip_mps", "test-bed: true slip", ls="--")
    fig.savefig(out / "fig7.png", dpi=110)
    plt.close(fig)
    falls, rises, text = _trend(tb, "slip_mps")
    err = [abs(r["slip_mps"] - r["true_slip_mps"]) / max(abs(r["true_slip_mps"]), 1e-9) for r in tb]
    step = _smallest_step(tb, "true_slip_mps")
    measured = ("reproduction, through the counted lines",
                f"the trend is the creep law's (the test-bed's true slip has it by construction); the "
                f"measured one fails where the counted lines' error (median {100 * sorted(err)[len(err) // 2]:.1f} %, "
                f"largest {100 * max(err):.1f} % over 3 s runs) exceeds the grid's smallest step "
                f"({100 * step:.1f} % of the slip)")  # fmt: skip
    claim("7", "measured slip on the test-bed falls with normal force", text, falls, *measured)
    claim("7", "measured slip on the test-bed rises with roller speed", text, rises, *measured)
    larger = sum(
        r["slip_mps"] > ideal[(r["normal_force_n"], r["roller_speed_mps"])]["true_slip_mps"] for r in tb
    )
    drag = sum(
        r["true_slip_mps"] > ideal[(r["normal_force_n"], r["roller_speed_mps"])]["true_slip_mps"] for r in tb
    )
    without = {
        label: sum(
            r["slip_mps"] > ideal[(r["normal_force_n"], r["roller_speed_mps"])]["true_slip_mps"]
            for r in results["fig7_ablation"]
            if r["ablation"] == label
        )
        for label, _ in attribution.FIG7_ABLATIONS
    }
    claim(
        "7",
        "measured slip on the test-bed is larger than the simulated slip",
        f"larger in {larger} of {len(tb)} conditions; the test-bed's TRUE slip is larger than the ideal "
        f"plant's in {drag} of {len(tb)} (encoder drag and run-out load the nip); measured vs true on the "
        f"test-bed differs by a median {100 * sorted(err)[len(err) // 2]:.0f} % (the counted lines' "
        "resolution over a 3 s run)",
        larger > len(tb) // 2,
        "reproduction, through what loads the nip",
        "measured slip larger, in conditions of "
        + str(len(tb))
        + ", with "
        + "; ".join(f"{label}: {n}" for label, n in without.items())
        + f". Pass mark: more than {len(tb) // 2}, the paper's 'show larger magnitudes' read as a majority "
        "of the conditions, its weakest reading. The claim rests on what loads the nip (the encoders' "
        "drag, the adjuster making the force follow the run-out), not on the sensors' resolution the "
        "paper blames: with every effect off and the counted lines kept it "
        + ("fails" if without[attribution.FIG7_ABLATIONS[-1][0]] <= len(tb) // 2 else "still holds"),
    )

    # Figs. 9, 10, 11, 13: time series (graph-equivalent core runs)
    ctl = {(r["sensing"], r["controller"]): r for r in results["controllers"]}
    by_sensing = {name: groups["controllers"][i * len(CONTROLLERS)] for i, name in enumerate(SENSING)}
    series = {
        "9": ("open_loop", "ideal", "Fig. 9: open loop, ideal plant, 0.7 N, 60 mm/s", True),
        "10": ("fuzzy2", "ideal", "Fig. 10: fuzzy2 (2 inputs, 7 rules), ideal plant", False),
        "11": ("fuzzy2", "testbed (paper's sensing)", "Fig. 11: fuzzy2 on the test-bed", False),
        "13": ("fuzzy4", "testbed (paper's sensing)", "Fig. 13: fuzzy4 (4 inputs, 12 rules) on the test-bed", False),
    }  # fmt: skip
    from dataclasses import replace

    from mts_core.experiment import closed_loop_run

    for fig_no, (c, sensing, title, roller) in series.items():
        exp = replace(by_sensing[sensing], controller=c)
        _plot_run(out / f"fig{fig_no}.png", closed_loop_run(exp, cfg), title, roller)
    r9 = ctl[("ideal", "open_loop")]
    claim("9", "open loop at 0.7 N, 60 mm/s the sheet runs slower than the rollers",
          f"true slip {100 * r9['true_slip_mps'] / r9['roller_speed_mean_mps']:.2f} % of roller speed; "
          f"sheet {1e3 * r9['true_sheet_speed_mean_mps']:.2f} mm/s", r9["true_slip_mps"] > 0,
          "model-consistency check", "cannot fail: any positive creep coefficient makes the sheet slower "
          "than the rollers under a driving torque")  # fmt: skip
    r10 = ctl[("ideal", "fuzzy2")]
    r11_rms = ctl[("testbed (paper's sensing)", "fuzzy2")]["true_steady_rms_pct"]
    claim("10", "fuzzy2 converges on the ideal plant (RMS <= 0.3 % over the steady window)",
          f"true sheet speed RMS {r10['true_steady_rms_pct']:.3f} %, mean {r10['true_steady_mean_pct']:+.3f} %",
          r10["true_steady_rms_pct"] <= 0.3, "reproduction",
          f"{'fails' if r11_rms > 0.3 else 'holds too'} on the test-bed's counted lines (Fig. 11: RMS {r11_rms:.2f} %)")  # fmt: skip
    r11 = ctl[("testbed (paper's sensing)", "fuzzy2")]
    claim("11", "fuzzy2 does not converge on the test-bed (RMS >= 1 % or p-p >= 3 %)",
          f"RMS {r11['true_steady_rms_pct']:.2f} %, p-p {r11['true_steady_pp_pct']:.2f} %",
          _fails_to_converge(r11),
          "reproduction, through the counting window",
          _window_verdict(att) + ": " + ", ".join(
              f"W = {w:g} s {att['window'][(f'W = {w:g} s', 'fuzzy2')]['true_steady_rms_pct']:.2f} %"
              for w in attribution.WINDOWS) + "; with every rig effect off and W = 0.5 s "
          f"{att['effects'][(attribution.EFFECTS[-1][0], 'fuzzy2')]['true_steady_rms_pct']:.2f} %. The paper "
          "does not state its window; 0.5 s is argued from resolution (docs/estimator.md)")  # fmt: skip
    r13 = ctl[("testbed (paper's sensing)", "fuzzy4")]
    claim("13", "fuzzy4 converges on the test-bed (RMS <= 0.5 %, |mean| <= 0.2 %, with the tail RMS <= 0.5 %)",
          f"RMS {r13['true_steady_rms_pct']:.3f} %, mean {r13['true_steady_mean_pct']:+.3f} %, "
          f"with the tail {r13['true_sheet_rms_pct']:.3f} %",
          _converges_as_fig13(r13), "reproduction, mostly through the gain", _fig13_fails(
              att, r13, attribution.envelope_counts(results["envelope"])))  # fmt: skip

    # Fig. 12: the output surfaces
    from mts_core.fuzzy import evaluator, load_rule_base
    from mts_core.fuzzy.surface import plot_surface, surface

    for rb, x, y in (("fuzzy2", "e", "a"), ("fuzzy4", "e", "ed")):
        rule_base = load_rule_base(data_file(f"{rb}.yaml"))
        fig12 = out / f"fig12_{rb}.png"
        plot_surface(
            rule_base, surface(rule_base, evaluator(rule_base, "skfuzzy", None).evaluate, x, y, 41), fig12
        )
        print(f"wrote {fig12}")
    claim(
        "12",
        "the rule bases' output surfaces (no figure-level claim to test)",
        "fig12_fuzzy2.png, fig12_fuzzy4.png",
        None,
    )

    with open(out / "claims.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(
            f, fieldnames=["figure", "claim", "kind", "paper", "measured", "holds", "fails_when"]
        )
        w.writeheader()
        w.writerows(claims)
    cols = ["true_steady_mean_pct", "true_steady_rms_pct", "true_steady_pp_pct", "true_steady_position_error_m",
            "true_sheet_rms_pct"]  # fmt: skip
    with open(out / "controllers.csv", "w", newline="", encoding="utf-8") as f:
        sheet = csv.writer(f)
        sheet.writerow(["sensing", "controller", *cols])
        for row in results["controllers"]:
            sheet.writerow([row["sensing"], row["controller"], *[f"{row[c]:.6g}" for c in cols]])
    for name, rows in results.items():
        with open(out / f"runs_{name}.csv", "w", newline="", encoding="utf-8") as f:
            keys = sorted({k for r in rows for k in r})
            runs = csv.DictWriter(f, fieldnames=keys)
            runs.writeheader()
            runs.writerows(rows)
    write_json(
        out / "summary.json",
        {"claims": claims, "plant_file": str(ns.plant.source), "wall_time_s": time.monotonic() - t_wall},
    )
    att_rows = [r for name in ("effects", "window", "rules") for r in results[name]]
    write_table(results["fig7_ablation"],
                ["ablation", "normal_force_n", "roller_speed_mps", "slip_mps", "true_slip_mps"],
                out / "fig7_ablation")  # fmt: skip
    write_table(att_rows, ["row", "controller", *ATT_COLS], out / "attribution")
    write_table(results["envelope"], ["controller", "estimator", "normal_force_n", "target_speed_mps", *ATT_COLS],
                out / "envelope")  # fmt: skip
    _html(out, claims, results["controllers"], att, results["envelope"])
    held = sum(c["holds"] == "yes" for c in claims)
    tested = sum(c["holds"] != "n/a" for c in claims)
    for entry in claims:
        print(f"Fig. {entry['figure']:>2} [{entry['holds']:>3}] {entry['claim']}: {entry['measured']}")
    print(
        f"{held} of {tested} claims hold; report: {out}/report.html, {out}/claims.csv, {out}/controllers.csv"
    )
    return 0 if held == tested else 1


# the figures of the attribution tables (true sheet speed)
ATT_COLS = ("true_steady_rms_pct", "true_steady_mean_pct", "true_steady_pp_pct", "true_whole_rms_pct")


def _smallest_step(rows: list[dict[str, Any]], key: str) -> float:
    """The smallest relative difference between neighbouring points of the force x speed grid."""
    grid = {(r["normal_force_n"], r["roller_speed_mps"]): r[key] for r in rows}
    steps = [abs(grid[(FORCES[i + 1], v)] - grid[(FORCES[i], v)]) / abs(grid[(FORCES[i], v)])
             for v in SPEEDS for i in range(len(FORCES) - 1)]  # fmt: skip
    steps += [abs(grid[(f, SPEEDS[j + 1])] - grid[(f, SPEEDS[j])]) / abs(grid[(f, SPEEDS[j])])
              for f in FORCES for j in range(len(SPEEDS) - 1)]  # fmt: skip
    return min(steps)


def _fails_to_converge(r: dict[str, Any]) -> bool:
    """Fig. 11's test: RMS >= 1 % or peak-to-peak >= 3 % (nan, a run that did not complete: it
    did not converge)."""
    rms, pp = r["true_steady_rms_pct"], r["true_steady_pp_pct"]
    return not (rms < 1.0 and pp < 3.0)


def _converges_as_fig13(r: dict[str, Any]) -> bool:
    """Fig. 13's test: RMS <= 0.5 %, |mean| <= 0.2 %, with the tail RMS <= 0.5 %."""
    return bool(r["true_steady_rms_pct"] <= 0.5 and abs(r["true_steady_mean_pct"]) <= 0.2
                and r["true_sheet_rms_pct"] <= 0.5)  # fmt: skip


def _window_verdict(att: dict[str, Any]) -> str:
    """What the window sweep and the all-effects-off row say about Fig. 11's cause."""
    short = att["window"][(f"W = {attribution.WINDOWS[1]:g} s", "fuzzy2")]
    off = att["effects"][(attribution.EFFECTS[-1][0], "fuzzy2")]
    if not _fails_to_converge(short) and _fails_to_converge(off):
        return "the window alone produces it (a short one converges; every rig effect off, it does not)"
    return "the window does not explain it alone"


def _fig13_fails(att: dict[str, Any], r13: dict[str, Any], counts: dict[tuple[str, str], int]) -> str:
    """Where Fig. 13's claim fails, and what produces its pass."""
    rules = {row: r["true_steady_rms_pct"] for (row, _), r in att["rules"].items()}
    eq = next(v for k, v in rules.items() if k.startswith("fuzzy2 at fuzzy4"))
    no_acc = next(v for k, v in rules.items() if "acceleration rules" in k)
    no_acc_row = next(r for (row, _), r in att["rules"].items() if "acceleration rules" in row)
    no_vel = next(v for k, v in rules.items() if "velocity rules" in k)
    fuzzy2 = att["effects"][(attribution.EFFECTS[0][0], "fuzzy2")]["true_steady_rms_pct"]
    off = att["effects"][("run-out off", "fuzzy4")]["true_steady_rms_pct"]
    base = r13["true_steady_rms_pct"]
    share = 100.0 * (1.0 - (off / base) ** 2) if base > 0 else float("nan")
    return (
        f"most of the step from fuzzy2's {fuzzy2:.2f} % is the lower error gain (fuzzy2 at fuzzy4's gain "
        f"{eq:.2f} %); the driven roller's acceleration rules take it the rest of the way (fuzzy4 without "
        f"them {no_acc:.2f} %: {'holds' if _converges_as_fig13(no_acc_row) else 'fails'}), its velocity rules "
        f"{'do nothing here' if abs(no_vel - base) <= 0.05 * base else 'matter'} (without them {no_vel:.3f} %). "
        f"Run-out is {share:.0f} % of the residual's variance (run-out off: {off:.3f} %). It fails over the "
        f"whole sheet ({r13['true_whole_rms_pct']:.2f} % from 0.5 s after the first line: blind while the "
        f"window fills) and off this point: over the 25-point envelope fuzzy4 on the counted lines meets "
        f"steady <= 0.3 % and whole sheet <= 0.5 % at {counts.get(('fuzzy4', 'counting'), 0)} points; on "
        f"the fused estimate fuzzy2 at {counts.get(('fuzzy2', 'fused'), 0)}, fuzzy4 at "
        f"{counts.get(('fuzzy4', 'fused'), 0)} (docs/estimator.md)"
    )


def _html(
    out: Path,
    claims: list[dict[str, Any]],
    controllers: list[dict[str, Any]],
    att: dict[str, Any],
    envelope: list[dict[str, Any]],
) -> None:
    e = html.escape
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>mts paper</title><style>"
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
        "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:3px 8px;font-size:90%}"
        ".yes{background:#dfd}.no{background:#fdd}blockquote{color:#444;border-left:3px solid #ccc;"
        "margin:0;padding-left:1em}img{max-width:100%}</style></head><body>",
        "<h1>Kim et al., IFAC 2005: the paper's figures reproduced on the simulated rig</h1>",
        "<p>Every run goes through the core-only loop that the lockstep ROS graph agrees with to 1e-6 m/s; "
        "ideal = the clean physics, test-bed = the paper's rig with its sensing and disturbances "
        "(docs/plant.md). The paper's figures are not reproduced as images here: its own words for what "
        "each shows stand beside ours.</p>",
    ]
    figs = {"5": ["fig5.png"], "7": ["fig7.png"], "9": ["fig9.png"], "10": ["fig10.png"], "11": ["fig11.png"],
            "12": ["fig12_fuzzy2.png", "fig12_fuzzy4.png"], "13": ["fig13.png"]}  # fmt: skip
    for fig_no, images in figs.items():
        parts.append(f"<h2>Fig. {fig_no}</h2><blockquote>{e(PAPER[fig_no])}</blockquote>")
        parts += [f"<p><img src='{img}'></p>" for img in images]
        parts.append("<table><tr><th>claim</th><th>kind</th><th>measured</th><th>holds</th>"
                     "<th>where it would fail</th></tr>")  # fmt: skip
        for c in claims:
            if c["figure"] == fig_no:
                parts.append(
                    f"<tr><td>{e(c['claim'])}</td><td>{e(c['kind'])}</td><td>{e(c['measured'])}</td>"
                    f"<td class='{c['holds']}'>{c['holds']}</td><td>{e(c['fails_when'])}</td></tr>"
                )
        parts.append("</table>")
    parts.append(
        "<h2>Beyond the paper: every controller on every sensing chain</h2><p>True sheet speed, 0.7 N, "
        "60 mm/s: over the steady window (mean, RMS, peak-to-peak, registration error) and over the whole "
        "sheet with its tail (RMS).</p><table><tr><th>sensing</th><th>controller</th><th>mean %</th>"
        "<th>RMS %</th><th>p-p %</th><th>registration um</th><th>with tail RMS %</th></tr>"
    )
    for r in controllers:
        parts.append(
            f"<tr><td>{e(r['sensing'])}</td><td>{e(r['controller'])}</td><td>{r['true_steady_mean_pct']:+.3f}</td>"
            f"<td>{r['true_steady_rms_pct']:.3f}</td><td>{r['true_steady_pp_pct']:.3f}</td>"
            f"<td>{1e6 * r['true_steady_position_error_m']:.0f}</td><td>{r['true_sheet_rms_pct']:.3f}</td></tr>"
        )
    parts.append("</table>")
    parts += _attribution_html(att, envelope)
    parts.append("</body></html>")
    (out / "report.html").write_text("\n".join(parts), encoding="utf-8")


def _attribution_html(att: dict[str, Any], envelope: list[dict[str, Any]]) -> list[str]:
    """The attribution tables and the envelope beside Fig. 13."""
    e = html.escape
    parts = [
        "<h2>Attribution: which mechanism produces Figs. 11 and 13</h2><p>True sheet speed, 0.7 N, 60 mm/s, "
        "test-bed profile, the counted lines (W = 0.5 s) unless the row says otherwise. steady: RMS over the "
        "steady window; whole: RMS from 0.5 s after the first line until the tail leaves the nip.</p>"
    ]
    for name, title in (("effects", "each test-bed effect off in turn"), ("window", "the counting window"),
                        ("rules", "equal-gain rule bases and fuzzy4's rule groups")):  # fmt: skip
        rows = att[name]
        labels = list(dict.fromkeys(row for row, _ in rows))
        ctls = list(dict.fromkeys(c for _, c in rows))
        parts.append(f"<h3>{e(title)}</h3><table><tr><th></th>"
                     + "".join(f"<th>{c} steady %</th><th>{c} whole %</th>" for c in ctls) + "</tr>")  # fmt: skip
        for label in labels:
            cells = "".join(
                "".join(f"<td>{float(rows[(label, c)].get(k, math.nan)):.3f}</td>"
                        for k in ("true_steady_rms_pct", "true_whole_rms_pct"))
                if (label, c) in rows else "<td></td><td></td>" for c in ctls
            )  # fmt: skip
            parts.append(f"<tr><td>{e(label)}</td>{cells}</tr>")
        parts.append("</table>")
    parts.append("<h2>Beside Fig. 13: the envelope (0.1-1.0 N x 30-150 mm/s, seed 0)</h2><p>steady RMS % / "
                 "whole-sheet RMS %; green: both bars met (0.3 %, 0.5 %). Fig. 13 is one point of it (0.7 N, "
                 "60 mm/s). <code>mts envelope</code> runs any grid with heat maps.</p>")  # fmt: skip
    combos = list(dict.fromkeys((r["controller"], r["estimator"]) for r in envelope))
    for c, est in combos:
        sel = {(r["normal_force_n"], r["target_speed_mps"]): r for r in envelope
               if r["controller"] == c and r["estimator"] == est}  # fmt: skip
        forces = sorted({k[0] for k in sel})
        speeds = sorted({k[1] for k in sel})
        parts.append(f"<h3>{e(c)}, {e(est)}</h3><table><tr><th>N \\ mm/s</th>"
                     + "".join(f"<th>{1e3 * v:.0f}</th>" for v in speeds) + "</tr>")  # fmt: skip
        for f in forces:
            tds = []
            for v in speeds:
                r = sel[(f, v)]
                st, wh = (float(r.get(k, math.nan)) for k in ("true_steady_rms_pct", "true_whole_rms_pct"))
                ok = bool(r.get("completed")) and st <= 0.3 and wh <= 0.5
                tds.append(f"<td class='{'yes' if ok else 'no'}'>{st:.2f} / {wh:.2f}</td>")
            parts.append(f"<tr><td>{f:g}</td>{''.join(tds)}</tr>")
        parts.append("</table>")
        # why each point that misses does (mts envelope's attribution, on this run's true error)
        misses = [(k, why(sel[k], 0.3, 0.5)) for k in sorted(sel)]
        misses = [(k, w) for k, w in misses if w]
        if misses:
            parts.append("<p>Why the others miss:</p><ul>" + "".join(
                f"<li>{f:g} N, {1e3 * v:.0f} mm/s: {e(w)}</li>" for (f, v), w in misses) + "</ul>")  # fmt: skip
    return parts
