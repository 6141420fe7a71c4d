"""The planner's tick in several builds, timed alternately in one run.

Each variant is a source tree and an environment (for example a release
checked out in a worktree, this tree, and this tree with ``VPBO_HPIPM_DIR``
naming an HPIPM and BLASFEO built for the machine). Every round runs
``bench_planner.py --tick-only`` (this tree's script, which runs against any
vpbo on ``PYTHONPATH``) once per variant, one after the other, so a shared,
noisy machine loads all variants alike. Per variant it prints the medians
over the rounds of the tick's mean and p99, wall and CPU time of the
planner's thread [ms], the mean profile, the lap times, and per round the
ratio of the first variant's CPU mean to each other's (the speed-up).

Usage::

    python benchmarks/bench_tick_alternate.py --rounds 5 \\
        --variant base=/work/wt/base --variant here=. \\
        --variant here+hpipm=.:VPBO_HPIPM_DIR=/opt/hpipm

A variant is ``LABEL=TREE[:NAME=VALUE...]``; the first is the baseline.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _parse(text: str) -> tuple[str, Path, dict[str, str]]:
    label, _, rest = text.partition("=")
    tree, *assignments = rest.split(":")
    env = dict(a.split("=", 1) for a in assignments)
    return label, Path(tree).resolve(), env


def _run(tree: Path, env_extra: dict[str, str], horizon: int, repeat: int, cache: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree / "src"), "MPLBACKEND": "Agg", **env_extra}
    cmd = [sys.executable, str(HERE / "bench_planner.py"), "--tick-only", "--horizons", str(horizon),
           "--repeat", str(repeat), "--cache", str(cache)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    data = json.loads(out.stdout)
    return {"hpipm": data.get("hpipm"), **data["results"][0]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--variant", action="append", required=True, help="LABEL=TREE[:NAME=VALUE...]")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--horizon", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=2, help="races per variant and round")
    args = ap.parse_args()
    variants = [_parse(v) for v in args.variant]
    runs: dict[str, list[dict]] = {label: [] for label, _, _ in variants}
    with tempfile.TemporaryDirectory() as tmp:
        caches = {label: Path(tmp) / label for label, _, _ in variants}
        for label, tree, env in variants:  # compile once outside the timed rounds
            caches[label].mkdir()
            _run(tree, env, args.horizon, 1, caches[label])
        for _ in range(args.rounds):
            for label, tree, env in variants:
                runs[label].append(_run(tree, env, args.horizon, args.repeat, caches[label]))
    base = variants[0][0]
    summary = {}
    for label, _, env in variants:
        rs = runs[label]
        prof = [r["profile_ms"] for r in rs if r.get("profile_ms")]
        summary[label] = {
            "env": env, "hpipm": rs[0]["hpipm"], "lap_times": rs[0]["lap_times"][0],
            "tick_ms_mean": float(np.median([r["tick_ms"]["mean"] for r in rs])),
            "tick_ms_p99": float(np.median([r["tick_ms"]["p99"] for r in rs])),
            "tick_cpu_ms_mean": float(np.median([r["tick_cpu_ms"]["mean"] for r in rs])),
            "tick_cpu_ms_p99": float(np.median([r["tick_cpu_ms"]["p99"] for r in rs])),
            "cpu_speedup_per_round": [b["tick_cpu_ms"]["mean"] / r["tick_cpu_ms"]["mean"]
                                      for b, r in zip(runs[base], rs, strict=True)],
            "wall_speedup_per_round": [b["tick_ms"]["mean"] / r["tick_ms"]["mean"]
                                       for b, r in zip(runs[base], rs, strict=True)],
            "profile_ms": {k: float(np.median([p[k] for p in prof])) for k in prof[0]} if prof else None,
        }
        s = summary[label]
        s["cpu_speedup_median"] = float(np.median(s["cpu_speedup_per_round"]))
        s["wall_speedup_median"] = float(np.median(s["wall_speedup_per_round"]))
        s["p99_over_mean_wall"] = s["tick_ms_p99"] / s["tick_ms_mean"]
    print(json.dumps({"benchmark": "tick_alternate", "N": args.horizon, "rounds": args.rounds,
                      "repeat": args.repeat, "baseline": base, "load_average": os.getloadavg(),
                      "variants": summary}, indent=2))


if __name__ == "__main__":
    main()
