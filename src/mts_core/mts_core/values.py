"""Checks of values that every layer shares, in a module that imports nothing heavy (the nodes'
input gates import it at start-up)."""

from __future__ import annotations

import math


def finite(*values: float) -> bool:
    """True when every value is a finite float (NaN and inf are sensor faults): the one check,
    used by the controller (mts_core.control.controller) and the nodes' input gates
    (mts_nodes.framework.inputs)."""
    for v in values:  # a loop, not all(<generator>): it runs several times a sample
        if not math.isfinite(v):
            return False
    return True
