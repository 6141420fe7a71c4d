"""The declared checks of settings dataclasses (``vpbo._config``: Range, Integer, OneOf, check_fields)."""

from __future__ import annotations

import dataclasses
import doctest
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
import pytest

import vpbo._config
from vpbo._config import Integer, OneOf, Range, Rule, check_fields, checked, from_mapping
from vpbo.errors import CompileError, ConfigError, LogError, ParamsError, TrackError, VpboError


@dataclass(frozen=True)
class Example:
    xi: float = checked(0.5, Range(0, 1, closed="right"))
    horizon: int = checked(20, Integer(1))
    scheme: Literal["rti", "sqp"] = "rti"
    gain: float = 1.0
    count: int = 0
    flag: bool = True
    limit: float | None = checked(None, Range(0, closed="neither"))
    name: str = "free"

    def __post_init__(self) -> None:
        check_fields(self, what="example")


@dataclass(frozen=True)
class Table:
    field_rules: ClassVar[Mapping[str, Rule]] = {
        name: Range(0, 10, closed="left") for name in ("a", "b")
    } | {"mode": OneOf(("x", "y"))}
    a: float = 1.0
    b: float = 2.0
    mode: str = "x"

    def __post_init__(self) -> None:
        check_fields(self, error=ParamsError)


@pytest.mark.parametrize(
    ("rule", "text"),
    [
        (Range(0, 1, closed="right"), "a number in (0, 1]"),
        (Range(0, 1, closed="left"), "a number in [0, 1)"),
        (Range(0, 1), "a number in [0, 1]"),
        (Range(-2.5, 3, closed="neither"), "a number in (-2.5, 3)"),
        (Range(0, closed="neither"), "a number > 0"),
        (Range(0), "a number >= 0"),
        (Range(high=5, closed="left"), "a number < 5"),
        (Range(high=5), "a number <= 5"),
        (Range(), "a finite number"),
        (Range(0, finite=False), "a number >= 0 (inf allowed)"),
        (Range(1e-6, 1e6), "a number in [1e-06, 1e+06]"),
        (Integer(1), "an integer >= 1"),
        (Integer(high=3), "an integer <= 3"),
        (Integer(1, 10), "an integer in [1, 10]"),
        (Integer(), "an integer"),
        (OneOf(("rti", "sqp")), "one of rti, sqp"),
    ],
)
def test_rules_describe_themselves(rule: Rule, text: str) -> None:
    assert rule.describe() == text


@pytest.mark.parametrize(
    ("value", "ok"),
    [
        (0.0, False), (1e-300, True), (0.5, True), (1.0, True), (1 + 1e-12, False), (1, True),
        (np.float64(0.25), True), (np.float32(0.75), True), (np.int64(1), True),
        (True, False), (np.bool_(True), False), ("0.5", False), (None, False),
        (math.nan, False), (math.inf, False),
    ],
)
def test_range_half_open(value: object, ok: bool) -> None:
    assert Range(0, 1, closed="right").holds(value) is ok


def test_range_bounds_open_and_closed() -> None:
    assert not Range(0, 1, closed="neither").holds(0.0)
    assert not Range(0, 1, closed="neither").holds(1.0)
    assert Range(0, 1, closed="left").holds(0.0) and not Range(0, 1, closed="left").holds(1.0)
    assert Range(0, 1).holds(0.0) and Range(0, 1).holds(1.0)
    assert Range(-1).holds(1e300) and not Range(-1).holds(-1.5)


def test_range_inf_only_when_allowed() -> None:
    assert not Range(0).holds(math.inf)
    assert Range(0, finite=False).holds(math.inf)
    assert not Range(0, finite=False).holds(-math.inf)
    assert not Range(finite=False).holds(math.nan)


def test_range_declaration_mistakes() -> None:
    with pytest.raises(TypeError, match="closed"):
        Range(0, 1, closed="open")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="above high"):
        Range(2, 1)


@pytest.mark.parametrize(
    ("value", "ok"),
    [(1, True), (7, True), (np.int64(3), True), (0, False), (-1, False), (True, False),
     (np.bool_(True), False), (1.0, False), (2.5, False), ("3", False)],
)
def test_integer(value: object, ok: bool) -> None:
    assert Integer(1).holds(value) is ok


def test_integer_closed_upper_bound() -> None:
    assert Integer(1, 3).holds(3) and not Integer(1, 3).holds(4)


def test_one_of_compares_type_too() -> None:
    assert OneOf((1, 2)).holds(2)
    assert not OneOf((1, 2)).holds(True)
    assert not OneOf((1, 2)).holds(3)
    assert OneOf(("a", None)).holds(None)


