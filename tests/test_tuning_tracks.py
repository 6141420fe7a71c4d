"""Multi-track tuning: TuningSettings.tracks, TrackCase and the evaluator's worst-over-tracks J."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from vpbo.errors import ConfigError
from vpbo.planner.theta import default_params
from vpbo.race import make_setup
from vpbo.sim import SimConfig
from vpbo.track import load_track
from vpbo.tuning import evaluation
from vpbo.tuning.problem import TrackCase, TuningProblem
from vpbo.tuning.scoring import RaceScore
from vpbo.tuning.settings import LapSettings, TuningSettings

ONE_LAP = LapSettings(warmup=0, timed=1)


@pytest.fixture(scope="module")
def setup():
    return make_setup(load_track("four_corners"), "vpmpcc")


@pytest.fixture(scope="module")
def oval_setup():
    return make_setup(load_track("oval"), "vpmpcc")


@pytest.fixture(scope="module")
def problem(setup) -> TuningProblem:
    return TuningProblem.from_settings(setup, TuningSettings(laps=ONE_LAP, tracks=("oval",)))


def _x(problem: TuningProblem) -> tuple[float, ...]:
    return tuple(float(v) for v in problem.point(default_params("vpmpcc").theta))


# --------------------------------------------------------------------------- settings


def test_yaml_tracks_list(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("tracks: [oval]\n")
    assert TuningSettings.from_yaml(path).tracks == ("oval",)


@pytest.mark.parametrize("text", ["tracks: oval\n", "tracks: [1]\n", "tracks: ['']\n", "tracks: {a: 1}\n"])
def test_yaml_tracks_not_a_list_of_names(tmp_path: Path, text: str) -> None:
    """Anything but a list of non-empty strings is one ConfigError line naming the file and the key."""
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        TuningSettings.from_yaml(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg == f"{path}: tracks: expected a list of track names or files"


def test_constructor_rejects_empty_name() -> None:
    with pytest.raises(ConfigError, match="tracks: expected a list"):
        TuningSettings(tracks=("",))


def test_to_dict_without_tracks_has_no_key() -> None:
    """Single-track settings serialise as before the key existed (their settings hash is unchanged)."""
    data = TuningSettings().to_dict()
    assert "tracks" not in data
    assert TuningSettings.from_dict(data) == TuningSettings()


def test_to_dict_round_trip_with_tracks() -> None:
    settings = TuningSettings(tracks=("oval", "circuit_2"))
    data = settings.to_dict()
    assert data["tracks"] == ["oval", "circuit_2"]
    assert TuningSettings.from_dict(data) == settings


# --------------------------------------------------------------------------- problem


def test_from_settings_builds_a_track_case(setup, oval_setup, problem: TuningProblem) -> None:
    """One TrackCase per extra track: scale = T_limit(four_corners) / T_limit(oval), objective scaled to oval."""
    assert len(problem.tracks) == 1
    case = problem.tracks[0]
    assert isinstance(case, TrackCase)
    assert case.setup.track.name == "oval"
    assert case.setup.spec == setup.spec
    assert case.scale == pytest.approx(setup.limits.lap_time / oval_setup.limits.lap_time, rel=1e-12)
    settings = TuningSettings(laps=ONE_LAP)
    assert case.objective == settings.objective_config(oval_setup.limits.lap_time, oval_setup.reference_length)
    assert case.objective.D_ref == pytest.approx(oval_setup.reference_length, rel=1e-12)
    assert problem.objective.D_ref == pytest.approx(setup.reference_length, rel=1e-12)
    # J_fail is proportional to the limits lap time, so a failure costs the same on either track's scale.
    assert case.objective.J_fail * case.scale == pytest.approx(problem.objective.J_fail, rel=1e-12)
    assert case.race.laps == 1


def test_from_settings_without_tracks(setup) -> None:
    assert TuningProblem.from_settings(setup, TuningSettings(laps=ONE_LAP)).tracks == ()


# --------------------------------------------------------------------------- evaluator (stubbed races)


def _score(J: float, failed: bool = False, reason: str | None = None) -> RaceScore:
    return RaceScore(J, failed, reason, 0 if failed else None, {"J": J}, ())


class _Stub:
    """Stands in for the planner and the race: run_race returns (track name, plant) and score_race looks it up."""

    def __init__(self, scores: dict[tuple[str, int], RaceScore]) -> None:
        self.scores = scores
        self.races: list[tuple[str, int]] = []
        self.objectives: dict[tuple[str, int], Any] = {}

    def install(self, monkeypatch: pytest.MonkeyPatch, problem: TuningProblem) -> None:
        plants = (problem.simulator, *problem.plants)
        monkeypatch.setattr(evaluation, "load_stage_functions",
                            lambda *a, **k: SimpleNamespace(compile_time=0.0))
        monkeypatch.setattr(evaluation, "make_controller",
                            lambda setup, theta, funcs=None, predictor=None: setup.track.name)

        def run_race(planner: str, sim: Any, track: Any, reference: Any, race: Any) -> tuple[str, int]:
            key = (track.name, next(i for i, p in enumerate(plants) if p == sim.config))
            self.races.append(key)
            return key

        def score_race(log: tuple[str, int], objective: Any, laps: Any) -> RaceScore:
            self.objectives[log] = objective
            return self.scores[log]

        monkeypatch.setattr(evaluation, "run_race", run_race)
        monkeypatch.setattr(evaluation, "score_race", score_race)


@pytest.mark.parametrize("j_main, j_oval", [(10.0, 9.0), (12.0, 9.0), (8.0, 8.0)])
def test_evaluator_takes_the_worst_scaled_track(problem: TuningProblem, monkeypatch: pytest.MonkeyPatch,
                                                 j_main: float, j_oval: float) -> None:
    """J = max(J_main, scale · J_oval), each scored with its own track's objective; terms of the worst."""
    stub = _Stub({("four_corners", 0): _score(j_main), ("oval", 0): _score(j_oval)})
    stub.install(monkeypatch, problem)
    scale = problem.tracks[0].scale
    assert 1.1 < scale < 1.4  # 7.85 s / 6.38 s: the cases above straddle both orders
    out = evaluation.ClosedLoopEvaluator(problem)(_x(problem))
    assert stub.races == [("four_corners", 0), ("oval", 0)]
    assert stub.objectives[("four_corners", 0)] == problem.objective
    assert stub.objectives[("oval", 0)] == problem.tracks[0].objective
    assert not out.failed and out.status == "ok" and out.reason is None
    expected = max(j_main, scale * j_oval)
    assert out.J == pytest.approx(expected, rel=1e-12)
    assert out.terms == {"J": j_main if j_main >= scale * j_oval else j_oval}


