"""--plant FILE and --set SECTION.NAME=VALUE on the experiment verbs: the plant a run
simulates, the same in both engines, recorded in its directory; the profile they imply."""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import pytest
from mts_bringup.cli.options import add_plant_options, parse_args
from mts_core.plant import load_plant_config

from tests.graph import CORE_DATA
from tests.graph import mts as mts_cli

WS = Path(__file__).resolve().parents[2]
SOFT = "contact:\n  creep_coefficient: 0.31\n"  # half the shipped nip's creep stiffness
ONE = ["sweep", "--forces", "0.7", "--speeds", "0.06", "--sim-seconds", "0.5", "--workers", "1"]


def mts(*args: str, timeout: float = 300):
    return mts_cli(*args, timeout=timeout, cwd=WS)


def row(out: Path) -> dict[str, str]:
    (r,) = list(csv.DictReader(open(out / "results.csv")))
    return r


@pytest.mark.parametrize(
    "argv, profile",
    [
        ([], "testbed"),  # the verb's default
        (["--plant", "{twin}"], "ideal"),  # the file's own
        (["--plant", "{twin}", "--profile", "testbed"], "testbed"),  # --profile wins
        (["--set", "profile=ideal"], "ideal"),
        (["--plant", "{twin}", "--set", "profile=testbed"], "testbed"),
        (["--profile", "ideal", "--set", "profile=testbed"], "ideal"),
    ],
)
def test_the_profile_is_the_options_then_the_plants_then_the_verbs(tmp_path: Path, argv, profile) -> None:
    twin = tmp_path / "twin.yaml"
    twin.write_text("profile: ideal\ncontact:\n  creep_coefficient: 0.5\n")
    p = argparse.ArgumentParser(prog="mts x")
    add_plant_options(p, "profile", default="testbed")
    ns = parse_args(p, [a.format(twin=twin) for a in argv])
    assert ns.profile == ns.plant.config.profile == profile
    assert ns.plant.config.contact.creep_coefficient == (0.5 if "--plant" in argv else 0.62)


def test_a_plant_files_force_and_model_are_the_runs_to_set_and_said_so(tmp_path: Path, capsys) -> None:
    from mts_bringup.cli.options import add_run_arguments
    from mts_bringup.experiments.options import print_plant_notes

    twin = tmp_path / "twin.yaml"
    twin.write_text("contact:\n  normal_force: 0.5\nsheet:\n  grammage: 0.1\n")
    p = argparse.ArgumentParser(prog="mts x")
    add_run_arguments(p)
    add_plant_options(p, "profile")
    print_plant_notes("x", parse_args(p, ["--plant", str(twin), "--force", "0.3", "--model", "flexible"]))
    # the file's force differs from --force; the file does not name the sheet model
    assert (
        capsys.readouterr().out
        == f"mts x: note: {twin} sets contact.normal_force = 0.5; the runs use 0.3 (--force)\n"
    )


def test_plant_and_set_change_a_core_run_and_are_recorded(tmp_path: Path) -> None:
    """A nip half as stiff in creep slips about twice as much; --set on the shipped file and
    a file saying the same give the same run; each run directory holds the plant it read."""
    soft = tmp_path / "soft.yaml"
    soft.write_text(SOFT)
    outs = {k: tmp_path / k for k in ("shipped", "plant", "set")}
    for name, extra in (("shipped", []), ("plant", ["--plant", str(soft)]),
                        ("set", ["--set", "contact.creep_coefficient=0.31"])):  # fmt: skip
        r = mts(*ONE, *extra, "--out", str(outs[name]))
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    base, plant, by_set = (float(row(outs[k])["true_slip_mps"]) for k in ("shipped", "plant", "set"))
    assert plant == pytest.approx(by_set, abs=1e-12)
    assert 1.7 < plant / base < 2.2, (base, plant)
    assert (outs["shipped"] / "plant.yaml").read_bytes() == (CORE_DATA / "plant.yaml").read_bytes()
    assert (outs["plant"] / "plant.yaml").read_text() == SOFT
    recorded = outs["set"] / "plant.yaml"
    assert "--set contact.creep_coefficient=0.31" in recorded.read_text()
    assert load_plant_config(recorded) == load_plant_config(CORE_DATA / "plant.yaml").with_overrides(
        {"contact.creep_coefficient": 0.31}
    )


