"""report.html of ``mts identify fit``: each fitted signal measured against the twin's replay
of the bag's own commands, the residuals, the parameters with their intervals and
correlations, and the validation on held-out segments."""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import numpy as np

from mts_bringup.experiments.identify_fit import png


def _spans(rec: Any, kind: str) -> list[tuple[Any, float, float]]:
    return [(m, a, b) for m, a, b in rec.segment_spans() if m.segment.kind == kind]


def write_report(path: Path, result: Any, merged: Any, recs: list[Any], twins: list[Any],
                 validation: list[dict[str, Any]], base: Any, fitted: Any, bags: list[Path],
                 held: set[int]) -> None:  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mts_core.identification.fit import creep_model
    from mts_core.identification.twin_config import PLANT_KEYS, shaft_speeds

    figs: list[tuple[str, str]] = []
    R = base.rollers.radius_driving
    est = result.estimates
    # 1. the creep law: speed ratios against force
    ivs = result.intervals
    params = np.array([est["contact.creep_coefficient"].value, est["contact.creep_exponent"].value,
                       est["driven.coulomb_torque"].value, est["driven.viscous"].value])  # fmt: skip
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    speeds = sorted({iv.marker.segment.speed for iv in ivs})
    for v in speeds:
        for ax, sheet, label in ((axes[0], True, "sheet / driving roller"), (axes[1], True, "driven / driving, sheet in nip"),
                                 (axes[2], False, "driven / driving, rollers alone")):  # fmt: skip
            sel = [iv for iv in ivs if iv.marker.segment.speed == v and iv.sheet == sheet]
            if not sel:
                continue
            f = np.array([iv.force for iv in sel])
            meas = np.array([iv.sheet_ratio if ax is axes[0] else iv.kappa for iv in sel])
            (line,) = ax.plot(f, meas, "o", label=f"{v * 1e3:.0f} mm/s measured")
            fg = np.linspace(max(0.05, f.min() * 0.9), f.max() * 1.05, 40)
            om2 = np.full(fg.size, float(np.mean([iv.omega2 for iv in sel])))
            ps, pd = creep_model(params, fitted, fg, om2, np.full(fg.size, sheet))
            ax.plot(fg, ps if ax is axes[0] else pd, "-", color=line.get_color(), lw=1)
            ax.set_title(label, fontsize=10)
            ax.set_xlabel("nip force (load cells), N")
            ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("speed ratio (points: measured; lines: fitted creep law)")
    axes[0].legend(fontsize=7)
    figs.append(("The creep law: steady speed ratios against the nip force, per roller speed", png(fig)))
    plt.close(fig)
    res = result.details.get("creep_residuals")
    if res is not None and len(res):
        fig, ax = plt.subplots(figsize=(9, 3), constrained_layout=True)
        ax.plot(1e3 * np.asarray(res), "o", ms=3)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_ylabel("residual (1e-3 of speed ratio)")
        ax.set_xlabel("interval (encoders' ratios, then the sheet's)")
        ax.grid(True, alpha=0.3)
        figs.append(("Residuals of the creep-law fit", png(fig)))
        plt.close(fig)
    # 2. time series: the first bag against its twin, over a held-out sheet (or the first)
    rec, tw = recs[0], twins[0]
    tb, wb = shaft_speeds(rec.enc_t, rec.theta, window=0.02)
    tt, wt = shaft_speeds(tw.enc_t, tw.theta, window=0.02)
    sheets = _spans(rec, "sheet")
    chosen = next(((m, a, b) for m, a, b in sheets if m.index in held), sheets[0] if sheets else None)
    if chosen is not None:
        m, a, b = chosen
        fig, ax = plt.subplots(3, 1, figsize=(12, 8), sharex=True, constrained_layout=True)
        sel_b = (tb >= a) & (tb < b)
        sel_t = (tt >= a) & (tt < b)
        for i, name in enumerate(("driving", "driven")):
            ax[0].plot(tb[sel_b], 1e3 * R * wb[sel_b, i], lw=0.8, label=f"{name} (bag)")
            ax[0].plot(tt[sel_t], 1e3 * R * wt[sel_t, i], lw=0.8, ls="--", label=f"{name} (twin)")
        ax[0].set_ylabel("roller surface speed, mm/s")
        ax[0].legend(fontsize=7, ncol=4)
        fb = (rec.force_t >= a) & (rec.force_t < b)
        ft = (tw.force_t >= a) & (tw.force_t < b)
        ax[1].plot(rec.force_t[fb], rec.force[fb], ".", ms=2, label="load cells (bag)")
        ax[1].plot(tw.force_t[ft], tw.force[ft], "-", lw=0.8, label="twin")
        ax[1].set_ylabel("nip force, N")
        ax[1].legend(fontsize=7)
        sb = (rec.sheet_t >= a) & (rec.sheet_t < b) & rec.sheet_present
        st = (tw.sheet_t >= a) & (tw.sheet_t < b) & tw.sheet_present
        ax[2].plot(rec.sheet_t[sb], 1e3 * rec.sheet_v[sb], lw=0.8, label="line sensors (bag)")
        ax[2].plot(tw.sheet_t[st], 1e3 * tw.sheet_v[st], lw=0.8, ls="--", label="twin")
        if sb.any():
            lo, hi = np.percentile(1e3 * rec.sheet_v[sb], [10, 100])
            ax[2].set_ylim(lo - 0.02 * hi, hi * 1.02)
        ax[2].set_ylabel("sheet speed, mm/s")
        ax[2].set_xlabel("time, s")
        ax[2].legend(fontsize=7)
        for x in ax:
            x.grid(True, alpha=0.3)
        held_note = "held out of the fit" if m.index in held else "used by the fit"
        figs.append((f"Segment {m.index} (sheet, {m.segment.force} N, {m.segment.speed * 1e3:.0f} mm/s, {held_note}): "
                     "the bag against the twin replaying its commands", png(fig)))  # fmt: skip
        plt.close(fig)
        # residual of the force: bag minus twin
        fig, axr = plt.subplots(figsize=(12, 2.8), constrained_layout=True)
        axr.plot(rec.force_t[fb], rec.force[fb] - np.interp(rec.force_t[fb], tw.force_t, tw.force), ".", ms=2)
        axr.axhline(0, color="k", lw=0.6)
        axr.set_ylabel("force residual, N")
        axr.set_xlabel("time, s")
        axr.grid(True, alpha=0.3)
        figs.append(("Load-cell force, bag minus twin, over the same segment", png(fig)))
        plt.close(fig)
    coasts = _spans(rec, "coast")
    if coasts:
        fig, ax = plt.subplots(
            1, len(coasts), figsize=(6 * len(coasts), 3.6), constrained_layout=True, squeeze=False
        )
        for j, (m, a, b) in enumerate(coasts):
            sb = (tb >= a - 0.2) & (tb < b)
            st = (tt >= a - 0.2) & (tt < b)
            for i, name in enumerate(("driving", "driven")):
                ax[0, j].plot(tb[sb], wb[sb, i], lw=0.8, label=f"{name} (bag)")
                ax[0, j].plot(tt[st], wt[st, i], lw=0.8, ls="--", label=f"{name} (twin)")
            ax[0, j].set_title(f"coast-down from {m.segment.speed * 1e3:.0f} mm/s", fontsize=10)
            ax[0, j].set_xlabel("time, s")
            ax[0, j].set_ylabel("shaft speed, rad/s")
            ax[0, j].grid(True, alpha=0.3)
            ax[0, j].legend(fontsize=7)
        figs.append(
            (
                "Coast-downs: the drive cut, both shafts to rest (the shafts' drag over their inertia)",
                png(fig),
            )
        )
        plt.close(fig)
    # tables
    rows = []
    for e in est.values():
        key = PLANT_KEYS.get(e.name, "")
        rows.append(f"<tr><td>{html.escape(e.name)}</td><td>{html.escape(key)}</td><td>{e.value:.5g}</td>"
                    f"<td>[{e.low:.5g}, {e.high:.5g}]</td><td>{html.escape(e.unit)}</td><td>{html.escape(e.signal)}</td>"
                    f"<td>{e.residual_rms:.3g} {html.escape(e.residual_unit)}</td></tr>")  # fmt: skip
    corr = result.correlation
    ctab = "<tr><th></th>" + "".join(f"<th>{html.escape(n)}</th>" for n in corr["names"]) + "</tr>"
    for i, n in enumerate(corr["names"]):
        ctab += f"<tr><th>{html.escape(n)}</th>" + "".join(
            f"<td>{corr['matrix'][i][j]:+.2f}</td>" for j in range(len(corr["names"]))) + "</tr>"  # fmt: skip
    vrows = "".join(
        f"<tr><td>{html.escape(v['bag'])}</td><td>{v['segments']}</td><td>{v['driving_speed']:.4f}</td>"
        f"<td>{v['driven_speed']:.4f}</td><td>{v['load_cell_force']:.4f}</td><td>{v['measured_slip']:.4f}</td></tr>"
        for v in validation
    )  # fmt: skip
    dropped = result.details.get("dropped", [])
    notes = [
        f"{len(result.intervals)} steady intervals fitted; {len(dropped)} dropped as not steady "
        "(driven roller stalled or sliding: its speed ratio over 0.5 s windows varied by more than 2 %)",
        f"{len(result.details.get('sheets_not_found', []))} sheet segments left out: the sheet was not found "
        "in the nip within its segment (it stalled or came late)",
        f"{len(held)} segments held out of the fit and scored below",
        f"the run-out from the encoders alone used {result.details.get('runout_intervals')} intervals "
        "(where the slip's response to the force ripple is small)",
    ]
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>mts identify fit</title>",
        "<style>body{font-family:sans-serif;max-width:1200px;margin:2em auto}table{border-collapse:collapse;"
        "margin:1em 0}td,th{border:1px solid #ccc;padding:3px 6px;font-size:13px}img{max-width:100%}</style>",
        "</head><body><h1>The twin of the rig: identification fit</h1>",
        "<p>Bags: " + ", ".join(html.escape(str(b)) for b in bags) + ". Only the rig's own topics were read "
        "(encoders, load cells, line sensors, the speed command, the segment markers).</p>",
        "<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in notes) + "</ul>",
        "<h2>Parameters (95 % intervals)</h2><table><tr><th>estimate</th><th>plant.yaml key</th><th>value</th>"
        "<th>interval</th><th>unit</th><th>signal</th><th>residual RMS</th></tr>"
        + "".join(rows)
        + "</table>",
        "<p>Rows named <code>check.*</code> are the same quantities from a second signal (the encoders' "
        "angle ripple, through the slip model), a consistency check of the first; <code>coast.*</code> "
        "are both shafts together.</p>",
        "<h2>Correlations of the creep-law and drag fit</h2><table>" + ctab + "</table>",
        "<h2>Validation: the twin replaying each bag's commands, held-out segments</h2>"
        "<p>NRMSE = RMS error over the measured signal's 1-99 % range.</p><table><tr><th>bag</th>"
        "<th>segments</th><th>driving speed</th><th>driven speed</th><th>load-cell force</th>"
        "<th>measured slip</th></tr>" + vrows + "</table>",
    ]
    for title, src in figs:
        parts.append(f"<h2>{html.escape(title)}</h2><img src='{src}'>")
    parts.append("</body></html>")
    path.write_text("\n".join(parts), encoding="utf-8")
