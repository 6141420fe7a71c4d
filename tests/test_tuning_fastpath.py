"""The set-up kept between evaluations (``SetupCache``) and the faster loop change no evaluation: the same J
to the last bit."""

from __future__ import annotations

import pickle

import pytest

from helpers_locate import plain_locate
from helpers_tuning import outcome_bits
from vpbo.bo import OptimizerConfig
from vpbo.geometry import ClosedCurve
from vpbo.planner.theta import default_params
from vpbo.race import make_setup
from vpbo.sim import SimConfig
from vpbo.sim import simulator as simulator_module
from vpbo.track import load_track
from vpbo.tuning import evaluation
from vpbo.tuning.evaluation import ClosedLoopEvaluator, SetupCache, worker_cache
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.settings import LapSettings, TuningSettings
from vpbo.tuning.study import TuningStudy

ONE_LAP = LapSettings(warmup=0, timed=1)

SPINS = {"N_p": 10, "q_v": 42.83728138295333, "gamma": 5.154794362104849, "q_con": 1.0,
         "q_lag": 6.560804179359746, "q_dv": 18.333571071450933, "q_ddelta": 7.229580123714845,
         "q_dvp": 16.1749915599008, "xi": 0.3679822109458172}
"""A θ that spins in its first lap on ``four_corners`` (a point of a seeded tuning run)."""


@pytest.fixture(scope="module")
def setup():
    return make_setup(load_track("four_corners"), "vpmpcc")


def _x(problem: TuningProblem, values: dict[str, float]) -> tuple[float, ...]:
    return tuple(float(values[d.name]) for d in problem.space.dims)


def test_the_kept_set_up_gives_the_same_outcome_to_the_last_bit(setup):
    """Fixed θ, one failing: the evaluator with a set-up cache and the one without agree exactly,
    on the main plant and on a further one (which reuses the pose prediction too)."""
    settings = TuningSettings(laps=ONE_LAP, plants=(SimConfig(mu_scale=0.9),))
    problem = TuningProblem.from_settings(setup, settings)
    plain, fast = ClosedLoopEvaluator(problem), ClosedLoopEvaluator(problem, SetupCache())
    default = {n: float(getattr(default_params("vpmpcc").theta, n)) for n in SPINS}
    outcomes = []
    for values in (SPINS, default):
        x = _x(problem, values)
        a, b = plain(x), fast(x)
        assert outcome_bits(a) == outcome_bits(b)
        outcomes.append(b)
    assert outcomes[0].failed and outcomes[0].reason == "spin" and outcomes[0].failed_lap == 0
    assert not outcomes[1].failed and len(outcomes[1].laps) == 1 and outcomes[1].J < outcomes[0].J
    assert outcomes[1].compile_time == 0.0  # the second evaluation of the cache reuses the first one's load


def test_the_faster_loop_gives_the_loop_of_before_to_the_last_bit(setup, monkeypatch):
    """θ raced by the loop as it was (no set-up kept, a new simulator for every race stepping in
    Python, the foot points found by the plain search) and by today's (set-up and idle simulators
    kept, the compiled sub-step, samples inlined): the same outcome, bits and all, for a θ that
    spins and, on the simulator the spin left behind, for the shipped θ on two plants."""
    settings = TuningSettings(laps=ONE_LAP, plants=(SimConfig(mu_scale=0.9),))
    problem = TuningProblem.from_settings(setup, settings)
    fast = ClosedLoopEvaluator(problem, SetupCache())
    default = {n: float(getattr(default_params("vpmpcc").theta, n)) for n in SPINS}
    xs = [_x(problem, values) for values in (SPINS, default)]
    now = [outcome_bits(fast(x)) for x in xs]
    with fast.cache.simulator(setup, problem.simulator) as simulator:  # the one the races used
        assert simulator.compiled or not simulator_module.load_rk4()
    with monkeypatch.context() as m:
        m.setattr(ClosedCurve, "locate", plain_locate)
        m.setattr(simulator_module, "load_rk4", lambda: None)
        before = [outcome_bits(ClosedLoopEvaluator(problem)(x)) for x in xs]
    assert now == before
    assert now[0][3] == "spin" and now[1][1] is False


