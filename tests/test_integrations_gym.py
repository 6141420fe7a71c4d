"""vpbo.integrations.f1tenth_gym: the mapping to the gym's conventions, and (with the gym installed) races in it.

The gym's tests skip without f1tenth_gym (install it from its repository, branch v1.0.0, to run them).
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from vpbo.control import Command
from vpbo.errors import ConfigError
from vpbo.export import export_track
from vpbo.integrations.f1tenth_gym import (
    FEATURES,
    GymRace,
    action_from_command,
    gym_config,
    gym_params,
    observation_from_gym,
)
from vpbo.raceline import compute_raceline
from vpbo.track import load_track
from vpbo.vehicle import VehicleParams

GYM_CAR = VehicleParams.preset("f1tenth_gym")
GYM_DEFAULT_PARAMS = {  # f1tenth_gym v1.0.0, F110Env.default_config()["params"]
    "mu": 1.0489, "C_Sf": 4.718, "C_Sr": 5.4562, "lf": 0.15875, "lr": 0.17145, "h": 0.074, "m": 3.74,
    "I": 0.04712, "s_min": -0.4189, "s_max": 0.4189, "sv_min": -3.2, "sv_max": 3.2, "v_switch": 7.319,
    "a_max": 9.51, "v_min": -5.0, "v_max": 20.0, "width": 0.31, "length": 0.58,
}


def _features(**values: float) -> dict[str, float]:
    base = {name: 0.0 for name in FEATURES}
    base.update(values)
    return base


def test_the_preset_gives_the_gyms_default_params() -> None:
    params = gym_params(GYM_CAR)
    assert params.keys() == GYM_DEFAULT_PARAMS.keys()
    for key, value in GYM_DEFAULT_PARAMS.items():
        assert params[key] == pytest.approx(value, rel=1e-12), key
    with pytest.raises(ConfigError, match="linear tyres"):
        gym_params(VehicleParams())
    config = gym_config("four_corners", GYM_CAR)
    assert config["control_input"] == ["speed", "steering_angle"] and config["timestep"] == 0.01
    assert config["observation_config"] == {"type": "features", "features": list(FEATURES)}


def test_observation_mapping() -> None:
    """CG position and body-frame velocities pass through in SI units; the yaw is unwrapped next to the last."""
    obs = observation_from_gym(_features(pose_x=1.5, pose_y=-2.0, pose_theta=0.3, linear_vel_x=4.0,
                                         linear_vel_y=-0.2, ang_vel_z=0.7, delta=0.05), t=1.25)
    assert (obs.t, obs.x, obs.y, obs.psi, obs.vx, obs.vy, obs.yaw_rate, obs.delta) == pytest.approx(
        (1.25, 1.5, -2.0, 0.3, 4.0, -0.2, 0.7, 0.05))
    # The gym wraps its yaw to [0, 2 pi): 2 pi - 0.1 is -0.1 on a first reading ...
    assert observation_from_gym(_features(pose_theta=2 * math.pi - 0.1), 0.0).psi == pytest.approx(-0.1)
    # ... and continues a yaw that has turned past a full circle.
    later = observation_from_gym(_features(pose_theta=0.02), 0.05, previous_psi=2 * math.pi - 0.03)
    assert later.psi == pytest.approx(2 * math.pi + 0.02)
    back = observation_from_gym(_features(pose_theta=2 * math.pi - 0.02), 0.05, previous_psi=-4 * math.pi + 0.01)
    assert back.psi == pytest.approx(-4 * math.pi - 0.02)
    assert observation_from_gym(_features(delta=0.3), 0.0, delta=0.11).delta == 0.11  # the filtered reading


def test_action_order_is_steering_then_speed() -> None:
    action = action_from_command(Command(v=6.5, delta=-0.2))
    assert action.shape == (1, 2)
    np.testing.assert_allclose(action, [[-0.2, 6.5]], rtol=1e-7)


def test_race_table() -> None:
    race = GymRace("vtapp", (9.0, 8.5, 8.7), 3)
    assert race.completed and race.mean_lap_time == pytest.approx(8.6)
    assert race.table(7.74)[-1] == "  mean flying lap 8.600 s (90.0 % of the vehicle limits' speed)"


def test_gym_export_layout(tmp_path) -> None:
    """<maps>/<name>/<name>_map.yaml with exactly the keys of the gym's TrackSpec (no 'mode')."""
    track = load_track("oval")
    out = export_track(track, compute_raceline(track, GYM_CAR), tmp_path, layout="f1tenth_gym")
    assert out.map_yaml == tmp_path / "oval" / "oval_map.yaml"
    spec = yaml.safe_load(out.map_yaml.read_text())
    assert set(spec) == {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"}
    assert (tmp_path / "oval" / spec["image"]).is_file()
    default = export_track(track, compute_raceline(track, GYM_CAR), tmp_path / "ros")
    assert yaml.safe_load(default.map_yaml.read_text())["mode"] == "trinary"  # map_server keeps it


# ------------------------------------------------------------------ with the gym installed


def _maps_dir() -> Path:
    from f1tenth_gym.envs.track import utils

    return Path(utils.__file__).parent.parent.parent.parent / "maps"


def test_export_loads_in_the_gym_unchanged(tmp_path) -> None:
    """``vpbo tracks export --format f1tenth_gym`` into the gym's maps folder; the gym loads it by name."""
    pytest.importorskip("f1tenth_gym")
    from click.testing import CliRunner
    from f1tenth_gym.envs.track import Track as GymTrack

    from vpbo import cli

    maps = _maps_dir()
    target = maps / "oval"
    if target.exists():
        pytest.skip(f"{target} exists already")
    try:
        cli._register()
        r = CliRunner().invoke(cli.cli, ["tracks", "export", "oval", str(maps), "--format", "f1tenth_gym",
                                         "--vehicle", "f1tenth_gym"])
        assert r.exit_code == 0, r.output
        gym_track = GymTrack.from_track_name("oval")
        assert gym_track.spec.resolution == 0.05
        vpbo_track = load_track("oval")
        assert gym_track.centerline.length == pytest.approx(vpbo_track.length, rel=0.01)
        assert gym_track.raceline.length == pytest.approx(compute_raceline(vpbo_track, GYM_CAR).length, rel=0.01)
    finally:
        shutil.rmtree(target, ignore_errors=True)


@pytest.fixture(scope="module")
def gym_env(tmp_path_factory):
    pytest.importorskip("f1tenth_gym")
    from vpbo.integrations.f1tenth_gym import load_gym_track, make_env

    folder = tmp_path_factory.mktemp("maps")
    track = load_track("oval")
    export_track(track, compute_raceline(track, GYM_CAR), folder, layout="f1tenth_gym")
    return make_env(load_gym_track(folder / "oval"), GYM_CAR), track


def test_gym_conventions_against_vpbo_simulator(gym_env) -> None:
    """Same manoeuvre in the gym and in vpbo's simulator with the preset: the CG, the wrapped yaw,
    the body-frame velocities and the servo agree (the same body; tolerances: the standing start)."""
    from vpbo.integrations.f1tenth_gym import action_from_command as act
    from vpbo.sim import SimConfig, Simulator

    env, _ = gym_env
    start = (0.0, 0.0, -0.4)
    obs, _ = env.reset(options={"poses": np.array([start])})
    sim = Simulator(GYM_CAR, None, SimConfig())
    sim.reset(*start)
    psi = None
    for k in range(20):
        cmd = Command(4.0, 0.1 if k >= 10 else 0.0)
        for _ in range(5):
            obs, *_ = env.step(act(cmd))
        o = observation_from_gym(obs["agent_0"], 0.05 * (k + 1), psi)
        psi = o.psi
        sim.step(cmd, 0.05)
    s = sim.state
    assert 0.0 <= float(obs["agent_0"]["pose_theta"]) < 2 * math.pi
    # measured: 1.5 cm, 0.0005 rad, vx 0.07 %, vy 0.7 %, yaw rate 0.1 % (the start, below 0.8 m/s, where the
    # gym switches to its kinematic model at 0.5 m/s and vpbo blends between 0.3 and 0.8 m/s)
    assert o.psi == pytest.approx(s.psi, abs=0.005)
    assert (o.x, o.y) == pytest.approx((s.x, s.y), abs=0.03)
    assert o.vx == pytest.approx(s.vx, rel=0.005)
    assert o.vy < 0.0 and s.vy < 0.0 and o.vy == pytest.approx(s.vy, rel=0.02)  # the CG slides outward
    assert o.yaw_rate == pytest.approx(s.r, rel=0.01)
    assert o.delta == pytest.approx(s.delta, abs=1e-6)  # the same servo: the same grid of angles


def test_vtapp_laps_in_the_gym_match_vpbo_simulator(gym_env) -> None:
    """Two laps of VTAPP on the oval: no collision, lap times within 5 % of vpbo's simulator with the preset."""
    from vpbo.integrations.f1tenth_gym import race_in_gym
    from vpbo.race import make_controller, make_setup

    env, track = gym_env
    setup = make_setup(track, "vtapp", GYM_CAR)
    race = race_in_gym(make_controller(setup), env, track, 2, reference=setup.reference,
                       lap_timeout=setup.race_config(2).lap_timeout)
    assert race.completed and not race.event, race.table()
    own = setup.race(None, 2)
    assert len(own.laps) == 2 and all(lap.completed for lap in own.laps)
    for mine, theirs in zip(race.lap_times, (lap.lap_time for lap in own.laps), strict=True):
        assert mine == pytest.approx(theirs, rel=0.05)


def test_vpmpcc_with_the_shipped_gym_theta_races_in_the_gym(gym_env) -> None:
    """The θ shipped for the f1tenth_gym car, reference line 0.45 m clear: two laps of the oval, no collision."""
    from vpbo.integrations.f1tenth_gym import race_in_gym
    from vpbo.planner.theta import default_params
    from vpbo.race import SetupOptions, make_controller, make_setup

    env, track = gym_env
    setup = make_setup(track, "vpmpcc", GYM_CAR, options=SetupOptions(raceline_margin=0.45))
    theta = default_params("vpmpcc", track.name, GYM_CAR).theta
    race = race_in_gym(make_controller(setup, theta), env, track, 2, reference=setup.reference,
                       lap_timeout=setup.race_config(2).lap_timeout)
    assert race.completed and not race.event, race.table()
    assert all(0.9 * setup.limits.lap_time < t < 2.0 * setup.limits.lap_time for t in race.lap_times)


# ------------------------------------------------- community maps, start pose, collisions
def _community_folder(folder: Path, clockwise: bool) -> Path:
    """A track folder laid out as in f1tenth_racetracks: walls drawn on free paper (a ring of radii 1.5 and
    2.5 m between 10 cm walls, origin at (-5, -5)), the yaml without 'mode', and a centerline CSV with its
    '# x_m, y_m, w_tr_right_m, w_tr_left_m' header, going clockwise or counter-clockwise from (2, 0)."""
    from PIL import Image

    from vpbo.export import FREE, OCCUPIED

    yy, xx = np.mgrid[0:200, 0:200]
    r = np.hypot(xx - 99.5, yy - 99.5) * 0.05
    img = np.full((200, 200), FREE, dtype=np.uint8)
    img[((r > 1.4) & (r <= 1.5)) | ((r >= 2.5) & (r < 2.6))] = OCCUPIED
    out = folder / "Ring"
    out.mkdir()
    Image.fromarray(img).save(out / "Ring_map.png")
    (out / "Ring_map.yaml").write_text("image: Ring_map.png\nresolution: 0.05\norigin: [-5.0, -5.0, 0.000000]\n"
                                       "negate: 0\noccupied_thresh: 0.45\nfree_thresh: 0.196\n", encoding="utf-8")
    th = np.linspace(0.0, 2.0 * np.pi, 60, endpoint=False) * (-1.0 if clockwise else 1.0)
    (out / "Ring_centerline.csv").write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\n" + "".join(
        f"{2 * np.cos(a):.6f}, {2 * np.sin(a):.6f}, 0.45, 0.45\n" for a in th), encoding="utf-8")
    return out


