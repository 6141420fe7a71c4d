"""Figures (vpbo.viz): new axes, saving, track and raceline plots."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from vpbo.errors import ConfigError
from vpbo.raceline import compute_raceline
from vpbo.track import load_track
from vpbo.viz.figure import axes_for, image_format, new_figure, save_figure


@pytest.fixture(autouse=True)
def _agg_figures():
    """Draw with the Agg backend and close the pyplot figures a test made."""
    matplotlib.use("Agg")
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


def test_axes_for_returns_given_axes_or_a_standalone_figure() -> None:
    import matplotlib.pyplot as plt

    ax = Figure().add_subplot()
    assert axes_for(ax) is ax
    before = set(plt.get_fignums())
    new = axes_for(None, (3.0, 2.0))
    assert isinstance(new, Axes) and set(plt.get_fignums()) == before
    assert tuple(new.figure.get_size_inches()) == (3.0, 2.0)
    assert new.figure.get_layout_engine() is not None
    shown = axes_for(None, (3.0, 2.0), pyplot=True)
    assert set(plt.get_fignums()) - before == {shown.figure.number}
    assert tuple(new_figure().get_size_inches()) == (7.0, 5.0)


def test_image_format_and_save_figure(tmp_path) -> None:
    assert image_format("a/b.PNG") == "png"
    with pytest.raises(ConfigError, match="unknown image type"):
        image_format("x.nope")
    fig = new_figure((2.0, 2.0))
    fig.add_subplot().plot([0, 1], [0, 1])
    save_figure(fig, tmp_path / "sub" / "f.png")
    assert (tmp_path / "sub" / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_functions_return_axes(tmp_path) -> None:
    from matplotlib.axes import Axes

    from vpbo.viz.track import plot_raceline, plot_speed_profile, save_raceline_figure

    track = load_track("oval")
    line = compute_raceline(track, kind="centerline")
    assert isinstance(plot_raceline(line, track), Axes)
    ax = plot_speed_profile(line)
    assert isinstance(ax, Axes)
    assert plot_speed_profile(line, ax) is ax
    path = tmp_path / "fig.svg"
    save_raceline_figure(line, track, path)
    assert path.read_text(encoding="utf-8").lstrip().startswith("<?xml")


@pytest.fixture(scope="module")
def raced():
    """Three laps of the shipped VPMPCC θ on four_corners, with the set-up."""
    from vpbo.planner.theta import default_params
    from vpbo.race import make_setup

    setup = make_setup(load_track("four_corners"), "vpmpcc")
    return setup, setup.race(default_params("vpmpcc", "four_corners").theta, 3)


def test_race_figures_carry_titles_limits_budget_and_lap_starts(raced) -> None:
    from vpbo.viz.race import LEGEND_LAPS, lap_start_times, race_figures

    setup, log = raced
    figs = dict(race_figures(log, setup.track, setup.reference, setup.limits))
    assert sorted(figs) == ["cost.png", "solve_time.png", "speed.png", "trajectory.png"]
    for fig in figs.values():
        assert fig.axes[0].get_title()
    traj = figs["trajectory.png"].axes[0]
    labels = traj.get_legend_handles_labels()[1]
    assert "reference line (mincurv)" in labels and "start" in labels
    speed = figs["speed.png"].axes[0]
    lines = {ln.get_label(): ln for ln in speed.get_lines()}
    limits = lines["vehicle limits, 1 μg"]
    assert max(limits.get_ydata()) == pytest.approx(setup.limits.max_speed, rel=1e-9)
    assert "reference profile (RVP), 0.9 μg" in lines
    assert 3 <= LEGEND_LAPS and sum(1 for k in lines if k.startswith("lap ")) == 3
    solve = figs["solve_time.png"].axes[0]
    t = log.column("solve_time")
    t = t[np.isfinite(t) & (t > 0)] * 1e3
    marks = {ln.get_label().split()[0]: ln.get_xdata()[0] for ln in solve.get_lines()}
    assert marks["mean"] == pytest.approx(t.mean()) and marks["p99"] == pytest.approx(np.percentile(t, 99))
    assert marks["budget"] == pytest.approx(50.0) and solve.get_xscale() == "log"
    starts = lap_start_times(log)
    assert starts.shape == (2,)
    assert starts[0] == pytest.approx(log.laps[0].lap_time, abs=0.03)  # the race logs at 40 Hz
    assert starts[1] - starts[0] == pytest.approx(log.laps[1].lap_time, abs=0.03)
    cost = figs["cost.png"].axes[0]
    vertical = [ln.get_xdata()[0] for ln in cost.get_lines() if len(set(ln.get_xdata())) == 1]
    assert vertical == pytest.approx(list(starts))


def test_many_laps_are_coloured_by_number_and_three_named() -> None:
    from vpbo.race import LOG_FIELDS, LapResult, RaceLog
    from vpbo.viz.race import plot_speed_over_s

    n = 9
    rows = []
    for lap in range(n):
        for k in range(20):
            row = [0.0] * len(LOG_FIELDS)
            row[0] = lap * 10 + k * 0.5
            row[4] = 5.0 + lap * 0.1
            row[10] = lap * 10.0 + k * 0.5
            row[15] = lap
            rows.append(row)
    laps = tuple(LapResult(i, True, None, 10.0 - 0.1 * (i == 4), 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 1)
                 for i in range(n))
    log = RaceLog("c", "t", 10.0, np.array(rows), laps)
    ax = plot_speed_over_s(log)
    named = [t for t in ax.get_legend_handles_labels()[1]]
    assert named == ["lap 0 (10.00 s)", "lap 4 (9.90 s), fastest", "lap 8 (10.00 s)"]
    assert len(ax.get_lines()) == n and len(ax.figure.axes) == 2  # the colourbar of the lap number


def test_iteration_ticks_are_integers() -> None:
    from vpbo.viz.tuning import plot_convergence, plot_failures

    ax = plot_convergence(np.array([5.0, 4.0, 4.5]), np.array([False, False, True]))
    ax.figure.canvas.draw()
    ticks = [t for t in ax.get_xticks() if 0.5 <= t <= 3.5]
    assert ticks and all(float(t).is_integer() for t in ticks)
    ax = plot_failures([None, "spin", "off_track", None])
    labels = ax.get_legend_handles_labels()[1]
    assert labels == ["successful (2)", "off_track (1)", "spin (1)"]
    assert [float(y) for y in ax.get_lines()[0].get_ydata()] == [1.0, 1.0, 1.0, 2.0]


def test_slices_and_parallel_coordinates_draw_every_evaluation() -> None:
    from vpbo.viz.figure import new_figure
    from vpbo.viz.tuning import plot_parallel, plot_slices

    X = np.array([[1.0, 10.0], [2.0, 30.0], [3.0, 20.0], [4.0, 40.0]])
    J = np.array([6.0, 5.0, 17.6, 7.0])
    failed = np.array([False, False, True, False])
    fig = plot_slices(("a", "b"), X, J, failed, new_figure((6.0, 3.0)))
    ax = fig.axes[0]
    assert ax.get_xlabel() == "a" and not fig.axes[2].get_visible()  # a 1 x 3 grid, two parameters
    crosses = [ln for ln in ax.get_lines() if ln.get_marker() == "x"]
    assert len(crosses) == 1 and list(crosses[0].get_xdata()) == [3.0]
    y = float(crosses[0].get_ydata()[0])
    assert 7.0 < y < 17.6 and y == pytest.approx(7.0 + 2 * 0.08 * 2.0)  # above the best-to-worst range
    star = [ln for ln in ax.get_lines() if ln.get_marker() == "*"][0]
    assert list(star.get_xdata()) == [2.0] and list(star.get_ydata()) == [5.0]
    ax = plot_parallel(("a", "b"), X, J, failed)
    lines = ax.get_lines()
    assert len(lines) == 5  # four evaluations and the best drawn again
    best = [ln for ln in lines if ln.get_label() == "best"][0]
    assert list(best.get_ydata()) == pytest.approx([1 / 3, 2 / 3])  # (2 - 1) / 3, (30 - 10) / 30
