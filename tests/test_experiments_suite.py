"""The circuit-suite experiment (vpbo.experiments.suite) in its --small form."""

from __future__ import annotations

import json
from pathlib import Path

import pytest


@pytest.mark.slow
@pytest.mark.codegen
def test_small_suite_writes_rows_and_markdown(tmp_path: Path) -> None:
    """--small races 3 methods × 3 tracks for 2 laps each: 9 rows in suite.json, every one attempting
    2 laps, and suite.md with one column per track and a "completed" column."""
    from vpbo.experiments.suite import main

    out = tmp_path / "suite"
    main(["--small", "--out", str(out)])
    summary = json.loads((out / "suite.json").read_text())
    rows = summary["rows"]
    tracks = ["four_corners", "oval", "circuit_4"]
    methods = ["vpmpcc", "vpmpcc 0.1", "vtapp"]
    assert len(rows) == 9
    assert sorted((r["track"], r["method"]) for r in rows) == sorted((t, m) for t in tracks for m in methods)
    assert all(r["laps_attempted"] == 2 for r in rows)
    assert all(0 <= r["laps"] <= 2 for r in rows)
    assert (out / "suite.csv").is_file()
    lines = (out / "suite.md").read_text().splitlines()
    assert lines[0] == "| method | four_corners | oval | circuit_4 | completed |"
    assert [line.split(" | ")[0].lstrip("| ") for line in lines[2:]] == methods
    for method, line in zip(methods, lines[2:]):
        done = line.rstrip(" |").rsplit(" | ", 1)[1]
        completed = sum(1 for r in rows if r["method"] == method and r["laps"] == r["laps_attempted"])
        assert done == f"{completed}/3"
