"""An experiment as a pure function of its inputs: (controller, plant parameters, profile,
scenario, seed) -> metrics, through the core-only, graph-equivalent loop (no ROS).

The metrics are those of a recorded graph run's summary (mts_core.analysis.report.summarize),
computed on the same windows from the same samples: the measured window (the estimate
present with quality >= MEASUREMENT_QUALITY), its last ``steady_fraction`` for the steady figures, and the
sheet window (from there until the trailing edge leaves the nip). The graph engine runs the
same experiment as a recorded lockstep graph; the two agree on every true quantity to 1e-6
(tests/bringup/test_bringup.py, tests/test_experiment.py).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mts_core.analysis.metrics import error_mechanisms, ripple_metrics, running_integral, steady_start
from mts_core.analysis.report import whole_window
from mts_core.control.runout import ROLLER_RADIUS

PROFILE_ESTIMATOR = {"ideal": "kalman", "testbed": "counting"}  # as config/graph.yaml plant_profiles


@dataclass(frozen=True)
class Experiment:
    """The inputs of one run (SI). ``estimator`` '' = the profile's own (ideal: kalman,
    testbed: counting); ``seconds`` 0 = the scenario's length at the target; ``plant``,
    ``controller_params`` and ``estimator_params`` are (name, value) pairs (dotted plant names;
    ControllerConfig fields, over the estimator's defaults; the line_velocity_estimator node's parameter names); ``table`` a look-up table CSV ('' = the plant's true line positions);
    ``sheet_source`` what the law reads as the sheet's speed and acceleration: ``estimate``
    (as the graph and a rig run it) or ``truth``, the core loop's ablation (run_closed_loop)."""

    controller: str = "open_loop"
    normal_force: float = 0.7  # N
    target: float = 0.06  # m/s (open loop: the roller speed commanded)
    profile: str = "ideal"
    estimator: str = ""
    scenario: str = "constant"
    sheet_model: str = "rigid"
    seed: int = 0
    seconds: float = 0.0
    period: float = 0.002  # s
    plant: tuple[tuple[str, Any], ...] = ()
    controller_params: tuple[tuple[str, Any], ...] = ()
    estimator_params: tuple[tuple[str, Any], ...] = ()
    table: str = ""
    steady_fraction: float = 0.4
    sheet_source: str = "estimate"
    extra: dict[str, Any] = field(default_factory=dict, compare=False)  # labels carried to the row

    def method(self) -> str:
        """The sheet-state method the run's estimator uses: ``estimator``, else the profile's."""
        return self.estimator or PROFILE_ESTIMATOR.get(self.profile, "")

    def controller_defaults(self) -> dict[str, Any]:
        """The controller settings the run takes from its estimator's defaults
        (mts_core.control.config.estimator_defaults): those ``controller_params`` leave."""
        from mts_core.control.config import estimator_defaults

        given = {k for k, _ in self.controller_params}
        return {k: v for k, v in estimator_defaults(self.method()).items() if k not in given}

    def inputs(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("extra")
        d["plant"] = [list(p) for p in self.plant]
        d["controller_params"] = [list(p) for p in self.controller_params]
        if self.estimator_params:  # (absent when empty: the keys of earlier results stay valid)
            d["estimator_params"] = [list(p) for p in self.estimator_params]
        else:
            d.pop("estimator_params")
        if self.sheet_source == "estimate":  # (absent as the graph runs it: the same keys as before)
            d.pop("sheet_source")
        defaults = self.controller_defaults()
        if defaults:  # the values the run uses beside controller_params (and in its key)
            d["controller_defaults"] = [[k, v] for k, v in sorted(defaults.items())]
        return d

    def key(self, config_file: str | None = None) -> str:
        """sha256 of the inputs and of the content of every file they read (plant config,
        the law's rule base or slip map, look-up table): a result stored under it is valid
        while none changed."""
        from mts_core.control.config import config_for, law_files
        from mts_core.control.laws import LAWS

        h = hashlib.sha256(json.dumps(self.inputs(), sort_keys=True).encode())
        files: list[str | Path | None] = [config_file, self.table or None]
        if self.controller in LAWS:  # the files the controller reads, as it finds them
            files += law_files(
                config_for(self.method(), controller=self.controller, **dict(self.controller_params))
            )
        for f in files:
            if f:
                h.update(Path(f).read_bytes())
        return h.hexdigest()[:20]


def run_experiment(exp: Experiment, config_file: str | None = None) -> dict[str, Any]:
    """Run ``exp`` through the core loop; returns its metrics (a flat dict, SI, % in %)."""
    return labelled(exp.extra, metrics_of(closed_loop_run(exp, config_file), exp.steady_fraction))


def labelled(labels: dict[str, Any], metrics: dict[str, Any]) -> dict[str, Any]:
    """A result row: the run's ``labels`` (its inputs: force, speed, seed ...) with its
    ``metrics``. A label always wins: a figure of the same name that differs (a recorded
    run's measured normal force beside the force it was run at) is kept as NAME_measured,
    so a point is never filed under what the run measured instead of what it was asked."""
    row = dict(metrics)
    for k, v in labels.items():
        if k in row and row[k] != v:
            row[f"{k}_measured"] = row[k]
        row[k] = v
    return row


def closed_loop_run(exp: Experiment, config_file: str | None = None) -> Any:
    """The graph-equivalent core run of ``exp``, every sample kept (ClosedLoopRun); with
    ``exp.sheet_source`` ``truth`` the law reads the plant's true sheet state, an ablation with
    no graph twin (run_closed_loop)."""
    from mts_core.estimation.lut import load_lut
    from mts_core.scenarios import scenario
    from mts_core.simulation.closed_loop import run_closed_loop

    sc = scenario(exp.scenario, exp.target)
    seconds = exp.seconds or sc.seconds_at(exp.target)
    plant = {"sheet.model": exp.sheet_model, **dict(exp.plant)}
    return run_closed_loop(
        exp.controller,
        normal_force=exp.normal_force,
        target=exp.target,
        seconds=seconds,
        seed=exp.seed,
        period=exp.period,
        table=load_lut(exp.table) if exp.table else None,
        config_file=config_file,
        profile=exp.profile,
        estimator=exp.method(),
        plant_overrides=plant,
        controller_overrides=dict(exp.controller_params),
        scenario=exp.scenario,
        estimator_params=dict(exp.estimator_params),
        sheet_source=exp.sheet_source,
    )


def metrics_of(run: Any, steady_fraction: float = 0.4) -> dict[str, Any]:
    """The summary's figures from a graph-equivalent core run."""
    t = np.asarray(run.estimated_t)
    v_est = np.asarray(run.estimated_all)
    meas = np.asarray(run.meas, dtype=bool)
    v = np.asarray(run.truth_all)
    x = np.asarray(run.truth_pos)
    nip = np.asarray(run.truth_in_nip, dtype=bool)
    r = np.asarray(run.target_all)
    out: dict[str, Any] = {}
    idx = np.nonzero(meas)[0]
    nan = math.nan
    if idx.size == 0:
        return {"completed": False}
    mask = np.zeros_like(meas)
    mask[idx[0] : idx[-1] + 1] = meas[idx[0] : idx[-1] + 1]
    t0, t1 = float(t[mask][0]), float(t[mask][-1])
    ts = steady_start(t0, t1, steady_fraction)  # (the graph's report takes the same)
    steady = (t >= ts) & (t <= t1)
    st_meas = steady & mask
    target = float(r[-1])
    v_ss = float(np.mean(v_est[st_meas])) if st_meas.any() else nan
    roller = np.asarray(run.roller_all)
    slip_meas = roller - v_est
    out.update(
        target_speed_mps=target,
        sheet_speed_mean_mps=v_ss,
        steady_state_error_pct=100.0 * (v_ss - target) / target,
        slip_mps=float(np.nanmean(slip_meas[st_meas])) if st_meas.any() else nan,
        roller_speed_mean_mps=float(np.nanmean(roller[st_meas])) if st_meas.any() else nan,
        true_sheet_speed_mean_mps=float(np.mean(v[steady])),
        true_slip_mps=float(np.mean(np.asarray(run.true_slip_all)[steady])),
        true_slip_pct=float(np.mean(np.asarray(run.true_slip_pct_all)[steady])),
        measured_from_s=t0,
        measured_to_s=t1,
        completed=True,
    )
    table = run.line_table  # the line table's check (mts_core.estimation.tablecheck)
    out.update(line_table=table.verdict, line_table_r=table.r, line_table_expected=table.expected)
    out["slip_pct"] = 100.0 * out["slip_mps"] / out["roller_speed_mean_mps"]
    x_est = np.asarray(run.estimated_pos)
    out.update(
        ripple_metrics(t[st_meas], v_est[st_meas], x_est[st_meas], r[st_meas]).as_dict("measured_steady")
    )
    sel = steady & nip
    out.update(ripple_metrics(t[sel], v[sel], x[sel], r[sel]).as_dict("true_steady"))
    sheet = (t >= ts) & nip
    out.update(ripple_metrics(t[sheet], v[sheet], x[sheet], r[sheet]).as_dict("true_sheet"))
    window = whole_window(t, np.asarray(run.present_all, dtype=bool), t, nip)
    if window is not None:
        whole = (t >= window[0]) & (t <= window[1]) & nip
        out.update(ripple_metrics(t[whole], v[whole], x[whole], r[whole]).as_dict("true_whole"))
        # the driving shaft's angle, from its encoder's surface speed over its nominal radius
        angle = running_integral(t, roller) / ROLLER_RADIUS
        force = np.asarray(run.normal_force_all)
        out.update(error_mechanisms(t, v, r, angle, sel, whole, force).as_dict("true"))
    return out
