"""The planner's additions: PlannerSpec.for_vehicle(additions=, latency=), SetupOptions, labels, CLI."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from vpbo import cli
from vpbo.cli.options import setup_additions
from vpbo.errors import ConfigError, ParamsError
from vpbo.planner import PlannerSpec
from vpbo.planner.spec import ADDITIONS, DEFAULT_ADDITIONS, version_additions
from vpbo.race import RaceConfig, SetupOptions, make_setup
from vpbo.race.setup import TIMEOUT_FACTOR
from vpbo.track import load_track
from vpbo.vehicle import VehicleParams

CAR = VehicleParams()

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
FIRST_RELEASE_PARAMS = EXAMPLES / "params" / "four_corners_vpmpcc_first_release.json"
"""Version 0.1's shipped four_corners θ, tuned with that planner (the shipped θ now is tuned with 0.3's)."""


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    cli._register()
    return CliRunner()


@pytest.fixture(scope="module")
def four_corners():
    return load_track("four_corners")


# --------------------------------------------------------------------------- vehicle


def test_rear_slip_gain_formula() -> None:
    """k = m l_f / (L C_r) with C_r from cornering_stiffness(); ≈ 0.00885 rad s²/m for the default car."""
    _, c_r = CAR.cornering_stiffness()
    expected = CAR.mass * CAR.l_f / (CAR.wheelbase * c_r)
    assert CAR.rear_slip_gain() == pytest.approx(expected, rel=1e-9)
    assert CAR.rear_slip_gain() == pytest.approx(0.00885, abs=5e-6)
    # It is the rear share of the understeer gradient: K = m l_r / (L C_f) - k.
    c_f, _ = CAR.cornering_stiffness()
    assert CAR.understeer_gradient() == pytest.approx(CAR.mass * CAR.l_r / (CAR.wheelbase * c_f) - expected,
                                                      rel=1e-9)


# --------------------------------------------------------------------------- spec


def test_no_additions_is_planner_version_0_1() -> None:
    """additions=() switches every addition off: planner version 0.1's values of each field."""
    assert version_additions("0.1") == ()
    spec = PlannerSpec.for_vehicle(CAR, additions=())
    assert spec.grip == "lateral"
    assert spec.slip_gain == 0.0
    assert spec.boundary_weight == 0.0
    assert spec.regularization == "absolute"
    assert spec.reference_at_position is False
    assert spec.load_aware_steering is False
    assert spec.delay_compensation == 0.15
    assert spec.friction_aware is True


def test_default_additions() -> None:
    """The default (None) is DEFAULT_ADDITIONS: slip, boundary, step regularisation, the plant's delay and
    the dynamic model, which replaces slip and the steering correction by the car's own dynamics."""
    assert DEFAULT_ADDITIONS == ("slip", "boundary", "step_regularization", "plant_delay", "dynamics", "footprint")
    assert version_additions("0.4") == DEFAULT_ADDITIONS and version_additions("0.3") == DEFAULT_ADDITIONS[:5]
    spec = PlannerSpec.for_vehicle(CAR)
    assert spec.cost.boundary_footprint is True and spec.car.car_length == CAR.length
    assert PlannerSpec.for_vehicle(CAR, additions=DEFAULT_ADDITIONS[:5]).cost.boundary_footprint is False
    assert spec == PlannerSpec.for_vehicle(CAR, additions=DEFAULT_ADDITIONS)
    assert spec.model == "dynamic"
    assert spec.slip_gain == 0.0 and spec.understeer_curve == () and spec.understeer_gradient == 0.0
    assert spec.command_change_penalty is False and spec.speed_from_measurement is False
    # the servo lag is in the model: the pose is predicted over the dead time alone (0 for this car)
    assert spec.delay_compensation == CAR.steer_delay == 0.0
    kinematic = PlannerSpec.for_vehicle(CAR, additions=DEFAULT_ADDITIONS[:4])
    assert kinematic.model == "kinematic"
    assert kinematic.slip_gain == pytest.approx(CAR.rear_slip_gain(), rel=1e-12)
    # plant_delay with no latency: the servo lag alone.
    assert kinematic.delay_compensation == pytest.approx(CAR.steer_time_constant, abs=1e-15)
    assert spec.boundary_weight > 0.0
    assert spec.regularization == "step"
    assert spec.grip == "lateral"
    assert spec.reference_at_position is False and spec.load_aware_steering is False


