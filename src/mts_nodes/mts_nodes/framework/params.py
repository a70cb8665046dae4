"""Validated node parameters: a declaration per parameter (:class:`Param`), the refusal of
a bad value with its reason, the old value kept, and the runtime changes a respawn of the
node resumes (:class:`Parameters`)."""

import math
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

# a directory of the launch's own, which outlives each process the launcher respawns (and no
# later launch sees): where a node keeps the state that must survive its own crash
STATE_DIR_ENV = "MTS_STATE_DIR"


# --- Parameters ----------------------------------------------------------------------------
@dataclass
class Param:
    """One declared parameter: default, description with unit, range, and optional checks.

    ``lo``/``hi`` become the descriptor's range (inclusive; ROS refuses values outside it on
    its own). ``choices`` restricts a string; ``check`` returns a reason string when a value
    is refused, or None. ``read_only`` is for hardware constants fixed at start-up.
    ``safer`` marks a safety limit ("lower" or "higher": the direction that makes the motor
    stop sooner or move less): at runtime it may only be moved that way from its start-up
    value, so no parameter request can switch a protection off; loosening it takes a restart
    with the new value (a params file, ``-p``), where it is on the record.
    """

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: Sequence[str] | None = None
    check: Callable[[Any], str | None] | None = None
    read_only: bool = False
    dynamic_typing: bool = False
    safer: str | None = None  # "lower" | "higher": the only way a runtime change may move it
    extra: dict[str, Any] = field(default_factory=dict)

    def descriptor(self) -> ParameterDescriptor:
        desc = self.description
        if self.safer:
            desc += f" (a safety limit: at runtime only {'lowered' if self.safer == 'lower' else 'raised'})"
        if self.choices:
            desc += f" (one of: {', '.join(self.choices)})"
        d = ParameterDescriptor(
            description=desc, read_only=self.read_only, dynamic_typing=self.dynamic_typing
        )
        if self.lo is not None or self.hi is not None:
            lo = -math.inf if self.lo is None else self.lo
            hi = math.inf if self.hi is None else self.hi
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                d.integer_range = [
                    IntegerRange(from_value=int(max(lo, -(2**62))), to_value=int(min(hi, 2**62)), step=0)
                ]
            elif isinstance(self.default, float):
                d.floating_point_range = [
                    FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)
                ]
        return d

    def loosens(self, value: Any, start: Any) -> str | None:
        """Reason a runtime change to ``value`` is refused as loosening the safety limit this
        parameter had at start-up (``start``), or None."""
        if self.safer not in ("lower", "higher") or not isinstance(value, (int, float)):
            return None
        if (value > start) if self.safer == "lower" else (value < start):
            way = "lowered" if self.safer == "lower" else "raised"
            return (
                f"{self.name} = {value}: a safety limit, only {way} at runtime (start-up value {start}); "
                f"restart the node with {self.name}:={value} to loosen it"
            )
        return None

    def validate(self, value: Any) -> str | None:
        """Reason the value is refused, or None. Also enforced for the initial value."""
        if isinstance(value, float) and not math.isfinite(value):
            return f"{self.name} must be finite, got {value}"
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.lo is not None and value < self.lo:
                return f"{self.name} = {value} is below its minimum {self.lo}"
            if self.hi is not None and value > self.hi:
                return f"{self.name} = {value} is above its maximum {self.hi}"
        if self.choices is not None and value not in self.choices:
            return f"{self.name} = {value!r} is not one of {', '.join(self.choices)}"
        if self.check is not None:
            return self.check(value)
        return None


def regex_check(name: str) -> Callable[[Any], str | None]:
    """A ``Param`` check: the value must compile as a regular expression."""

    def check(value: Any) -> str | None:
        try:
            re.compile(value)
        except re.error as e:
            return f"{name} = {value!r} is not a valid regular expression: {e}"
        return None

    return check


def params_of(
    cls: type, names: Sequence[str], read_only: bool = False, safer: dict[str, str] | None = None
) -> list[Param]:
    """The parameters of the core dataclass ``cls``'s settings ``names``, default, unit,
    range and meaning read from the fields themselves (mts_core.fields.setting): a node's
    parameter table repeats none of them. ``safer``: name -> the node's runtime policy for
    that safety limit (Param.safer)."""
    from mts_core.fields import described

    safer = safer or {}
    return [
        Param(d.name, d.default, d.description, lo=d.lo, hi=d.hi, choices=d.choices, read_only=read_only,
              safer=safer.get(d.name))
        for d in described(cls, names)
    ]  # fmt: skip


def _declare_reason(p: Param, e: Exception) -> str:
    if isinstance(e, InvalidParameterTypeException):
        return f"{p.name} must be of type {type(p.default).__name__} ({e})"
    return f"{p.name}: {e}"


class ParameterError(ValueError):
    """A node's start-up parameter is invalid; the process exits naming it and its limit."""


# Node-level parameters no node may change at runtime, with the reason given on refusal.
START_ONLY = {
    "use_sim_time": "use_sim_time can only be set at start (-p use_sim_time:=...): the node's "
    "timers, watchdogs and stamp checks run on the clock it picked then",
}


