"""Several cars in one race: start slots, the leader's laps, contacts, overtakes, the tracker and the opponents."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from helpers_track import circle_points
from vpbo import cli
from vpbo.baselines import Vtapp
from vpbo.control import Observation, OpponentAware, TrackedCar
from vpbo.errors import ConfigError
from vpbo.geometry.footprint import footprint_corners, footprints_touch
from vpbo.race import RaceConfig, make_setup, run_race
from vpbo.race.multi import MultiRaceConfig, RaceCar, StartSlot, grid_slots, run_multi_race
from vpbo.race.opponents import Defender, OpponentSpec, scaled_reference
from vpbo.race.tracker import OpponentTracker, SeenCar, TrackerConfig
from vpbo.sim import Simulator
from vpbo.sim.simulator import CarState
from vpbo.track import Track, load_track


@pytest.fixture(scope="module")
def oval():  # noqa: ANN201
    return make_setup(load_track("oval"), "vtapp")


def _car(setup, name: str, scale: float = 1.0, slot: StartSlot | None = None, controller=None) -> RaceCar:  # noqa: ANN001
    ref = scaled_reference(setup.reference, scale)
    ctrl = Vtapp(ref, setup.vehicle) if controller is None else controller
    return RaceCar(name=name, controller=ctrl, vehicle=setup.vehicle, reference=ref,
                   slot=StartSlot() if slot is None else slot)


# ------------------------------------------------------------------------------------------- start slots
def test_start_slots_on_a_circle() -> None:
    """On a circle the reference profile is one speed v, so a slot g seconds ahead is g v metres ahead."""
    track = Track.from_arrays("circle", circle_points(6.0, 120), 1.0, 1.0)
    ref = make_setup(track, "vtapp").reference
    v = float(ref.v.mean())
    assert float(ref.v.max() - ref.v.min()) < 0.01
    assert StartSlot(1.0, "s").arc_length(ref, 0.0) == pytest.approx(v, abs=0.01)
    assert StartSlot(-0.5, "s").arc_length(ref, 3.0) == pytest.approx(3.0 - 0.5 * v, abs=0.01)
    assert StartSlot(2.5).arc_length(ref, 1.0) == 3.5
    with pytest.raises(ConfigError, match="more than half"):
        StartSlot(0.6 * ref.lap_time, "s").arc_length(ref, 0.0)


def test_cars_start_at_their_slots(oval) -> None:  # noqa: ANN001
    """Each car's first logged pose is its slot on its line (it moves well under 1 cm in the first 25 ms)."""
    slots = (StartSlot(), StartSlot(2.0), StartSlot(0.5, "s"))
    cars = [_car(oval, f"c{k}", slot=s) for k, s in enumerate(slots)]
    race = run_multi_race(cars, oval.track, MultiRaceConfig(race=RaceConfig(laps=1, lap_timeout=0.1)))
    ref = oval.reference
    t = ref.t
    s_half = float(np.interp(0.5, t, ref.s))  # 0.5 s of the profile from s = 0
    for log, s in zip(race.logs, (0.0, 2.0, s_half), strict=True):
        np.testing.assert_allclose(log.samples[0, 1:3], ref.curve.position(s), atol=0.01)
    # progress counts from the common line: the centerline distance to each slot
    c0, _ = oval.track.project(ref.curve.position(0.0))
    c1, _ = oval.track.project(ref.curve.position(2.0))
    length = oval.track.length
    ahead = (float(c1 - c0) + 0.5 * length) % length - 0.5 * length  # the start s = 0 is just before c = 0
    assert race.logs[1].column("progress")[0] - race.logs[0].column("progress")[0] == pytest.approx(ahead, abs=0.01)


def test_grid_slots() -> None:
    assert grid_slots(3, 1.5) == (StartSlot(0.0), StartSlot(-1.5), StartSlot(-3.0))


