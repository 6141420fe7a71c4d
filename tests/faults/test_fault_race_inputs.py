"""Bad opponents of ``vpbo race --opponent``: one line on stderr, exit status 2, nothing written.

Each case runs through the ``vpbo`` command line with the corpus harness.
``python tests/faults/report.py`` counts them.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from harness import run_case


@pytest.mark.parametrize(("spec", "phrase"), [
    ("vtap:0.85", "opponent 'vtap:0.85': unknown kind 'vtap' (choose from vtapp, vpmpcc, defender)"),
    ("vtapp", "opponent 'vtapp': expected kind:scale[@gap]"),
    ("vtapp:fast", "speed scale 'fast' is not a number"),
    ("vtapp:0", "speed scale must be in (0, 1.5], got 0"),
    ("vtapp:nan", "speed scale must be in (0, 1.5], got nan"),
    ("vpmpcc:0.9@soon", "gap 'soon' is not a number"),
    ("vpmpcc:0.9@1.0h", "gap '1.0h' is not a number"),
    ("vtapp:0.85@-inf", "gap must be finite"),
])
def test_bad_opponent_spec(spec: str, phrase: str, tmp_path: Path) -> None:
    """Refused before anything is built or written."""
    result = run_case({"name": spec, "argv": ["race", "--planner", "vtapp", "--laps", "1", "--opponent", spec,
                                              "--out", "{tmp}/out"]}, tmp_path)
    assert result.outcome == "error", result
    assert phrase in result.message, result.message
    assert not (tmp_path / "out").exists()


def test_opponent_slot_beyond_half_a_lap(tmp_path: Path) -> None:
    """A start 60 s ahead on the oval (a lap of about 7 s) is more than half a lap away."""
    result = run_case({"name": "far", "argv": ["race", "--track", "oval", "--planner", "vtapp", "--laps", "1",
                                               "--opponent", "vtapp:0.8@60s", "--out", "{tmp}/out"]}, tmp_path)
    assert result.outcome == "error", result
    assert "start slot 60 s is more than half the" in result.message, result.message


def test_two_opponents_on_one_start_slot(tmp_path: Path) -> None:
    """Two opponents given the same gap on the same profile would start inside each other: refused before the
    race, and what the output directory held is kept."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("kept\n")
    result = run_case({"name": "same slot", "argv": [
        "race", "--track", "oval", "--planner", "vtapp", "--laps", "1", "--opponent", "vtapp:0.8@1s",
        "--opponent", "vtapp:0.8@1.0s", "--out", "{tmp}/out"]}, tmp_path)
    assert result.outcome == "error", result
    assert "cars 1 (vtapp:0.8, 1 s ahead) and 2 (vtapp:0.8, 1 s ahead) overlap at the start" in result.message, \
        result.message
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert (out / "notes.txt").read_text() == "kept\n"
