"""Declared checks of settings dataclasses: :class:`Range`, :class:`Integer`, :class:`OneOf`.

See the docstring of :mod:`vpbo._config` for how a class declares its rules
and calls :func:`check_fields`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal, TypeVar

import numpy as np

from vpbo.errors import ConfigError, show

T = TypeVar("T")

RULE_KEY = "vpbo_rule"
"""Key of a field's rule in its ``dataclasses.field`` metadata (see :func:`checked`)."""

_CLOSED = ("both", "left", "right", "neither")


def is_real(value: object) -> typing.TypeGuard[numbers.Real]:
    """Whether ``value`` is a real number: a Python or numpy integer or float, not a ``bool``."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def as_float(value: numbers.Real) -> float:
    """``float(value)``, with an integer too large for a float taken as ``±inf`` (then refused as non-finite)."""
    try:
        return float(value)
    except OverflowError:
        negative = isinstance(value, numbers.Integral) and int(value) < 0
        return -math.inf if negative else math.inf


def is_integer(value: object) -> typing.TypeGuard[numbers.Integral]:
    """Whether ``value`` is an integer: a Python or numpy integer, not a ``bool``."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)


def _num(x: float) -> str:
    return f"{x:g}"


@dataclass(frozen=True)
class Range:
    """A real number (``bool`` refused), finite unless ``finite=False``, within optional bounds.

    Parameters
    ----------
    low, high
        Bounds; ``None`` for none.
    closed
        Which bounds belong to the range: ``"both"``, ``"left"``,
        ``"right"`` or ``"neither"``.
    finite
        Refuse ``inf`` and ``-inf`` (``nan`` is always refused).
    """

    low: float | None = None
    high: float | None = None
    closed: Literal["both", "left", "right", "neither"] = "both"
    finite: bool = True

    def __post_init__(self) -> None:
        if self.closed not in _CLOSED:
            raise TypeError(f"Range: closed must be one of {', '.join(_CLOSED)}, got {self.closed!r}")
        if self.low is not None and self.high is not None and not self.low <= self.high:
            raise TypeError(f"Range: low {self.low} is above high {self.high}")

    def holds(self, value: object) -> bool:
        """Whether ``value`` obeys the rule."""
        if not is_real(value):
            return False
        try:
            v = float(value)
        except OverflowError:  # an int beyond the float range
            v = math.inf if is_integer(value) and int(value) > 0 else -math.inf
        if math.isnan(v) or (self.finite and math.isinf(v)):
            return False
        left = self.closed in ("both", "left")
        right = self.closed in ("both", "right")
        if self.low is not None and (v < self.low or (v == self.low and not left)):
            return False
        return not (self.high is not None and (v > self.high or (v == self.high and not right)))

    def describe(self) -> str:
        """The rule in words: ``"a number in (0, 1]"``, ``"a number >= 0"``, ``"a finite number"``."""
        kind = "a finite number" if self.finite else "a number"
        left = self.closed in ("both", "left")
        right = self.closed in ("both", "right")
        if self.low is not None and self.high is not None:
            return (f"a number in {'[' if left else '('}{_num(self.low)}, "
                    f"{_num(self.high)}{']' if right else ')'}")
        if self.low is not None:
            text = f"a number {'>=' if left else '>'} {_num(self.low)}"
        elif self.high is not None:
            text = f"a number {'<=' if right else '<'} {_num(self.high)}"
        else:
            return kind
        return text if self.finite else text + " (inf allowed)"


@dataclass(frozen=True)
class Integer:
    """An integer (``bool`` refused; numpy integers accepted) within optional closed bounds ``[low, high]``."""

    low: int | None = None
    high: int | None = None

    def holds(self, value: object) -> bool:
        """Whether ``value`` obeys the rule."""
        if not is_integer(value):
            return False
        v = int(value)
        return (self.low is None or v >= self.low) and (self.high is None or v <= self.high)

    def describe(self) -> str:
        """The rule in words: ``"an integer >= 1"``, ``"an integer in [1, 10]"``."""
        if self.low is not None and self.high is not None:
            return f"an integer in [{self.low}, {self.high}]"
        if self.low is not None:
            return f"an integer >= {self.low}"
        if self.high is not None:
            return f"an integer <= {self.high}"
        return "an integer"


