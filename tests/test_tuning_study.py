"""The tuning loop with a synthetic evaluator (a quadratic bowl over the unit cube of the search space):
seeds, files, resume, executors, and a run killed with SIGKILL.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import pytest

from conftest import Bowl
from vpbo.bo import OptimizerConfig, Space
from vpbo.errors import ConfigError, LogError
from vpbo.planner.theta import ParamsFile
from vpbo.race import make_setup
from vpbo.track import load_track
from vpbo.tuning.evaluation import EvaluationOutcome
from vpbo.tuning.log import LOG_NAME, read_log
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.settings import TuningSettings
from vpbo.tuning.study import TuningStudy

FAST_OPT = OptimizerConfig(n_initial=3, n_candidates=256, n_restarts_optimizer=0, n_refine=1, seed=3)
FAST = TuningSettings(optimizer=FAST_OPT)


@pytest.fixture(scope="module")
def setup():
    return make_setup(load_track("four_corners"), "vpmpcc")


@dataclass
class CountingBowl:
    """A :class:`Bowl` that counts its calls."""

    space: Space
    calls: list[tuple[float, ...]] = field(default_factory=list)

    def __call__(self, x: tuple[float, ...]) -> EvaluationOutcome:
        self.calls.append(x)
        return Bowl(self.space)(x)


def _study(setup, out=None, resume=False, settings=FAST, evaluator=None, **kw):
    space = TuningProblem.from_settings(setup, settings).space
    return TuningStudy(setup, settings, out, resume=resume,
                       evaluator=evaluator if evaluator is not None else Bowl(space), **kw)


def test_same_seed_same_sequence_and_best(setup):
    a = _study(setup).run(8)
    b = _study(setup).run(8)
    assert [r.x for r in a.history] == [r.x for r in b.history]
    assert len({json.dumps(r.x) for r in a.history}) == 8
    ok = [r for r in a.history if r.ok]
    assert a.best == min(ok, key=lambda r: r.J)
    assert a.convergence_iteration == max(r.iteration for r in ok if r.J == a.best.J)
    other = _study(setup, settings=FAST.with_options(seed=4)).run(3)
    assert [r.x for r in other.history] != [r.x for r in a.history[:3]]


def test_files_and_best_json(setup, tmp_path):
    out = tmp_path / "run"
    with _study(setup, out) as study:
        result = study.run(6)
        study.write_outputs()  # the figure is drawn outside the loop (run_tuning does it)
    assert sorted(p.name for p in out.iterdir()) == [
        "best.json", "convergence.png", "evaluations.jsonl", "settings.json", "summary.json"]
    lines = (out / LOG_NAME).read_text().splitlines()
    assert len(lines) == 6
    rec = json.loads(lines[0])
    for key in ("x", "theta", "J", "terms", "lap_times", "status", "reason", "wall_time", "worker", "seed",
                "iteration", "versions", "compile_time"):
        assert key in rec
    assert rec["versions"] == {} or "numpy" in rec["versions"]
    params = ParamsFile.load(out / "best.json")
    assert params == result.best_params and params.info["J"] == result.best.J
    summary = json.loads((out / "summary.json").read_text())
    assert summary["evaluations"] == 6 and summary["best"]["iteration"] == result.best.iteration
    assert summary["convergence_iteration"] == result.convergence_iteration


def test_resume_reproduces_the_log_without_reevaluating(setup, tmp_path):
    full = tmp_path / "full"
    with _study(setup, full) as s:
        s.run(5)
    part = tmp_path / "part"
    with _study(setup, part) as s:
        s.run(3)
    before = (part / LOG_NAME).read_bytes()
    space = TuningProblem.from_settings(setup, FAST).space
    counter = CountingBowl(space)
    with _study(setup, part, resume=True, evaluator=counter) as s:
        assert s.n_evaluations == 3
        s.run(5)
    after = (part / LOG_NAME).read_bytes()
    assert after.startswith(before)
    assert len(counter.calls) == 2
    xs = [json.loads(line)["x"] for line in after.decode().splitlines()]
    assert xs == [json.loads(line)["x"] for line in (full / LOG_NAME).read_text().splitlines()]
    with _study(setup, part, resume=True, evaluator=counter) as s:
        s.run(5)
    assert len(counter.calls) == 2


def test_existing_log_without_resume_is_refused(setup, tmp_path):
    with _study(setup, tmp_path) as s:
        s.run(1)
    with pytest.raises(LogError, match="--resume"):
        _study(setup, tmp_path)


def test_resume_with_other_settings_names_the_key(setup, tmp_path):
    with _study(setup, tmp_path) as s:
        s.run(2)
    with pytest.raises(LogError, match=r"settings\.optimizer\.seed = 3, now 9"):
        _study(setup, tmp_path, resume=True, settings=FAST.with_options(seed=9))


def test_several_in_flight_on_a_thread_pool(setup, tmp_path):
    with _study(setup, tmp_path) as s, cf.ThreadPoolExecutor(3) as pool:
        result = s.run(9, pool, max_in_flight=3)
    assert [r.iteration for r in result.history] == list(range(1, 10))
    assert sorted(r.asked for r in result.history) == list(range(1, 10))
    assert len({json.dumps(r.x) for r in result.history}) == 9
    assert s.optimizer.pending.shape[0] == 0


def test_run_tuning_rejects_negative_iterations(setup):
    from vpbo.tuning import RunOptions, run_tuning

    with pytest.raises(ConfigError, match="iterations"):
        run_tuning(setup, FAST, RunOptions(iterations=-1))


def test_convergence_plot():
    from vpbo.viz.tuning import best_so_far, plot_convergence

    J = np.array([9.0, 7.0, 8.0, 6.5, 7.5])
    failed = np.array([True, False, False, False, True])
    best = best_so_far(J, failed)
    assert np.isnan(best[0]) and best[1:].tolist() == [7.0, 7.0, 6.5, 6.5]
    ax = plot_convergence(J, failed)
    assert ax.get_xlabel() == "iteration" and ax.get_ylabel() == "J [s]"


def test_study_refuses_a_setup_built_with_other_options(setup, tmp_path):
    settings = TuningSettings.from_dict({"setup": {"friction_aware": False}})
    with pytest.raises(ConfigError, match="options=settings.setup"):
        TuningStudy(setup, settings, tmp_path / "o")
    assert not (tmp_path / "o").exists()


SIGKILL_SCRIPT = """\
import sys, time
from dataclasses import dataclass
from vpbo.race import make_setup
from vpbo.sim import SimConfig
from vpbo.track import load_track
from vpbo.bo import OptimizerConfig
from vpbo.tuning import EvaluationOutcome, TuningSettings, TuningStudy

@dataclass(frozen=True)
class Slow:
    def __call__(self, x):
        time.sleep(0.2)
        return EvaluationOutcome(J=5.0 + sum(v * v for v in x) * 1e-4, failed=False, status="ok", reason=None)

settings = TuningSettings(optimizer=OptimizerConfig(n_initial=50, seed=2))
setup = make_setup(load_track("four_corners"), "vpmpcc")
with TuningStudy(setup, settings, sys.argv[1], resume=True, evaluator=Slow()) as study:
    print("ready", flush=True)
    study.run(int(sys.argv[2]))
"""


@pytest.mark.slow
def test_sigkill_loses_at_most_the_evaluation_in_flight(tmp_path):
    script = tmp_path / "run.py"
    script.write_text(SIGKILL_SCRIPT)
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, str(script), str(out), "1000"], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        log = out / LOG_NAME
        deadline = time.time() + 60
        while time.time() < deadline and (not log.exists() or log.read_bytes().count(b"\n") < 4):
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    contents = read_log(out / LOG_NAME)
    n = len(contents.records)
    assert n >= 4
    r = subprocess.run([sys.executable, str(script), str(out), str(n + 2)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert len(read_log(out / LOG_NAME).records) == n + 2
