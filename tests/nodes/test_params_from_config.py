"""A node's parameters of a core config's settings are generated from the config's fields
(mts_core.fields, mts_nodes.framework.params_of): default, range and description are the
config's, and a node exposes every setting it lists."""

from __future__ import annotations

from mts_core.control import ControllerConfig
from mts_core.estimation.estimator import EstimatorConfig
from mts_core.fields import described


def test_the_nodes_parameters_are_the_configs_settings() -> None:
    """The estimator's and the controller's parameters of a config's setting carry its
    default, range and description, and each node exposes every setting it lists."""
    import mts_nodes.fuzzy_controller as fc
    import mts_nodes.line_velocity_estimator as lve

    for module, cls, names in (
        (fc, ControllerConfig, fc.CONFIG_PARAMS),
        (lve, EstimatorConfig, lve.FILTER_FIELDS),
    ):
        params = {p.name: p for p in module.PARAMS}
        for d in described(cls, names):
            p = params[d.name]
            assert (p.default, p.description, p.lo, p.hi) == (d.default, d.description, d.lo, d.hi), d.name
    assert {p.name: p.safer for p in fc.PARAMS if p.safer} == fc.SAFER
