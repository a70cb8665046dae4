"""Each package owns the data its code reads by default and finds it one way (mts_core.data).

The core never names the bringup package: a copied (non-symlink) install or a wheel of
mts_core alone has every file its defaults need.
"""

from __future__ import annotations

import re

import pytest
from mts_core.control import Controller, ControllerConfig, SlipMap
from mts_core.data import data_dir, data_file, package_data
from mts_core.devices.load_cell import load_calibration
from mts_core.fuzzy import load_rule_base
from mts_core.plant import load_plant_config

from tests.graph import WS


def test_the_core_ships_the_plant_the_rule_bases_and_the_slip_map() -> None:
    assert load_plant_config(data_file("plant.yaml")).profile in ("ideal", "testbed")
    for name in ("fuzzy2.yaml", "fuzzy4.yaml"):
        assert load_rule_base(data_file(name)).rules
    assert SlipMap.load(data_file("slip_map.csv")).forces
    assert data_dir() == data_file("plant.yaml").parent


def test_the_controllers_default_rule_bases_are_the_cores_own() -> None:
    for law in ("fuzzy2", "fuzzy4", "slipmap"):
        Controller(ControllerConfig(controller=law))  # rule_base_dir '' = mts_core's data


def test_the_nodes_ship_the_load_cell_calibration() -> None:
    assert set(load_calibration(package_data("mts_nodes", "load_cells.yaml"))) == {"left", "right"}


def test_a_missing_data_file_names_the_package_the_file_and_the_directory() -> None:
    with pytest.raises(
        FileNotFoundError, match=r"mts_core ships no data file 'nope\.yaml' \(looked in .*data\)"
    ):
        data_file("nope.yaml")


def test_no_file_of_the_core_names_the_bringup_package() -> None:
    core = WS / "src" / "mts_core"
    named = [
        str(p.relative_to(WS))
        for p in sorted(core.rglob("*"))
        if p.is_file() and p.suffix in (".py", ".yaml", ".csv", ".xml", ".cfg")
        and re.search(r"mts_bringup", p.read_text(encoding="utf-8", errors="replace"))
    ]  # fmt: skip
    assert not named, f"the core names mts_bringup in {named}"
