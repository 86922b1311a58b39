"""Declarative node parameters: one spec per node, declared with descriptors, validated in the
on-set callback, applied in the post-set callback, and printed as the README's tables.

A node lists its parameters once, as a tuple of :class:`Param`, at module level (so
:mod:`scoop_node.docs` can print them without starting the node), and hands it to
:class:`Parameters` in its constructor::

    PARAMETERS = (
        Param("rate", "float", 10.0, "publication rate, Hz", range=(0.1, 100.0)),
        Param("mode", "str", "fast", "how to run", choices=("fast", "slow"), read_only=True),
    )

    class MyNode(Node):
        def __init__(self) -> None:
            super().__init__("my_node")
            self.params = Parameters(self, PARAMETERS, validate=self._check, apply=self._apply)

What happens to a parameter:

1. **declared** with a ``ParameterDescriptor``: description, ``read_only``, the inclusive
   integer or floating-point range (numbers), and the choices, length and any further
   constraint as ``additional_constraints``; rclpy enforces type, read-only and range on every
   set before any callback runs;
2. **checked at start**: each value (default or override) against its own spec (finite,
   range, choices, length, ``check``) and the bounds every parameter has (numbers within
   ``MAX_MAGNITUDE``, arrays of at most ``MAX_ELEMENTS``, strings of at most ``MAX_CHARS``:
   no parameter of this project means more, and a client's nonsense stops there); a value that breaks it raises :class:`ParameterError`
   (the shared main prints it and exits with code 2);
3. **validated on set** (on-set callback): each changed value against its spec, then the
   node's ``validate(changes)`` for what involves several parameters or a costly check; a
   refusal carries a sentence that names the valid range, choices or length;
4. **applied after set** (post-set callback): the node's ``apply(changes)`` with the accepted
   values; it cannot refuse any more (whatever can fail belongs in ``validate``).

Only rcl_interfaces and rclpy's Node are used; the spec itself (:class:`Param`) is plain data.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult

from scoop_node.errors import ParameterError

KINDS = ("bool", "int", "float", "str", "bool[]", "int[]", "float[]", "str[]")
MAX_MAGNITUDE = 1e12  # largest |number| of any parameter without a range of its own
MAX_ELEMENTS = 1024  # longest array of any parameter without a length of its own
MAX_CHARS = 4096  # longest string (a path, a topic or service name, a YAML spec)
_SCALAR = {"bool": bool, "int": int, "float": float, "str": str}


def _plain(value: Any) -> Any:
    """A parameter value as plain Python: arrays (array.array, numpy, tuples) as lists."""
    if isinstance(value, str | bytes) or not hasattr(value, "__iter__"):
        return value
    return list(value.tolist() if hasattr(value, "tolist") else value)


def format_value(value: Any) -> str:
    """A value as a README or log shows it: strings quoted, floats in shortest form, lists in [ ]."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


@dataclass(frozen=True)
class Param:
    """One parameter of a node's spec.

    Args:
        name: the ROS parameter name (dots for groups, e.g. ``cell.T_tray_base``).
        kind: one of :data:`KINDS` (``float``, ``int[]``, ...): the ROS parameter type.
        default: the value declared when no override is given (converted to ``kind``).
        description: one sentence with the unit (``..., m/s``).
        range: inclusive (min, max) of an ``int`` or ``float``, in the parameter's unit.
        read_only: set once at start (from the command line or a parameter file) only.
        choices: the valid values of a ``str`` (or of each element of a ``str[]``).
        length: the exact number of elements of an array.
        check: a further test of one value: returns "" when valid, else what is wrong.
        constraint: that test in words, for the descriptor and the README (e.g. "3 positive numbers").
    """

    name: str
    kind: str
    default: Any
    description: str
    range: tuple[float, float] | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()
    length: int | None = None
    check: Callable[[Any], str] | None = None
    constraint: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ParameterError(
                f"parameter {self.name}: kind {self.kind!r} is not one of {', '.join(KINDS)}"
            )
        if self.range is not None and self.kind not in ("int", "float"):
            raise ParameterError(f"parameter {self.name}: a range needs kind int or float, not {self.kind}")
        if self.range is not None and not self.range[0] <= self.range[1]:
            raise ParameterError(f"parameter {self.name}: range {self.range} is empty")
        if self.choices and self.kind not in ("str", "str[]"):
            raise ParameterError(f"parameter {self.name}: choices need kind str or str[], not {self.kind}")
        if self.length is not None and not self.kind.endswith("[]"):
            raise ParameterError(f"parameter {self.name}: a length needs an array kind, not {self.kind}")
        if self.kind.endswith("[]") and not len(list(self.default)):
            raise ParameterError(
                f"parameter {self.name}: an array default needs one element (ROS infers its type)"
            )
        if why := self.problem(self.value()):
            raise ParameterError(f"parameter {self.name}: its default is invalid: {why}")

    @property
    def is_array(self) -> bool:
        return self.kind.endswith("[]")

    def value(self) -> Any:
        """The default, converted to the kind's Python type (what rclpy infers the ROS type from)."""
        cast = _SCALAR[self.kind.removesuffix("[]")]
        if self.is_array:
            return [cast(v) for v in self.default]
        return cast(self.default)

    def descriptor(self) -> ParameterDescriptor:
        """The ParameterDescriptor it is declared with (description, read_only, range, constraints)."""
        d = ParameterDescriptor(
            description=self.description, read_only=self.read_only, additional_constraints=self.constraints()
        )
        if self.range is not None and self.kind == "int":
            d.integer_range = [
                IntegerRange(from_value=int(self.range[0]), to_value=int(self.range[1]), step=1)
            ]
        elif self.range is not None:
            d.floating_point_range = [
                FloatingPointRange(from_value=float(self.range[0]), to_value=float(self.range[1]), step=0.0)
            ]
        return d

    def constraints(self) -> str:
        """What a valid value is, beyond its type, in words ("" if anything of the type is)."""
        parts = []
        if self.range is not None:
            lo, hi = (format_value(self._scalar(v)) for v in self.range)
            parts.append(f"in [{lo}, {hi}]")
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        if self.length is not None:
            parts.append(f"{self.length} values")
        if self.constraint:
            parts.append(self.constraint)
        return "; ".join(parts)

    def _scalar(self, v: float) -> float | int:
        return int(v) if self.kind == "int" else float(v)

    def problem(self, value: Any) -> str:
        """ "" if ``value`` satisfies this spec, else a sentence naming the parameter and the valid values."""
        value = _plain(value)
        items = value if self.is_array else [value]
        if self.is_array and not isinstance(value, list):
            return f"{self.name} must be a list ({self.kind}), got {format_value(value)}"
        if self.kind.startswith("float") and not all(
            isinstance(v, int | float) and math.isfinite(v) for v in items
        ):
            return f"{self.name} must be finite, got {format_value(value)}"
        if self.length is not None and len(items) != self.length:
            what = f" ({self.constraint})" if self.constraint else ""
            return f"{self.name} must have {self.length} values{what}, got {len(items)}"
        if self.is_array and len(items) > MAX_ELEMENTS:
            return f"{self.name} must have at most {MAX_ELEMENTS} values, got {len(items)}"
        if self.range is None and any(
            isinstance(v, int | float) and not isinstance(v, bool) and abs(v) > MAX_MAGNITUDE for v in items
        ):
            return f"{self.name} must be within +-{MAX_MAGNITUDE:g}, got {format_value(value)[:200]}"
        if any(isinstance(v, str) and len(v) > MAX_CHARS for v in items):
            return (
                f"{self.name} must be at most {MAX_CHARS} characters, got {max(len(str(v)) for v in items)}"
            )
        if self.range is not None:
            lo, hi = self.range
            if not lo <= value <= hi:
                return f"{self.name} must be in [{format_value(self._scalar(lo))}, {format_value(self._scalar(hi))}], got {format_value(value)}"
        if self.choices and any(v not in self.choices for v in items):
            return f"{self.name} must be one of {', '.join(self.choices)}; got {format_value(value)}"
        if self.check is not None and (why := self.check(value)):
            return f"{self.name}: {why}"
        return ""