# ------------------------------------------------------------------------------------------- race end
def test_the_race_ends_at_the_leaders_laps(oval) -> None:  # noqa: ANN001
    """VTAPP at full pace ahead of one at 0.7 starting 3 m behind: the race ends when the leader has done 2 laps,
    and a car that ignores the others drives exactly as alone (contact is detected, not simulated)."""
    config = RaceConfig(laps=2, lap_timeout=30.0)
    race = run_multi_race([_car(oval, "fast"), _car(oval, "slow", 0.7, StartSlot(-3.0))], oval.track,
                          MultiRaceConfig(race=config))
    lead, other = race.logs
    assert race.end == "laps" and lead.completed_laps == 2 and other.completed_laps <= 1
    assert lead.samples[-1, 0] == other.samples[-1, 0] == pytest.approx(sum(lap.lap_time for lap in lead.laps))
    assert race.contacts == () and race.overtakes() == ()
    alone = run_race(Vtapp(oval.reference, oval.vehicle), Simulator(oval.vehicle, oval.track), oval.track,
                     oval.reference, config)
    assert [lap.lap_time for lap in alone.laps] == [lap.lap_time for lap in lead.laps]
    np.testing.assert_array_equal(alone.samples[:, :12], lead.samples[:, :12])


# ------------------------------------------------------------------------------------------- contact
def test_faster_car_behind_makes_contact(oval) -> None:  # noqa: ANN001
    """VTAPP at full pace 1 s of profile behind VTAPP at 0.6: neither avoids, so the faster one runs into the
    slower one's rear when their centres come within about one car length (0.58 m; a little more where the
    headings differ in a turn): at the last sample before, the centres are farther apart, and from there to
    the contact they close at the speed difference times the 25 ms log step."""
    cars = [_car(oval, "fast"), _car(oval, "slow", 0.6, StartSlot(1.0, "s"))]
    race = run_multi_race(cars, oval.track, MultiRaceConfig(race=RaceConfig(laps=3, lap_timeout=30.0),
                                                            stop_at_contact=True))
    assert race.end == "contact" and len(race.contacts) == 1
    contact = race.contacts[0]
    assert contact.cars == (0, 1)
    fast, slow = race.logs
    apart = [math.hypot(a[1] - b[1], a[2] - b[2]) for a, b in zip(fast.samples[-2:], slow.samples[-2:], strict=True)]
    assert apart[0] > 0.58 - 0.02 and apart[1] <= 0.58 + 0.02
    closing = 0.025 * (fast.column("vx")[-1] - slow.column("vx")[-1])
    assert apart[0] - apart[1] == pytest.approx(closing, rel=0.1)
    assert fast.laps[-1].failure == "contact" == slow.laps[-1].failure
    length, width = oval.vehicle.length, oval.vehicle.width
    row = fast.samples[-1], slow.samples[-1]
    assert footprints_touch(*(footprint_corners(r[1], r[2], r[3], length, width) for r in row))
    row = fast.samples[-2], slow.samples[-2]
    assert not footprints_touch(*(footprint_corners(r[1], r[2], r[3], length, width) for r in row))


def test_racing_on_through_a_contact_gives_an_overtake(oval) -> None:  # noqa: ANN001
    """Without the stop, the faster car drives through the slower one: one contact, then the change of order."""
    cars = [_car(oval, "fast"), _car(oval, "slow", 0.6, StartSlot(1.0, "s"))]
    race = run_multi_race(cars, oval.track, MultiRaceConfig(race=RaceConfig(laps=1, lap_timeout=30.0)))
    assert race.end == "laps"
    assert [c.cars for c in race.contacts] == [(0, 1)]
    (over,) = race.overtakes()
    assert (over.car, over.passed, over.lap) == (0, 1, 0)
    assert over.t > race.contacts[0].t
    s_over, _ = oval.track.project(np.array([over.x, over.y]))
    assert over.s == pytest.approx(float(s_over), abs=0.01)  # where it is on the centerline, like a contact's s
    i = int(np.searchsorted(race.logs[0].column("t"), over.t))
    p = [log.column("progress") for log in race.logs]
    assert p[0][i] > p[1][i] and p[0][i - 1] < p[1][i - 1]
    assert race.order(0) == (1, 0) and race.order(-1) == (0, 1)
    gaps = race.gaps(every=0.5)
    end = len(gaps["t"]) - 1
    assert gaps["leader"][end] == 0
    row = (end + 1) * 20 - 1  # every 0.5 s is every 20th sample of 25 ms, from the 20th
    assert gaps["t"][end] == pytest.approx(race.logs[0].column("t")[row])
    assert gaps["distance"][1][end] == pytest.approx(p[0][row] - p[1][row], abs=1e-12)
    assert gaps["distance"][0][end] == 0.0 and gaps["time"][0][end] == 0.0


# ------------------------------------------------------------------------------------------- tracker
def _state(x: float, y: float, v: float = 2.0) -> CarState:
    return CarState(0.0, x, y, 0.3, v, 0.0, 0.0, 0.0)