def test_a_cache_lends_its_idle_simulators(setup):
    """One simulator per plant goes round the evaluations in turn; two races at once get two; a copy
    of the set-up (as a worker receives it) finds the same plant; another plant gets its own."""
    cache = SetupCache()
    with cache.simulator(setup, SimConfig()) as first:
        with cache.simulator(setup, SimConfig()) as second:
            assert second is not first
    copy = pickle.loads(pickle.dumps(setup))
    with cache.simulator(copy, SimConfig()) as again:
        assert again is first or again is second
    with cache.simulator(setup, SimConfig(mu_scale=0.9)) as other:
        assert other is not first and other is not second
        assert other.config.mu_scale == 0.9


def test_a_cache_loads_the_stage_functions_once(setup, monkeypatch):
    """The first evaluation loads and records the compile time; later ones reuse the same functions."""
    real = evaluation.load_stage_functions
    calls = []

    def counting(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(evaluation, "load_stage_functions", counting)
    cache = SetupCache()
    first, hit = cache.stage_functions(setup, True)
    again, hit_again = cache.stage_functions(setup, True)
    assert (hit, hit_again) == (False, True) and again is first and len(calls) == 1
    uncompiled, hit_plain = cache.stage_functions(setup, False)
    assert not hit_plain and not uncompiled.compiled and len(calls) == 2
    assert cache.predictor() is cache.predictor()
    assert cache.versions() == evaluation.package_versions()


def test_a_cache_travels_by_its_token():
    """Pickled, a cache is its token; unpickled in the process that made it, it is the same cache;
    a process keeps at most MAX_WORKER_CACHES of them."""
    cache = SetupCache()
    assert pickle.loads(pickle.dumps(cache)) is cache
    assert worker_cache(cache.token) is cache
    others = [SetupCache() for _ in range(evaluation.MAX_WORKER_CACHES)]
    fresh = worker_cache(cache.token)  # dropped as the oldest: a new, empty cache of the same token
    assert fresh is not cache and fresh.token == cache.token
    assert worker_cache(others[-1].token) is others[-1]


@pytest.mark.slow
def test_a_seeded_tune_logs_the_same_evaluations_with_and_without_the_cache(setup, tmp_path):
    """Eight evaluations of a seeded run (three laps each): the same points, J, failures and lap times."""
    opt = OptimizerConfig(n_initial=4, n_candidates=256, n_restarts_optimizer=0, n_refine=1, seed=0)
    settings = TuningSettings(optimizer=opt, start_from_default=True)
    logs = []
    for name, plain in (("fast", False), ("plain", True)):
        evaluator = ClosedLoopEvaluator(TuningProblem.from_settings(setup, settings)) if plain else None
        study = TuningStudy(setup, settings, out_dir=tmp_path / name, evaluator=evaluator)
        if not plain:
            assert isinstance(study.evaluator, ClosedLoopEvaluator) and study.evaluator.cache is not None
        study.run(8)
        logs.append([(r.x, r.theta, r.J, r.failed, r.reason, r.lap_times) for r in study.history])
    assert logs[0] == logs[1] and len(logs[0]) == 8


def test_the_collector_pause_nests_and_restores_the_collector():
    """Paused inside (also nested), enabled again after the outermost exit; left off if it was off."""
    import gc

    pause = evaluation.CollectorPause()
    assert gc.isenabled()
    with pause:
        assert not gc.isenabled()
        with pause:
            assert not gc.isenabled()
        assert not gc.isenabled()
    assert gc.isenabled()
    gc.disable()
    try:
        with pause:
            assert not gc.isenabled()
        assert not gc.isenabled()
    finally:
        gc.enable()
