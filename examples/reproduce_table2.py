"""Reproduce the paper's Table II: VPMPCC, VTAPP and MPCC racing 25 laps beside the vehicle limits.

Full run (tunes VPMPCC and MPCC with OFR, 200 evaluations each; about 8
minutes on 2 cores; resumable)::

    python examples/reproduce_table2.py --out results/table2

Several seeds, each in ``OUT/seed<k>``, and the table of the seeds' spread
(``OUT/table2_seeds.json``)::

    python examples/reproduce_table2.py --out results/table2 --seeds 0 1 2

Small end-to-end check (what the test suite runs)::

    python examples/reproduce_table2.py --small --out /tmp/table2
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from vpbo.experiments import Table2Config, run_table2, summarize_seeds, table2_markdown, table2_seeds_markdown


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/table2", help="output directory (resumable)")
    ap.add_argument("--small", action="store_true", help="tiny budget: 3 evaluations per planner, 2 laps")
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--laps", type=int, default=25)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", type=int, nargs="+", default=None,
                    help="run each seed in OUT/seed<k> and write the seeds' table OUT/table2_seeds.json")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--validate-top", type=int, default=30,
                    help="best evaluations raced for --laps laps when choosing each optimum")
    args = ap.parse_args(argv)
    if args.small:
        config = Table2Config(iterations=3, n_initial=2, workers=1, laps=2, validate_top=1)
    else:
        config = Table2Config(iterations=args.iterations, laps=args.laps, seed=args.seed, workers=args.workers,
                              validate_top=args.validate_top)
    if args.seeds:
        for k in args.seeds:
            run_table2(Path(args.out) / f"seed{k}", replace(config, seed=k), progress=print)
        seeds = summarize_seeds(args.out, tuple(args.seeds))
        print(table2_seeds_markdown(seeds))
        return seeds
    summary = run_table2(args.out, config, progress=print)
    print("friction limit on:\n" + table2_markdown(summary, "friction_on"))
    print("friction limit off:\n" + table2_markdown(summary, "friction_off"))
    return summary


if __name__ == "__main__":
    main()
