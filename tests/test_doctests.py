"""The docstring examples of the package run as doctests.

Every module of ``vpbo`` is searched for ``>>>`` examples; each module that
has some is one test. A module that needs an optional dependency which is not
installed (the gym, ROS) is skipped with the missing name.
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import vpbo


def _module_names() -> list[str]:
    names = ["vpbo"]
    for info in pkgutil.walk_packages(vpbo.__path__, prefix="vpbo."):
        names.append(info.name)
    return sorted(names)


def _examples(name: str) -> list[doctest.DocTest]:
    try:
        module = importlib.import_module(name)
    except ImportError as exc:  # an optional extra that is not installed
        pytest.skip(f"{name} needs {exc.name}")
    finder = doctest.DocTestFinder(exclude_empty=True)
    return [test for test in finder.find(module) if test.examples]


def _with_examples() -> list[str]:
    found = []
    for name in _module_names():
        spec = importlib.util.find_spec(name)
        origin = getattr(spec, "origin", None) if spec else None
        if origin and origin.endswith(".py"):
            with open(origin, encoding="utf-8") as handle:
                if ">>>" in handle.read():
                    found.append(name)
    return found


def test_there_are_doctests() -> None:
    """The package's top-level example and the optimizer's are among them."""
    found = _with_examples()
    assert "vpbo" in found
    assert "vpbo.bo.optimizer" in found


@pytest.mark.parametrize("name", _with_examples())
def test_doctests(name: str) -> None:
    """Every example in the module's docstrings gives the output it shows."""
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    tests = _examples(name)
    assert tests, f"{name} has '>>>' but no examples were found"
    for test in tests:
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"