def test_tracker_range() -> None:
    """A car 5 m away (3-4-5) is seen by a 5.1 m tracker and not by a 4.9 m one."""
    other = [SeenCar(1, _state(3.0, 4.0), 0.58, 0.31)]
    assert OpponentTracker(TrackerConfig(detection_range=4.9), 0).observe(0.0, _state(0.0, 0.0), other) == ()
    (seen,) = OpponentTracker(TrackerConfig(detection_range=5.1), 0).observe(1.5, _state(0.0, 0.0), other)
    assert seen == TrackedCar(car=1, t=1.5, x=3.0, y=4.0, psi=0.3, speed=2.0, length=0.58, width=0.31)


def test_tracker_noise_statistics() -> None:
    """20 000 noisy observations: means within 4 standard errors, standard deviations within 3 %."""
    cfg = TrackerConfig(noise_pos=0.1, noise_yaw=0.05, noise_speed=0.2, seed=7)
    tracker = OpponentTracker(cfg, 2)
    other = [SeenCar(1, _state(3.0, 4.0), 0.58, 0.31)]
    obs = np.array([[o.x, o.y, o.psi, o.speed] for _ in range(20_000)
                    for o in tracker.observe(0.0, _state(0.0, 0.0), other)])
    truth = np.array([3.0, 4.0, 0.3, 2.0])
    sigma = np.array([0.1, 0.1, 0.05, 0.2])
    n = obs.shape[0]
    assert n == 20_000
    assert np.all(np.abs(obs.mean(axis=0) - truth) < 4 * sigma / math.sqrt(n))
    np.testing.assert_allclose(obs.std(axis=0), sigma, rtol=0.03)
    assert abs(np.corrcoef(obs[:, 0], obs[:, 1])[0, 1]) < 4 / math.sqrt(n)
    again = OpponentTracker(cfg, 2).observe(0.0, _state(0.0, 0.0), other)
    other_car = OpponentTracker(cfg, 3).observe(0.0, _state(0.0, 0.0), other)
    assert again[0].x == obs[0, 0] and other_car[0].x != obs[0, 0]


class _Recorder(Vtapp):
    """VTAPP that records what its tracker reports."""

    def __init__(self, *args, **kwargs) -> None:  # noqa: ANN002, ANN003
        super().__init__(*args, **kwargs)
        self.seen: list[tuple[Observation, tuple[TrackedCar, ...]]] = []

    def step_with_opponents(self, obs: Observation, opponents: tuple[TrackedCar, ...]):  # noqa: ANN201
        self.seen.append((obs, opponents))
        return self.step(obs)


def test_an_opponent_beyond_the_range_is_not_observed(oval) -> None:  # noqa: ANN001
    """A 5 m tracker on a car 8 m behind a slower one: nothing at first, the car once within 5 m."""
    rec = _Recorder(oval.reference, oval.vehicle)
    assert isinstance(rec, OpponentAware) and not isinstance(Vtapp(oval.reference, oval.vehicle), OpponentAware)
    cars = [_car(oval, "rec", controller=rec), _car(oval, "slow", 0.5, StartSlot(8.0))]
    run_multi_race(cars, oval.track, MultiRaceConfig(race=RaceConfig(laps=1, lap_timeout=30.0),
                                                     tracker=TrackerConfig(detection_range=5.0),
                                                     stop_at_contact=True))
    assert rec.seen[0][1] == ()
    seen = [(obs, opp) for obs, opp in rec.seen if opp]
    assert seen, "the slower car was never seen"
    for obs, (car,) in seen:
        assert car.car == 1 and math.hypot(car.x - obs.x, car.y - obs.y) <= 5.0
    unseen = [obs for obs, opp in rec.seen if not opp]
    assert all(obs.t < seen[0][0].t for obs in unseen)  # once within range it stays so until the contact


# ------------------------------------------------------------------------------------------- opponents
@pytest.mark.parametrize(("text", "spec"), [
    ("vtapp:0.85", OpponentSpec("vtapp", 0.85)),
    ("vpmpcc:0.9@1.0s", OpponentSpec("vpmpcc", 0.9, StartSlot(1.0, "s"))),
    ("defender:0.8@2.5m", OpponentSpec("defender", 0.8, StartSlot(2.5, "m"))),
    ("vtapp:1@-0.5", OpponentSpec("vtapp", 1.0, StartSlot(-0.5, "s"))),
])
def test_opponent_specs(text: str, spec: OpponentSpec) -> None:
    assert OpponentSpec.parse(text) == spec


