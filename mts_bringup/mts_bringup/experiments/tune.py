"""``mts tune``: optuna (TPE) tunes a controller against a robust objective (core engine).

Every trial runs the controller with its candidate parameters over one fixed Monte Carlo set
of papers (mts robust's set: --samples, --seed, --plant with its uncertainty intervals;
docs/batch.md) and scores it by --objective
(default p95_rms: the 95th percentile of the steady RMS speed error, % of target; a run that
does not complete scores 100 %). Searched:

* pi: kp in [0.05, 5] and ki in [0.5, 200] 1/s (log scale);
* fuzzy2 / fuzzy4: the input gains of e and a (fuzzy4: also ed, ad) and the output gain, each
  0.25 .. 4 times the hand design (log scale), and the error input's membership breakpoints
  (small s in [0.1, 0.5], big b in [s + 0.1, 0.95]: NB/NS/Z/PS/PB on -b, -s, 0, s, b).

Writes DIR/tuned.yaml (the fuzzy_controller node's parameters: `controller`, and kp, ki or
rule_base_dir + fuzzyN_file), for a fuzzy law DIR/fuzzyN.yaml (the tuned rule base, the hand
design's format), DIR/history.png and history.csv (objective per trial, best so far),
DIR/compare.csv, compare_cdf.png, compare_box.png (hand-designed vs tuned over the tuning set
and over a fresh validation set, root seed + 1). The study is stored in DIR/study.db and
every run under DIR/results/: --resume continues it. ``--verify N`` re-runs N points (the
tuned law's best and worst samples, alternately) as recorded lockstep graph runs and reports
core vs graph.
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path
from typing import Any, cast

import numpy as np
from mts_core.control.laws import FUZZY_LAWS

from mts_bringup.experiments.batch.tables import write_table
from mts_bringup.experiments.common import write_json
from mts_bringup.experiments.options import Options
from mts_bringup.experiments.robust import (
    columns_of,
    mc_dir,
    mc_set,
    percentile,
    plot_distributions,
    run_mc,
    summary_rows,
)

PENALTY = 100.0  # %, the score of a run that did not complete
OBJECTIVES = {
    "p95_rms": ("true_steady_rms_pct", 95.0),
    "mean_rms": ("true_steady_rms_pct", None),
    "max_rms": ("true_steady_rms_pct", 100.0),
    "p95_pp": ("true_steady_pp_pct", 95.0),
    "p95_position": ("true_steady_position_error_m", 95.0),
}
TUNABLE = ("pi", *FUZZY_LAWS)  # pi: its gains; a fuzzy law: its rule base's gains and breakpoints


def fuzzy_inputs(controller: str) -> list[str]:
    """The input names of a fuzzy law's hand rule base (the one :func:`rule_base` tunes)."""
    import yaml
    from mts_core.data import data_file

    doc = yaml.safe_load(data_file(f"{controller}.yaml").read_text(encoding="utf-8"))
    return [str(inp["name"]) for inp in doc["inputs"]]


def objective_of(rows: list[dict[str, Any]], objective: str) -> float:
    col, q = OBJECTIVES[objective]
    scale = 1e3 if col.endswith("_m") else 1.0  # position error in mm
    vals = []
    for r in rows:
        v = abs(float(r.get(col, math.nan))) * scale
        vals.append(v if r.get("completed") and math.isfinite(v) else PENALTY)
    if q is None:
        return float(np.mean(vals))
    return percentile(vals, q)


# ------------------------------------------------------------------ the parameter spaces
def suggest(trial: Any, controller: str) -> dict[str, float]:
    if controller == "pi":
        return {
            "kp": trial.suggest_float("kp", 0.05, 5.0, log=True),
            "ki": trial.suggest_float("ki", 0.5, 200.0, log=True),
        }
    p = {f"gain_{n}": trial.suggest_float(f"gain_{n}", 0.25, 4.0, log=True) for n in fuzzy_inputs(controller)}
    p["gain_out"] = trial.suggest_float("gain_out", 0.25, 4.0, log=True)
    s = trial.suggest_float("e_small", 0.1, 0.5)
    p["e_small"] = s
    p["e_big"] = trial.suggest_float("e_big", s + 0.1, 0.95)
    return p


