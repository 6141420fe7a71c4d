"""One overwrite rule for every command that writes: its own earlier output, anything else only with --force.

Each case puts files that vpbo did not write where a command is about to
write, runs the command and expects one ``vpbo: error:`` line, exit status 2
and every file as it was (``run_case`` classifies a changed or a new file as
an overwrite). The same commands then replace their own earlier output
without ``--force``, and foreign files with it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from harness import CaseResult, run_case

from vpbo._outputs import MANIFEST_NAME, check_outputs, is_own_output, record_outputs
from vpbo.errors import VpboError

FOREIGN = b"a file of the user's, not vpbo's\n"


def _put(*names: str) -> Callable[[Path], None]:
    def prepare(work: Path) -> None:
        for name in names:
            path = work / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(FOREIGN)
    return prepare


def _race_dir(work: Path) -> None:
    """A directory that looks like a race output to ``vpbo report``, with a report.html of the user's."""
    (work / "race").mkdir()
    (work / "race" / "summary.json").write_text("{}")
    (work / "race" / "log.csv").write_text("t\n")
    (work / "race" / "report.html").write_bytes(FOREIGN)


REFUSED: list[tuple[dict[str, Any], Callable[[Path], None]]] = [
    ({"name": "race --out over a summary.json and log.csv",
      "argv": ["race", "--track", "oval", "--planner", "vtapp", "--laps", "1", "--out", "{tmp}/race"]},
     _put("race/summary.json", "race/log.csv")),
    ({"name": "race --out --plot over a figure",
      "argv": ["race", "--track", "oval", "--planner", "vtapp", "--laps", "1", "--plot", "--out", "{tmp}/race"]},
     _put("race/speed.png")),
    ({"name": "race --out --report over a report.html",
      "argv": ["race", "--track", "oval", "--planner", "vtapp", "--laps", "1", "--report", "--out", "{tmp}/race"]},
     _put("race/report.html")),
    ({"name": "raceline --csv over a file", "argv": ["raceline", "oval", "--csv", "{tmp}/oval_raceline.csv"]},
     _put("oval_raceline.csv")),
    ({"name": "raceline --csv over the centerline CSV beside it",
      "argv": ["raceline", "oval", "--csv", "{tmp}/oval_raceline.csv"]},
     _put("oval_centerline.csv")),
    ({"name": "raceline --plot over a file", "argv": ["raceline", "oval", "--plot", "{tmp}/line.png"]},
     _put("line.png")),
    ({"name": "tracks from-map --out over a file",
      "argv": ["tracks", "from-map", "{tmp}/any_map.yaml", "--out", "{tmp}/mine.yaml"]},
     _put("mine.yaml")),
    ({"name": "tracks from-map --plot over a file",
      "argv": ["tracks", "from-map", "{tmp}/any_map.yaml", "--out", "{tmp}/new.yaml", "--plot", "{tmp}/map.png"]},
     _put("map.png")),
    ({"name": "tracks generate --out over a file",
      "argv": ["tracks", "generate", "--seed", "3", "--out", "{tmp}/mine.yaml"]},
     _put("mine.yaml")),
    ({"name": "tracks export into a folder with a file of the same name",
      "argv": ["tracks", "export", "oval", "{tmp}/maps"]},
     _put("maps/oval_raceline.csv")),
    ({"name": "tracks export --format f1tenth_gym over a map image",
      "argv": ["tracks", "export", "oval", "{tmp}/maps", "--format", "f1tenth_gym"]},
     _put("maps/oval/oval_map.png")),
    ({"name": "report --out over a file", "argv": ["report", "{tmp}/race", "--out", "{tmp}/page.html"]},
     lambda work: (_race_dir(work), _put("page.html")(work))),
    ({"name": "report over a report.html it did not write", "argv": ["report", "{tmp}/race"]}, _race_dir),
    ({"name": "lap-log --out over a file", "argv": ["lap-log", "{tmp}/no_bag", "--out", "{tmp}/laps.csv"]},
     _put("laps.csv")),
]
"""Commands over files they did not write: ``(case, prepare)``, the case in the form of ``tests/data/bad``."""


def run_refused(root: Path) -> list[CaseResult]:
    """Every case of :data:`REFUSED`, each in its own directory under ``root`` (also ``tests/faults/report.py``)."""
    results = []
    for i, (case, prepare) in enumerate(REFUSED):
        work = root / f"house{i:02d}"
        work.mkdir(parents=True)
        prepare(work)
        results.append(run_case(case, work, folder=work))
    return results