def spec_problems(spec: Iterable[Param]) -> list[str]:
    """Duplicate names in a spec (a malformed spec is caught where it is written, by its test)."""
    seen: set[str] = set()
    out = []
    for p in spec:
        if p.name in seen:
            out.append(f"parameter {p.name} is in the spec twice")
        seen.add(p.name)
    return out


Validate = Callable[[dict[str, Any]], str]
Apply = Callable[[dict[str, Any]], None]


class Parameters:
    """A node's parameters, declared from its spec, validated on set and applied after set.

    Args:
        node: the rclpy Node to declare them on (nothing of it is declared before).
        spec: the node's :class:`Param` entries (names unique).
        validate: ``validate(changes) -> reason``: the node's own test of a set (changes: the
            accepted-so-far values by name, arrays as lists); "" accepts. Read the other
            parameters with :meth:`values` ``(changes)``. An exception refuses the set with its text.
        apply: ``apply(changes)``: put accepted values to use (post-set; the parameters already
            hold them). An exception is logged.

    Raises:
        ParameterError: a duplicate name, or a value given at start that breaks its spec.
    """

    def __init__(
        self,
        node: Any,
        spec: Sequence[Param],
        *,
        validate: Validate | None = None,
        apply: Apply | None = None,
    ) -> None:
        if problems := spec_problems(spec):
            raise ParameterError("; ".join(problems))
        self._node = node
        self.spec: dict[str, Param] = {p.name: p for p in spec}
        self._validate = validate
        self._apply = apply
        for p in spec:
            node.declare_parameter(p.name, p.value(), p.descriptor())
        for p in spec:
            if why := p.problem(self[p.name]):
                raise ParameterError(f"{node.get_name()}: {why}")
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._on_post_set)

    def __getitem__(self, name: str) -> Any:
        """The current value of a parameter (arrays as lists)."""
        return _plain(self._node.get_parameter(name).value)

    def values(self, changes: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Every spec parameter's value by name, ``changes`` taking precedence over the current ones."""
        out = {name: self[name] for name in self.spec}
        out.update({k: _plain(v) for k, v in (changes or {}).items()})
        return out

    def _changes(self, parameters) -> dict[str, Any]:
        return {p.name: _plain(p.value) for p in parameters if p.name in self.spec}

    def _on_set(self, parameters) -> SetParametersResult:
        changes = self._changes(parameters)
        for name, value in changes.items():
            if why := self.spec[name].problem(value):
                return SetParametersResult(successful=False, reason=why)
        if changes and self._validate is not None:
            try:
                why = self._validate(changes)
            except Exception as exc:  # a validator's error refuses the set; it must not end the node
                why = f"{type(exc).__name__}: {exc}"
            if why:
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def _on_post_set(self, parameters) -> None:
        changes = self._changes(parameters)
        if changes and self._apply is not None:
            try:
                self._apply(changes)
            except Exception as exc:  # too late to refuse: say so
                self._node.get_logger().error(
                    f"applying {', '.join(changes)} failed ({type(exc).__name__}: {exc})"
                )