@pytest.mark.parametrize("clockwise", [False, True])
def test_vpbo_track_from_a_community_map_folder(tmp_path, clockwise: bool) -> None:
    """The track is the ring between the walls (not the free paper outside), in the CSV's direction."""
    from vpbo.integrations.f1tenth_gym import track_from_gym_map

    track = track_from_gym_map(_community_folder(tmp_path, clockwise))
    assert track.name == "Ring"
    assert track.length == pytest.approx(2 * np.pi * 2.0, rel=0.01)
    x, y = track.centerline.xy.T
    assert (np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0) == clockwise
    assert np.linalg.norm(track.centerline.xy[0] - [2.0, 0.0]) < 0.1  # started nearest the CSV's first point


def test_footprint_contact_on_a_gym_map() -> None:
    """A 0.58 x 0.31 m car beside a wall: 5 cm clear, then over it (the cells of a gym Track's occupancy map)."""
    from types import SimpleNamespace

    from vpbo.integrations.f1tenth_gym import footprint_contact

    occupancy = np.full((100, 100), 255.0, dtype=np.float32)
    occupancy[60:, :] = 0.0  # a wall from y = 3.0 m up (row 0 at the origin's y)
    gym_track = SimpleNamespace(spec=SimpleNamespace(resolution=0.05, origin=(0.0, 0.0, 0.0)), occupancy_map=occupancy)
    touches, clearance = footprint_contact(gym_track, 2.5, 3.0 - 0.155 - 0.05, 0.0, 0.58, 0.31)
    assert not touches and clearance == pytest.approx(0.05, abs=0.026)  # within a cell
    assert footprint_contact(gym_track, 2.5, 3.0 - 0.155 + 0.02, 0.0, 0.58, 0.31) == (True, 0.0)
    # turned across the wall, the long side reaches it: 0.29 m from the centre
    assert footprint_contact(gym_track, 2.5, 3.0 - 0.2, np.pi / 2, 0.58, 0.31)[0]
    assert footprint_contact(gym_track, 9.9, 1.0, 0.0, 0.58, 0.31) == (True, 0.0)  # off the map


