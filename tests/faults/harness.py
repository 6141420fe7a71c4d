"""Running one bad input through the ``vpbo`` command line and classifying what happened.

Each case runs in this process through click's test runner, in a fresh
working directory, with a SIGALRM deadline. The outcome is one of

``error``
    exit status 2 and exactly one line on stderr, ``vpbo: error: ...``, beside the step lines of
    the progress output;
``accepted``
    exit status 0;
``traceback``
    any other exception or exit status, or more than one line on stderr;
``hang``
    the deadline passed;
``overwrite``
    a file that existed before the case (in the corpus or the working
    directory) was changed or removed, or the case wrote a file although it
    failed.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from click.testing import CliRunner

BAD = Path(__file__).resolve().parents[1] / "data" / "bad"

DEADLINE = 20.0
"""Longest a bad input may take to be refused [s]."""


@dataclass(frozen=True)
class CaseResult:
    """What one case did.

    Attributes
    ----------
    name
        The case.
    outcome
        ``error``, ``accepted``, ``traceback``, ``hang`` or ``overwrite``.
    message
        The error line (or the exception / output for the others).
    seconds
        Wall time [s].
    """

    name: str
    outcome: str
    message: str
    seconds: float


class _Deadline(Exception):
    pass


@contextlib.contextmanager
def _alarm(seconds: float) -> Iterator[None]:
    def fire(signum: int, frame: Any) -> None:
        raise _Deadline()

    old = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def load_cases(folder: Path = BAD) -> list[dict[str, Any]]:
    """The cases of ``folder/cases.yaml``."""
    return yaml.safe_load((folder / "cases.yaml").read_text(encoding="utf-8"))


def _snapshot(*folders: Path) -> dict[Path, str]:
    out = {}
    for folder in folders:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                out[p] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


_STEP_LINE = re.compile(r"^[^\n]* \.\.\.( failed| \d+\.\d s)$")
"""A step line of :class:`vpbo.cli.progress.Progress` on stderr."""


def run_case(case: dict[str, Any], work: Path, folder: Path = BAD, deadline: float = DEADLINE) -> CaseResult:
    """Run ``case`` with ``work`` (an empty directory) as working directory and ``{tmp}``."""
    from vpbo import cli

    cli._register()
    argv = [a.replace("{bad}", str(folder)).replace("{tmp}", str(work)) for a in case["argv"]]
    before = _snapshot(folder, work)
    runner = CliRunner()
    cwd = os.getcwd()
    t0 = time.perf_counter()
    os.chdir(work)
    try:
        with _alarm(deadline):
            result = runner.invoke(cli.cli, argv, catch_exceptions=True)
    except _Deadline:
        return CaseResult(case["name"], "hang", f"no answer within {deadline:g} s", time.perf_counter() - t0)
    finally:
        os.chdir(cwd)
    seconds = time.perf_counter() - t0
    after = _snapshot(folder, work)
    changed = [p for p, h in before.items() if after.get(p) != h]
    stderr = result.stderr.strip("\n")
    if isinstance(result.exception, _Deadline):
        return CaseResult(case["name"], "hang", f"no answer within {deadline:g} s", seconds)
    if changed:
        return CaseResult(case["name"], "overwrite", f"changed {changed[0]}", seconds)
    if result.exit_code == 0:
        return CaseResult(case["name"], "accepted", result.stdout.strip()[:200], seconds)
    if result.exit_code == 2 and result.exception is None or isinstance(result.exception, SystemExit):
        # Step lines of the progress output ("set-up: ... ... failed") come before the error.
        lines = [line for line in stderr.splitlines() if line.strip() and not _STEP_LINE.match(line)]
        if result.exit_code == 2 and len(lines) == 1 and lines[0].startswith("vpbo: error: "):
            created = [p for p in after if p not in before]
            if created:
                return CaseResult(case["name"], "overwrite", f"wrote {created[0]} and failed", seconds)
            return CaseResult(case["name"], "error", lines[0], seconds)
        return CaseResult(case["name"], "traceback", f"exit {result.exit_code}: {stderr[:300]}", seconds)
    exc = result.exception
    return CaseResult(case["name"], "traceback", f"{type(exc).__name__}: {str(exc)[:300]}", seconds)


def run_corpus(tmp_root: Path, folder: Path = BAD) -> list[CaseResult]:
    """Every case of the corpus, each in its own empty directory under ``tmp_root``."""
    results = []
    for i, case in enumerate(load_cases(folder)):
        work = tmp_root / f"case{i:03d}"
        work.mkdir(parents=True)
        results.append(run_case(case, work, folder))
    return results
