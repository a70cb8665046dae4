"""The plant's compiled sample step (mts_core.plant.kernel, numba) against its reference, the
same source run by the interpreter: every device sample and every field of the truth equal,
bit for bit (the flexible sheet's too: its step no longer calls LAPACK), over runs
that reach each sub-step (the nip with a sheet, the rollers without,
the feeder, coasting to a stop on the guide, coils off, detent, run-out and the adjuster's
spring, lost steps, a downstream force, a normal force change, the flexible sheet)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import textwrap

import pytest
from mts_core.plant import Plant, load_plant_config
from mts_core.plant import kernel as K

needs_numba = pytest.mark.skipif(K.compiled() is K.REFERENCE, reason=f"numba unavailable: {K.NUMBA_ERROR}")

CASES = {
    "ideal rigid": {},
    "ideal coulomb nip": {"contact.law": "coulomb"},
    "testbed rigid": {"profile": "testbed"},
    "testbed flexible": {"profile": "testbed", "sheet.model": "flexible"},
    "testbed detent, low force": {
        "profile": "testbed",
        "testbed.detent_torque": 0.004,
        "contact.normal_force": 0.1,
    },
}


def _run(overrides: dict[str, object], backend: str, samples: int = 3200) -> list[tuple[object, ...]]:
    plant = Plant(load_plant_config(None, overrides), seed=5, backend=backend)
    assert plant.backend == backend
    plant.feed_sheet()
    rows = []
    for i in range(samples):
        if i < 10:
            rate = 0.0
        elif i < 1800:
            rate = 3000.0
        elif i < 1900:
            rate = 60000.0  # far beyond the pull-out: the rotor slips, steps are lost
        else:
            rate = 4500.0
        force = 0.02 if 900 <= i < 1000 else 0.0
        s = plant.step(rate, i < 3000, 0.002, load_torque=0.001 if i % 97 == 0 else 0.0, sheet_force=force)
        if i == 1200:
            plant.set_normal_force(0.5)
        rows.append(
            (s.t, s.encoder_counts, s.load_cells, s.load_cell_t, s.line_edges, dataclasses.astuple(s.truth))
        )
    return rows


@needs_numba
@pytest.mark.parametrize("case", list(CASES))
def test_the_compiled_step_is_the_reference(case: str) -> None:
    samples = 1200 if "flexible" in case else 3200
    ref = _run(CASES[case], "python", samples)
    got = _run(CASES[case], "numba", samples)
    assert len(got) == len(ref)
    for i, (a, b) in enumerate(zip(got, ref, strict=True)):
        assert a == b, f"{case}: sample {i} differs:\n compiled  {a}\n reference {b}"
    truth = [r[5] for r in ref]
    assert any(t[1] for t in truth), "the sheet was in the nip"
    if "flexible" not in case:
        assert not truth[-1][1], "and left it"
        assert ref[-1][5][15] > 0, "steps were lost at 60000 microsteps/s"


def test_the_backend_is_chosen_by_name_and_refused_when_unknown(monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = load_plant_config(None)
    assert Plant(cfg, backend="python").backend == "python"
    monkeypatch.setenv("MTS_PLANT_BACKEND", "python")
    assert Plant(cfg).backend == "python"
    with pytest.raises(ValueError, match="plant backend 'fast' must be one of auto, numba, python"):
        Plant(cfg, backend="fast")


def test_without_numba_the_plant_runs_its_reference_and_numba_is_refused_naming_why() -> None:
    probe = textwrap.dedent("""
        import sys
        sys.modules["numba"] = None  # import numba fails as where it is not installed
        from mts_core.plant import Plant, load_plant_config
        cfg = load_plant_config(None)
        p = Plant(cfg)
        p.feed_sheet()
        for _ in range(50):
            p.step(3000.0, True, 0.002)
        print(p.backend, p.s > 0.0 or p.s < 0.0)
        try:
            Plant(cfg, backend="numba")
        except ValueError as e:
            print(e)
    """)
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True
    )
    lines = out.stdout.strip().splitlines()
    assert lines[0] == "python True", out.stdout + out.stderr
    assert lines[1].startswith("plant backend 'numba' unavailable: ModuleNotFoundError"), lines