def hand_point(controller: str) -> dict[str, float]:
    """The hand design in the search's coordinates (the first trial enqueued)."""
    if controller == "pi":
        from mts_core.control import ControllerConfig

        c = ControllerConfig()
        return {"kp": c.kp, "ki": c.ki}
    p = {f"gain_{n}": 1.0 for n in fuzzy_inputs(controller)}
    p.update(gain_out=1.0, e_small=0.3, e_big=0.6)
    return p


def rule_base(controller: str, point: dict[str, float]) -> dict[str, Any]:
    """The hand rule base with the point's gains and error breakpoints."""
    import yaml
    from mts_core.data import data_file

    doc = yaml.safe_load(data_file(f"{controller}.yaml").read_text(encoding="utf-8"))
    for inp in doc["inputs"]:
        inp["gain"] = float(inp["gain"]) * point[f"gain_{inp['name']}"]
        if inp["name"] == "e":
            s, b = point["e_small"], point["e_big"]
            inp["terms"] = {
                "NB": ["trapmf", [-1.0, -1.0, -b, -s]],
                "NS": ["trimf", [-b, -s, 0.0]],
                "Z": ["trimf", [-s, 0.0, s]],
                "PS": ["trimf", [0.0, s, b]],
                "PB": ["trapmf", [s, b, 1.0, 1.0]],
            }
    for out in doc["outputs"]:
        out["gain"] = float(out["gain"]) * point["gain_out"]
    doc["description"] = f"{doc.get('description', controller)} (tuned by mts tune)"
    return doc


def write_rule_base(path: Path, controller: str, point: dict[str, float], note: str) -> None:
    import yaml

    doc = rule_base(controller, point)
    head = f"# {controller} tuned by mts tune: {note}\n# point: " + ", ".join(
        f"{k} = {v:.4g}" for k, v in point.items()
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    body = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110)
    path.write_text(head + "\n" + body, encoding="utf-8")


def controller_params(controller: str, point: dict[str, float], files: Path) -> tuple[tuple[str, Any], ...]:
    """ControllerConfig fields of a point (a fuzzy law: its rule base written under ``files``)."""
    if controller == "pi":
        return (("kp", point["kp"]), ("ki", point["ki"]))
    name = f"{controller}.yaml"
    if not (files / name).exists():
        write_rule_base(files / name, controller, point, "a trial")
    return (("rule_base_dir", str(files)), (f"{controller}_file", name))


