"""Checks of values that every layer shares, in a module that imports nothing heavy (the nodes'
input gates import it at start-up)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any


def finite(*values: float) -> bool:
    """True when every value is a finite float (NaN and inf are sensor faults): the one check,
    used by the controller (mts_core.control.controller) and the nodes' input gates
    (mts_nodes.framework.inputs)."""
    for v in values:  # a loop, not all(<generator>): it runs several times a sample
        if not math.isfinite(v):
            return False
    return True


def frozen_reduce(obj: Any) -> tuple[Any, tuple[Any, ...]]:
    """``(class, field values)``: the ``__reduce__`` of a dataclass built from its fields, in a
    module mts_core.compiled compiles. mypyc's own pickling and copying set the attributes one
    by one afterwards, which a frozen class refuses (FrozenInstanceError), and call a written-out
    ``__init__`` without its arguments (the plant's sample); this builds it anew from its
    fields, compiled or not."""
    return type(obj), tuple(getattr(obj, f.name) for f in dataclasses.fields(obj))
