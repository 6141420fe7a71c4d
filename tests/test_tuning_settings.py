"""Tuning settings: the YAML schema, the search space and the problem resolved on a set-up."""

from __future__ import annotations

import dataclasses
import json
import math
import textwrap

import pytest

from vpbo.bo import OptimizerConfig
from vpbo.errors import ConfigError
from vpbo.objective import ObjectiveConfig
from vpbo.race import make_setup
from vpbo.track import load_track
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.settings import SpaceSettings, TuningSettings

FAST_OPT = OptimizerConfig(n_initial=3, n_candidates=256, n_restarts_optimizer=0, n_refine=1, seed=3)
FAST = TuningSettings(optimizer=FAST_OPT)


@pytest.fixture(scope="module")
def setup():
    return make_setup(load_track("four_corners"), "vpmpcc")


def test_default_space_is_the_paper_theta_with_an_integer_horizon_grid(setup):
    prob = TuningProblem.from_settings(setup, TuningSettings())
    assert prob.space.names == ("N_p", "q_v", "gamma", "q_con", "q_lag", "q_dv", "q_ddelta", "q_dvp", "xi")
    n_p = prob.space.dims[0]
    # floor(0.1 * D_ref) stages up to the cap of 40, step 2
    assert n_p.integer and n_p.step == 2
    assert n_p.low == math.floor(0.1 * setup.reference_length)
    assert n_p.high == n_p.low + 2 * ((40 - n_p.low) // 2)
    assert prob.space.bounds[1:].tolist() == [[1, 50], [1, 10], [1, 10], [1, 10], [0.1, 20], [1, 50], [1, 20],
                                              [0.01, 0.4]]
    theta = prob.theta([12, 3, 6, 3.9, 1, 19, 28, 15.7, 0.3])
    assert theta.N_p == 12 and theta.q_dvp == 15.7


def test_objective_is_scaled_to_the_track(setup):
    prob = TuningProblem.from_settings(setup, TuningSettings())
    t_limit = setup.limits.lap_time
    scaled = ObjectiveConfig.for_track(t_limit, setup.reference_length)
    assert prob.objective == dataclasses.replace(scaled, J_fail=2.0 * scaled.J_fail)
    assert prob.objective.t_lb == pytest.approx(1.108 * t_limit)
    assert prob.objective.J_fail == pytest.approx(2.0 * 1.108 * t_limit)
    given = TuningProblem.from_settings(setup, TuningSettings.from_dict({"objective": {"J_fail": 30.0}}))
    assert given.objective.J_fail == 30.0
    assert prob.race.laps == 3
    assert prob.race.lap_timeout == pytest.approx(3.0 * t_limit)


def test_mpcc_space_fixes_unused_weights_and_fraction_horizon_follows_the_paper():
    mpcc = make_setup(load_track("four_corners"), "mpcc")
    prob = TuningProblem.from_settings(mpcc, TuningSettings())
    assert "q_v" not in prob.space.names and "q_dvp" not in prob.space.names and prob.space.ndim == 7
    theta = prob.theta(prob.space.bounds[:, 0])
    assert theta.q_v == 0.0 and theta.q_dvp == 1.0
    data = {"space": {"dims": [{"name": "N_p", "low": 0.1, "high": 0.5}], "fixed": {}}}
    prob = TuningProblem.from_settings(mpcc, TuningSettings.from_dict(data))
    assert prob.space.ndim == 9 and not prob.space.dims[0].integer
    assert prob.theta([0.2, 3, 6, 3.9, 1, 19, 28, 15.7, 0.3]).N_p == math.floor(0.2 * mpcc.reference_length)


def test_settings_round_trip_and_yaml(tmp_path):
    text = textwrap.dedent("""
        objective: {kind: baseline, alpha: 5.0, lambdas: [20, 10, 0.5, -100]}
        optimizer: {n_initial: 4, seed: 7}
        space:
          horizon: {min: 6, max: 20, step: 2}
          dims: [{name: q_v, low: 1.0, high: 20.0, log: true}]
        laps: {warmup: 1, timed: 3, aggregate: mean}
        race: {lap_timeout: 25.0}
        simulator: {mu_scale: 0.95}
        setup: {friction_aware: false, rvp_friction: 0.8}
        start_from_default: true
    """)
    path = tmp_path / "tune.yaml"
    path.write_text(text)
    s = TuningSettings.from_yaml(path)
    assert s.objective_kind == "baseline" and s.optimizer.seed == 7 and s.laps.timed == 3
    assert s.space.dims[0].log and s.simulator.mu_scale == 0.95
    assert not s.setup.friction_aware and s.setup.rvp_friction == 0.8 and s.setup.lateral_limit == 0.85
    again = TuningSettings.from_dict(json.loads(json.dumps(s.to_dict())))
    assert again == s
    assert s.with_options(objective="ofr", seed=1, n_initial=2).optimizer.n_initial == 2


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("optimiser: {seed: 1}\n", "'optimiser'"),
        ("optimizer: {seeds: 1}\n", "'seeds'"),
        ("objective: {lambda: [1, 2, 3, -4]}\n", "'lambda'"),
        ("space: {horizon: {min: 6, maximum: 30}}\n", "'maximum'"),
        ("laps: {warm_up: 1}\n", "'warm_up'"),
        ("race: {timeout: 3}\n", "'timeout'"),
        ("simulator: {friction: 1}\n", "'friction'"),
        ("setup: {rvp_friction: 1.5}\n", "rvp_friction: must be a number in (0, 1]"),
        ("setup: {friction_limit: false}\n", "'friction_limit'"),
        ("setup: {friction_aware: 0}\n", "friction_aware"),
    ],
)
def test_config_errors_name_file_and_key(tmp_path, text, key):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        TuningSettings.from_yaml(path)
    assert str(path) in str(info.value) and key in str(info.value)