@pytest.mark.parametrize(("text", "phrase"), [
    ("vtap:0.8", "unknown kind 'vtap'"), ("vtapp", "expected kind:scale[@gap]"),
    ("vtapp:fast", "is not a number"), ("vtapp:0", "must be in (0, 1.5]"), ("vtapp:2", "must be in (0, 1.5]"),
    ("vtapp:nan", "must be in (0, 1.5]"), ("vtapp:0.8@x", "gap 'x' is not a number"),
    ("vtapp:0.8@1.0q", "gap '1.0q' is not a number"), ("vtapp:0.8@inf", "gap must be finite"),
])
def test_bad_opponent_specs(text: str, phrase: str) -> None:
    with pytest.raises(ConfigError, match=None) as info:
        OpponentSpec.parse(text)
    assert phrase in str(info.value) and repr(text) in str(info.value)


@pytest.mark.parametrize(("slot", "words"), [
    (StartSlot(), "at the start line"), (StartSlot(1.0, "s"), "1 s ahead"), (StartSlot(-2.5, "m"), "2.5 m behind"),
])
def test_start_slot_in_words(slot: StartSlot, words: str) -> None:
    assert slot.describe() == words


@pytest.mark.parametrize(("texts", "slots"), [
    (("vtapp:0.85", "vtapp:0.8"), [1.0, 2.0]),
    (("vtapp:0.85", "vpmpcc:0.9@1.0s"), [2.0, 1.0]),  # the default skips the slot given to the other
    (("vtapp:0.85@1.2s", "vtapp:0.8", "vtapp:0.7"), [1.2, 2.0, 3.0]),
    (("vtapp:0.85@1.6s", "vtapp:0.8"), [1.6, 1.0]),  # 0.6 s apart: far enough
    (("vtapp:0.85@1.0m", "vtapp:0.8"), [1.0, 1.0]),  # a gap in metres is not compared with seconds
])
def test_default_start_slots_keep_clear_of_given_ones(texts: tuple[str, ...], slots: list[float]) -> None:
    from vpbo.cli.race_opponents import parse_opponents

    specs = parse_opponents(texts)
    assert [s.slot.ahead for s in specs] == slots
    assert [s.slot.unit for s in specs] == [OpponentSpec.parse(t).slot.unit if "@" in t else "s" for t in texts]


def test_scaled_profile(oval) -> None:  # noqa: ANN001
    """Speeds times k, accelerations times k², times and the lap time over k."""
    ref = oval.reference
    slow = scaled_reference(ref, 0.8)
    np.testing.assert_allclose(slow.v, 0.8 * ref.v)
    np.testing.assert_allclose(slow.ax, 0.64 * ref.ax)
    assert slow.lap_time == pytest.approx(ref.lap_time / 0.8, rel=1e-12)
    with pytest.raises(ConfigError):
        scaled_reference(ref, 0.0)


def _on_line(ref, s: float, offset: float = 0.0, t: float = 0.0) -> Observation:  # noqa: ANN001
    p, n = ref.curve.position(s), ref.curve.normal(s)
    return Observation(t=t, x=float(p[0] + offset * n[0]), y=float(p[1] + offset * n[1]),
                       psi=float(ref.curve.heading(s)), vx=3.0)


def _tracked(obs: Observation) -> TrackedCar:
    return TrackedCar(1, obs.t, obs.x, obs.y, obs.psi, obs.vx, 0.58, 0.31)


def test_defender_targets_the_attacker_behind(oval) -> None:  # noqa: ANN001
    """The target is the offset of a car 1.5 m behind; a car 4 m behind (beyond 3 m) or ahead is not blocked."""
    ref = oval.reference
    d = Defender(ref, oval.vehicle)
    d.reset(_on_line(ref, 5.0))
    assert d.target_offset(5.0, (_tracked(_on_line(ref, 3.5, 0.4)),)) == pytest.approx(0.4, abs=1e-3)
    assert d.target_offset(5.0, (_tracked(_on_line(ref, 1.0, 0.4)),)) == 0.0
    assert d.target_offset(5.0, (_tracked(_on_line(ref, 6.0, 0.4)),)) == 0.0
    both = (_tracked(_on_line(ref, 2.5, -0.3)), _tracked(_on_line(ref, 4.0, 0.2)))
    assert d.target_offset(5.0, both) == pytest.approx(0.2, abs=1e-3)  # the nearer of the two


