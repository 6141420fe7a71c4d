"""The experiment drivers: their formulas by hand, and the small modes end to end."""

from __future__ import annotations

import json
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

from vpbo.experiments.table1 import _ratios, _stats

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_paper_ratios_from_the_papers_table() -> None:
    """The paper's Table I: (133 - 76) / 133 = 42.86 %, (16.12 - 17.73) / 17.73 = -9.07 %."""
    base = {"convergence_iteration": _stats([133.0]), "iterations_to_target": {"2%": _stats([133.0])},
            "optimal_lap_time": _stats([17.73])}
    ofr = {"convergence_iteration": _stats([76.0]), "iterations_to_target": {"2%": _stats([76.0])},
           "optimal_lap_time": _stats([16.12])}
    r = _ratios(base, ofr)
    assert r["training_efficiency"] == pytest.approx(0.4286, abs=1e-4)
    assert r["lap_time_change"] == pytest.approx(-0.0908, abs=1e-4)
    assert r["training_efficiency_to_target"]["2%"] == pytest.approx(0.4286, abs=1e-4)


def test_stats_count_never_reached_as_infinite() -> None:
    s = _stats([10.0, 20.0, float("inf"), float("inf"), float("inf")])
    assert s["median"] is None and s["min"] == 10.0 and s["n"] == 5
    s = _stats([10.0, 40.0, 20.0, float("inf"), 30.0, None])
    assert s["median"] == 30.0 and s["n"] == 5


def _run(name: str, out: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "argv", [name, "--small", "--out", str(out)])
    runpy.run_path(str(EXAMPLES / name), run_name="__main__")


def test_reproduce_table1_small(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _run("reproduce_table1.py", tmp_path, monkeypatch)
    summary = json.loads((tmp_path / "table1.json").read_text())
    assert {r["objective"] for r in summary["runs"]} == {
        "baseline", "ofr", "ofr_relative", "ablation1", "ablation2", "ablation3"}
    assert all(r["evaluations"] == 3 for r in summary["runs"])
    assert summary["objectives"]["baseline"]["vs_baseline"]["training_efficiency"] == 0.0
    assert (tmp_path / "table1_convergence.png").stat().st_size > 0
    from vpbo.experiments import table1_markdown

    text = table1_markdown(summary)
    assert text.count("\n") == 2 + 6 and "| ofr_relative |" in text
    assert "| ofr |" in text and "failed evaluations" in text
    # Resuming a finished experiment evaluates nothing again.
    before = (tmp_path / "ofr" / "seed0" / "evaluations.jsonl").read_text()
    _run("reproduce_table1.py", tmp_path, monkeypatch)
    assert (tmp_path / "ofr" / "seed0" / "evaluations.jsonl").read_text() == before


def test_reproduce_table2_small(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _run("reproduce_table2.py", tmp_path, monkeypatch)
    summary = json.loads((tmp_path / "table2.json").read_text())
    lim = summary["limits"]
    for key in ("friction_on", "friction_off"):
        assert [r["controller"] for r in summary[key]] == ["vpmpcc", "vtapp", "mpcc"]
        for row in summary[key]:
            if row["laps"]:
                t = row["mean_lap_time"]
                assert row["lap_time_gap"] == pytest.approx((t - lim["lap_time"]) / t, rel=1e-9)
                assert row["vp_ratio"] == pytest.approx(row["mean_vp"] / lim["mean_vp"], rel=1e-9)
    assert summary["friction_on"][1]["laps"] == 2  # VTAPP has no planner options to switch
    for planner in ("vpmpcc", "mpcc"):  # each optimum's validation is beside its tuning log
        validation = json.loads((tmp_path / f"tune-{planner}" / "validation.json").read_text())
        assert validation["validated"] == summary["optima"][planner]["validated"]
    assert (tmp_path / "table2_lap.png").stat().st_size > 0
    from vpbo.experiments import table2_markdown

    text = table2_markdown(summary, "friction_off")
    assert text.count("\n") == 2 + 4 and "| vehicle limits |" in text and "| vtapp |" in text
    # The seeds' table: two copies of this run, the second with VTAPP 0.1 s slower.
    from vpbo.experiments import summarize_seeds, table2_seeds_markdown

    for k, extra in ((3, 0.0), (4, 0.1)):
        data = json.loads((tmp_path / "table2.json").read_text())
        data["friction_on"][1]["mean_lap_time"] += extra
        (tmp_path / "many" / f"seed{k}").mkdir(parents=True)
        (tmp_path / "many" / f"seed{k}" / "table2.json").write_text(json.dumps(data))
    seeds = summarize_seeds(tmp_path / "many", (3, 4, 5))  # seed 5 was never run
    assert list(seeds["seeds"]) == ["3", "4"]
    t_vtapp = summary["friction_on"][1]["mean_lap_time"]
    assert seeds["spread"]["vtapp"]["mean_lap_time"] == pytest.approx([t_vtapp, t_vtapp + 0.1])
    assert seeds["spread"]["vtapp"]["completed"] == "2/2"
    assert json.loads((tmp_path / "many" / "table2_seeds.json").read_text())["spread"] == seeds["spread"]
    lines = table2_seeds_markdown(seeds).splitlines()
    assert lines[0] == "| seed | vpmpcc | vtapp | mpcc |" and len(lines) == 4 and "N_p = " in lines[2]


def test_transfer_small(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _run("transfer.py", tmp_path, monkeypatch)
    rows = json.loads((tmp_path / "transfer.json").read_text())["rows"]
    assert {r["condition"] for r in rows} == {"nominal", "mu -10%"}
    assert {r["method"] for r in rows} == {"vpmpcc (tuned)", "vpmpcc (generic default)", "vtapp", "mpcc"}
    nominal = [r for r in rows if r["condition"] == "nominal" and r["method"] == "vtapp"][0]
    assert nominal["laps"] == 1 and np.isfinite(nominal["vp_ratio"])
    from vpbo.experiments import transfer_markdown

    text = transfer_markdown(json.loads((tmp_path / "transfer.json").read_text()))
    assert text.splitlines()[0] == "| track | plant | vpmpcc (tuned) | vpmpcc (generic default) | vtapp | mpcc |"
    assert len(text.splitlines()) == 2 + 2
