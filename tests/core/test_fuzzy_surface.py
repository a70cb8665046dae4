"""The output surface of a shipped rule base (mts_core.fuzzy.surface, the paper's Fig. 12):
the numbers, the figure, and the refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mts_core.data import data_file
from mts_core.fuzzy import evaluator, load_rule_base
from mts_core.fuzzy.surface import plot_surface, surface


@pytest.mark.parametrize(
    ("rb", "x", "y", "held"), [("fuzzy2", "e", "a", []), ("fuzzy4", "e", "ed", ["a", "ad"])]
)
def test_the_surface_is_odd_in_the_error_and_grows_with_it(rb: str, x: str, y: str, held: list[str]) -> None:
    """Along the error axis at zero rate the output rises from its negative to its positive
    bound through 0 (a faster sheet is slowed, a slower one sped up): a rule base with a
    sign flipped or a rule lost would break one of these."""
    model = load_rule_base(data_file(f"{rb}.yaml"))
    s = surface(model, evaluator(model, "skfuzzy", None).evaluate, x, y, 21)
    assert s.z.shape == (21, 21) and s.held == held and (s.x_name, s.y_name) == (x, y)
    mid = s.z[10]
    assert abs(mid[10]) < 1e-12
    assert np.all(np.diff(mid) >= -1e-12) and mid[0] < -0.01 and mid[-1] > 0.01
    np.testing.assert_allclose(mid, -mid[::-1], atol=1e-12)


def test_a_name_that_is_no_input_or_a_grid_of_one_is_refused(tmp_path: Path) -> None:
    model = load_rule_base(data_file("fuzzy2.yaml"))
    ev = evaluator(model, "skfuzzy", None).evaluate
    with pytest.raises(ValueError, match=r"'v' is not an input of .* \(e, a\)"):
        surface(model, ev, "v", "a")
    with pytest.raises(ValueError, match="at least 2 points"):
        surface(model, ev, "e", "a", grid=1)


def test_the_figure_is_written(tmp_path: Path) -> None:
    model = load_rule_base(data_file("fuzzy4.yaml"))
    out = tmp_path / "fig12.png"
    plot_surface(model, surface(model, evaluator(model, "skfuzzy", None).evaluate, "e", "ed", 11), out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
