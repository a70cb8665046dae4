"""One envelope point through the core loop, as `mts envelope` runs it: fuzzy4 on the test-bed
with the fused estimate, the paper's settings under the ones a test gives (the fused
estimate's defaults do not apply: a test names what it varies)."""

from __future__ import annotations

from typing import Any

from mts_core.control.config import paper_settings
from mts_core.experiment import Experiment, run_experiment


def fuzzy4_fused(force: float, speed: float, **settings: Any) -> tuple[float, float]:
    """(steady RMS %, whole-sheet RMS %) of the TRUE sheet speed at ``force`` N and ``speed``
    m/s, seed 0, with the controller ``settings`` over the paper's."""
    m = run_experiment(
        Experiment(
            controller="fuzzy4", profile="testbed", estimator="fused", normal_force=force, target=speed,
            controller_params=tuple(sorted({**paper_settings(), **settings}.items())),
        )
    )  # fmt: skip
    return float(m["true_steady_rms_pct"]), float(m["true_whole_rms_pct"])
