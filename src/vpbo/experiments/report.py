"""Markdown tables of the experiment summaries (the tables of ``docs/results.md``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any


def _num(value: Any, fmt: str = ".3f", unit: str = "") -> str:
    if value is None:
        return "—"
    try:
        return f"{float(value):{fmt}}{unit}"
    except (TypeError, ValueError):
        return str(value)


def _pct(value: Any) -> str:
    if value is None:
        return "—"
    return f"{100.0 * float(value) + 0.0:.1f} %".replace("-0.0 %", "0.0 %")


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def table1_markdown(summary: Mapping[str, Any]) -> str:
    """Table I from ``table1.json``: per objective the medians [quartiles] over seeds and the ratios.

    Columns: optimal lap time [s], its change against the baseline, the
    convergence iteration (last improvement of the objective's own J), the
    training efficiency ``(N_BL − N) / N_BL``, per tolerance the iterations to
    a lap time within it of the best optimal lap of all runs (median
    [quartiles], and the runs reaching it), and the median share of failed
    evaluations.
    """
    targets = summary["target_lap_times"]
    rows = []
    for name, s in summary["objectives"].items():
        lap, conv = s["optimal_lap_time"], s["convergence_iteration"]
        fail = s.get("failure_rate", {}).get("median")
        vs = s.get("vs_baseline", {})
        row = [
            name,
            f"{_num(lap['median'])} [{_num(lap['q25'])}, {_num(lap['q75'])}]",
            _pct(vs.get("lap_time_change")),
            f"{_num(conv['median'], '.0f')} [{_num(conv['q25'], '.0f')}, {_num(conv['q75'], '.0f')}]",
            _pct(vs.get("training_efficiency")),
        ]
        for k in targets:
            t = s["iterations_to_target"][k]
            row.append(f"{_num(t['median'], '.0f')} [{_num(t['q25'], '.0f')}, {_num(t['q75'], '.0f')}] "
                       f"({s['runs_reaching_target'][k]}/{s['runs']})")
        row.append(_pct(fail))
        rows.append(row)
    header = ["objective", "optimal lap time [s]", "vs BL", "convergence iteration", "training efficiency"]
    header += [f"iterations to ≤ {lap:.3f} s ({k}; runs)" for k, lap in targets.items()]
    return _table([*header, "failed evaluations"], rows)


def table2_markdown(summary: Mapping[str, Any], key: str = "friction_on") -> str:
    """Table II from ``table2.json`` (``key``: ``"friction_on"`` or ``"friction_off"``), limits row first."""
    lim = summary["limits"]
    rows = [["vehicle limits", _num(lim["lap_time"], unit=" s"), "—", _num(lim["mean_vp"], unit=" m/s"), "—",
             _num(lim["max_speed"], ".2f", " m/s"), "—", "—", "—", "—", "—", "—", "—"]]
    for r in summary[key]:
        done = r["laps"] > 0
        rows.append([
            r["controller"],
            _num(r["mean_lap_time"], unit=" s") if done else "—",
            _pct(r["lap_time_gap"]) if done else "—",
            _num(r["mean_vp"], unit=" m/s") if done else "—",
            _pct(r["vp_ratio"]) if done else "—",
            _num(r["max_speed"], ".2f", " m/s") if done else "—",
            f"{r['laps']}/{r['laps_attempted']}",
            _num(r["std_ct"], ".2f", " ms"),
            _num(r["mean_ct"], ".2f", " ms"),
            _num(r["std_cost"], ".2f") if r["controller"] != "vtapp" else "—",
            _num(r["std_ax"], ".2f", " m/s²") if done else "—",
            r["failure"] or "none",
            str(r["fallbacks"]) if r["controller"] != "vtapp" else "—",
        ])
    return _table(["method", "mean L.T.", "vs limits", "mean v_p", "of limits", "max v", "laps", "std C.T.",
                   "mean C.T.", "std cost", "std a_x", "crash", "fallbacks"], rows)


def transfer_markdown(summary: Mapping[str, Any]) -> str:
    """The transfer table from ``transfer.json``: one row per track and condition, one column per method.

    A cell is the share of the plant's limits' mean projected velocity over
    the completed laps and the laps completed, or the failure.
    """
    rows_in = summary["rows"]
    methods: list[str] = []
    for r in rows_in:
        if r["method"] not in methods:
            methods.append(r["method"])
    keys: list[tuple[str, str]] = []
    cells: dict[tuple[str, str, str], str] = {}
    for r in rows_in:
        key = (r["track"], r["condition"])
        if key not in keys:
            keys.append(key)
        n, total = r["laps"], r["laps_attempted"]
        if n == total:
            cell = f"{_pct(r['vp_ratio'])}, {n}/{total}"
        elif n > 0:
            cell = f"{r['failure']} in lap {n + 1} ({_pct(r['vp_ratio'])} before)"
        else:
            cell = f"{r['failure']} in lap 1"
        cells[(key[0], key[1], r["method"])] = cell
    rows = [[t, c] + [cells.get((t, c, m), "—") for m in methods] for t, c in keys]
    return _table(["track", "plant"] + methods, rows)


def table2_seeds_markdown(summary: Mapping[str, Any]) -> str:
    """One row per seed of ``table2_seeds.json``: each method's mean lap time and share of the limits."""
    names = list(next(iter(summary["seeds"].values()), {}))
    rows = []
    for k, per in summary["seeds"].items():
        row = [k]
        for name in names:
            r = per[name]
            cell = (f"{_num(r['mean_lap_time'], unit=' s')}, {_pct(r['vp_ratio'])}" if r["laps"] == r["laps_attempted"]
                    else f"{r['failure']} in lap {r['laps'] + 1}")
            if "N_p" in r:
                cell += f" (N_p = {int(r['N_p'])})"
            row.append(cell)
        rows.append(row)
    return _table(["seed", *names], rows)
