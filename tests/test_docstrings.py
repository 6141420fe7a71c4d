"""Every public module, function, class and method of ``vpbo`` has a docstring.

What is checked
---------------
* Modules: ``vpbo`` itself and every module ``pkgutil.walk_packages`` finds
  under it, except those with a dotted-name component starting with ``_``.
  Each needs a module docstring.
* The public names of a module are its ``__all__`` if it has one, otherwise
  the names in its namespace not starting with ``_``; of these, only the
  objects defined in that module (``obj.__module__ == module.__name__``) are
  checked, so a re-exported name is checked once, where it is defined.
* Checked objects: functions, classes (``typing.Protocol`` classes included:
  their methods document the interface), click commands (the docstring of
  the callback, which is the command's ``--help`` text), and, for every
  public class, the functions, properties, classmethods and staticmethods
  in the class's own ``__dict__`` whose name does not start with ``_``.
  Dunder and private methods (which covers those ``dataclasses``
  generates) and members inherited from other classes are not checked.
* A docstring is missing when it is ``None``, empty or whitespace only; for
  a dataclass, the signature docstring that ``dataclasses`` writes
  (``Name(field: type, ...)``) also counts as missing.

Array shapes: every checked function or method with a parameter annotated
with ``ndarray``, ``NDArray`` or ``ArrayLike`` has a docstring that says
``shape`` or writes a shape tuple, see :data:`SHAPE`.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import re
from collections.abc import Callable, Iterator
from types import ModuleType

import click
import pytest

import vpbo

ARRAY_ANNOTATION = re.compile(r"\b(?:ndarray|NDArray|ArrayLike)\b")

_DIM = r"(?:\.\.\.|\d+|[A-Za-z_]\w*(?:\s*[+-]\s*\d+)?)"
SHAPE = re.compile(rf"\bshape\b|\(\s*{_DIM}\s*,(?:\s*{_DIM}\s*,)*(?:\s*{_DIM})?\s*\)|\(\s*\.\.\.\s*\)")
"""The word ``shape``, or a parenthesised shape tuple: ``(N, 2)``, ``(n,)``,
``(..., 2)``, ``(N + 1, nx)`` or ``(...)``; a single name in parentheses,
such as ``(optional)``, is not a shape."""


def _public_modules() -> list[ModuleType]:
    names = ["vpbo"] + sorted(
        info.name
        for info in pkgutil.walk_packages(vpbo.__path__, prefix="vpbo.")
        if not any(part.startswith("_") for part in info.name.split("."))
    )
    return [importlib.import_module(name) for name in names]


MODULES = _public_modules()


def _missing(doc: str | None) -> bool:
    return doc is None or not doc.strip()


def _class_doc_missing(cls: type) -> bool:
    doc = vars(cls).get("__doc__")
    if _missing(doc):
        return True
    return dataclasses.is_dataclass(cls) and doc.startswith(f"{cls.__name__}(")


def _public_names(module: ModuleType) -> list[str]:
    names = getattr(module, "__all__", None)
    if names is None:
        names = [name for name in vars(module) if not name.startswith("_")]
    return list(names)


def _members(cls: type, module_name: str) -> Iterator[tuple[str, Callable[..., object] | property]]:
    """Public methods and properties defined in the class body, as ``(name, object)``."""
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        func = value.__func__ if isinstance(value, (classmethod, staticmethod)) else value
        if isinstance(func, property):
            if func.fget is not None and func.fget.__module__ == module_name:
                yield name, func
        elif inspect.isfunction(func) and func.__module__ == module_name:
            yield name, func


def _documented_objects() -> Iterator[tuple[str, object, str | None]]:
    """Every checked object as ``(module.qualname, object, docstring)``."""
    for module in MODULES:
        mod_name = module.__name__
        for name in _public_names(module):
            obj = getattr(module, name)
            if isinstance(obj, click.Command):
                callback = obj.callback
                if callback is not None and callback.__module__ == mod_name:
                    yield f"{mod_name}.{name}", callback, callback.__doc__
                continue
            if getattr(obj, "__module__", None) != mod_name:
                continue
            if inspect.isclass(obj):
                yield f"{mod_name}.{obj.__qualname__}", obj, None if _class_doc_missing(obj) else obj.__doc__
                for member_name, member in _members(obj, mod_name):
                    yield f"{mod_name}.{obj.__qualname__}.{member_name}", member, member.__doc__
            elif inspect.isroutine(obj):
                yield f"{mod_name}.{getattr(obj, '__qualname__', name)}", obj, obj.__doc__


def _array_parameters(func: object) -> list[str]:
    """Names of the parameters of a function annotated as arrays (none for classes and properties)."""
    if inspect.isclass(func) or not inspect.isroutine(func):
        return []
    try:
        params = inspect.signature(inspect.unwrap(func)).parameters.values()
    except (TypeError, ValueError):
        return []
    out = []
    for param in params:
        annotation = param.annotation
        if annotation is inspect.Parameter.empty:
            continue
        text = annotation if isinstance(annotation, str) else repr(annotation)
        if ARRAY_ANNOTATION.search(text):
            out.append(param.name)
    return out


def test_walk_finds_the_package() -> None:
    names = {module.__name__ for module in MODULES}
    assert {"vpbo", "vpbo.track", "vpbo.planner", "vpbo.planner.ocp", "vpbo.cli"} <= names
    assert not any(part.startswith("_") for name in names for part in name.split("."))


def test_every_module_has_a_docstring() -> None:
    missing = [module.__name__ for module in MODULES if _missing(module.__doc__)]
    assert not missing, "modules without a docstring:\n  " + "\n  ".join(missing)


def test_every_public_object_has_a_docstring() -> None:
    checked = list(_documented_objects())
    assert len(checked) > 100
    missing = sorted(name for name, _obj, doc in checked if _missing(doc))
    assert not missing, f"{len(missing)} public objects without a docstring:\n  " + "\n  ".join(missing)


def test_array_parameters_have_documented_shapes() -> None:
    checked = 0
    missing = []
    for name, obj, doc in _documented_objects():
        params = _array_parameters(obj)
        if not params:
            continue
        checked += 1
        if doc is None or not SHAPE.search(doc):
            missing.append(f"{name} ({', '.join(params)})")
    assert checked > 20
    assert not missing, (
        "functions with array parameters whose docstring gives no shape:\n  " + "\n  ".join(sorted(missing))
    )


@pytest.mark.parametrize(
    ("text", "found"),
    [
        ("points ``(N, 2)`` [m]", True),
        ("(M,) arc length [m]", True),
        ("(...) bool", True),
        ("(..., 2) positions [m]", True),
        ("shape ``(d,)``", True),
        ("a matrix (N + 1, nx)", True),
        ("Fraction in ``(0, 1]`` [-]", False),
        ("Target spacing (optional) [m]", False),
        ("The reshaped array", False),
    ],
)
def test_shape_pattern(text: str, found: bool) -> None:
    assert bool(SHAPE.search(text)) is found