def test_dynamics_delay_is_dead_time_and_latency() -> None:
    """With the dynamic model the pose is predicted over the steering's dead time plus the latency only."""
    gym = VehicleParams.preset("f1tenth_gym")
    spec = PlannerSpec.for_vehicle(gym, latency=0.05)
    assert spec.delay_compensation == pytest.approx(gym.steer_delay + 0.05, abs=1e-12) == pytest.approx(0.07)
    assert len(spec.vehicle_dynamics) == 25


def test_grip_addition() -> None:
    """"grip" selects the friction ellipse, alone or with the defaults."""
    assert PlannerSpec.for_vehicle(CAR, additions=("grip",)).grip == "ellipse"
    assert PlannerSpec.for_vehicle(CAR, additions=(*DEFAULT_ADDITIONS, "grip")).grip == "ellipse"


def test_latency_with_plant_delay() -> None:
    """With plant_delay the pose is predicted over the latency plus the servo lag; without it, a fixed 0.15 s."""
    spec = PlannerSpec.for_vehicle(CAR, latency=0.05, additions=("plant_delay",))
    assert spec.delay_compensation == pytest.approx(0.05 + CAR.steer_time_constant, abs=1e-12)
    assert PlannerSpec.for_vehicle(CAR, latency=0.05, additions=()).delay_compensation == 0.15


def test_unknown_addition_is_named() -> None:
    with pytest.raises(ParamsError, match=r"unknown planner addition 'nope'"):
        PlannerSpec.for_vehicle(CAR, additions=("slip", "nope"))


@pytest.mark.parametrize("latency", [-0.01, float("nan"), float("inf")])
def test_bad_latency(latency: float) -> None:
    with pytest.raises(ParamsError, match="latency must be finite and >= 0"):
        PlannerSpec.for_vehicle(CAR, latency=latency)


