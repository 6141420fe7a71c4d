"""A race of several cars that ends at one car's last lap (``MultiRaceConfig.finisher``)."""

from __future__ import annotations

import pytest

from vpbo.baselines import Vtapp
from vpbo.errors import ConfigError
from vpbo.race import RaceConfig, make_setup
from vpbo.race.multi import MultiRaceConfig, RaceCar, StartSlot, run_multi_race
from vpbo.race.opponents import scaled_reference
from vpbo.track import load_track


def _cars(setup):  # noqa: ANN001, ANN202
    out = []
    for name, scale, slot in (("slow", 0.7, StartSlot()), ("fast", 1.0, StartSlot(2.0))):
        ref = scaled_reference(setup.reference, scale)
        out.append(RaceCar(name=name, controller=Vtapp(ref, setup.vehicle), vehicle=setup.vehicle, reference=ref,
                           slot=slot))
    return out


def test_the_race_ends_at_the_finishers_last_lap() -> None:
    """VTAPP at 0.7 of the profile (car 0) and at the full profile 2 m ahead (car 1), 2 laps: by default the race
    ends at the fast car's second lap with the slow one short of it; with finisher 0 the fast car retires after
    its laps and the race ends at the slow car's second lap."""
    setup = make_setup(load_track("oval"), "vtapp")
    race = RaceConfig(laps=2, lap_timeout=30.0)
    leader = run_multi_race(_cars(setup), setup.track, MultiRaceConfig(race=race))
    assert leader.end == "laps" and leader.logs[1].completed_laps == 2 and leader.logs[0].completed_laps < 2
    own = run_multi_race(_cars(setup), setup.track, MultiRaceConfig(race=race, finisher=0))
    assert own.end == "laps" and own.logs[0].completed_laps == 2 and own.logs[1].completed_laps == 2
    t_slow = own.logs[0].column("t")[-1]
    assert t_slow > own.logs[1].column("t")[-1]
    assert t_slow == pytest.approx(sum(lap.lap_time for lap in own.logs[0].laps), abs=1e-9)


def test_a_finisher_must_be_one_of_the_cars() -> None:
    setup = make_setup(load_track("oval"), "vtapp")
    with pytest.raises(ConfigError, match="finisher 2 is not one of the 2 cars"):
        run_multi_race(_cars(setup), setup.track, MultiRaceConfig(finisher=2))
    with pytest.raises(ConfigError, match="finisher must be"):
        MultiRaceConfig(finisher=-1)
