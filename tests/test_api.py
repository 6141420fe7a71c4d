"""The notebook-facing API: top-level names, summaries of the result objects and their ``plot`` methods."""

from __future__ import annotations

import subprocess
import sys

import matplotlib
import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.figure import Figure

import vpbo
from conftest import Bowl
from vpbo.errors import LogError
from vpbo.tuning import TuningProblem


@pytest.fixture(autouse=True)
def _agg_figures():
    """Draw with the Agg backend and close the pyplot figures a test made."""
    matplotlib.use("Agg")
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


@pytest.fixture(scope="module")
def track() -> vpbo.Track:
    return vpbo.load_track("four_corners")


@pytest.fixture(scope="module")
def setup(track) -> vpbo.RaceSetup:
    return vpbo.make_setup(track, "vpmpcc")


@pytest.fixture(scope="module")
def log(setup) -> vpbo.RaceLog:
    planner = vpbo.make_controller(setup, vpbo.default_params("vpmpcc").theta)
    return vpbo.run_race(planner, setup.make_simulator(), setup.track, setup.reference, vpbo.RaceConfig(laps=2))


def _ax() -> Axes:
    return Figure().add_subplot()


# ---------------------------------------------------------------------------
# Top-level names
# ---------------------------------------------------------------------------


def test_every_public_name_resolves_and_old_names_still_work():
    for name in vpbo.__all__:
        assert getattr(vpbo, name) is not None, name
    assert set(vpbo.__all__) <= set(dir(vpbo))
    from vpbo.bo import BayesianOptimizer
    from vpbo.objective import evaluate
    from vpbo.tuning import TuningStudy, run_tuning

    assert vpbo.evaluate_lap is evaluate
    assert vpbo.BayesianOptimizer is BayesianOptimizer
    assert vpbo.TuningStudy is TuningStudy and vpbo.run_tuning is run_tuning
    with pytest.raises(AttributeError, match="no_such_name"):
        _ = vpbo.no_such_name