def run(ns: Options, argv: list[str]) -> int:
    import optuna

    out, plant_file = mc_dir("tune", ns, argv)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name="tune",
        storage=f"sqlite:///{out / 'study.db'}",
        direction="minimize",
        sampler=optuna.samplers.TPESampler(seed=ns.seed, n_startup_trials=min(8, max(1, ns.trials // 3))),
        load_if_exists=True,
    )
    if not study.trials:
        study.enqueue_trial(hand_point(ns.controller))
    t0 = time.monotonic()

    def evaluate(trial: Any) -> float:
        point = suggest(trial, ns.controller)
        params = controller_params(ns.controller, point, out / "trials" / f"{trial.number:04d}")
        exps = mc_set(ns, ns.controller, params)
        rows = run_mc(ns, exps, out, plant_file, f"trial {trial.number + 1}/{ns.trials}")
        return objective_of(rows, ns.objective)

    remaining = ns.trials - sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
    if remaining > 0:
        study.optimize(evaluate, n_trials=remaining, catch=())
    trials = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    best = study.best_trial
    hand = trials[0]
    point = {k: float(v) for k, v in best.params.items()}
    print(
        f"{len(trials)} trials in {time.monotonic() - t0:.0f} s; {ns.objective}: hand {hand.value:.4g}, tuned {best.value:.4g}"
    )

    # the tuned law as the node loads it
    node: dict[str, Any] = {"controller": ns.controller, **ns.controller_params}  # what the runs used
    if ns.controller == "pi":
        node.update(kp=point["kp"], ki=point["ki"])
    else:
        fname = f"{ns.controller}.yaml"
        write_rule_base(
            out / fname, ns.controller, point, f"{ns.objective} {best.value:.4g} (hand {hand.value:.4g})"
        )
        node.update(rule_base_dir=str(out.resolve()), **{f"{ns.controller}_file": fname})
    import yaml

    (out / "tuned.yaml").write_text(
        "# fuzzy_controller parameters of the tuned law (mts tune); the node loads them as given\n"
        + yaml.safe_dump({"fuzzy_controller": {"ros__parameters": node}}, sort_keys=False),
        encoding="utf-8",
    )
    _history(trials, ns.objective, out)

    # hand vs tuned, the tuning set and a fresh one
    tuned_params = controller_params(ns.controller, point, out)
    rows: list[dict[str, Any]] = []
    val = copy.copy(ns)  # the validation set: the same options, the next root seed
    val.seed = ns.seed + 1
    for set_name, set_ns in (("tuning", ns), ("validation", val)):
        for variant, params in (("hand", ()), ("tuned", tuned_params)):
            exps = mc_set(set_ns, ns.controller, params)
            for r in run_mc(ns, exps, out, plant_file, f"{variant} on the {set_name} set"):
                rows.append({**r, "variant": f"{variant} ({set_name})", "set": set_name})
    groups = [f"{v} ({s})" for s in ("tuning", "validation") for v in ("hand", "tuned")]
    write_table(rows, ["variant", "set", *columns_of(ns)], out / "compare")
    summary = summary_rows(rows, groups, key="variant")
    write_table(summary, list(summary[0]), out / "compare_summary")
    paths = plot_distributions(rows, groups, out, f"{ns.controller}: hand-designed vs tuned", key="variant")
    for pth in paths:
        pth.rename(out / f"compare_{pth.name}")
    print(f"{'':<22} {'RMS % median':>13} {'p95':>8} {'max':>8}")
    for s in summary:
        print(
            f"{s['variant']:<22} {s['true_steady_rms_pct_median']:13.4f} {s['true_steady_rms_pct_p95']:8.4f} "
            f"{s['true_steady_rms_pct_max']:8.4f}"
        )
    print(
        f"tuned law: {out / 'tuned.yaml'}"
        + ("" if ns.controller == "pi" else f", rule base {out / f'{ns.controller}.yaml'}")
    )
    print(f"figures: {out / 'history.png'}, {out / 'compare_cdf.png'}, {out / 'compare_box.png'}")
    if ns.verify:
        tuned_rows = [r for r in rows if r["variant"] == "tuned (tuning)"]
        return _verify(ns, out, plant_file, tuned_rows, tuned_params, node)
    return 0


def _history(trials: list[Any], objective: str, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vals = [float(t.value) for t in trials]
    best = list(np.minimum.accumulate(vals))
    write_table(
        [
            {"trial": t.number, "objective": v, "best": b, **t.params}
            for t, v, b in zip(trials, vals, best, strict=True)
        ],
        ["trial", "objective", "best", *trials[0].params],
        out / "history",
    )
    fig, ax = plt.subplots(figsize=(8, 4.2), constrained_layout=True)
    ax.plot(range(len(vals)), vals, "o", ms=4, alpha=0.6, label="trial")
    ax.plot(range(len(vals)), best, "-", lw=2, drawstyle="steps-post", label="best so far")
    cast(Any, ax.xaxis.get_major_locator()).set_params(integer=True)  # a MaxNLocator; the stub types the base
    ax.plot([0], [vals[0]], "s", ms=8, color="C3", label=f"hand design: {vals[0]:.4g}")
    ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel(objective + (" (mm)" if objective.endswith("position") else " (% of target)"))
    ax.set_title(f"optimisation history (TPE): best {best[-1]:.4g}")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend()
    fig.savefig(out / "history.png", dpi=110)
    plt.close(fig)


def _verify(
    ns: Options,
    out: Path,
    plant_file: Path,
    rows: list[dict[str, Any]],
    params: tuple[tuple[str, Any], ...],
    node: dict[str, Any],
) -> int:
    """The tuned law's best and worst samples again, core and recorded graph, on what the
    graph's parameters carry: the sample's grammage, roller and guide friction, force and
    target, and the draws of --plant's uncertain parameters (in the plant file the graph
    reads), with plant seed 0 and the shipped look-up table (the graph's estimator reads it)."""
    from dataclasses import replace

    from mts_core.analysis.report import summarize
    from mts_core.analysis.series import load_run
    from mts_core.experiment import Experiment, closed_loop_run, run_experiment

    from mts_bringup.experiments.batch.graph_check import plant_file_for
    from mts_bringup.experiments.common import run_recorded
    from mts_bringup.graph.files import config_dir
    from mts_bringup.outputs import fresh_output

    order = sorted(rows, key=lambda r: float(r.get("true_steady_rms_pct", math.inf)))
    picks: list[dict[str, Any]] = []
    lo, hi = 0, len(order) - 1
    while len(picks) < min(ns.verify, len(order)):
        picks.append(order[lo] if len(picks) % 2 == 0 else order[hi])
        lo, hi = (lo + 1, hi) if len(picks) % 2 == 1 else (lo, hi - 1)
    report = []
    figs = ("true_steady_rms_pct", "true_steady_pp_pct", "slip_mps")
    for r in picks:
        g, mu, mu_g = r["grammage_kg_m2"], r["mu_roller"], r["mu_guide"]
        exp = Experiment(
            controller=ns.controller,
            normal_force=r["normal_force_n"],
            target=r["target_speed_set_mps"],
            profile=ns.profile,
            seconds=ns.seconds,
            table=str(config_dir() / "line_lut.csv"),
            plant=tuple(
                sorted(
                    {
                        "contact.mu_driven": mu,
                        "contact.mu_driving": mu,
                        "guide.mu": mu_g,
                        "sheet.grammage": g,
                        **{k: r[k] for k in columns_of(ns) if "." in k},  # the uncertain draws
                    }.items()
                )
            ),
            controller_params=tuple(sorted({**ns.controller_params, **dict(params)}.items())),
            estimator=ns.estimator,
            estimator_params=tuple(sorted(ns.estimator_params.items())),
        )
        exp = replace(exp, seed=0)
        core = run_experiment(exp, str(plant_file))
        trace = closed_loop_run(exp, str(plant_file))
        run_out = out / "verify" / f"sample{r['sample']:05d}"
        fresh_output(run_out, overwrite=True)  # an earlier --verify of this batch
        run_out.mkdir(parents=True, exist_ok=True)
        node_params = {**ns.controller_params, **{k: v for k, v in node.items() if k != "controller"}}
        graph_args = {"estimator": ns.estimator} if ns.estimator else {}
        res = run_recorded(
            run_out,
            {
                "controller": ns.controller,
                "target_speed": str(r["target_speed_set_mps"]),
                "normal_force": str(r["normal_force_n"]),
                "seed": "0",
                "profile": ns.profile,
                "plant_file": str(plant_file_for(exp, str(plant_file), run_out)),
                **graph_args,
            },
            overrides={
                "sim_plant": {"mu_roller": mu, "mu_guide": mu_g, "grammage": 1e3 * g},
                "fuzzy_controller": node_params,
                **({"line_velocity_estimator": dict(ns.estimator_params)} if ns.estimator_params else {}),
            },
            sim_seconds=ns.seconds,
            settle_after=0.0,
        )
        run = load_run(res.bag)
        summ = summarize(run, res.bag, target=r["target_speed_set_mps"])
        truth = run["truth"]
        t_core = np.round(np.asarray(trace.estimated_t) * 1e9).astype(np.int64)
        t_graph = np.round(truth.t * 1e9).astype(np.int64)
        _, ic, ig = np.intersect1d(t_core, t_graph, return_indices=True)
        dv = np.abs(np.asarray(trace.truth_all)[ic] - truth["sheet_velocity"][ig])
        row: dict[str, Any] = {
            "sample": r["sample"],
            "bag": str(res.bag),
            "common_samples": int(ic.size),
            "max_sheet_speed_diff_mps": float(dv.max()) if dv.size else math.nan,
        }
        for f in figs:
            c, gv = core.get(f, math.nan), summ.get(f)
            gv = math.nan if gv is None else float(gv)
            row.update({f"{f}_core": c, f"{f}_graph": gv, f"{f}_diff": gv - c})
        report.append(row)
        print(
            f"verify sample {r['sample']}: true sheet speed core vs graph within "
            f"{row['max_sheet_speed_diff_mps']:.1e} m/s over {ic.size} samples; steady RMS core "
            f"{row['true_steady_rms_pct_core']:.5f} %, graph {row['true_steady_rms_pct_graph']:.5f} %"
        )
    write_table(report, list(report[0]) if report else ["sample"], out / "verify")
    write_json(out / "verify.json", {"points": report})
    worst = max((r["max_sheet_speed_diff_mps"] for r in report), default=0.0)
    print(
        f"verify: {len(report)} graph runs, max |true sheet speed core - graph| = {worst:.1e} m/s "
        f"({out / 'verify.csv'}; the summary figures differ by where each run's measured window ends)"
    )
    return 0 if all(math.isfinite(r["max_sheet_speed_diff_mps"]) for r in report) else 1
