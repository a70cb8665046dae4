"""ROS messages to YAML and CSV text, and YAML values into messages, as ros2cli prints and
reads them (``ros2 topic echo`` / ``pub``, ``ros2 service call``).

Field order is the message definition's; arrays, sequences and strings longer than
``truncate_length`` are cut and end in '...'; ``no_arr`` / ``no_str`` replace array and string
fields by a short description of their type and length.
"""

from __future__ import annotations

import array
import importlib
import sys
from collections import OrderedDict
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
import yaml
from rosidl_parser import definition as idl

from mts_bringup.graph.params import number_text

DEFAULT_TRUNCATE_LENGTH = 128


def _type_label(t: Any) -> str:
    if isinstance(t, idl.BasicType):
        return str(t.typename)
    if isinstance(t, idl.AbstractString):
        return "string"
    if isinstance(t, idl.AbstractWString):
        return "wstring"
    if isinstance(t, idl.NamespacedType):
        return "/".join(t.namespaced_name())
    return "unknown"


def _array_summary(value: Any, t: Any) -> str:
    label = _type_label(t.value_type)
    if isinstance(t, idl.Array):
        return f"<array type: {label}[{t.size}]>"
    if isinstance(t, idl.BoundedSequence):
        return f"<sequence type: {label}[{t.maximum_size}], length: {len(value)}>"
    return f"<sequence type: {label}, length: {len(value)}>"


def fields(msg: Any) -> list[tuple[str, Any]]:
    """(field name, rosidl_parser type) of a message, in definition order."""
    return list(zip(msg.get_fields_and_field_types().keys(), msg.SLOT_TYPES, strict=True))


def _value(v: Any, t: Any, trunc: int | None, no_arr: bool, no_str: bool) -> Any:
    if isinstance(v, bytes):
        text = "".join(chr(c) for c in v[: trunc if trunc is not None else len(v)])
        return text + "..." if trunc is not None and len(v) > trunc else text
    if isinstance(v, str):
        if no_str:
            return f"<string length: <{len(v)}>>"
        return v[:trunc] + "..." if trunc is not None and len(v) > trunc else v
    if isinstance(v, (list, tuple, array.array, np.ndarray)):
        if no_arr and t is not None:
            return _array_summary(v, t)
        items = list(v)
        cut = trunc is not None and len(items) > trunc
        if cut:
            items = items[:trunc]
        out = [_value(x, None, trunc, no_arr, no_str) for x in items] + (["..."] if cut else [])
        return tuple(out) if isinstance(v, tuple) else out
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (bool, int, float)):
        return v
    return to_ordereddict(v, truncate_length=trunc, no_arr=no_arr, no_str=no_str)


def to_ordereddict(
    msg: Any, *, truncate_length: int | None = None, no_arr: bool = False, no_str: bool = False
) -> OrderedDict[str, Any]:
    """A message as an ordered mapping of plain Python values (nested messages as mappings)."""
    return OrderedDict(
        (name, _value(getattr(msg, name), t, truncate_length, no_arr, no_str)) for name, t in fields(msg)
    )


class _Dumper(yaml.SafeDumper):
    pass


def _represent_ordered(dumper: yaml.SafeDumper, data: OrderedDict[str, Any]) -> yaml.MappingNode:
    return dumper.represent_mapping("tag:yaml.org,2002:map", data.items())


_Dumper.add_representer(OrderedDict, _represent_ordered)
_Dumper.add_representer(tuple, lambda d, data: d.represent_list(list(data)))


def to_yaml(
    msg: Any,
    *,
    truncate_length: int | None = None,
    no_arr: bool = False,
    no_str: bool = False,
    flow_style: bool = False,
) -> str:
    """A message as one YAML document (block style unless ``flow_style``), ending in a newline."""
    data = to_ordereddict(msg, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)
    return yaml.dump(
        data, Dumper=_Dumper, allow_unicode=True, width=sys.maxsize, default_flow_style=flow_style
    )


def to_csv(
    msg: Any, *, truncate_length: int | None = None, no_arr: bool = False, no_str: bool = False
) -> str:
    """Every leaf value of a message, depth first, joined by commas."""

    def text(v: Any, t: Any = None) -> str:
        if isinstance(v, (list, tuple, array.array, np.ndarray)):
            if no_arr and t is not None:
                return _array_summary(v, t)
            parts = []
            for i, x in enumerate(v):
                if truncate_length is not None and i >= truncate_length:
                    parts.append("...")
                    break
                parts.append(text(x))
            return ",".join(parts)
        if isinstance(v, (bool, bytes, float, int, str, np.generic)):
            if no_str and isinstance(v, str):
                return f"<string length: <{len(v)}>>"
            if truncate_length is not None and isinstance(v, bytes) and len(v) > truncate_length:
                v = v[:truncate_length] + b"..."
            elif truncate_length is not None and isinstance(v, str) and len(v) > truncate_length:
                v = v[:truncate_length] + "..."
            return str(v)
        return to_csv(v, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)

    return ",".join(text(getattr(msg, name), t) for name, t in fields(msg))


_INT_RANGES = {
    "int8": (-(2**7), 2**7 - 1), "uint8": (0, 2**8 - 1), "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1), "int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1), "uint64": (0, 2**64 - 1), "octet": (0, 255), "char": (0, 255),
}  # fmt: skip