@dataclass(frozen=True)
class OneOf:
    """One of ``choices`` (compared with ``==``; ``True`` is not taken for ``1``)."""

    choices: tuple[object, ...]

    def holds(self, value: object) -> bool:
        """Whether ``value`` obeys the rule."""
        return any(value == c and type(value) is type(c) or value is c for c in self.choices)

    def describe(self) -> str:
        """The rule in words: ``"one of rti, sqp"``."""
        return "one of " + ", ".join(map(str, self.choices))


@dataclass(frozen=True)
class _Bool:
    def holds(self, value: object) -> bool:
        return isinstance(value, bool | np.bool_)

    def describe(self) -> str:
        return "true or false"


Rule = Range | Integer | OneOf
"""A declared rule of a field."""


def checked(default: T, rule: Rule) -> T:
    """A dataclass field with ``default`` and the rule :func:`check_fields` applies to it.

    ``name: float = checked(0.5, Range(0, 1))`` is
    ``name: float = dataclasses.field(default=0.5, metadata={RULE_KEY: Range(0, 1)})``.
    """
    return dataclasses.field(default=default, metadata={RULE_KEY: rule})


@functools.cache
def _field_plan(cls: type) -> tuple[tuple[str, Rule | _Bool, bool], ...]:
    """(name, rule, ``None`` allowed) for each checked field of ``cls``, read once per class."""
    hints = typing.get_type_hints(cls)
    table: Mapping[str, Rule] = getattr(cls, "field_rules", {})
    names = {f.name for f in dataclasses.fields(cls)}
    if set(table) - names:
        raise TypeError(f"{cls.__name__}.field_rules names no field: {', '.join(sorted(set(table) - names))}")
    plan: list[tuple[str, Rule | _Bool, bool]] = []
    for f in dataclasses.fields(cls):
        annotation = hints[f.name]
        optional = False
        if typing.get_origin(annotation) in (typing.Union, types.UnionType):
            args = typing.get_args(annotation)
            rest = tuple(a for a in args if a is not type(None))
            if len(rest) == 1 and len(rest) < len(args):
                annotation, optional = rest[0], True
        rule: Rule | _Bool | None = f.metadata.get(RULE_KEY)
        if rule is not None and f.name in table:
            raise TypeError(f"{cls.__name__}.{f.name}: rule declared twice (on the field and in field_rules)")
        rule = table.get(f.name, rule)
        if rule is None:
            if typing.get_origin(annotation) is typing.Literal:
                rule = OneOf(typing.get_args(annotation))
            elif annotation is float:
                rule = Range()
            elif annotation is int:
                rule = Integer()
            elif annotation is bool:
                rule = _Bool()
            else:
                continue
        elif (annotation is int and isinstance(rule, Range)) or (annotation is float and isinstance(rule, Integer)):
            raise TypeError(f"{cls.__name__}.{f.name}: a {type(rule).__name__} rule on a field of type "
                            f"{annotation.__name__}")
        plan.append((f.name, rule, optional))
    return tuple(plan)


def check_fields(obj: object, *, what: str = "", error: type[Exception] = ConfigError) -> None:
    """Check every declared rule of the dataclass instance ``obj``; call it in ``__post_init__``.

    Parameters
    ----------
    obj
        A dataclass instance; its rules are read from its class (see the module docstring).
    what
        Words before the field's name in the message (``"vehicle parameter"``).
    error
        Exception class raised.

    Raises
    ------
    error
        For the first field in declaration order that breaks its rule:
        ``"<what> <name>: must be <rule>, got <value>"``.
    """
    plan = _field_plan(type(obj))  # type: ignore[arg-type]  # mypy takes type[object] for unhashable
    for name, rule, optional in plan:
        value = getattr(obj, name)
        if (value is None and optional) or rule.holds(value):
            continue
        label = f"{what} {name}" if what else name
        rest = " or None" if optional else ""
        raise error(f"{label}: must be {rule.describe()}{rest}, got {show(value)}")


def check_value(value: object, rule: Rule, label: str, *, error: type[Exception] = ConfigError) -> None:
    """Check one value against ``rule``, for a function's argument or a file's entry.

    Raises
    ------
    error
        ``"<label>: must be <rule>, got <value>"`` when ``value`` breaks ``rule``.
    """
    if not rule.holds(value):
        raise error(f"{label}: must be {rule.describe()}, got {show(value)}")