class Parameters:
    """Declares a node's parameters and guards every later change.

    A change is applied only if every parameter in the request passes its checks (and the
    node's own ``on_change`` hook accepts it); otherwise the whole request is refused with a
    reason and the old values are kept. Values are available as attributes of ``.values``.
    The node-level parameters in ``start_only`` (default START_ONLY: use_sim_time) are
    refused at runtime with their reason.

    Under the launcher (``MTS_STATE_DIR`` set: a directory of the launch's own, which
    outlives each process it respawns and no later launch sees) every accepted runtime
    change is also kept in ``<state dir>/<node>.params.yaml``, and a new process of the
    same node resumes those values over its start-up ones, saying so: an operator's
    target of 0 m/s, or a max_speed lowered at runtime, survive a crash and respawn of the
    controller instead of silently reverting to the launch's values. A kept value is
    checked as a runtime change is (its range, its checks, a safety limit only tightened
    from the launch's start-up value); one that fails is dropped with a warning.
    """

    def __init__(
        self,
        node: Node,
        params: Sequence[Param],
        on_change: Callable[[dict[str, Any]], str | None] | None = None,
        start_only: dict[str, str] | None = None,
    ) -> None:
        self._node = node
        self._specs = {p.name: p for p in params}
        self._on_change = on_change
        self._start_only = START_ONLY if start_only is None else start_only
        self.values: dict[str, Any] = {}
        self.start: dict[str, Any] = {}  # the start-up values: the bounds of the safety limits
        for p in params:
            try:
                node.declare_parameter(p.name, p.default, p.descriptor())
            except (InvalidParameterValueException, InvalidParameterTypeException) as e:
                # the start-up value (-p, a params file) is out of the declared range or of
                # the wrong type: refused like any other bad start-up parameter
                given = getattr(node, "_parameter_overrides", {}).get(p.name)
                value = given.value if given is not None else None
                reason = p.validate(value) if isinstance(e, InvalidParameterValueException) else None
                raise ParameterError(f"{node.get_name()}: {reason or _declare_reason(p, e)}") from None
            value = node.get_parameter(p.name).value
            reason = p.validate(value)
            if reason is not None:
                raise ParameterError(f"{node.get_name()}: {reason}")
            self.values[p.name] = value
            self.start[p.name] = value
        self._kept_file = _kept_file(node)
        self._kept: dict[str, Any] = {}
        self._resume(node)
        node.add_on_set_parameters_callback(self._on_set)

    def _resume(self, node: Node) -> None:
        """Apply the runtime changes an earlier process of this node kept (see the class)."""
        if self._kept_file is None or not self._kept_file.is_file():
            return
        import yaml

        try:
            kept = yaml.safe_load(self._kept_file.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
            node.get_logger().warning(f"{self._kept_file}: not read ({e}): starting from the launch's values")
            return
        resumed: list[str] = []
        for name, value in (kept if isinstance(kept, dict) else {}).items():
            spec = self._specs.get(name)
            if spec is None or spec.read_only:
                continue
            value, reason = self._checked(spec, value)
            if reason is None:
                result = node.set_parameters([Parameter(name, value=value)])[0]
                reason = None if result.successful else result.reason
            if reason is not None:
                node.get_logger().warning(f"{self._kept_file}: {name} not resumed: {reason}")
                continue
            self.values[name] = value
            self._kept[name] = value
            resumed.append(f"{name}={value!r}")
        if resumed:
            node.get_logger().warning(
                "resumed the values set at runtime before this process restarted: " + ", ".join(resumed)
            )

    def _keep(self, changes: dict[str, Any]) -> None:
        if self._kept_file is None:
            return
        import yaml

        self._kept.update(changes)
        tmp = self._kept_file.with_name(self._kept_file.name + ".tmp")
        try:
            tmp.write_text(yaml.safe_dump(self._kept, sort_keys=True), encoding="utf-8")
            tmp.replace(self._kept_file)  # whole or not at all
        except OSError as e:
            self._node.get_logger().error(
                f"{self._kept_file}: {e.strerror or e}: a respawn would not resume it"
            )

    def _checked(self, spec: Param, value: Any) -> tuple[Any, str | None]:
        """A runtime value for ``spec``: converted (an int for a float), else the reason it
        is refused (type, range, checks, a safety limit loosened)."""
        expected = type(spec.default)
        if not spec.dynamic_typing and not isinstance(value, expected):
            if expected is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            else:
                return value, f"{spec.name} must be of type {expected.__name__}, got {type(value).__name__}"
        return value, spec.validate(value) or spec.loosens(value, self.start[spec.name])

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        for param in params:
            spec = self._specs.get(param.name)
            if spec is None:
                if param.name in self._start_only:
                    return SetParametersResult(successful=False, reason=self._start_only[param.name])
                continue  # other node-level parameters
            if param.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False, reason=f"{param.name} cannot be undeclared")
            value, reason = self._checked(spec, param.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            changes[param.name] = value
        if changes and self._on_change is not None:
            reason = self._on_change(changes)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        self.values.update(changes)
        if changes:
            self._keep(changes)
        return SetParametersResult(successful=True)


def state_file(fqn: str, suffix: str) -> Path | None:
    """The file in the launch's state directory (``MTS_STATE_DIR``) where the node ``fqn``
    keeps a state of its own (``suffix``: ".params.yaml", ".latch"), or None outside the
    launcher: /rig/stepper_driver -> <state dir>/rig.stepper_driver.latch."""
    state_dir = os.environ.get(STATE_DIR_ENV, "")
    return Path(state_dir) / (fqn.strip("/").replace("/", ".") + suffix) if state_dir else None


def _kept_file(node: Node) -> Path | None:
    return state_file(node.get_fully_qualified_name(), ".params.yaml")


def param_type_name(t: int) -> str:
    return {
        ParameterType.PARAMETER_BOOL: "bool",
        ParameterType.PARAMETER_INTEGER: "int",
        ParameterType.PARAMETER_DOUBLE: "float",
        ParameterType.PARAMETER_STRING: "str",
    }.get(t, str(t))
