"""Race the tuned VPMPCC θ, unchanged, on every built-in track and on perturbed plants.

Full run (25 laps per condition, a few minutes)::

    python examples/transfer.py --out results/transfer [--params best.json]

Small end-to-end check (what the test suite runs)::

    python examples/transfer.py --small --out /tmp/transfer
"""

from __future__ import annotations

import argparse

from vpbo.experiments import CONDITIONS, TransferConfig, run_transfer, transfer_markdown


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/transfer", help="output directory")
    ap.add_argument("--params", default=None, help="params file of the θ (default: shipped, tuned on four_corners)")
    ap.add_argument("--laps", type=int, default=25)
    ap.add_argument("--small", action="store_true", help="one lap, one track, two conditions")
    args = ap.parse_args(argv)
    if args.small:
        config = TransferConfig(params=args.params, tracks=("oval",), conditions=CONDITIONS[:2], laps=1)
    else:
        config = TransferConfig(params=args.params, laps=args.laps)
    summary = run_transfer(args.out, config, progress=print)
    print(transfer_markdown(summary))
    return summary


if __name__ == "__main__":
    main()