def test_space_beyond_the_params_file_range_is_refused(setup):
    bad = TuningSettings(space=SpaceSettings.from_dict({"dims": [{"name": "gamma", "low": 1, "high": 40}]}))
    with pytest.raises(ConfigError, match="gamma"):
        TuningProblem.from_settings(setup, bad)


def test_plants_section_round_trip_and_errors(tmp_path):
    s = TuningSettings.from_dict({"plants": [{"mu_scale": 0.9}, {"latency": 0.05}]})
    assert [p.mu_scale for p in s.plants] == [0.9, 1.0] and s.plants[1].latency == 0.05
    assert TuningSettings.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    path = tmp_path / "tune.yaml"
    path.write_text("plants: {mu_scale: 0.9}\n")
    with pytest.raises(ConfigError, match="plants: expected a list"):
        TuningSettings.from_yaml(path)
    path.write_text("plants: [{mu: 0.9}]\n")
    with pytest.raises(ConfigError, match=r"plants\[0\]"):
        TuningSettings.from_yaml(path)


def test_paper_space_is_the_paper_theta():
    from vpbo.bo import Dimension, Space
    from vpbo.planner.theta import THETA_LOWER, THETA_NAMES, THETA_UPPER
    from vpbo.tuning.problem import paper_space

    space = paper_space()
    assert space == Space(tuple(Dimension(n, lo, hi) for n, lo, hi in zip(THETA_NAMES, THETA_LOWER, THETA_UPPER)))
    assert space.names == THETA_NAMES and not any(d.integer or d.log for d in space.dims)
    assert space.bounds[0].tolist() == [0.1, 1.0] and space.bounds[-1].tolist() == [0.01, 0.4]


def test_race_settings_share_race_config_defaults(setup):
    from vpbo.race import RaceConfig
    from vpbo.tuning.settings import RaceSettings

    race, config = RaceSettings(), RaceConfig()
    for name in ("stall_speed", "stall_time", "log_substeps"):
        assert getattr(race, name) == getattr(config, name)
    built = RaceSettings(lap_timeout=25.0, stall_time=3.0).race_config(4, 0.05, 10.0)
    assert built == RaceConfig(laps=4, control_period=0.05, lap_timeout=25.0, stall_time=3.0)
    assert RaceSettings(timeout_factor=2.0).race_config(3, 0.05, 10.0).lap_timeout == 20.0
    with pytest.raises(ConfigError, match="race: stall_time: must be a number > 0"):
        RaceSettings(stall_time=0.0)


@pytest.mark.parametrize("d_ref", [420.0, 580.0])
def test_default_horizon_grid_falls_back_to_stages_on_a_long_reference_line(d_ref):
    """floor(0.1 * 420) = 42 > 40: the paper's fraction leaves no grid, so the grid runs 6, 8, ..., 40 stages."""
    space = SpaceSettings()
    assert space.horizon_grid(d_ref) == (6, 40, 2)
    note = space.horizon_note(d_ref)
    assert note is not None and f"= {math.floor(0.1 * d_ref)} stages" in note and "\n" not in note
    assert space.horizon_grid(62.8) == (6, 40, 2) and space.horizon_note(62.8) is None  # the paper's track: its rule
    assert space.horizon_grid(385.0) == (38, 40, 2) and space.horizon_note(385.0) is None  # two values: still the rule
    with pytest.raises(ConfigError, match="has one value"):
        SpaceSettings(horizon_min=42).horizon_grid(d_ref)  # a horizon min the user chose is kept


def test_the_default_space_builds_on_a_long_generated_circuit():
    """A 1:10 circuit longer than 400 m (not raced): the default problem builds, with one warning line."""
    from vpbo.track.circuits import generate_circuit

    track = next(t for t in (generate_circuit(seed) for seed in range(1, 30)) if t.length > 420.0)
    setup = make_setup(track, "vpmpcc")
    assert math.floor(0.1 * setup.reference_length) > 40
    prob = TuningProblem.from_settings(setup, TuningSettings())
    n_p = prob.space.dims[0]
    assert (n_p.low, n_p.high, n_p.step) == (6, 40, 2)
    assert prob.theta(prob.space.bounds[:, 0]).N_p == 6
    from vpbo.tuning.study import TuningStudy

    warned: list[str] = []
    TuningStudy(setup, TuningSettings(), on_warning=warned.append)
    assert len(warned) == 1 and "from 6 instead" in warned[0]
