"""The Bayesian optimizer on its own: any black box, evaluated by several workers at once.

The black box here is the Branin function with an integer dimension and a region where it
"crashes" (no value at all), evaluated by a pool of four threads; each evaluation takes a
little while, and they finish in any order. Four points are pending at all times: every
finished evaluation is told by its trial and one more point is asked. See docs/optimizer.md.

Run::

    python examples/ask_tell.py [EVALUATIONS]
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import random
import sys
import time

from vpbo.bo import BayesianOptimizer, Dimension, OptimizerConfig, Space

SPACE = Space((
    Dimension("x1", -5.0, 10.0),
    Dimension("x2", 0, 15, integer=True),  # searched on its grid, returned as int
))
"""Branin's box, with x2 restricted to whole numbers (minimum 0.43234 at x1 = -3.0792, x2 = 12)."""


def black_box(params: dict[str, int | float]) -> float | None:
    """Branin at the point, or ``None`` (a crash) where ``x1 > 8`` and ``x2 < 4``."""
    x1, x2 = params["x1"], params["x2"]
    time.sleep(random.uniform(0.0, 0.02))  # evaluations finish out of order
    if x1 > 8.0 and x2 < 4:
        return None
    b, c, t = 5.1 / (4 * math.pi**2), 5 / math.pi, 1 / (8 * math.pi)
    return (x2 - b * x1**2 + c * x1 - 6) ** 2 + 10 * (1 - t) * math.cos(x1) + 10


def main(evaluations: int = 40, workers: int = 4) -> BayesianOptimizer:
    opt = BayesianOptimizer(SPACE, OptimizerConfig(seed=1, n_initial=8))
    with cf.ThreadPoolExecutor(workers) as pool:
        running = {pool.submit(black_box, dict(t.params)): t for t in opt.ask(workers)}
        asked = workers
        while running:
            done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            for future in done:
                trial = running.pop(future)
                y = future.result()
                if y is None:
                    opt.tell(trial, failed=True)  # a failure needs no made-up value
                else:
                    opt.tell(trial, y)
                if asked < evaluations:
                    (new,) = opt.ask()
                    running[pool.submit(black_box, dict(new.params))] = new
                    asked += 1
    x_best, y_best = opt.best
    print(f"{opt.n_observations} evaluations ({int(opt.failed.sum())} crashed), "
          f"best y {y_best:.4f} at {opt.best_params}")
    return opt


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 40)