def test_defaults_pass() -> None:
    e = Example()
    assert (e.xi, e.horizon, e.scheme, e.limit) == (0.5, 20, "rti", None)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"xi": -0.1}, "example xi: must be a number in (0, 1], got -0.1"),
        ({"xi": 0.0}, "example xi: must be a number in (0, 1], got 0.0"),
        ({"xi": math.nan}, "example xi: must be a number in (0, 1], got nan"),
        ({"xi": "0.5"}, "example xi: must be a number in (0, 1], got '0.5'"),
        ({"horizon": 0}, "example horizon: must be an integer >= 1, got 0"),
        ({"horizon": True}, "example horizon: must be an integer >= 1, got True"),
        ({"horizon": 2.0}, "example horizon: must be an integer >= 1, got 2.0"),
        ({"scheme": "ipopt"}, "example scheme: must be one of rti, sqp, got 'ipopt'"),
        ({"gain": math.inf}, "example gain: must be a finite number, got inf"),
        ({"gain": False}, "example gain: must be a finite number, got False"),
        ({"count": 1.5}, "example count: must be an integer, got 1.5"),
        ({"flag": 1}, "example flag: must be true or false, got 1"),
        ({"limit": 0.0}, "example limit: must be a number > 0 or None, got 0.0"),
    ],
)
def test_one_message_naming_field_and_rule(changes: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError) as info:
        Example(**changes)  # type: ignore[arg-type]
    assert str(info.value) == message


def test_first_broken_field_in_declaration_order() -> None:
    with pytest.raises(ConfigError, match="^example xi:"):
        Example(horizon=0, xi=2.0)


def test_fields_without_rule_or_checked_type_are_left_alone() -> None:
    assert Example(name=3).name == 3  # type: ignore[arg-type]


def test_optional_field_with_a_value() -> None:
    assert Example(limit=2.5).limit == 2.5


def test_class_table_and_error_type() -> None:
    assert Table(a=0.0).a == 0.0
    with pytest.raises(ParamsError, match=r"^b: must be a number in \[0, 10\), got 10$"):
        Table(b=10)
    with pytest.raises(ParamsError, match="^mode: must be one of x, y, got 'z'$"):
        Table(mode="z")


def test_declaration_mistakes_are_type_errors() -> None:
    @dataclass(frozen=True)
    class Twice:
        field_rules: ClassVar[Mapping[str, Rule]] = {"a": Range(0)}
        a: float = checked(1.0, Range(1))

    @dataclass(frozen=True)
    class Unknown:
        field_rules: ClassVar[Mapping[str, Rule]] = {"nope": Range(0)}
        a: float = 1.0

    @dataclass(frozen=True)
    class Mismatch:
        n: int = checked(1, Range(0))  # type: ignore[arg-type]

    with pytest.raises(TypeError, match="declared twice"):
        check_fields(Twice())
    with pytest.raises(TypeError, match="names no field: nope"):
        check_fields(Unknown())
    with pytest.raises(TypeError, match="Range rule on a field of type int"):
        check_fields(Mismatch())


def test_checked_is_a_field_with_metadata() -> None:
    f = {f.name: f for f in dataclasses.fields(Example)}["xi"]
    assert f.default == 0.5
    assert f.metadata[vpbo._config.RULE_KEY] == Range(0, 1, closed="right")


def test_from_mapping_keeps_the_check_message() -> None:
    with pytest.raises(ConfigError) as info:
        from_mapping(Example, {"xi": 3.0}, "file.yaml")
    assert str(info.value) == "example xi: must be a number in (0, 1], got 3.0"
    assert from_mapping(Example, {"horizon": 4}, "file.yaml").horizon == 4


@pytest.mark.parametrize("cls", [ConfigError, ParamsError, TrackError, LogError])
def test_value_errors_are_value_errors(cls: type[VpboError]) -> None:
    assert issubclass(cls, ValueError) and issubclass(cls, VpboError)
    with pytest.raises(ValueError, match="bad"):
        raise cls("bad")


def test_compile_error_is_not_a_value_error() -> None:
    assert not issubclass(CompileError, ValueError)


def test_module_docstring_example_runs() -> None:
    result = doctest.testmod(vpbo._config, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 5 and result.failed == 0


def test_race_config_raises_config_error_like_its_siblings() -> None:
    from vpbo.race import RaceConfig

    with pytest.raises(ConfigError, match=r"^race laps: must be an integer >= 1, got 0$"):
        RaceConfig(laps=0)
    with pytest.raises(ValueError, match=r"^race control_period: must be a number > 0, got -0.05$"):
        RaceConfig(control_period=-0.05)
    with pytest.raises(ConfigError, match=r"^race log_substeps: must be an integer >= 1, got 1.5$"):
        RaceConfig(log_substeps=1.5)  # type: ignore[arg-type]


def test_an_int_beyond_the_float_range_is_an_infinite_number() -> None:
    huge = 10**400
    assert not Range().holds(huge)
    assert Range(0, finite=False).holds(huge) and not Range(0, finite=False).holds(-huge)
    assert Integer(1).holds(huge)