def test_race_in_gym_needs_a_reference_or_a_start() -> None:
    from types import SimpleNamespace

    from vpbo.integrations.f1tenth_gym import race_in_gym

    env = SimpleNamespace(unwrapped=SimpleNamespace(timestep=0.01))
    with pytest.raises(ConfigError, match="reference line"):
        race_in_gym(None, env, load_track("oval"), 1)  # type: ignore[arg-type]


def test_community_folder_loads_in_the_gym_and_vtapp_starts_on_the_reference_line(tmp_path) -> None:
    """The gym reads the folder with its own loaders; the race starts where run_race starts: on the reference
    line at its heading (0.22 m and 0.3 rad from the centerline's origin on four_corners, per the docs)."""
    pytest.importorskip("f1tenth_gym")
    from vpbo.integrations.f1tenth_gym import load_gym_track, make_env, race_in_gym, track_from_gym_map
    from vpbo.race import make_controller, make_setup

    folder = _community_folder(tmp_path, clockwise=False)
    gym_track = load_gym_track(folder)
    assert gym_track.spec.resolution == 0.05 and gym_track.centerline is not None
    track = track_from_gym_map(folder)
    setup = make_setup(track, "vtapp", GYM_CAR)
    env = make_env(gym_track, GYM_CAR)
    seen = []
    controller = make_controller(setup)
    original = controller.reset
    controller.reset = lambda obs: (seen.append(obs), original(obs))[1]  # type: ignore[method-assign]
    race = race_in_gym(controller, env, track, 1, reference=setup.reference, lap_timeout=30.0)
    p = setup.reference.curve.position(0.0)
    assert (seen[0].x, seen[0].y) == pytest.approx((float(p[0]), float(p[1])), abs=1e-6)
    assert seen[0].psi == pytest.approx(float(setup.reference.curve.heading(0.0)), abs=1e-6)
    assert race.completed or race.contact is not None, race.table()


