"""The standard set-up: options and the planner spec they produce."""

from __future__ import annotations

import json
import math

import pytest
from click.testing import CliRunner

from vpbo import cli
from vpbo.errors import ConfigError
from vpbo.race import SetupOptions, make_setup
from vpbo.track import load_track
from vpbo.tuning import TuningSettings


@pytest.fixture(scope="module")
def oval():
    return load_track("oval")


def test_default_setup_has_the_planner_additions(oval) -> None:
    spec = make_setup(oval, "vpmpcc").spec
    assert spec.friction_aware and spec.model == "dynamic" and len(spec.vehicle_dynamics) == 25
    assert spec.delay_compensation == 0.0  # the servo lag is in the model; the default car has no dead time
    assert math.isfinite(spec.steer_rate_max) and math.isfinite(spec.accel_max)
    kinematic = make_setup(oval, "vpmpcc", options=SetupOptions(additions=(
        "slip", "boundary", "step_regularization", "plant_delay"))).spec
    assert kinematic.command_change_penalty and kinematic.speed_from_measurement
    assert kinematic.delay_compensation == 0.15 and kinematic.understeer_curve


@pytest.mark.parametrize("controller", ["vpmpcc", "mpcc"])
def test_as_printed_drops_the_friction_limit_and_every_addition(oval, controller: str) -> None:
    options = SetupOptions(as_printed=True)
    assert not options.friction_aware and not options.nonlinear_understeer
    setup = make_setup(oval, controller, options=options)
    spec = setup.spec
    assert not spec.friction_aware
    assert spec.steer_rate_max == spec.accel_max == spec.brake_max == math.inf
    assert spec.delay_compensation == 0.0 and spec.understeer_gradient == 0.0 and spec.understeer_curve == ()
    assert not spec.command_change_penalty and not spec.speed_from_measurement
    assert setup.planner_label == "as printed"
    assert make_setup(oval, controller, options=SetupOptions(friction_aware=False)).planner_label == (
        "friction limit off")


def test_as_printed_in_tuning_settings_round_trips_and_is_validated() -> None:
    s = TuningSettings.from_dict({"setup": {"as_printed": True}})
    assert s.setup.as_printed and not s.setup.friction_aware
    again = TuningSettings.from_dict(json.loads(json.dumps(s.to_dict())))
    assert again.setup == s.setup
    with pytest.raises(ConfigError, match="setup: as_printed: expected true or false"):
        TuningSettings.from_dict({"setup": {"as_printed": "yes"}})


def test_cli_race_as_printed_labels_the_table(tmp_path) -> None:
    cli._register()
    res = CliRunner().invoke(cli.cli, ["race", "--as-printed", "--laps", "1", "--out", str(tmp_path)])
    assert res.exit_code == 3, res.output  # it leaves the track on the first lap
    assert "vpmpcc (as printed)" in res.output
