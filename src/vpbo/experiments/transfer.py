"""Transfer: the tuned VPMPCC θ, unchanged, on other tracks and on perturbed plants.

The paper trains in simulation and races the same θ on the real car; here
the same question is asked of the simulator. The θ (by default the shipped
parameters tuned on ``four_corners``) races ``laps`` laps on every built-in
track and, on each, on plants whose friction, mass or latency differ from
the planner's model, which stays nominal. The generic shipped VPMPCC θ,
VTAPP and MPCC (its shipped default θ) race the same conditions for comparison. Each condition's limits row
is that of the perturbed plant (friction and mass scaled; latency does not
change it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from vpbo.experiments.common import plant_limits, provenance, race, setup_for, table2_row, write_csv, write_json
from vpbo.planner import Theta
from vpbo.planner.theta import ParamsFile, default_params
from vpbo.sim import SimConfig
from vpbo.track import builtin_track_names

CONDITIONS: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = (
    ("nominal", ()),
    ("mu -10%", (("mu_scale", 0.9),)),
    ("mu +10%", (("mu_scale", 1.1),)),
    ("mass -10%", (("mass_scale", 0.9),)),
    ("mass +10%", (("mass_scale", 1.1),)),
    ("latency +50 ms", (("latency", 0.05),)),
)
"""Plant conditions: name and :class:`~vpbo.sim.SimConfig` fields (latency = one control period)."""


@dataclass(frozen=True)
class TransferConfig:
    """Settings of the transfer experiment.

    Attributes
    ----------
    params
        Params file of the θ under test (``None``: the shipped parameters
        tuned on ``four_corners``).
    tracks
        Tracks raced (``()``: every built-in track).
    conditions
        Plant conditions, see :data:`CONDITIONS`.
    laps
        Laps per race.
    references
        Also race the generic shipped VPMPCC θ, VTAPP and MPCC (shipped default θ).
    """

    params: str | None = None
    tracks: tuple[str, ...] = ()
    conditions: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = CONDITIONS
    laps: int = 25
    references: bool = True


def run_transfer(
    out: str | Path, config: TransferConfig = TransferConfig(), progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Race every (method, track, condition) and write ``transfer.json`` and ``transfer.csv``.

    Returns
    -------
    dict
        ``rows``: per method, track and condition, the Table II row of
        :func:`~vpbo.experiments.common.table2_row` against that plant's
        limits; ``theta`` under test, ``config`` and provenance.
    """
    out = Path(out)
    tuned = ParamsFile.load(config.params) if config.params else default_params("vpmpcc", "four_corners")
    methods: list[tuple[str, str, Theta | None]] = [("vpmpcc (tuned)", "vpmpcc", tuned.theta)]
    if config.references:
        methods += [("vpmpcc (generic default)", "vpmpcc", default_params("vpmpcc").theta), ("vtapp", "vtapp", None),
                    ("mpcc", "mpcc", default_params("mpcc").theta)]
    rows = []
    for track in config.tracks or builtin_track_names():
        setups = {ctl: setup_for(track, ctl) for ctl in {m[1] for m in methods}}
        for cond, changes in config.conditions:
            sim = replace(SimConfig(), **dict[str, Any](changes))
            limits = plant_limits(setups["vpmpcc"] if "vpmpcc" in setups else next(iter(setups.values())), sim)
            for label, ctl, theta in methods:
                log = race(setups[ctl], theta, config.laps, sim)
                row = {"method": label, "track": track, "condition": cond, **table2_row(log, limits, config.laps)}
                rows.append(row)
                if progress is not None:
                    progress(f"{track} / {cond} / {label}: {row['laps']}/{config.laps} laps"
                             + (f", {100 * row['vp_ratio']:.1f} % of the limits' v_p" if row["laps"] else
                                f", {row['failure']}"))
    summary = {
        "config": asdict(config),
        "theta": asdict(tuned.theta),
        "theta_source": tuned.info.get("source") if isinstance(tuned.info, dict) else None,
        "rows": rows,
        **provenance(),
    }
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "transfer.json", summary)
    write_csv(out / "transfer.csv", rows)
    return summary
