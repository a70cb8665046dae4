"""Messages filled from the core's dataclasses that mirror them.

The core returns a dataclass per message (``PlantTruth``, ``SlipSample``, ``ControlStep``)
whose fields carry the message's names. ``Mirror(MsgType)`` copies such a value into a new
message, every field but the header, each value converted to the field's type: the core's
numbers may be numpy scalars or ints where the message wants a float, which rclpy refuses.
A field the dataclass lacks is an AttributeError at the first message, naming the field.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

_CONVERT: dict[str, Callable[[Any], Any]] = {
    "string": str,
    "double": float,
    "float": float,
    "boolean": bool,
    "int32": int,
    "uint32": int,
    "int64": int,
    "uint64": int,
    "sequence<string>": lambda v: [str(x) for x in v],
    "sequence<double>": lambda v: [float(x) for x in v],
}


class Mirror:
    """Fills ``msg_type`` messages from a dataclass with the same field names (header excepted)."""

    def __init__(self, msg_type: Any, exclude: tuple[str, ...] = ("header",)) -> None:
        self.msg_type = msg_type
        self.fields: dict[str, Callable[[Any], Any]] = {}
        for name, kind in msg_type.get_fields_and_field_types().items():
            if name in exclude:
                continue
            if kind not in _CONVERT:
                raise TypeError(f"{msg_type.__name__}.{name}: no conversion for field type {kind!r}")
            self.fields[name] = _CONVERT[kind]

    def fill(self, msg: Any, source: Any) -> Any:
        """``msg`` with every mirrored field set from ``source``'s attribute of the same name."""
        for name, convert in self.fields.items():
            setattr(msg, name, convert(getattr(source, name)))
        return msg

    def __call__(self, source: Any, stamp: Any) -> Any:
        """A new message stamped ``stamp``, filled from ``source``."""
        msg = self.msg_type()
        msg.header.stamp = stamp
        return self.fill(msg, source)