def test_defender_moves_across_at_its_rate_within_the_track(oval) -> None:  # noqa: ANN001
    """1 m/s: 0.05 m per 50 ms tick toward the target, and never closer to a boundary than half its width + 0.15."""
    ref = oval.reference
    d = Defender(ref, oval.vehicle)
    d.reset(_on_line(ref, 5.0))
    attacker = (_tracked(_on_line(ref, 3.5, 0.4)),)
    offsets = []
    for k in range(12):
        d.step_with_opponents(_on_line(ref, 5.0, t=0.05 * k), attacker)
        offsets.append(d.offset)
    np.testing.assert_allclose(offsets[:9], 0.05 * np.arange(9), atol=1e-9)
    assert offsets[-1] == pytest.approx(0.4, abs=1e-3)
    d.offset = 5.0  # far beyond the track
    pose = _on_line(ref, 5.0)
    point = d.pursuit_point(pose, 3.0, 5.0)
    shifted = d._shifted(point, pose)
    room_left = float(ref.corridor(point.s)[0])
    moved = math.hypot(shifted.x - point.x, shifted.y - point.y)
    assert moved == pytest.approx(room_left - 0.5 * oval.vehicle.width - 0.15, abs=1e-9)


# ------------------------------------------------------------------------------------------- command line
def test_cli_race_against_an_opponent(tmp_path: Path) -> None:
    """One lap of VTAPP on the oval against VTAPP at 0.6 one second ahead: the tables, the contact, race.json."""
    cli._register()
    out = tmp_path / "out"
    res = CliRunner().invoke(cli.cli, ["race", "--track", "oval", "--planner", "vtapp", "--laps", "1", "-q",
                                       "--out", str(out), "--opponent", "vtapp:0.6@1.0s"])
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert lines[0].startswith("method") and lines[2].startswith("vtapp ")
    assert "cars: 0 ego (vtapp) (at the start line); 1 vtapp:0.6 (1 s ahead)" in lines
    assert "contacts: 1" in lines and "overtakes: 1" in lines and "race ended: laps" in lines
    race = json.loads((out / "race.json").read_text())
    assert [c["cars"] for c in race["contacts"]] == [[0, 1]]
    assert race["cars"][1]["name"] == "vtapp:0.6" and (out / "car1" / "log.csv").is_file()
    assert len(race["gaps"]["t"]) == len(race["gaps"]["time"][1])


@pytest.mark.slow
@pytest.mark.codegen
def test_vpmpcc_ego_passes_a_slower_car(oval) -> None:  # noqa: ANN001
    """The VPMPCC planner keeps other cars out of its plan: behind VTAPP at 0.6 on the oval it passes it in its
    first lap without contact."""
    from vpbo.planner.theta import default_params
    from vpbo.race import make_controller

    setup = make_setup(oval.track, "vpmpcc")
    ego = make_controller(setup, default_params("vpmpcc", "oval", setup.vehicle).theta)
    cars = [RaceCar(name="ego", controller=ego, vehicle=setup.vehicle, reference=setup.reference),
            _car(setup, "slow", 0.6, StartSlot(1.0, "s"))]
    race = run_multi_race(cars, oval.track, MultiRaceConfig(race=RaceConfig(laps=2, lap_timeout=30.0),
                                                            stop_at_contact=True))
    assert race.end == "laps" and not race.contacts
    passes = [o for o in race.overtakes() if o.car == 0 and o.passed == 1]
    assert passes and passes[0].lap == 0
    assert race.logs[0].completed_laps == 2


@pytest.mark.parametrize(("extra", "status", "end"), [
    (["--opponent", "vtapp:0.6@1.0s", "--stop-at-contact"], 3, "contact"),
    (["--opponent", "vtapp:1.0@2.0s"], 0, "laps"),
])
def test_cli_exit_status_with_opponents(tmp_path: Path, extra: list[str], status: int, end: str) -> None:
    """Status 3 when the planner's race ends at a contact; 0 when an opponent 2 s ahead at the same pace simply
    finishes first (the planner has no failed lap)."""
    cli._register()
    res = CliRunner().invoke(cli.cli, ["race", "--track", "oval", "--planner", "vtapp", "--laps", "1", "-q",
                                       "--out", str(tmp_path / "out"), *extra])
    assert res.exit_code == status, res.output
    assert f"race ended: {end}" in res.stdout.splitlines()
