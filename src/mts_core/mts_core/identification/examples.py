"""Example hidden rigs: test-bed plants that differ from the shipped one by 20-60 % in the
creep law, each roller's run-out (amplitude and phase), the adjuster stiffness and the driven
shaft's drag. The identification's checks record them and fit the recording without being
told any of this (tests/core/test_identification.py, benchmarks/bench_identify.py)."""

from __future__ import annotations

from typing import Any

HIDDEN_RIGS: dict[str, dict[str, Any]] = {
    # creep 1.4x stiffer and exponent +30 %, driving run-out 1.5x, driven 0.7x, adjuster 0.6x,
    # driven drag 1.4x
    "H1": {"contact.creep_coefficient": 0.868, "contact.creep_exponent": 0.65,
           "rollers.bearing_torque_driven": 1.02e-4, "rollers.bearing_viscous_driven": 1.4e-5,
           "testbed.runout_driving": 57e-6, "testbed.runout_driven": 26.6e-6,
           "testbed.runout_phase_driving": 1.0, "testbed.runout_phase_driven": -1.5,
           "testbed.adjuster_stiffness": 600.0},
    # creep 0.7x, exponent +40 %, driving run-out 0.6x, driven 1.4x, adjuster 1.4x, driven drag
    # 0.75x (a lighter encoder on both shafts)
    "H2": {"contact.creep_coefficient": 0.434, "contact.creep_exponent": 0.70,
           "rollers.bearing_torque_driven": 0.35e-4, "rollers.bearing_viscous_driven": 0.75e-5,
           "testbed.encoder_torque": 1.0e-4, "testbed.runout_driving": 22.8e-6, "testbed.runout_driven": 53.2e-6,
           "testbed.runout_phase_driving": 2.5, "testbed.runout_phase_driven": 0.5,
           "testbed.adjuster_stiffness": 1400.0},
    # creep 1.25x, exponent -30 %, both run-outs 1.3x, adjuster 1.25x, driven Coulomb drag 1.6x
    # with its viscous part 0.6x
    "H3": {"contact.creep_coefficient": 0.775, "contact.creep_exponent": 0.35,
           "rollers.bearing_torque_driven": 1.38e-4, "rollers.bearing_viscous_driven": 0.6e-5,
           "testbed.runout_driving": 49.4e-6, "testbed.runout_driven": 49.4e-6,
           "testbed.runout_phase_driving": -2.0, "testbed.runout_phase_driven": 3.0,
           "testbed.adjuster_stiffness": 1250.0},
}  # fmt: skip
