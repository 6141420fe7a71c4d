"""The track figure of a race of several cars: the overtakes and contacts marked where the race logged them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from vpbo import cli
from vpbo.baselines import Vtapp
from vpbo.race import RaceConfig, make_setup
from vpbo.race.multi import MultiRaceConfig, RaceCar, StartSlot, run_multi_race
from vpbo.race.opponents import scaled_reference
from vpbo.track import load_track
from vpbo.viz.figure import new_figure
from vpbo.viz.headtohead import (
    CONTACT_GID,
    OVERTAKE_FIGURE,
    OVERTAKE_GID,
    overtake_figure_from_dir,
    plot_overtakes,
    plot_race_overtakes,
)


def _markers(ax, gid: str) -> np.ndarray:  # noqa: ANN001
    lines = [line for line in ax.get_lines() if line.get_gid() == gid]
    assert len(lines) == 1
    return np.asarray(lines[0].get_xydata(), dtype=float).reshape(-1, 2)


@pytest.fixture(scope="module")
def race():  # noqa: ANN201
    """VTAPP at the full profile behind VTAPP at 0.7 of it, 1 s ahead, on the oval: blind to each other,
    the faster drives through the slower (a contact, recorded, not stopping the race) and passes it."""
    setup = make_setup(load_track("oval"), "vtapp")
    cars = []
    for name, scale, slot in (("fast", 1.0, StartSlot()), ("slow", 0.7, StartSlot(1.0, "s"))):
        ref = scaled_reference(setup.reference, scale)
        cars.append(RaceCar(name=name, controller=Vtapp(ref, setup.vehicle), vehicle=setup.vehicle, reference=ref,
                            slot=slot))
    return setup.track, run_multi_race(cars, setup.track, MultiRaceConfig(race=RaceConfig(laps=1, lap_timeout=30.0)))


def test_the_markers_sit_at_the_logged_positions(race) -> None:  # noqa: ANN001
    track, multi = race
    overtakes, contacts = multi.overtakes(), multi.contacts
    assert len(overtakes) >= 1 and len(contacts) >= 1
    ax = plot_race_overtakes(multi, track, new_figure().add_subplot())
    np.testing.assert_array_equal(_markers(ax, OVERTAKE_GID), [[o.x, o.y] for o in overtakes])
    np.testing.assert_array_equal(_markers(ax, CONTACT_GID), [[c.x, c.y] for c in contacts])
    fast = multi.logs[0]
    o = overtakes[0]
    i = int(np.nonzero(fast.column("t") == o.t)[0][0])  # the passing car's logged position at that instant
    assert (o.car, o.passed) == (0, 1)
    assert (o.x, o.y) == (fast.column("x")[i], fast.column("y")[i])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert f"1: fast passes slow, t={o.t:.2f} s, lap {o.lap}" in labels


def test_an_empty_race_draws_no_markers() -> None:
    ax = plot_overtakes({"cars": [{"name": "a"}], "overtakes": [], "contacts": []}, None, new_figure().add_subplot())
    assert _markers(ax, OVERTAKE_GID).shape == (0, 2) and _markers(ax, CONTACT_GID).shape == (0, 2)


def test_vpbo_race_with_opponents_plots_the_overtakes(tmp_path: Path) -> None:
    """``vpbo race --opponent ... --plot`` writes overtakes.png; redrawn from race.json, the markers are at
    race.json's positions (rounded as written)."""
    cli._register()
    out = tmp_path / "race"
    result = CliRunner().invoke(cli.cli, ["race", "--planner", "vtapp", "--track", "oval", "--laps", "1",
                                           "--opponent", "vtapp:0.7@1s", "--plot", "-q", "--out", str(out)])
    assert result.exit_code == 0, result.output
    figure = out / OVERTAKE_FIGURE
    assert figure.is_file() and figure.stat().st_size > 10_000
    assert f"figure: {figure}" in result.output
    written = json.loads((out / "race.json").read_text(encoding="utf-8"))
    assert written["overtakes"] and written["contacts"]
    again = tmp_path / "again.png"
    assert overtake_figure_from_dir(out, path=again) == str(again) and again.is_file()
    ax = plot_overtakes(written, None, new_figure().add_subplot())
    np.testing.assert_array_equal(_markers(ax, OVERTAKE_GID), [[o["x"], o["y"]] for o in written["overtakes"]])
    np.testing.assert_array_equal(_markers(ax, CONTACT_GID), [[c["x"], c["y"]] for c in written["contacts"]])