def test_evaluator_fails_when_the_extra_track_fails(problem: TuningProblem,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """A failed race on the extra track fails the evaluation; the reason names the track; J is J_fail."""
    case = problem.tracks[0]
    stub = _Stub({("four_corners", 0): _score(10.0), ("oval", 0): _score(case.objective.J_fail, True, "spin")})
    stub.install(monkeypatch, problem)
    out = evaluation.ClosedLoopEvaluator(problem)(_x(problem))
    assert out.failed and out.status == "failed"
    assert out.reason == "spin (oval)"
    assert out.J == pytest.approx(problem.objective.J_fail, rel=1e-12)


def test_evaluator_skips_extra_tracks_after_a_failure(problem: TuningProblem,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """A failure on the tuned track ends the evaluation: the extra track is not raced."""
    stub = _Stub({("four_corners", 0): _score(problem.objective.J_fail, True, "off track")})
    stub.install(monkeypatch, problem)
    out = evaluation.ClosedLoopEvaluator(problem)(_x(problem))
    assert stub.races == [("four_corners", 0)]
    assert out.failed and out.reason == "off track"
    assert out.J == problem.objective.J_fail


def test_evaluator_races_every_track_on_every_plant(setup, monkeypatch: pytest.MonkeyPatch) -> None:
    """With a further plant each extra track is raced on both plants; labels are "oval" and "oval, plant 1"."""
    prob = TuningProblem.from_settings(
        setup, TuningSettings(laps=ONE_LAP, tracks=("oval",), plants=(SimConfig(mu_scale=0.9),)))
    scale = prob.tracks[0].scale
    scores = {("four_corners", 0): _score(10.0), ("four_corners", 1): _score(10.5),
              ("oval", 0): _score(8.0), ("oval", 1): _score(9.0)}
    stub = _Stub(scores)
    stub.install(monkeypatch, prob)
    out = evaluation.ClosedLoopEvaluator(prob)(_x(prob))
    assert stub.races == [("four_corners", 0), ("four_corners", 1), ("oval", 0), ("oval", 1)]
    assert out.J == pytest.approx(max(10.5, 9.0 * scale), rel=1e-12)

    scores[("oval", 1)] = _score(prob.tracks[0].objective.J_fail, True, "spin")
    failing = _Stub(scores)
    failing.install(monkeypatch, prob)
    out = evaluation.ClosedLoopEvaluator(prob)(_x(prob))
    assert out.failed and out.reason == "spin (oval, plant 1)"


# --------------------------------------------------------------------------- evaluator (real races)


@pytest.mark.slow
@pytest.mark.codegen
def test_evaluator_matches_two_scored_races(problem: TuningProblem) -> None:
    """The real evaluator's J equals max(J_main, scale · J_oval) of the two races scored here (same θ, same
    deterministic plant), to 1e-9 relative."""
    from vpbo.race import make_controller, run_race
    from vpbo.tuning.scoring import score_race

    x = _x(problem)
    theta = problem.theta(x)
    out = evaluation.ClosedLoopEvaluator(problem)(x)
    main = score_race(run_race(make_controller(problem.setup, theta), problem.setup.make_simulator(problem.simulator),
                               problem.setup.track, problem.setup.reference, problem.race),
                      problem.objective, problem.laps)
    case = problem.tracks[0]
    oval = score_race(run_race(make_controller(case.setup, theta), case.setup.make_simulator(problem.simulator),
                               case.setup.track, case.setup.reference, case.race),
                      case.objective, problem.laps)
    assert not main.failed and not oval.failed, (main.reason, oval.reason)
    assert not out.failed
    assert out.J == pytest.approx(max(main.J, case.scale * oval.J), rel=1e-9)


def test_an_unknown_further_track_names_the_config_file(tmp_path: Path, setup) -> None:
    path = tmp_path / "tune.yaml"
    path.write_text("tracks: [no_such_track]\n")
    with pytest.raises(ConfigError, match=r"tune\.yaml: tracks: 'no_such_track': "):
        TuningProblem.from_settings(setup, TuningSettings.from_yaml(path))


def test_an_invalid_space_corner_names_the_config_file(tmp_path: Path, setup) -> None:
    path = tmp_path / "tune.yaml"
    path.write_text("space: {dims: [{name: xi, low: 0.01, high: 1.5}]}\n")
    with pytest.raises(ConfigError, match=r"tune\.yaml: space: its upper bounds give an invalid θ"):
        TuningProblem.from_settings(setup, TuningSettings.from_yaml(path))