@pytest.mark.slow
def test_the_preset_matches_the_gym_open_loop_over_the_circuits_speed_range() -> None:
    """From 2 to 15 m/s, a steady turn, braking 5 m/s and accelerating 3 m/s in it, and a slalom: after 1 s
    the preset's CG is within 10 cm of the gym car's (measured: 5.4 cm at worst, braking in a turn from
    14 m/s, where both cars spin; every other case within 1.4 cm)."""
    pytest.importorskip("f1tenth_gym")
    from vpbo.experiments.gym_match import TOLERANCE, run

    result = run(speeds=(2.0, 8.0, 11.0, 14.0, 15.0))
    assert result["within"] == result["cases"], result["worst"]
    assert TOLERANCE == 0.10
    assert max(r["v0"] for r in result["results"]) >= 14.0


@pytest.mark.slow
def test_gym_laps_record_of_vtapp_on_the_oval() -> None:
    """The closed-loop experiment's record: VTAPP, 2 laps of the oval in both plants from the same start (measured
    on 10 laps: 7.102 s in the gym, 7.103 s in vpbo's simulator)."""
    pytest.importorskip("f1tenth_gym")
    from vpbo.experiments.gym_laps import race_both

    record = race_both("oval", "vtapp", 2, 0.3)
    assert len(record["gym"]["lap_times"]) == 2 and record["gym"]["event"] == "" and record["gym"]["contact"] is None
    assert len(record["vpbo"]["lap_times"]) == 2
    assert abs(record["gym_vs_vpbo"]) < 0.02


@pytest.mark.slow
def test_gym_laps_with_another_car_keeps_the_gym_car_and_its_limits(tmp_path) -> None:
    """--vehicle changes the car vpbo plans for and simulates, not the gym's own car nor the limits the share
    is taken of: a car with 20 % less grip in vpbo (a slower velocity profile), VTAPP on the oval, 1 lap."""
    pytest.importorskip("f1tenth_gym")
    from vpbo.experiments.gym_laps import race_both

    gym_car = VehicleParams.preset("f1tenth_gym")
    heavier = gym_car.with_overrides(mu=0.8 * gym_car.mu)
    same = race_both("oval", "vtapp", 1, 0.3)
    other = race_both("oval", "vtapp", 1, 0.3, car=heavier)
    assert other["limits_lap_s"] == pytest.approx(same["limits_lap_s"], rel=1e-12)
    assert len(other["gym"]["lap_times"]) == 1 and other["gym"]["event"] == ""
    assert other["vpbo"]["lap_times"][0] > same["vpbo"]["lap_times"][0]