@pytest.mark.graph
def test_a_graph_run_simulates_the_given_plant_and_records_it(tmp_path: Path) -> None:
    """The same condition on --plant's file through the lockstep graph and the core: the
    plant's true slip agrees within 1e-6 m/s, and the graph run's directory holds the file."""
    soft = tmp_path / "soft.yaml"
    soft.write_text(SOFT)
    slip = {}
    for engine in ("core", "graph"):
        out = tmp_path / engine
        r = mts(*ONE, "--plant", str(soft), "--engine", engine, "--out", str(out))
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
        slip[engine] = float(row(out)["true_slip_mps"])
        assert (out / "plant.yaml").read_text() == SOFT
    assert slip["graph"] == pytest.approx(slip["core"], abs=1e-6)
    logs = (tmp_path / "graph" / "runs").glob("*/logs.txt")
    assert any(f"config {tmp_path / 'graph' / 'plant.yaml'}" in f.read_text() for f in logs)


def test_robust_draws_the_plants_uncertain_parameters(tmp_path: Path) -> None:
    twin = tmp_path / "twin.yaml"
    twin.write_text(
        "contact:\n  creep_coefficient: 0.58\nuncertainty:\n  contact.creep_coefficient: [0.55, 0.61]\n"
    )
    r = mts("robust", "--controller", "pi", "--samples", "3", "--seconds", "1", "--workers", "1",
            "--plant", str(twin), "--out", str(tmp_path / "out"))  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "also draws contact.creep_coefficient" in r.stdout
    rows = list(csv.DictReader(open(tmp_path / "out" / "results.csv")))
    creep = [float(x["contact.creep_coefficient"]) for x in rows]
    assert len(set(creep)) == 3 and all(0.50 < c < 0.66 for c in creep), creep
    assert (tmp_path / "out" / "plant.yaml").read_text() == twin.read_text()


def test_set_estimator_and_controller_settings_change_a_core_run_and_are_recorded(tmp_path: Path) -> None:
    """--set estimator.count_window=0.1 (the paper's window is 0.5 s) makes fuzzy2 converge on
    the test-bed's counted lines (about 10 % -> 0.34 % steady RMS); the settings are written
    into the run directory and every sample's run_hash changes with them."""
    base = ["robust", "--controller", "fuzzy2", "--samples", "1", "--profile", "testbed", "--workers", "1"]
    outs = {k: tmp_path / k for k in ("paper", "short")}
    r = mts(*base, "--out", str(outs["paper"]))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    r = mts(*base, "--set", "estimator.count_window=0.1", "--set", "controller.runout_feedforward=false",
            "--out", str(outs["short"]))  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    paper, short = row(outs["paper"]), row(outs["short"])
    assert float(paper["true_steady_rms_pct"]) > 2.0
    assert float(short["true_steady_rms_pct"]) < 1.0
    assert paper["run_hash"] != short["run_hash"]
    assert not (outs["paper"] / "settings.yaml").exists()
    text = (outs["short"] / "settings.yaml").read_text()
    assert "count_window: 0.1" in text and "runout_feedforward: false" in text


def test_an_estimator_setting_no_method_of_the_run_reads_is_said(capsys: pytest.CaptureFixture[str]) -> None:
    from mts_bringup.cli.options import add_estimator_option

    p = argparse.ArgumentParser(prog="mts x")
    add_plant_options(p, "profile")
    add_estimator_option(p)
    parse_args(p, ["--profile", "testbed", "--set", "estimator.rate_angle=0.2"])
    assert (
        "--set estimator.rate_angle is the fused method's; the runs use counting" in capsys.readouterr().out
    )
    parse_args(p, ["--profile", "testbed", "--estimator", "fused", "--set", "estimator.rate_angle=0.2",
                   "--set", "estimator.count_window=0.2"])  # fmt: skip
    assert "note" not in capsys.readouterr().out  # fused reads both (its slow channel counts lines)


def test_a_number_yaml_1_1_reads_as_text_is_a_number_to_set() -> None:
    """--set estimator.scale_walk=1e-5 (YAML 1.1 needs a dot for a float: '1e-5' is text to
    it) is the number, for the laws' settings as for the plant's; a word is still refused,
    naming the setting."""
    from mts_bringup.experiments.options import law_settings, parse_plant_set

    assert parse_plant_set(["estimator.scale_walk=1e-5", "contact.creep_coefficient=2.5e3"]) == {
        "estimator.scale_walk": 1e-5,
        "contact.creep_coefficient": 2500.0,
    }
    est, ctl = law_settings(["estimator.scale_walk=1e-5", "controller.runout_gain=2e-1"])
    assert est == {"scale_walk": 1e-5} and ctl == {"runout_gain": 0.2}
    with pytest.raises(ValueError, match="scale_walk must be a number, got 'fast'"):
        law_settings(["estimator.scale_walk=fast"])
    with pytest.raises(ValueError, match="scale_walk must be finite"):
        law_settings(["estimator.scale_walk=nan"])
