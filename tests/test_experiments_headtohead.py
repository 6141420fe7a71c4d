"""The head-to-head experiment's counts and its contact attribution."""

from __future__ import annotations

import numpy as np

from vpbo.experiments.headtohead import HeadToHead, attribute, summarize
from vpbo.race.multilog import Contact, MultiRaceLog


class _Log:
    """The two columns of a car's log that the attribution reads."""

    def __init__(self, t: np.ndarray, progress: np.ndarray) -> None:
        self.samples = np.column_stack([t, progress])

    def column(self, name: str) -> np.ndarray:
        return self.samples[:, {"t": 0, "progress": 1}[name]]


def test_the_car_behind_at_the_contact_is_the_attacker() -> None:
    """Car 0 at 9.0 m and car 1 at 9.4 m when they touch at t = 1.0 s: car 0 (behind) is the attacker."""
    t = np.arange(0.0, 2.0, 0.5)
    logs = (_Log(t, np.array([0.0, 4.0, 9.0, 12.0])), _Log(t, np.array([1.0, 5.0, 9.4, 11.0])))
    contact = Contact(t=1.0, cars=(0, 1), x=0.0, y=0.0, s=9.2)
    race = MultiRaceLog(names=("ego", "opp"), logs=logs, contacts=(contact,),  # type: ignore[arg-type]
                        laps=1, track_length=50.0, end="laps")
    (c,) = attribute(race)
    assert c["attacker"] == 0 and c["attacker_name"] == "ego"


def test_summary_counts() -> None:
    """Two races: one passes within the laps, finishes all 5 and has no contact; the other has one contact by
    the ego and a failure."""
    records = [
        {"passes": {"o": 7.0}, "passed_within": {"o": True}, "contacts": [], "ego_attacker_contacts": 0,
         "ego_laps": 5, "failure": None, "time_lost": 1.0, "mean_tick_ms": 2.0},
        {"passes": {}, "passed_within": {"o": False}, "contacts": [{"attacker": 0}], "ego_attacker_contacts": 1,
         "ego_laps": 2, "failure": "spin", "time_lost": 3.0, "mean_tick_ms": 4.0},
    ]
    s = summarize(records, HeadToHead())
    assert (s["races"], s["passed_all_within"], s["passed_any"], s["races_with_contact"], s["contacts"]) == (2, 1, 1,
                                                                                                          1, 1)
    assert (s["ego_attacker_contacts"], s["ego_completed_all_laps"], s["ego_failures"]) == (1, 1, 1)
    assert s["clean_pass_and_finish"] == 1
    assert s["mean_time_lost"] == 2.0 and s["mean_tick_ms"] == 3.0