def test_import_vpbo_loads_neither_matplotlib_nor_scikit_learn():
    code = ("import sys, vpbo; heavy = [m for m in ('matplotlib', 'sklearn') if m in sys.modules]; "
            "print(','.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


# ---------------------------------------------------------------------------
# Track and raceline
# ---------------------------------------------------------------------------


def test_track_summary_repr_and_plot(track):
    s = track.summary()
    assert s["length"] == pytest.approx(track.length) and s["min_width"] == pytest.approx(1.8)
    text = repr(track)
    assert text.startswith("Track('four_corners'") and f"{track.length:.2f} m" in text and "\n" not in text
    html = track._repr_html_()
    assert "<table>" in html and f"{track.length:.2f} m" in html
    ax = _ax()
    assert track.plot(ax) is ax
    assert len(ax.lines) == 3  # two boundaries and the centerline
    assert ax.get_xlabel() == "x [m]" and track.name in ax.get_title()
    bare = track.plot(_ax(), centerline=False)
    assert len(bare.lines) == 2


def test_plot_without_axes_makes_a_pyplot_figure(track):
    import matplotlib.pyplot as plt

    before = set(plt.get_fignums())
    ax = track.plot()
    assert isinstance(ax, Axes)
    assert set(plt.get_fignums()) - before == {ax.figure.number}


def test_raceline_repr_and_plots(setup, track):
    ref = setup.reference
    text = repr(ref)
    assert f"lap {ref.lap_time:.3f} s" in text and "mincurv" in text and len(text) < 200
    assert f"{ref.lap_time:.3f} s" in ref._repr_html_()
    ax = _ax()
    assert ref.plot(ax, track=track) is ax
    assert any(isinstance(c, LineCollection) for c in ax.collections)
    assert len(ax.lines) >= 3  # boundaries, centerline, start marker
    alone = ref.plot(_ax())
    assert len(alone.lines) == 1  # the start marker; the line is a LineCollection
    speed = ref.plot(_ax(), kind="speed")
    assert speed.get_xlabel() == "s [m]" and len(speed.lines) == 2
    with pytest.raises(ValueError, match="kind"):
        ref.plot(_ax(), kind="nope")


def test_setup_repr(setup):
    text = repr(setup)
    assert "vpmpcc" in text and f"{setup.limits.lap_time:.3f} s" in text and len(text) < 250
    assert "vehicle limits" in setup._repr_html_()


# ---------------------------------------------------------------------------
# Race log and objective
# ---------------------------------------------------------------------------


def test_race_log_repr(log):
    s = log.summary()
    text = repr(log)
    assert "2/2 laps" in text and f"{s['mean_lap_time']:.3f} s" in text and "\n" not in text
    html = log._repr_html_()
    assert html.count("<tr>") == 1 + 2  # header and one row per lap
    assert f"{log.laps[1].lap_time:.3f}" in html


@pytest.mark.parametrize(
    ("kind", "check"),
    [
        ("trajectory", lambda ax: any(isinstance(c, PathCollection) for c in ax.collections)),
        ("speed", lambda ax: len(ax.lines) == 3),  # two laps and the reference profile
        ("solve_time", lambda ax: len(ax.patches) > 0),
        ("cost", lambda ax: len(ax.lines) == 2),  # the cost and the start of lap 1
    ],
)
def test_race_log_plots(log, setup, kind, check):
    ax = _ax()
    assert log.plot(ax, kind=kind, track=setup.track, reference=setup.reference) is ax
    assert check(ax)


def test_race_log_trajectory_on_the_track_and_one_lap(log, setup):
    ax = log.plot(_ax(), track=setup.track, lap=1)
    assert len(ax.lines) == 3  # the boundaries and the start marker
    (points,) = [c for c in ax.collections if isinstance(c, PathCollection)]
    assert len(points.get_offsets()) == log.lap_samples(1).shape[0]
    with pytest.raises(ValueError, match="kind"):
        log.plot(_ax(), kind="nope")


def test_lap_observation_and_its_score(log, setup):
    obs = log.lap_observation(1)
    assert obs.lap_time == log.laps[1].lap_time
    assert obs.points.shape == (log.lap_samples(1).shape[0] + 1, 2)
    assert "T_lap" in repr(obs) and len(repr(obs)) < 200
    with pytest.raises(IndexError):
        log.lap_observation(2)
    objective = vpbo.ObjectiveConfig.for_track(setup.limits.lap_time, setup.reference_length)
    result = vpbo.evaluate_lap(obs, objective)
    assert not result.failed
    text = repr(result)
    assert f"J {result.J:.3f} s" in text and "ok" in text
    assert f"{result.J:.3f} s" in result._repr_html_()
    ax = _ax()
    assert result.plot(ax) is ax
    assert len(ax.patches) == 4  # L, I, B and J
    _, _, _, _, _, scores = vpbo.score_race(log, objective, vpbo.LapSettings(warmup=1, timed=1))
    assert scores[1].J == pytest.approx(result.J)


def test_failed_objective_result_shows_the_reason():
    obs = vpbo.LapObservation(float("nan"), np.zeros(3), np.zeros((3, 2)), failure="off_track")
    result = vpbo.evaluate_lap(obs, vpbo.ObjectiveConfig())
    assert "failed: off_track" in repr(result)
    ax = result.plot(_ax())
    assert "off_track" in ax.get_title()


# ---------------------------------------------------------------------------
# Tuning and the optimizer
# ---------------------------------------------------------------------------




FAST = vpbo.TuningSettings(optimizer=vpbo.OptimizerConfig(n_initial=3, n_candidates=256, n_restarts_optimizer=0,
                                                          n_refine=1, seed=3))


def test_tuning_study_and_result_summaries_plots_and_load(setup, tmp_path):
    space = TuningProblem.from_settings(setup, FAST).space
    with vpbo.TuningStudy(setup, FAST, tmp_path, evaluator=Bowl(space)) as study:
        result = study.run(6)
        text = repr(study)
        assert "6 evaluations" in text and str(tmp_path) in text
        assert "<table>" in study._repr_html_()
        ax = _ax()
        assert study.plot(ax) is ax
    best = result.best
    assert best is not None
    text = repr(result)
    assert "6 evaluations" in text and f"best J {best.J:.3f}" in text and "\n" not in text
    html = result._repr_html_()
    assert "best θ" in html and f"iteration {best.iteration}" in html
    record = repr(best)
    assert record.startswith(f"EvaluationRecord(iteration {best.iteration}") and len(record) < 250
    ax = _ax()
    assert result.plot(ax) is ax
    assert ax.get_xlabel() == "iteration" and len(ax.lines) >= 2
    loaded = vpbo.TuningResult.load(tmp_path)
    assert loaded.history == result.history
    assert (loaded.track, loaded.planner, loaded.objective) == ("four_corners", "vpmpcc", "ofr")
    with pytest.raises(LogError, match="settings.json"):
        vpbo.TuningResult.load(tmp_path / "nothing")


def test_optimizer_repr_and_plot():
    space = vpbo.Space((vpbo.Dimension("x", -2.0, 2.0),))
    opt = vpbo.BayesianOptimizer(space, vpbo.OptimizerConfig(n_initial=3, n_candidates=128, seed=0))
    assert "0 observations" in repr(opt)
    for _ in range(5):
        (trial,) = opt.ask()
        opt.tell(trial, float((trial.params["x"] - 0.5) ** 2))
    text = repr(opt)
    assert "5 observations" in text and f"best y {opt.best[1]:.6g}" in text
    ax = _ax()
    assert opt.plot(ax) is ax
    assert ax.get_ylabel() == "y" and len(ax.lines) >= 2


def test_profile_over_centerline_starts_at_the_start() -> None:
    """The RVP mapped onto centerline progress: rising abscissa in [0, L), same speeds, start at 0."""
    from vpbo.viz.race import profile_over_centerline

    setup = vpbo.make_setup(vpbo.load_track("four_corners"), "vpmpcc")
    ref, track = setup.reference, setup.track
    x, v = profile_over_centerline(ref, track)
    assert np.all(np.diff(x) >= 0) and x[0] >= 0 and x[-1] < track.length
    assert np.allclose(np.sort(v), np.sort(ref.v))
    assert v[np.argmin(x)] == pytest.approx(float(ref.speed(0.0)), rel=1e-9)
