"""Self-describing configuration fields: a dataclass field that carries its unit, its range
and its meaning, so that whatever exposes the setting (a node's parameter table, a report)
is generated from the one place the setting is defined, default included.

    jerk_psd: float = setting(0.03, "Kalman process noise (white-jerk spectral density)",
                              unit="m^2/s^5", lo=1e-9, hi=1e6)

:func:`described` reads them back (``mts_nodes.framework.params.params_of`` turns them into
ROS parameters). The range is the one a user may set; the dataclass's own checks (in
``__post_init__``) stay the model's limits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import MISSING, Field, dataclass, field, fields
from typing import Any


def setting(
    default: Any,
    doc: str,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    choices: Sequence[str] | None = None,
) -> Any:
    """A dataclass field with ``default`` that describes itself (SI ``unit``, ``doc``, the
    range ``lo`` .. ``hi`` or the ``choices``)."""
    return field(
        default=default,
        metadata={
            "doc": doc,
            "unit": unit,
            "lo": lo,
            "hi": hi,
            "choices": tuple(choices) if choices else None,
        },
    )


@dataclass(frozen=True)
class Described:
    """One setting as its field describes it; ``description`` is "unit, doc" (doc alone
    for a dimensionless setting)."""

    name: str
    default: Any
    description: str
    unit: str
    lo: float | None
    hi: float | None
    choices: tuple[str, ...] | None

    def check(self, value: Any) -> Any:
        """``value`` as this setting takes it (of the default's type; an integer for a real
        setting becomes a float), or ValueError naming the setting and its limit."""
        kind = type(self.default)
        if kind is bool:
            if not isinstance(value, bool):
                raise ValueError(f"{self.name} must be true or false, got {value!r}")
            return value
        if kind in (int, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{self.name} must be a number, got {value!r}")
            if kind is int and not isinstance(value, int):
                raise ValueError(f"{self.name} must be an integer, got {value!r}")
            value = kind(value)
            if not math.isfinite(value):
                raise ValueError(f"{self.name} must be finite, got {value}")
            if self.lo is not None and value < self.lo:
                raise ValueError(f"{self.name} = {value} is below its limit {self.lo}")
            if self.hi is not None and value > self.hi:
                raise ValueError(f"{self.name} = {value} is above its limit {self.hi}")
            return value
        if not isinstance(value, str):
            value = str(value)
        if self.choices is not None and value not in self.choices:
            raise ValueError(f"{self.name} must be one of {', '.join(self.choices)}, got {value!r}")
        return value


def described(cls: type, names: Sequence[str]) -> list[Described]:
    """The settings ``names`` of dataclass ``cls``, in that order; ValueError naming a field
    that is not one of its settings (no such field, or one made without :func:`setting`)."""
    by_name: dict[str, Field[Any]] = {f.name: f for f in fields(cls)}
    out = []
    for name in names:
        f = by_name.get(name)
        if f is None or "doc" not in f.metadata or f.default is MISSING:
            raise ValueError(
                f"{cls.__name__}.{name} is not a described setting (dataclasses field with setting())"
            )
        md = f.metadata
        description = f"{md['unit']}, {md['doc']}" if md["unit"] else md["doc"]
        out.append(Described(name, f.default, description, md["unit"], md["lo"], md["hi"], md["choices"]))
    return out