@pytest.mark.parametrize(("case", "prepare"), REFUSED, ids=[c["name"] for c, _ in REFUSED])
def test_a_command_refuses_files_it_did_not_write(tmp_path: Path, case: dict[str, Any],
                                                  prepare: Callable[[Path], None]) -> None:
    prepare(tmp_path)
    result = run_case(case, tmp_path, folder=tmp_path)
    assert result.outcome == "error", result
    assert "pass --force" in result.message and "\n" not in result.message
    assert not (tmp_path / MANIFEST_NAME).exists()


def test_raceline_replaces_its_own_csvs_and_foreign_ones_only_with_force(tmp_path: Path) -> None:
    argv = ["raceline", "oval", "--csv", "{tmp}/oval_raceline.csv"]
    assert run_case({"name": "first", "argv": argv}, tmp_path, folder=tmp_path).outcome == "accepted"
    line, center = tmp_path / "oval_raceline.csv", tmp_path / "oval_centerline.csv"
    assert is_own_output(line) and is_own_output(center)
    again = run_case({"name": "again", "argv": argv + ["--friction-scale", "0.8"]}, tmp_path, folder=tmp_path)
    assert again.outcome == "overwrite"  # its own files, replaced without --force (run_case reports the change)
    assert is_own_output(line)
    line.write_bytes(line.read_bytes() + b"# edited by hand\n")  # no longer what vpbo wrote
    refused = run_case({"name": "edited", "argv": argv}, tmp_path, folder=tmp_path)
    assert refused.outcome == "error" and "oval_raceline.csv" in refused.message
    assert line.read_bytes().endswith(b"# edited by hand\n")
    forced = run_case({"name": "forced", "argv": argv + ["--force"]}, tmp_path, folder=tmp_path)
    assert forced.outcome == "overwrite" and is_own_output(line)


def test_export_then_from_map_replace_their_own_output(tmp_path: Path) -> None:
    export = {"name": "export", "argv": ["tracks", "export", "oval", "{tmp}/maps"]}
    assert run_case(export, tmp_path, folder=tmp_path).outcome == "accepted"
    assert run_case(export, tmp_path, folder=tmp_path).outcome == "accepted"  # same bytes again: no change
    from_map = {"name": "from-map", "argv": ["tracks", "from-map", "{tmp}/maps/oval_map.yaml", "--out",
                                             "{tmp}/back.yaml"]}
    assert run_case(from_map, tmp_path, folder=tmp_path).outcome == "accepted"
    assert run_case(from_map, tmp_path, folder=tmp_path).outcome == "accepted"
    assert is_own_output(tmp_path / "back.yaml")


def test_race_replaces_its_own_output_and_report_its_own_page(tmp_path: Path) -> None:
    race = {"name": "race", "argv": ["race", "--track", "oval", "--planner", "vtapp", "--laps", "1", "--out",
                                     "{tmp}/race", "--report", "-q"]}
    first = run_case(race, tmp_path, folder=tmp_path)
    assert first.outcome == "accepted", first
    summary = json.loads((tmp_path / "race" / "summary.json").read_text())
    assert summary["summary"]["laps_completed"] == 1
    second = run_case(race, tmp_path, folder=tmp_path)
    assert second.outcome in ("accepted", "overwrite"), second  # timings in summary.json differ between runs
    assert is_own_output(tmp_path / "race" / "summary.json")
    page = run_case({"name": "report", "argv": ["report", "{tmp}/race", "-q"]}, tmp_path, folder=tmp_path)
    assert page.outcome in ("accepted", "overwrite"), page
    assert is_own_output(tmp_path / "race" / "report.html")


def test_the_rule_itself(tmp_path: Path) -> None:
    mine, theirs = tmp_path / "mine.txt", tmp_path / "theirs.txt"
    mine.write_text("vpbo wrote this\n")
    theirs.write_text("the user wrote this\n")
    record_outputs([mine])
    check_outputs([mine, tmp_path / "absent.txt"])  # own output and a new file: allowed
    with pytest.raises(VpboError, match="theirs.txt: exists; pass --force"):
        check_outputs([mine, theirs])
    check_outputs([theirs], force=True)
    with pytest.raises(VpboError, match="is a directory"):
        check_outputs([tmp_path], force=True)  # a directory in the way is never replaced
    (tmp_path / MANIFEST_NAME).write_text("not json")
    assert not is_own_output(mine)  # a damaged manifest lists nothing: the safe side
