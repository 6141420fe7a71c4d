"""The circuit suite: planners and planner variants raced on the built-in tracks and the generated circuits.

A planner is judged on tracks it was not tuned on. This experiment races
each method (a planner, its θ and the planner additions it uses, see
:data:`vpbo.planner.spec.ADDITIONS`) ``laps`` laps from a standing start on
every track: the built-in tracks and the development suite of generated
circuits (:func:`vpbo.track.suite_track_names`), and writes one Table II
row per (method, track) against that track's vehicle limits. With the
default methods it is the ablation table: the planner, then the planner
with each addition left out in turn, planner version 0.1 (no additions)
with each addition alone, the paper-literal planner and VTAPP.

Run it with ``python -m vpbo.experiments.suite --out DIR`` (``--methods
planners``: the four planners of :func:`planner_methods` instead of the
ablation; ``--small``: three tracks, two laps).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from vpbo.experiments.common import limits_row, provenance, table2_row, write_csv, write_json
from vpbo.planner.spec import ADDITIONS, DEFAULT_ADDITIONS, version_additions
from vpbo.planner.theta import ParamsFile, default_params
from vpbo.race import SetupOptions, make_setup
from vpbo.track import builtin_track_names, load_track, suite_track_names


@dataclass(frozen=True)
class Method:
    """One row group of the suite table.

    Attributes
    ----------
    label
        Name in the table.
    planner
        ``"vpmpcc"``, ``"mpcc"`` or ``"vtapp"``.
    params
        Params file of its θ; ``None``: the shipped parameters (tuned on the
        track where vpbo ships some, else the generic default).
    additions
        Planner additions used (:attr:`vpbo.race.SetupOptions.additions`; ``None``: the default ones).
    as_printed
        The paper's eq. (6) as printed.
    """

    label: str
    planner: str = "vpmpcc"
    params: str | None = None
    additions: tuple[str, ...] | None = None
    as_printed: bool = False


def planner_methods(params: str | None = None) -> tuple[Method, ...]:
    """VPMPCC (planner version 0.3, the dynamic model), VPMPCC with planner versions 0.2 (the kinematic
    model with the additions) and 0.1 (the kinematic model without them), MPCC and VTAPP, shipped θ."""
    return (Method("vpmpcc", params=params),
            Method("vpmpcc 0.2, kinematic", params=params, additions=version_additions("0.2")),
            Method("vpmpcc 0.1", params=params, additions=version_additions("0.1")),
            Method("mpcc", planner="mpcc"), Method("vtapp", planner="vtapp"))


def ablation_methods(params: str | None = None) -> tuple[Method, ...]:
    """The planner; each default addition left out in turn; each optional one added; planner version 0.1
    (no additions), each default addition alone on it; the paper's planner; VTAPP."""
    optional = [n for n in ADDITIONS if n not in DEFAULT_ADDITIONS]
    return (
        Method("vpmpcc", params=params),
        *(Method(f"vpmpcc without {n}", params=params, additions=tuple(a for a in DEFAULT_ADDITIONS if a != n))
          for n in DEFAULT_ADDITIONS),
        *(Method(f"vpmpcc with {n}", params=params, additions=(*DEFAULT_ADDITIONS, n)) for n in optional),
        Method("vpmpcc 0.1", params=params, additions=version_additions("0.1")),
        *(Method(f"vpmpcc 0.1 + {n}", params=params, additions=(n,)) for n in DEFAULT_ADDITIONS),
        Method("vpmpcc, as printed", params=params, as_printed=True),
        Method("vtapp", planner="vtapp"),
    )


@dataclass(frozen=True)
class SuiteConfig:
    """Settings of the suite experiment.

    Attributes
    ----------
    tracks
        Tracks raced (``()``: the built-in tracks and the circuit suite).
    methods
        What is raced on each (``()``: :func:`ablation_methods`).
    laps
        Laps per race.
    """

    tracks: tuple[str, ...] = ()
    methods: tuple[Method, ...] = ()
    laps: int = 10