def _primitive(value: Any, t: Any, full: str) -> Any:
    """A YAML scalar checked against a primitive field type (and converted: int -> float)."""
    label = _type_label(t)
    if isinstance(t, (idl.AbstractString, idl.AbstractWString)):
        if not isinstance(value, str):
            raise ValueError(f"field '{full}' ({label}): expected a string, got {value!r}")
        return value
    name = str(getattr(t, "typename", ""))
    if name == "boolean":
        if not isinstance(value, bool):
            raise ValueError(f"field '{full}' (bool): expected true or false, got {value!r}")
        return value
    if name in ("float", "double", "long double"):
        if isinstance(value, str):  # 6e-2, 1e308: YAML 1.1 text, a number as ros2cli reads it
            value = number_text(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"field '{full}' ({label}): expected a number, got {value!r}")
        return float(value)
    if name in _INT_RANGES:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"field '{full}' ({label}): expected an integer, got {value!r}")
        lo, hi = _INT_RANGES[name]
        if not lo <= value <= hi:
            raise ValueError(f"field '{full}' ({label}): {value} is outside {lo}..{hi}")
        return value
    return value


def _class_of(t: Any) -> Any:
    *ns, name = t.namespaced_name()
    return getattr(importlib.import_module(".".join(ns)), name)


def _is_header(cls: type) -> bool:
    return cls.__module__.startswith("std_msgs.msg") and cls.__name__ == "Header"


def _is_time(cls: type) -> bool:
    return cls.__module__.startswith("builtin_interfaces.msg") and cls.__name__ == "Time"


def set_fields(
    msg: Any, values: Any, *, expand_header_auto: bool = False, expand_time_now: bool = False, path: str = ""
) -> list[Callable[[Any], None]]:
    """Fill ``msg`` from a mapping (parsed YAML): field name -> value, nested mappings for
    nested messages, lists for arrays. Integers are accepted for float fields. With
    ``expand_header_auto`` a Header given as 'auto', with ``expand_time_now`` a Time given as
    'now', is left for the caller: the returned setters stamp them (call each with a
    builtin_interfaces/Time). Raises ValueError naming the field for an unknown field or a value
    of the wrong type."""
    stampers: list[Callable[[Any], None]] = []
    if values is None:
        return stampers
    if not isinstance(values, dict):
        where = f"field '{path}'" if path else "the message"
        raise ValueError(f"{where}: expected a mapping of field names to values, got {values!r}")
    types = dict(fields(msg))
    for name, value in values.items():
        full = f"{path}.{name}" if path else str(name)
        if name not in types:
            known = ", ".join(types) or "none"
            raise ValueError(f"{type(msg).__name__} has no field '{full}' (fields: {known})")
        t = types[name]
        current = getattr(msg, name)
        try:
            if isinstance(t, idl.NamespacedType):
                cls = _class_of(t)
                if expand_header_auto and value == "auto" and _is_header(cls):
                    stampers.append(partial(setattr, current, "stamp"))
                    continue
                if expand_time_now and value == "now" and _is_time(cls):
                    stampers.append(partial(setattr, msg, name))
                    continue
                sub = cls()
                stampers += set_fields(
                    sub,
                    value,
                    expand_header_auto=expand_header_auto,
                    expand_time_now=expand_time_now,
                    path=full,
                )
                setattr(msg, name, sub)
            elif isinstance(t, idl.AbstractNestedType):
                if not isinstance(value, list):
                    raise ValueError(f"field '{full}': expected a list, got {value!r}")
                if isinstance(t.value_type, idl.NamespacedType):
                    cls = _class_of(t.value_type)
                    items = []
                    for i, v in enumerate(value):
                        sub = cls()
                        stampers += set_fields(
                            sub, v, expand_header_auto=expand_header_auto, expand_time_now=expand_time_now,
                            path=f"{full}[{i}]",
                        )  # fmt: skip
                        items.append(sub)
                    setattr(msg, name, items)
                else:
                    items = [_primitive(v, t.value_type, f"{full}[{i}]") for i, v in enumerate(value)]
                    if isinstance(current, array.array):
                        setattr(msg, name, array.array(current.typecode, items))
                    elif isinstance(current, np.ndarray):
                        setattr(msg, name, np.array(items, dtype=current.dtype))
                    else:
                        setattr(msg, name, items)
            else:
                setattr(msg, name, _primitive(value, t, full))
        except (AssertionError, TypeError, OverflowError) as e:
            detail = str(e).split("\n")[0] or type(e).__name__
            raise ValueError(
                f"field '{full}' ({_type_label(getattr(t, 'value_type', t))}): {detail}"
            ) from None
    return stampers


def parse_yaml_values(text: str, what: str = "values") -> dict[str, Any]:
    """A YAML mapping given on the command line ('{a: 1, b: 2}' or 'a: 1'); ValueError otherwise."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ValueError(f"{what}: not valid YAML ({str(e).splitlines()[0]})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f"{what}: expected a YAML mapping such as '{{data: 1.0}}', got {text!r}")
    return data


def parameter_value(text: str, declared: int | None = None) -> Any:
    """VALUE of ``mts param set`` as a ParameterValue, typed as ros2param set types it (rclpy's
    get_parameter_value: YAML 1.1 through yaml.safe_load). One difference, for a parameter the
    node declares a double (``declared``, its ParameterType): a number YAML 1.1 reads as text
    (``6e-2``, ``1e308``: its floats need a dot) is sent as the double float() reads, where
    ros2param sends a string the node refuses as the wrong type; a string parameter still gets
    the text, and text float() cannot read stays a string."""
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import get_parameter_value

    value = get_parameter_value(text)
    if declared == ParameterType.PARAMETER_DOUBLE and value.type == ParameterType.PARAMETER_STRING:
        number = number_text(text.strip())
        if isinstance(number, float):
            value.type, value.string_value, value.double_value = ParameterType.PARAMETER_DOUBLE, "", number
    return value
