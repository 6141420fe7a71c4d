"""Bad opponent scenarios and overtake spaces of ``vpbo tune --config``: one line on stderr, exit 2, nothing written.

Each case writes a tuning config with one bad ``opponents`` or ``overtake_space`` entry and runs it through the ``vpbo``
command line with the corpus harness. ``python tests/faults/report.py`` counts them.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from harness import run_case


@pytest.mark.parametrize(("block", "phrase"), [
    ("opponents: vtapp:0.85", "opponents: expected a list of opponent scenarios"),
    ("opponents: [vtapp:0.85]", "opponents[0]: expected a mapping such as {kind: vtapp, scale: 0.85, gap: 1.0s}"),
    ("opponents: [{kind: vtap, scale: 0.85}]", "opponents[0]: kind: must be one of vtapp, vpmpcc, defender"),
    ("opponents: [{kind: vtapp}]", "opponents[0]: scale: missing"),
    ("opponents: [{kind: vtapp, scale: 0}]", "opponents[0]: scale: must be a number in (0, 1.5], got 0"),
    ("opponents: [{kind: vtapp, scale: fast}]", "opponents[0]: scale: expected a number, got 'fast'"),
    ("opponents: [{kind: vtapp, scale: 0.85, gap: 1h}]", "opponents[0]: gap: expected a number of seconds"),
    ("opponents: [{kind: vtapp, scale: 0.85, gap: .inf}]", "opponents[0]: gap: must be finite"),
    ("opponents: [{kind: vtapp, scale: 0.85, gap_unit: m}]", "opponents[0]: unknown key 'gap_unit'"),
    ("opponents: [{kind: vtapp, scale: 0.85, speed: 3}]", "opponents[0]: unknown key 'speed'"),
    ("opponents: [{kind: vtapp, scale: 0.85, follow_distance: 0}]", "follow_distance: must be a number > 0"),
    ("opponents: [{kind: vtapp, scale: 0.85, lost_weight: -1}]", "lost_weight: must be a number >= 0"),
    ("opponents: [{kind: vtapp, scale: 0.85, overtake: {clearance: -1}}]", "clearance: must be a number >= 0"),
    ("opponents: [{kind: vtapp, scale: 0.85, overtake: {clearnce: 0.3}}]", "overtake: unknown key 'clearnce'"),
    ("opponents: [{kind: vtapp, scale: 0.85, gap: 60s}]", "opponents[0]: on 'oval': start slot 60 s is more than"),
    ("overtake_space: [{name: max_curvature, low: 0.03, high: 0.2}]", "overtake_space: searches the overtake settings"),
    ("opponents: [{kind: vtapp, scale: 0.85}]\novertake_space: [{name: xi, low: 0.1, high: 0.2}]",
     "overtake_space[0]: unknown overtake setting 'xi'"),
    ("opponents: [{kind: vtapp, scale: 0.85}]\novertake_space: [{name: clearance, low: -1, high: 0.2}]",
     "overtake_space[0]: overtake settings clearance: must be a number >= 0"),
    ("opponents: [{kind: vtapp, scale: 0.85}]\novertake_space: [{name: clearance, low: 0.1}]",
     "overtake_space: dims[0]: missing key 'high'"),
])
def test_bad_opponent_scenario(block: str, phrase: str, tmp_path: Path) -> None:
    """Refused before anything is raced or written."""
    config = tmp_path / "h2h.yaml"
    config.write_text(block + "\n", encoding="utf-8")
    result = run_case({"name": block, "argv": ["tune", "oval", "--config", str(config), "--out", "{tmp}/tune",
                                               "--iterations", "1", "--validate-laps", "0"]}, tmp_path)
    assert result.outcome == "error", result
    assert phrase in result.message, result.message
    assert str(config) in result.message, result.message
    assert not (tmp_path / "tune").exists()
