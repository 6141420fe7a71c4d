"""`--vehicle`, `--lap-timeout`, `--margin` on `vpbo race` and `vpbo tune`; the tuning config's `vehicle` key."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from vpbo import cli
from vpbo.errors import ConfigError
from vpbo.tuning.settings import TuningSettings
from vpbo.vehicle import VehicleParams


def _invoke(args: list[str]):
    cli._register()
    return CliRunner().invoke(cli.cli, args)


def _one_error_line(result) -> str:
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("vpbo: error:"), result.output
    return lines[0]


@pytest.mark.parametrize("command", ["race", "tune"])
@pytest.mark.parametrize(("text", "phrase"), [
    ("mass: -1\n", "mass"), ("wheel_count: 4\n", "wheel_count"), ("tyre_model: slick\n", "tyre_model"),
    ("mass: [1\n", "car.yaml"),
])
def test_bad_vehicle_file_is_one_line_and_exit_2(tmp_path, command: str, text: str, phrase: str) -> None:
    car = tmp_path / "car.yaml"
    car.write_text(text)
    out = tmp_path / "out"
    args = (["race", "--track", "four_corners", "--laps", "1"] if command == "race"
            else ["tune", "four_corners", "--iterations", "1", "--validate-laps", "0"])
    r = _invoke([*args, "--vehicle", str(car), "--out", str(out)])
    assert r.exit_code == 2
    line = _one_error_line(r)
    assert phrase in line and str(car) in line
    assert not out.exists()


def test_unknown_vehicle_preset_is_one_line(tmp_path) -> None:
    r = _invoke(["race", "--vehicle", "kart", "--laps", "1", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "kart" in _one_error_line(r)


def test_race_with_the_gym_car_records_it_and_the_margin(tmp_path) -> None:
    out = tmp_path / "out"
    # oval: with the gym's body equations (braking without a yaw moment) VTAPP spins this car on
    # four_corners' hairpins, as the gym's own car hits a wall there (docs/results.md)
    r = _invoke(["race", "--planner", "vtapp", "--vehicle", "f1tenth_gym", "--track", "oval", "--laps", "1",
                 "--margin", "0.2", "--quiet", "--out", str(out)])
    assert r.exit_code == 0, r.output
    race = json.loads((out / "summary.json").read_text())["race"]
    assert VehicleParams.from_dict(race["vehicle"]) == VehicleParams.preset("f1tenth_gym")
    assert race["options"]["raceline_margin"] == 0.2


def test_lap_timeout_stops_the_race(tmp_path) -> None:
    r = _invoke(["race", "--planner", "vtapp", "--laps", "1", "--lap-timeout", "2", "--quiet",
                 "--out", str(tmp_path / "o")])
    assert r.exit_code == 3 and "stopped: timeout" in r.output


def test_default_lap_timeout_scales_with_the_limits_lap() -> None:
    from vpbo.race import make_setup
    from vpbo.race.setup import TIMEOUT_FACTOR
    from vpbo.track import load_track

    setup = make_setup(load_track("oval"), "vtapp")
    assert setup.race_config(1).lap_timeout == pytest.approx(TIMEOUT_FACTOR * setup.limits.lap_time)
    assert setup.race_config(1, 100.0).lap_timeout == 100.0


def test_settings_vehicle_key() -> None:
    gym = VehicleParams.preset("f1tenth_gym")
    assert TuningSettings.from_dict({"vehicle": "f1tenth_gym"}).vehicle == gym
    heavy = TuningSettings.from_dict({"vehicle": {"preset": "f1tenth_gym", "mass": 4.0}}).vehicle
    assert heavy == gym.with_overrides(mass=4.0)
    assert TuningSettings.from_dict({"vehicle": {"mass": 4.0}}).vehicle == VehicleParams(mass=4.0)
    stored = TuningSettings(vehicle=gym).to_dict()
    assert TuningSettings.from_dict(stored).vehicle == gym
    assert "vehicle" not in TuningSettings().to_dict()  # the default car: settings hashes of earlier runs hold
    with pytest.raises(ConfigError, match="settings: vehicle: .*mass"):
        TuningSettings.from_dict({"vehicle": {"mass": "heavy"}})
    with pytest.raises(ConfigError, match="settings: vehicle: .*kart"):
        TuningSettings.from_dict({"vehicle": "kart"})


def test_tune_records_the_car_and_resume_refuses_another(tmp_path) -> None:
    out = tmp_path / "run"
    base = ["tune", "four_corners", "--validate-laps", "0", "--quiet", "--out", str(out)]
    r = _invoke([*base, "--iterations", "0", "--vehicle", "f1tenth_gym", "--lap-timeout", "40", "--margin", "0.25"])
    assert r.exit_code == 0, r.output
    stored = json.loads((out / "settings.json").read_text())["settings"]
    assert VehicleParams.from_dict(stored["vehicle"]) == VehicleParams.preset("f1tenth_gym")
    assert stored["race"]["lap_timeout"] == 40 and stored["setup"]["raceline_margin"] == 0.25
    before = (out / "settings.json").read_text()
    r = _invoke([*base, "--iterations", "0", "--resume", "--vehicle", "f1tenth"])
    assert r.exit_code == 2 and "vehicle" in _one_error_line(r)
    assert (out / "settings.json").read_text() == before
    r = _invoke([*base, "--iterations", "0", "--resume"])  # the recorded car
    assert r.exit_code == 0, r.output
