"""An experiment's result key (mts_core.experiment.Experiment.key) covers every file its law
reads: a stored result is reused only while its inputs are unchanged. The slip-map law's map
was read by the run but not hashed, so an edited slip_map.csv reused results of the old one."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from mts_core.control.laws import LAWS
from mts_core.data import data_dir
from mts_core.experiment import Experiment


@pytest.mark.parametrize(
    ("controller", "file_param", "name"),
    [("fuzzy2", "fuzzy2_file", "fuzzy2.yaml"), ("fuzzy4", "fuzzy4_file", "fuzzy4.yaml"),
     ("slipmap", "slip_map_file", "slip_map.csv")],
)  # fmt: skip
def test_the_key_changes_with_the_file_the_law_reads(
    tmp_path: Path, controller: str, file_param: str, name: str
) -> None:
    f = tmp_path / name
    shutil.copy(data_dir() / name, f)
    value = str(f) if file_param == "slip_map_file" else name
    exp = Experiment(
        controller=controller, controller_params=(("rule_base_dir", str(tmp_path)), (file_param, value))
    )
    before = exp.key()
    assert exp.key() == before  # the same inputs, the same key
    f.write_text(f.read_text() + "\n# edited\n")
    assert exp.key() != before, f"{controller}: an edit of {name} kept the key"


def test_every_law_names_the_files_it_reads() -> None:
    from mts_core.control import ControllerConfig
    from mts_core.control.config import law_files

    for name in LAWS:
        for slip_feedforward in (False, True):
            cfg = ControllerConfig(controller=name, slip_feedforward=slip_feedforward)
            files = law_files(cfg)
            assert all(f.is_file() for f in files), f"{name}: {files}"
            assert any(f.name == "slip_map.csv" for f in files) == (slip_feedforward or name == "slipmap")