def run_suite(
    out: str | Path, config: SuiteConfig = SuiteConfig(), progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Race every (method, track) and write ``suite.json`` and ``suite.csv`` into ``out``.

    Returns
    -------
    dict
        ``rows``: per method and track, the Table II row of
        :func:`~vpbo.experiments.common.table2_row` against the track's limits,
        with ``method``, ``track`` and ``length`` [m]; ``config`` and provenance.
    """
    out = Path(out)
    tracks = config.tracks or (*builtin_track_names(), *suite_track_names())
    methods = config.methods or ablation_methods()
    rows = []
    for name in tracks:
        track = load_track(name)
        builtin = track.name if track.source == f"builtin:{track.name}" else None
        for method in methods:
            options = SetupOptions(additions=method.additions, as_printed=method.as_printed)
            setup = make_setup(track, method.planner, options=options)
            theta = None
            if method.planner != "vtapp":
                params = ParamsFile.load(method.params) if method.params else default_params(method.planner, builtin)
                theta = params.theta
            log = setup.race(theta, config.laps)
            row = {"method": method.label, "track": track.name, "length": track.centerline.length,
                   **table2_row(log, limits_row(setup), config.laps)}
            rows.append(row)
            if progress is not None:
                progress(f"{track.name} / {method.label}: {row['laps']}/{config.laps} laps"
                         + (f", {100 * row['vp_ratio']:.1f} % of the limits' v_p" if row["laps"] else
                            f", {row['failure']}"))
    summary = {"config": asdict(config), "rows": rows, **provenance()}
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "suite.json", summary)
    write_csv(out / "suite.csv", rows)
    return summary


def suite_markdown(summary: dict[str, Any]) -> str:
    """The suite as a markdown table: one row per method, one column per track (% of the limits' v_p,
    or the failure), and the number of tracks each method completed."""
    rows = summary["rows"]
    tracks = list(dict.fromkeys(r["track"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    cell = {(r["method"], r["track"]): r for r in rows}
    head = "| method | " + " | ".join(tracks) + " | completed |"
    lines = [head, "|" + "---|" * (len(tracks) + 2)]
    for m in methods:
        cells, done = [], 0
        for t in tracks:
            r = cell.get((m, t))
            if r is None:
                cells.append("")
            elif r["laps"] == r["laps_attempted"]:
                done += 1
                cells.append(f"{100 * r['vp_ratio']:.1f} %")
            else:
                reason = str(r.get("failure") or "failed").split(":")[0]
                cells.append(f"{r['laps']}/{r['laps_attempted']}, {reason}")
        lines.append(f"| {m} | " + " | ".join(cells) + f" | {done}/{len(tracks)} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    """Command line: ``python -m vpbo.experiments.suite --out DIR [--methods ablation|planners] [--small]
    [--laps N] [--params FILE] [--tracks A,B]``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--laps", type=int, default=10)
    parser.add_argument("--params", default=None, help="params file of the VPMPCC θ (default: shipped)")
    parser.add_argument("--tracks", default=None, help="comma-separated track names (default: all)")
    parser.add_argument("--methods", choices=("ablation", "planners"), default="ablation",
                        help="the ablation of the planner's additions, or the four planners")
    parser.add_argument("--small", action="store_true", help="three tracks, two laps, three methods")
    args = parser.parse_args(argv)
    tracks = tuple(args.tracks.split(",")) if args.tracks else ()
    methods = ablation_methods(args.params) if args.methods == "ablation" else planner_methods(args.params)
    laps = args.laps
    if args.small:
        tracks, laps = tracks or ("four_corners", "oval", "circuit_4"), 2
        methods = (methods[0], next(m for m in methods if m.additions == ()), methods[-1])
    summary = run_suite(args.out, SuiteConfig(tracks, methods, laps), progress=print)
    text = suite_markdown(summary)
    (Path(args.out) / "suite.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
