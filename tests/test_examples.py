"""The examples run end to end."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.mark.parametrize("name", ["race_four_corners.py"])
def test_example_runs(name: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(sys, "argv", [name, "1"])
    runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    assert "1/1 laps" in capsys.readouterr().out


def test_example_config_and_params_files_load() -> None:
    from vpbo.planner.theta import ParamsFile, check_theta_range
    from vpbo.tuning import TuningSettings

    settings = TuningSettings.from_yaml(EXAMPLES / "robust_tuning.yaml")
    assert [p.mu_scale for p in settings.plants] == [0.9, 1.0, 1.0] and settings.plants[1].latency == 0.05
    assert settings.plants[2].mass_scale == 1.1
    generic = TuningSettings.from_yaml(EXAMPLES / "generic_tuning.yaml")
    assert generic.tracks == ("oval", "technical", "circuit_2", "circuit_6") and generic.plants[0].mu_scale == 0.9
    assert TuningSettings.from_yaml(EXAMPLES / "mpcc_tuning.yaml").tracks == ("oval", "technical")
    for path in sorted((EXAMPLES / "params").glob("*.json")):
        params = ParamsFile.load(path)
        assert params.planner == ("mpcc" if path.name.startswith("default_mpcc") else "vpmpcc")
        assert params.track == "four_corners"
        check_theta_range(params.theta, str(path))


@pytest.mark.slow
def test_simulated_car_example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                               capsys: pytest.CaptureFixture[str]) -> None:
    # The ask/tell loop with the simulator as the car, through separate `vpbo` processes: one evaluation.
    monkeypatch.setattr(sys, "argv", ["simulated_car.py", str(tmp_path / "run"), "1"])
    runpy.run_path(str(EXAMPLES / "simulated_car.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert out.startswith("0001: J ") and "1 evaluations" in out and "outstanding: none" in out
    assert (tmp_path / "run" / "best.json").is_file()


def test_ask_tell_example(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """Four threads, four trials pending at all times, told out of order (in the order of their
    seeded durations, so the run is the same under any load): 40 evaluations reach
    the grid-restricted Branin minimum 0.43234 (x1 = -3.0792, x2 = 12, found by a bounded
    scalar search per grid value) within 0.01, with the crash region's failures told without a
    value and x2 returned as an int."""
    monkeypatch.setattr(sys, "argv", ["ask_tell.py", "40"])
    ns = runpy.run_path(str(EXAMPLES / "ask_tell.py"), run_name="not_main")
    opt = ns["main"](40)
    assert opt.n_observations == 40 and len(opt.pending) == 0
    assert opt.best[1] == pytest.approx(0.43234, abs=0.01)
    assert opt.best_params["x2"] == 12 and type(opt.best_params["x2"]) is int
    assert all(v != v for v, f in zip(opt.y, opt.failed, strict=True) if f)  # failures hold nan
    U = opt.space.to_unit(opt.X)
    assert len({tuple(u) for u in U.round(9)}) == 40
    assert "40 evaluations" in capsys.readouterr().out
