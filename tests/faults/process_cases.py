"""Process faults of a tuning run: kill -9 of the main process, of one worker, and the processes left behind.

The run is a real :class:`~vpbo.tuning.study.TuningStudy` on a real
:class:`~vpbo.tuning.executors.ProcessPool`, with a synthetic evaluator that
sleeps instead of racing (:class:`SleepyBowl`), so that a kill lands in the
middle of evaluations and the counts are quick to get.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from vpbo.errors import LogError
from vpbo.tuning.evaluation import EvaluationOutcome
from vpbo.tuning.log import LOG_NAME, read_log

HERE = Path(__file__).resolve().parent

RUN_SCRIPT = """\
import sys
sys.path.insert(0, {here!r})
from process_cases import main
if __name__ == "__main__":
    main(sys.argv[1:])
"""


@dataclass(frozen=True)
class SleepyBowl:
    """J = 5 + Σ u² over the unit cube after sleeping ``seconds``; ``poison`` points kill their worker.

    Attributes
    ----------
    lows, highs
        Bounds of the search space, to map x to the unit cube.
    seconds
        Sleep of every evaluation [s].
    poison
        Points (rounded to 9 digits) at which the worker process kills itself with SIGKILL.
    """

    lows: tuple[float, ...]
    highs: tuple[float, ...]
    seconds: float = 0.3
    poison: tuple[tuple[float, ...], ...] = ()

    def __call__(self, x: tuple[float, ...]) -> EvaluationOutcome:
        if tuple(round(v, 9) for v in x) in self.poison:
            os.kill(os.getpid(), signal.SIGKILL)
        time.sleep(self.seconds)
        u = [(v - lo) / (hi - lo) for v, lo, hi in zip(x, self.lows, self.highs)]
        return EvaluationOutcome(J=5.0 + sum(c * c for c in u), failed=False, status="ok", reason=None,
                                 wall_time=self.seconds, worker=f"pid:{os.getpid()}")


def make_study(out: Path | None, resume: bool, seconds: float, poison_first: bool = False, **kw):
    """A study of the standard four_corners set-up with a :class:`SleepyBowl` evaluator.

    ``poison_first``: the first point the optimizer asks kills its worker every time.
    """
    return _make_study(out, resume, seconds, _first_point() if poison_first else (), **kw)


def _first_point() -> tuple[tuple[float, ...], ...]:
    study = _make_study(None, False, 0.0, ())
    (trial,) = study.optimizer.ask(1)
    return (tuple(round(float(v), 9) for v in trial.x),)


def _make_study(out: Path | None, resume: bool, seconds: float, poison: tuple[tuple[float, ...], ...], **kw):
    from vpbo.bo import OptimizerConfig
    from vpbo.race import make_setup
    from vpbo.track import load_track
    from vpbo.tuning import TuningSettings, TuningStudy
    from vpbo.tuning.problem import TuningProblem

    settings = TuningSettings(optimizer=OptimizerConfig(n_initial=4, n_candidates=256, n_restarts_optimizer=0,
                                                        n_refine=1, seed=5))
    setup = make_setup(load_track("four_corners"), "vpmpcc")
    problem = TuningProblem.from_settings(setup, settings)
    lows = tuple(float(d.low) for d in problem.space.dims)
    highs = tuple(float(d.high) for d in problem.space.dims)
    evaluator = SleepyBowl(lows, highs, seconds, poison)
    return TuningStudy(setup, settings, out, resume=resume, evaluator=evaluator, **kw)


def _no_watch(pid: int, started: str | None) -> None:
    """A pool initializer that does not watch the parent."""


def main(argv: list[str]) -> None:
    """``OUT ITERATIONS WORKERS SECONDS``: run (or resume) a study, printing each logged iteration."""
    from vpbo.tuning import executors
    from vpbo.tuning.executors import ProcessPool

    if os.environ.get("VPBO_FAULTS_NO_WATCH"):  # to measure what the parent watch prevents
        executors._watch_parent = _no_watch  # type: ignore[assignment]
    out, iterations, workers, seconds = Path(argv[0]), int(argv[1]), int(argv[2]), float(argv[3])
    pool = ProcessPool(workers)
    try:
        with make_study(out, resume=True, seconds=seconds, on_warning=lambda m: None) as study:
            print(f"ready {os.getpid()}", flush=True)

            def logged(record, study) -> None:
                print(f"logged {record.iteration}", flush=True)

            study.run(iterations, pool, workers, logged)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    print("done", flush=True)


def descendants(pid: int) -> set[int]:
    """Every process descending from ``pid`` (Linux ``/proc``)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as fh:
                text = fh.read().decode("ascii", "replace")
        except OSError:
            continue
        fields = text[text.rfind(")") + 2:].split()
        children.setdefault(int(fields[1]), []).append(int(entry))
    out: set[int] = set()
    todo = [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            text = fh.read().decode("ascii", "replace")
    except OSError:
        return False
    return text[text.rfind(")") + 2:].split()[0] not in ("Z", "X")


@dataclass
class KillCounts:
    """What a series of kill -9 of the main process left: the suite's counts."""

    kills: int = 0
    lost: int = 0
    duplicated: int = 0
    corrupt: int = 0
    orphans: int = 0
    evaluations: int = 0
    resumes: int = 0


def kill_main_series(workdir: Path, kills: int, iterations: int, seed: int, workers: int = 2,
                     seconds: float = 0.3, grace: float = 3.0) -> KillCounts:
    """Kill ``vpbo``'s tuning process with SIGKILL ``kills`` times at seeded random moments, resuming each time.

    Counts: *lost*, iterations the process reported as logged that are not in
    the log afterwards; *duplicated*, points or asked numbers logged twice;
    *corrupt*, a log that does not read back (a damaged line anywhere but a
    torn last one); *orphans*, processes started by the killed process (pool
    workers, forkserver, resource tracker) still running ``grace`` seconds
    after the kill. After the last kill the run is resumed to the end.
    """
    rng = random.Random(seed)
    workdir.mkdir(parents=True, exist_ok=True)
    out = workdir / "run"
    script = workdir / "run.py"
    script.write_text(RUN_SCRIPT.format(here=str(HERE)))
    counts = KillCounts()
    acknowledged: set[int] = set()
    while True:
        proc = subprocess.Popen([sys.executable, str(script), str(out), str(iterations), str(workers), str(seconds)],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        assert proc.stdout is not None
        counts.resumes += 1
        line = proc.stdout.readline()
        if not line.startswith("ready"):
            proc.wait(30)
            raise RuntimeError(f"the run did not start: {line!r}")
        lines: list[str] = []
        reader = threading.Thread(target=lines.extend, args=(proc.stdout,), daemon=True)
        reader.start()
        if counts.kills >= kills:
            proc.wait(300)
            reader.join(10)
            acknowledged |= {int(x.split()[1]) for x in lines if x.startswith("logged")}
            break
        # A random moment after this session logged its first evaluation: workers are busy.
        start = time.monotonic()
        while (proc.poll() is None and time.monotonic() - start < 60
               and not any(x.startswith("logged") for x in lines)):
            time.sleep(0.02)
        deadline = time.monotonic() + rng.uniform(0.0, 1.2)
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.02)
        if proc.poll() is not None:  # the run ended before this kill
            reader.join(10)
            acknowledged |= {int(x.split()[1]) for x in lines if x.startswith("logged")}
            break
        family = descendants(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        reader.join(10)
        counts.kills += 1
        acknowledged |= {int(x.split()[1]) for x in lines if x.startswith("logged")}
        end = time.monotonic() + grace
        while time.monotonic() < end and any(_running(p) for p in family):
            time.sleep(0.1)
        alive = [p for p in family if _running(p)]
        counts.orphans += len(alive)
        for p in alive:  # leave the machine clean for the next round
            os.kill(p, signal.SIGKILL)
        try:
            read_log(out / LOG_NAME)
        except LogError:
            counts.corrupt += 1
            break
    try:
        records = read_log(out / LOG_NAME).records
    except LogError:
        counts.corrupt += 1
        return counts
    iterations_logged = {r.iteration for r in records}
    counts.lost = len(acknowledged - iterations_logged)
    asked = [r.asked for r in records]
    points = [json.dumps(r.x, sort_keys=True) for r in records]
    counts.duplicated = (len(asked) - len(set(asked))) + (len(points) - len(set(points)))
    counts.evaluations = len(records)
    return counts