def test_dataclass_defaults_are_the_default_car_with_default_additions() -> None:
    """PlannerSpec() is for_vehicle(default car) with the kinematic model (the default additions but
    ``dynamics``) and the linear understeer correction; lists differing fields."""
    a = PlannerSpec()
    b = PlannerSpec.for_vehicle(VehicleParams(), nonlinear_understeer=False, additions=DEFAULT_ADDITIONS[:4])
    diff = {f.name: (getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(PlannerSpec)
            if getattr(a, f.name) != getattr(b, f.name)}
    assert diff == {}


# --------------------------------------------------------------------------- SetupOptions


def test_setup_options_unknown_addition() -> None:
    with pytest.raises(ConfigError) as info:
        SetupOptions(additions=("nope",))
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("setup: additions:") and "'nope'" in msg


@pytest.mark.parametrize("latency", [-1, 1.5, 1.0, True, "0.1"])
def test_setup_options_bad_latency(latency: object) -> None:
    with pytest.raises(ConfigError) as info:
        SetupOptions(latency=latency)  # type: ignore[arg-type]
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("setup: latency")


def test_setup_options_additions_order_and_default() -> None:
    """additions are stored in ADDITIONS order, duplicates dropped; None means DEFAULT_ADDITIONS."""
    assert SetupOptions(additions=("grip", "slip")).additions == ("slip", "grip")
    assert SetupOptions(additions=("grip", "slip", "grip")).additions == ("slip", "grip")
    assert SetupOptions().additions is None
    assert SetupOptions().chosen_additions == DEFAULT_ADDITIONS
    assert SetupOptions(additions=()).chosen_additions == ()
    assert SetupOptions(latency=0.05).latency == 0.05


# --------------------------------------------------------------------------- RaceSetup


@pytest.mark.parametrize(
    "additions, expected",
    [
        (None, "friction limit on"),
        ((), "friction limit on, version 0.1"),
        (DEFAULT_ADDITIONS[:4], "friction limit on, version 0.2"),
        ((*DEFAULT_ADDITIONS, "grip"), "friction limit on, with grip"),
        (tuple(a for a in DEFAULT_ADDITIONS if a != "slip"), "friction limit on, without slip"),
        (("grip", *DEFAULT_ADDITIONS[1:]), "friction limit on, with grip, without slip"),
    ],
)
def test_planner_label(four_corners, additions, expected: str) -> None:
    setup = make_setup(four_corners, options=SetupOptions(additions=additions))
    assert setup.planner_label == expected


def test_planner_label_friction_off_and_as_printed(four_corners) -> None:
    assert make_setup(four_corners, options=SetupOptions(friction_aware=False)).planner_label == "friction limit off"
    assert make_setup(four_corners, options=SetupOptions(as_printed=True)).planner_label == "as printed"


def test_setup_spec_follows_options(four_corners) -> None:
    """make_setup passes additions and latency to for_vehicle."""
    setup = make_setup(four_corners, options=SetupOptions(additions=("plant_delay", "grip"), latency=0.05))
    assert setup.spec == PlannerSpec.for_vehicle(setup.vehicle, additions=("plant_delay", "grip"), latency=0.05)


def test_race_config_timeout_short_track(four_corners) -> None:
    """four_corners' limits lap is ≈ 7.85 s: the timeout is 3 × that, ≈ 23.5 s, not a constant."""
    setup = make_setup(four_corners)
    assert setup.limits.lap_time == pytest.approx(7.85, abs=0.05)
    config = setup.race_config(4)
    assert config.laps == 4
    assert config.lap_timeout == pytest.approx(3 * setup.limits.lap_time) and config.lap_timeout < 25.0
    assert setup.race_config(4, 60.0).lap_timeout == RaceConfig.lap_timeout == 60.0


def test_race_config_timeout_long_track() -> None:
    """On a 330 m circuit the limits lap is over 20 s: the timeout is 3 × that lap time."""
    setup = make_setup(load_track("circuit_1"))
    assert TIMEOUT_FACTOR * setup.limits.lap_time > 60.0
    assert setup.race_config(2).lap_timeout == pytest.approx(3.0 * setup.limits.lap_time, rel=1e-12)


# --------------------------------------------------------------------------- CLI


def test_setup_additions_options() -> None:
    """--planner-version 0.1 → (), with --with grip → (grip,); no option → None; --with grip --without slip
    → defaults + grip − slip; --planner-version 0.2 → the kinematic additions."""
    assert setup_additions("0.1", (), ()) == ()
    assert setup_additions("0.1", ("grip",), ()) == ("grip",)
    assert setup_additions("0.2", (), ()) == ("slip", "boundary", "step_regularization", "plant_delay")
    assert setup_additions("0.3", (), ()) == DEFAULT_ADDITIONS[:5]
    assert setup_additions("0.4", (), ()) == DEFAULT_ADDITIONS
    assert setup_additions(None, (), ()) is None
    expected = tuple(n for n in ADDITIONS if (n in DEFAULT_ADDITIONS or n == "grip") and n != "slip")
    assert setup_additions(None, ("grip",), ("slip",)) == expected
    assert expected == ("boundary", "step_regularization", "plant_delay", "grip", "dynamics", "footprint")


def test_cli_unknown_addition(runner: CliRunner, tmp_path: Path) -> None:
    """--with nope is a usage error: status 2, one error line naming the option and the value, no race."""
    res = runner.invoke(cli.cli, ["race", "--with", "nope", "--out", str(tmp_path / "out")])
    assert res.exit_code == 2
    errors = [line for line in res.output.splitlines() if "error" in line.lower()]
    assert len(errors) == 1, res.output
    assert "'nope'" in errors[0] and "--with" in errors[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.codegen
def test_cli_planner_version(runner: CliRunner, tmp_path: Path) -> None:
    """vpbo race --planner-version 0.1 races one lap and its table row names the version."""
    res = runner.invoke(cli.cli, ["race", "--laps", "1", "--planner-version", "0.1", "--no-plot", "--out",
                                  str(tmp_path), "--params", str(FIRST_RELEASE_PARAMS)])
    assert res.exit_code == 0, res.output
    row = next(line for line in res.output.splitlines() if line.startswith("vpmpcc ("))
    assert "(friction limit on, version 0.1)" in row
    assert "1/1" in row
    assert (tmp_path / "summary.json").is_file()


# --------------------------------------------------------------------------- cost over a race


def _lap_median_cost(log, lap: int) -> float:
    """Median plan cost of the 0-based lap ``lap``."""
    cost, laps = log.column("cost"), log.column("lap")
    values = cost[(laps == lap) & np.isfinite(cost)]
    assert values.size > 50
    return float(np.median(values))


@pytest.mark.slow
@pytest.mark.codegen
def test_plan_cost_is_flat_with_step_regularization(four_corners) -> None:
    """The step regularisation keeps the plan cost flat over laps; version 0.1's absolute one
    grows with the unwrapped arc length and heading (measured: 35.6 → 35.9 vs 41.8 → 97.6 over 25 laps)."""
    from vpbo.planner.theta import ParamsFile

    theta = ParamsFile.load(FIRST_RELEASE_PARAMS).theta  # version 0.1's shipped θ completes laps with both
    default = make_setup(four_corners).race(theta, 6)
    first = make_setup(four_corners, options=SetupOptions(additions=())).race(theta, 6)
    assert default.completed_laps == 6 and first.completed_laps == 6
    d2, d6 = _lap_median_cost(default, 1), _lap_median_cost(default, 5)
    f2, f6 = _lap_median_cost(first, 1), _lap_median_cost(first, 5)
    assert abs(d6 - d2) <= 0.10 * d2
    assert f6 > 1.03 * f2


def test_tune_records_the_additions_by_name(runner: CliRunner, tmp_path: Path) -> None:
    """A new run writes the additions in use into settings.json, not null, so that a later change of the
    default additions cannot change the planner of a resumed run."""
    import json

    out = tmp_path / "run"
    res = runner.invoke(cli.cli, ["tune", "four_corners", "--iterations", "1", "--workers", "1",
                                   "--validate-laps", "0", "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    stored = json.loads((out / "settings.json").read_text())["settings"]["setup"]["additions"]
    assert tuple(stored) == DEFAULT_ADDITIONS


def test_resuming_a_run_without_recorded_additions_warns(runner: CliRunner, tmp_path: Path) -> None:
    """A run whose settings.json names no additions (written through the API with the defaults) resumes with
    today's default additions and says so in one warning line."""
    from vpbo.race import make_setup as setup_for
    from vpbo.tuning import RunOptions, TuningSettings, run_tuning
    from vpbo.tuning.settings import LapSettings

    out = tmp_path / "run"
    settings = TuningSettings(laps=LapSettings(warmup=1, timed=1))
    assert settings.setup.additions is None
    run_tuning(setup_for(load_track("four_corners")), settings, RunOptions(iterations=1, out_dir=out))
    res = runner.invoke(cli.cli, ["tune", "four_corners", "--iterations", "2", "--workers", "1",
                                   "--validate-laps", "0", "--out", str(out), "--resume", "--quiet"])
    assert res.exit_code == 0, res.output
    warnings = [line for line in res.output.splitlines() if line.startswith("vpbo: warning:")]
    assert len(warnings) == 1 and "names no planner additions" in warnings[0] and "dynamics" in warnings[0]
