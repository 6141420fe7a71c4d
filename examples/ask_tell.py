"""The Bayesian optimizer on its own: any black box, evaluated by several workers at once.

The black box here is the Branin function with an integer dimension and a region where it
"crashes" (no value at all), evaluated by a pool of four threads; each evaluation takes a
little while, and they finish in another order than they were asked. Four points are pending at
all times: every finished evaluation is told by its trial and one more point is asked. The
durations are drawn from the trial's id and the results are told in the order the evaluations
finish on their own clock, so a run is the same on a loaded machine as on an idle one (with
real evaluations, ``concurrent.futures.wait(..., return_when=FIRST_COMPLETED)`` tells them as
they come). See docs/optimizer.md.

Run::

    python examples/ask_tell.py [EVALUATIONS]
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import random
import sys
import time

from vpbo.bo import BayesianOptimizer, Dimension, OptimizerConfig, Space, Trial

SPACE = Space((
    Dimension("x1", -5.0, 10.0),
    Dimension("x2", 0, 15, integer=True),  # searched on its grid, returned as int
))
"""Branin's box, with x2 restricted to whole numbers (minimum 0.43234 at x1 = -3.0792, x2 = 12)."""


def black_box(params: dict[str, int | float], duration: float) -> float | None:
    """Branin at the point after ``duration`` seconds, or ``None`` (a crash) where ``x1 > 8`` and ``x2 < 4``."""
    x1, x2 = params["x1"], params["x2"]
    time.sleep(duration)
    if x1 > 8.0 and x2 < 4:
        return None
    b, c, t = 5.1 / (4 * math.pi**2), 5 / math.pi, 1 / (8 * math.pi)
    return (x2 - b * x1**2 + c * x1 - 6) ** 2 + 10 * (1 - t) * math.cos(x1) + 10


def main(evaluations: int = 40, workers: int = 4) -> BayesianOptimizer:
    opt = BayesianOptimizer(SPACE, OptimizerConfig(seed=1, n_initial=8))
    with cf.ThreadPoolExecutor(workers) as pool:
        running: dict[cf.Future[float | None], tuple[float, Trial]] = {}  # future: (finish time [s], trial)

        def submit(trial: Trial, now: float) -> None:
            duration = random.Random(trial.id).uniform(0.0, 0.02)  # evaluations finish out of order
            running[pool.submit(black_box, dict(trial.params), duration)] = (now + duration, trial)

        for trial in opt.ask(workers):
            submit(trial, 0.0)
        asked = workers
        while running:
            future = min(running, key=lambda f: running[f][0])  # the next to finish
            now, trial = running.pop(future)
            y = future.result()
            if y is None:
                opt.tell(trial, failed=True)  # a failure needs no made-up value
            else:
                opt.tell(trial, y)
            if asked < evaluations:
                (new,) = opt.ask()
                submit(new, now)
                asked += 1
    x_best, y_best = opt.best
    print(f"{opt.n_observations} evaluations ({int(opt.failed.sum())} crashed), "
          f"best y {y_best:.4f} at {opt.best_params}")
    return opt


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 40)
