"""Several agents in the F1TENTH gym: start poses, the gym's collisions read as contacts, and an attack-and-pass race.

The races skip without f1tenth_gym (install it from its repository, branch v1.0.0).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from vpbo.errors import ConfigError
from vpbo.integrations.gym_headtohead import GymContact, _collisions, race_in_gym_multi, start_pose
from vpbo.race import make_setup
from vpbo.race.multi import StartSlot
from vpbo.track import load_track
from vpbo.vehicle import VehicleParams

GYM_CAR = VehicleParams.preset("f1tenth_gym")


def test_start_pose_is_the_slot_on_the_line() -> None:
    """Origin: the line's first point at its heading; 2 m ahead: the point at s = 2 m."""
    ref = make_setup(load_track("oval"), "vtapp", GYM_CAR).reference
    x, y, yaw = start_pose(ref)
    assert (x, y) == tuple(float(v) for v in ref.curve.position(0.0))
    assert yaw == float(ref.curve.heading(0.0))
    x2, y2, _ = start_pose(ref, StartSlot(2.0))
    np.testing.assert_allclose([x2, y2], ref.curve.position(2.0), atol=1e-12)


def _agent(x: float, y: float, collision: float) -> dict[str, float]:
    return {"pose_x": x, "pose_y": y, "collision": collision}


def test_collisions_tell_contacts_from_the_map() -> None:
    """Agents 0 and 2 touching (collision_idx 2, 0; their map flag clear): one contact at the midpoint (1, 2),
    recorded once while they keep touching; agent 1 with its map flag (``collision``) set: it hit the map."""
    raw = SimpleNamespace(sim=SimpleNamespace(collision_idx=np.array([2.0, -1.0, 0.0])))
    contacts: list[GymContact] = []
    touching: set[tuple[int, int]] = set()
    agents = [_agent(0.0, 1.0, 0.0), _agent(5.0, 5.0, 0.0), _agent(2.0, 3.0, 0.0)]
    event, wall = _collisions(raw, agents, 1.5, contacts, touching, [[], [], []])
    assert contacts == [GymContact(t=1.5, cars=(0, 2), x=1.0, y=2.0)] and wall is None
    assert event == "contact: cars 0 and 2 at t=1.50 s"
    _collisions(raw, agents, 1.51, contacts, touching, [[], [], []])
    assert len(contacts) == 1
    agents[1]["collision"] = 1.0
    event, wall = _collisions(raw, agents, 1.52, contacts, touching, [[], [7.0], []])
    assert wall == 1 and event == "collision with the map: car 1 at t=1.52 s (lap 2)" and len(contacts) == 1


def test_a_race_needs_a_finisher_among_the_cars() -> None:
    with pytest.raises(ConfigError, match="finisher"):
        race_in_gym_multi([], SimpleNamespace(unwrapped=None), load_track("oval"), 1)


@pytest.fixture(scope="module")
def oval_env(tmp_path_factory):  # noqa: ANN001, ANN201
    pytest.importorskip("f1tenth_gym")
    from vpbo.export import export_track
    from vpbo.integrations.f1tenth_gym import load_gym_track
    from vpbo.integrations.gym_headtohead import make_multi_env
    from vpbo.raceline import compute_raceline

    folder = tmp_path_factory.mktemp("maps")
    track = load_track("oval")
    export_track(track, compute_raceline(track, GYM_CAR), folder, layout="f1tenth_gym")
    return make_multi_env(load_gym_track(folder / "oval"), GYM_CAR, 2), track


@pytest.mark.slow
def test_the_gyms_collision_check_stops_a_blind_car_at_the_contact(oval_env) -> None:  # noqa: ANN001
    """VTAPP at the full profile behind VTAPP at 0.5 of it, 1 s ahead, neither seeing the other: the gym's body check
    finds the two agents touching, and the race stops there, with no collision with the map."""
    from vpbo.baselines import Vtapp
    from vpbo.integrations.gym_headtohead import GymCar
    from vpbo.race.opponents import scaled_reference

    env, track = oval_env
    setup = make_setup(track, "vtapp", GYM_CAR)
    slow = scaled_reference(setup.reference, 0.5)
    cars = [GymCar("fast", Vtapp(setup.reference, GYM_CAR), start_pose(setup.reference)),
            GymCar("slow", Vtapp(slow, GYM_CAR), start_pose(slow, StartSlot(1.0, "s")))]
    race = race_in_gym_multi(cars, env, track, 2, lap_timeout=30.0)
    assert race.event.startswith("contact: cars 0 and 1") and race.wall_collision is None
    assert len(race.contacts) == 1 and race.contacts[0].cars == (0, 1)
    c = race.contacts[0]
    assert 0.0 < c.t < 10.0 and np.hypot(c.x - cars[1].start[0], c.y - cars[1].start[1]) < 20.0


@pytest.mark.slow
def test_vpmpcc_attacks_and_passes_vtapp_in_the_gym_without_collision() -> None:
    """The experiment's race: VPMPCC (the default car's shipped θ, a 16-stage horizon) against VTAPP at 0.6 of the
    profile starting 1 s ahead on the oval, 2 laps: it passes in its first lap; no contact, no collision."""
    pytest.importorskip("f1tenth_gym")
    from vpbo.experiments.gym_headtohead import attack_in_gym

    record = attack_in_gym("oval", "vtapp:0.6@1.0s", laps=2, theta_car="f1tenth")
    assert record["event"] == "" and record["wall_collision"] is None and record["contacts"] == []
    assert record["cars"][0]["laps"] == 2
    passes = [p for p in record["passes"] if p["car"] == 0 and p["passed"] == 1]
    assert passes and passes[0]["lap"] == 0
