"""The attribution section of ``mts paper``: which mechanism produces Figs. 7, 11 and 13.

A claim is a result only if it could have failed; the tables here show where each would.
Core runs, one sheet each, 0.7 N, 60 mm/s, the test-bed profile and the paper's sensing
(counted lines) unless a row says otherwise:

* ``effects``: each test-bed effect off in turn (run-out, adjuster, encoder drag, DAQ
  sampling, the sensors' switching delay), and all of them off, for fuzzy2 and fuzzy4;
* ``window``: the counting window W swept (the paper's 0.5 s is argued from resolution
  alone, docs/estimator.md);
* ``rules``: equal-gain rule bases (fuzzy2 at fuzzy4's error gain) and fuzzy4 without each
  group of its driven-roller rules, written as rule-base files into DIR/attribution/;
* ``fig7_ablation``: the test-bed's slip sweep again without what loads the nip (the encoder
  drag, the adjuster, the run-out), for the claim that the measured slip is larger than the
  simulated one;
* ``envelope``: fuzzy4 on the paper's sensing, and fuzzy2 and fuzzy4 on the fused estimate,
  over 0.1-1.0 N x 30-150 mm/s (seed 0), beside Fig. 13's single point: the paper's controller
  on each (its settings pinned, not the fused estimate's defaults).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml
from mts_core.control.config import paper_settings
from mts_core.control.laws import FUZZY_LAWS

EFFECTS: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = (
    ("all test-bed effects on (the paper's rig)", ()),
    ("run-out off", (("testbed.runout_driving", 0.0), ("testbed.runout_driven", 0.0))),
    ("adjuster off (a rigid nip)", (("testbed.adjuster_stiffness", 0.0),)),
    ("encoder drag off", (("testbed.encoder_torque", 0.0),)),
    ("DAQ sampling off (exact edge times)", (("testbed.daq_rate", 0.0),)),
    ("sensor switching delay off", (("testbed.sensor_response", 0.0),)),
    (
        "all of those off (the counted lines remain)",
        (
            ("testbed.runout_driving", 0.0),
            ("testbed.runout_driven", 0.0),
            ("testbed.adjuster_stiffness", 0.0),
            ("testbed.encoder_torque", 0.0),
            ("testbed.daq_rate", 0.0),
            ("testbed.sensor_response", 0.0),
        ),
    ),
)
WINDOWS = (0.05, 0.1, 0.2, 0.3, 0.5)  # s
_DRAG = (("testbed.encoder_torque", 0.0),)
_RUNOUT = (("testbed.runout_driving", 0.0), ("testbed.runout_driven", 0.0))
# the test-bed's slip sweep (Fig. 7) again with what loads the nip taken away
FIG7_ABLATIONS: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = (
    ("the encoder drag off", _DRAG),
    ("the drag and the adjuster off", (*_DRAG, ("testbed.adjuster_stiffness", 0.0))),
    ("the drag and the run-out off", (*_DRAG, *_RUNOUT)),
    ("every effect off (the counted lines kept)", EFFECTS[-1][1]),
)
ENVELOPE_FORCES = (0.1, 0.3, 0.5, 0.7, 1.0)  # N
ENVELOPE_SPEEDS = (0.03, 0.06, 0.09, 0.12, 0.15)  # m/s
# fuzzy4's rules by what they read (data/fuzzy4.yaml): 8, 9 the driven roller's acceleration
# alone, 10, 11 its velocity error alone, 12 both
DRIVEN_INPUTS = ("ed", "ad")


def _reads(rule: dict[str, str], name: str) -> bool:
    return f"{name}[" in rule["if"]


def _never_firing(rb: dict[str, Any]) -> list[dict[str, str]]:
    """A rule for each input no rule reads any more, that never fires: its first and last
    terms joined by AND (they do not overlap, so the activation is 0 everywhere and the rule
    adds nothing to the output). The law still gets its four inputs, as the engine requires
    every input to appear in an antecedent."""
    out_name = rb["outputs"][0]["name"]
    zero = next(t for t in rb["outputs"][0]["terms"] if t == "Z")
    rules = []
    for i in rb["inputs"]:
        if not any(_reads(r, i["name"]) for r in rb["rules"]):
            terms = list(i["terms"])
            first, last = i["terms"][terms[0]][1], i["terms"][terms[-1]][1]
            assert first[-1] <= last[0], f"{i['name']}: {terms[0]} and {terms[-1]} overlap"
            rules.append(
                {"if": f"{i['name']}[{terms[0]}] & {i['name']}[{terms[-1]}]", "then": f"{out_name}[{zero}]"}
            )
    return rules


def rule_bases(out: Path) -> dict[str, tuple[str, str]]:
    """The ablated rule bases, written under ``out``: label -> (controller, file name)."""
    from mts_core.data import data_file

    out.mkdir(parents=True, exist_ok=True)
    f2 = yaml.safe_load(data_file("fuzzy2.yaml").read_text(encoding="utf-8"))
    f4 = yaml.safe_load(data_file("fuzzy4.yaml").read_text(encoding="utf-8"))
    gain4 = next(i["gain"] for i in f4["inputs"] if i["name"] == "e")
    made: dict[str, tuple[str, dict[str, Any]]] = {}
    eq = copy.deepcopy(f2)
    next(i for i in eq["inputs"] if i["name"] == "e")["gain"] = gain4
    eq["name"] = "fuzzy2_fuzzy4_gain"
    made[f"fuzzy2 at fuzzy4's error gain ({gain4:g} per m/s)"] = ("fuzzy2", eq)
    for label, drop in (
        ("fuzzy4 without its driven-roller rules (8-12)", lambda r: any(_reads(r, n) for n in DRIVEN_INPUTS)),
        ("fuzzy4 without its driven-roller acceleration rules (8, 9, 12)", lambda r: _reads(r, "ad")),
        ("fuzzy4 without its driven-roller velocity rules (10-12)", lambda r: _reads(r, "ed")),
    ):
        rb = copy.deepcopy(f4)
        rb["rules"] = [r for r in rb["rules"] if not drop(r)]
        rb["rules"] += _never_firing(rb)
        made[label] = ("fuzzy4", rb)
    files: dict[str, tuple[str, str]] = {}
    for i, (label, (controller, rb)) in enumerate(made.items()):
        name = f"rules_{i}_{controller}.yaml"
        (out / name).write_text(f"# mts paper attribution: {label}\n" + yaml.safe_dump(rb, sort_keys=False),
                                encoding="utf-8")  # fmt: skip
        files[label] = (controller, name)
    return files


def experiments(table: str, out: Path, fig7: list[Any]) -> dict[str, list[Any]]:
    """The attribution's runs by table. ``fig7``: the paper's test-bed sweep (its runs again
    without the encoder drag)."""
    from dataclasses import replace

    from mts_core.experiment import Experiment

    def closed(label: str, controller: str, **kw: Any) -> Any:
        return Experiment(controller=controller, profile="testbed", estimator=kw.pop("estimator", "counting"),
                          table=table, extra={"row": label, "controller": controller, **kw.pop("extra", {})},
                          **kw)  # fmt: skip

    effects = [closed(label, c, plant=plant) for label, plant in EFFECTS for c in FUZZY_LAWS]
    window = [closed(f"W = {w:g} s", c, estimator_params=(("count_window", w),), extra={"window_s": w})
              for w in WINDOWS for c in FUZZY_LAWS]  # fmt: skip
    rules = [closed(label, c, controller_params=(("rule_base_dir", str(out)), (f"{c}_file", name)))
             for label, (c, name) in rule_bases(out).items()]  # fmt: skip
    fig7_ablation = [replace(e, plant=(*e.plant, *plant), extra={**e.extra, "ablation": label})
                     for label, plant in FIG7_ABLATIONS for e in fig7]  # fmt: skip
    # the paper's controller on each estimate: its settings pinned, not the fused estimate's
    # own defaults (mts_core.control.config.ESTIMATOR_DEFAULTS; `mts envelope` runs those)
    paper = tuple(sorted(paper_settings().items()))
    envelope = [
        Experiment(controller=c, profile="testbed", estimator=est, normal_force=f, target=v, table=table,
                   controller_params=paper,
                   extra={"controller": c, "estimator": est, "normal_force_n": f, "target_speed_mps": v})
        for c, est in (("fuzzy4", "counting"), ("fuzzy2", "fused"), ("fuzzy4", "fused"))
        for f in ENVELOPE_FORCES for v in ENVELOPE_SPEEDS
    ]  # fmt: skip
    return {
        "effects": effects,
        "window": window,
        "rules": rules,
        "fig7_ablation": fig7_ablation,
        "envelope": envelope,
    }


def by_row(rows: list[dict[str, Any]]) -> dict[tuple[str, str], dict[str, Any]]:
    return {(r["row"], r["controller"]): r for r in rows}


def envelope_counts(
    rows: list[dict[str, Any]], steady: float = 0.3, whole: float = 0.5
) -> dict[tuple[str, str], int]:
    """(controller, estimator) -> the points meeting both bars."""
    out: dict[tuple[str, str], int] = {}
    for r in rows:
        key = (r["controller"], r["estimator"])
        ok = (
            bool(r.get("completed"))
            and r.get("true_steady_rms_pct", 1e9) <= steady
            and r.get("true_whole_rms_pct", 1e9) <= whole
        )
        out[key] = out.get(key, 0) + int(ok)
    return out
