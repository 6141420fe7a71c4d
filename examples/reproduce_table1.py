"""Reproduce the paper's Table I: tuning VPMPCC with the baseline objective, OFR and Ablations 1-3.

Full run (the published numbers: 6 objectives x 10 seeds x 200 evaluations, about
100 minutes on 2 cores; resumable, rerun the same command after an interruption)::

    python examples/reproduce_table1.py --out results/table1

Small end-to-end check (what the test suite runs)::

    python examples/reproduce_table1.py --small --out /tmp/table1
"""

from __future__ import annotations

import argparse
import json

from vpbo.experiments import Table1Config, run_table1, table1_markdown
from vpbo.tuning import LapSettings


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/table1", help="output directory (resumable)")
    ap.add_argument("--small", action="store_true", help="tiny budget: 1 seed, 3 evaluations, 1 lap each")
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    if args.small:
        config = Table1Config(seeds=(0,), iterations=3, workers=1, n_initial=2,
                              laps=LapSettings(warmup=0, timed=1), slip_laps=1)
    else:
        config = Table1Config(seeds=tuple(args.seeds), iterations=args.iterations, workers=args.workers)
    summary = run_table1(args.out, config, progress=print)
    print(table1_markdown(summary))
    print("slip angle along the optima [rad]:", json.dumps(summary["slip"]))
    return summary


if __name__ == "__main__":
    main()
