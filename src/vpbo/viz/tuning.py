"""Figures of a tuning run.

Like :mod:`vpbo.viz.track`, every function draws onto a matplotlib ``Axes`` it
is given (or a new one) with the object-oriented API, so nothing touches
pyplot's global state or needs a display.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from vpbo._format import fmt, html_table
from vpbo.bo import convergence_iteration
from vpbo.tuning.log import theta_text
from vpbo.viz.figure import axes_for
from vpbo.viz.track import save_figure

if TYPE_CHECKING:
    from vpbo.objective import ObjectiveResult
    from vpbo.tuning.analysis import Importance
    from vpbo.tuning.result import TuningResult

__all__ = [
    "best_so_far", "plot_convergence", "plot_failures", "plot_importance", "plot_objective_terms", "plot_parallel",
    "plot_result", "plot_slices", "result_html", "save_convergence_figure",
]


def best_so_far(J: np.ndarray, failed: np.ndarray) -> np.ndarray:
    """Running minimum of the successful values.

    Parameters
    ----------
    J
        Objective values in evaluation order, shape ``(n,)`` [s].
    failed
        Failure flags, shape ``(n,)``.

    Returns
    -------
    Shape ``(n,)``: the lowest successful ``J`` up to each evaluation, ``nan``
    before the first success.
    """
    y = np.where(np.asarray(failed, dtype=bool), np.inf, np.asarray(J, dtype=float))
    run = np.minimum.accumulate(y) if y.size else y
    return np.where(np.isfinite(run), run, np.nan)


def plot_convergence(
    J: np.ndarray, failed: np.ndarray, ax: Axes | None = None, title: str | None = None, ylabel: str = "J [s]"
) -> Axes:
    """Draw ``J`` per evaluation and the best successful value so far.

    Parameters
    ----------
    J
        Objective values in evaluation order, shape ``(n,)`` [s].
    failed
        Failure flags, shape ``(n,)``; failed evaluations are drawn as crosses
        at their recorded value (``J_fail``).
    ax
        Axes to draw onto; a new figure is made when ``None``.
    title
        Axes title.
    ylabel
        Label of the value axis.

    Returns
    -------
    matplotlib.axes.Axes
        The axes: iteration (1-based) against J [s], with the convergence
        iteration (last improvement of the best value) marked.
    """
    if ax is None:
        fig = Figure(figsize=(7.0, 4.2), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
    J = np.asarray(J, dtype=float)
    failed = np.asarray(failed, dtype=bool)
    it = np.arange(1, J.size + 1)
    ok = ~failed
    if ok.any():
        ax.plot(it[ok], J[ok], "o", color="tab:blue", markersize=4, label="successful")
    if failed.any():
        ax.plot(it[failed], J[failed], "x", color="tab:red", markersize=5, label="failed (J_fail)")
    best = best_so_far(J, failed)
    if np.isfinite(best).any():
        ax.step(it, best, where="post", color="black", linewidth=1.5, label="best so far")
        conv = convergence_iteration(np.where(failed, np.inf, J))
        if conv > 0:
            ax.axvline(conv, color="gray", linestyle="--", linewidth=1.0,
                       label=f"convergence iteration {conv}")
    ax.set_xlabel("iteration")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel(ylabel)
    if J.size:
        ax.set_xlim(0.5, J.size + 0.5)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title)
    return ax


_TERM_LABELS: tuple[tuple[str, str], ...] = (
    ("L", "L: lap time"),
    ("I", "I: trajectory length"),
    ("B", "B: distance barrier"),
    ("deviation", "alpha mean|d|"),
)


def plot_objective_terms(result: ObjectiveResult, ax: Axes | None = None, title: str | None = None) -> Axes:
    """Draw the components of one lap's objective value as horizontal bars.

    Parameters
    ----------
    result
        The objective value of a lap (:func:`vpbo.objective.evaluate`).
    ax
        Axes to draw onto; a new figure is made when ``None``.
    title
        Axes title; by default ``J`` and the failure reason, if any.

    Returns
    -------
    matplotlib.axes.Axes
        The axes: one bar per finite term ``L``, ``I``, ``B`` (and the
        baseline's deviation term) and one for ``J``, all in seconds.
    """
    if ax is None:
        fig = Figure(figsize=(6.0, 2.8), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
    labels: list[str] = []
    values: list[float] = []
    for key, label in _TERM_LABELS:
        value = result.terms.get(key)
        if value is not None and np.isfinite(value):
            labels.append(label)
            values.append(float(value))
    labels.append("J_fail" if result.failed else "J")
    values.append(float(result.J))
    colors = ["tab:gray" if v >= 0 else "tab:green" for v in values[:-1]]
    colors.append("tab:red" if result.failed else "tab:blue")
    y = np.arange(len(values))[::-1]
    ax.barh(y, values, color=colors)
    for yi, v in zip(y, values):
        ax.annotate(fmt(v, 3), (v, yi), xytext=(3 if v >= 0 else -3, 0), textcoords="offset points",
                    ha="left" if v >= 0 else "right", va="center", fontsize="small")
    ax.set_yticks(y, labels)
    ax.axvline(0.0, color="black", linewidth=0.8)
    ax.set_xlabel("value [s]")
    ax.margins(x=0.15)
    ax.grid(True, axis="x", alpha=0.3)
    if title is None:
        title = f"J = {result.J:.3f} s" + (f" (failed: {result.reason})" if result.failed else "")
    ax.set_title(title)
    return ax


def _title(result: TuningResult) -> str:
    return f"{result.planner} on {result.track}, objective {result.objective}"


def plot_result(result: TuningResult, ax: Axes | None = None, *, title: str | None = None) -> Axes:
    """Draw the convergence of a tuning run (what :meth:`TuningResult.plot <vpbo.tuning.TuningResult.plot>` shows).

    Parameters
    ----------
    result
        The run.
    ax
        Axes to draw onto; a new pyplot figure when ``None``.
    title
        Axes title; by default planner, track and objective.

    Returns
    -------
    matplotlib.axes.Axes
        Iteration (1-based) against ``J`` [s] (:func:`plot_convergence`).
    """
    text = _title(result) if title is None else title
    return plot_convergence(result.J, result.failed, axes_for(ax, (7.0, 4.2), pyplot=True), text)


def result_html(result: TuningResult, title: str) -> str:
    """HTML summary table of a tuning run under ``title`` (the Jupyter view of a result or study).

    Parameters
    ----------
    result
        The run.
    title
        Caption of the table.

    Returns
    -------
    str
        An HTML fragment: evaluations and failures, the best ``J``, lap time
        and θ, the convergence iteration, the median evaluation time and the
        compile share.
    """
    s = result.summary()
    fails = ", ".join(f"{k} {v}" for k, v in s["failures"].items())
    counts = f"{s['evaluations']} ({s['successful']} successful" + (f"; failed: {fails})" if fails else ")")
    rows: list[tuple[str, object]] = [("evaluations", counts)]
    best = s["best"]
    if best is not None:
        rows += [
            ("best J", f"{fmt(best['J'], 4, 's')} (iteration {best['iteration']})"),
            ("best lap time", f"{fmt(best['lap_time'], 3, 's')} (mean of the timed laps)"),
            ("best θ", theta_text(best["theta"])),
            ("convergence iteration", s["convergence_iteration"]),
        ]
    rows += [
        ("median evaluation", fmt(s["median_evaluation_time"], 2, "s")),
        ("compile share", f"{100.0 * s['compile_share']:.2f} %"),
    ]
    return html_table(title, rows)


def save_convergence_figure(result: TuningResult, path: str | os.PathLike[str], dpi: int = 120) -> None:
    """Write the convergence figure of a tuning run.

    Parameters
    ----------
    result
        The run.
    path
        Image file; the suffix picks the format. Written atomically.
    dpi
        Resolution of raster formats [dots per inch].
    """
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    plot_convergence(result.J, result.failed, ax, _title(result))
    save_figure(fig, path, dpi)


def plot_importance(importance: Importance, ax: Axes | None = None) -> Axes:
    """Horizontal bars of each parameter's importance (:func:`vpbo.tuning.analysis.parameter_importance`).

    Returns
    -------
    matplotlib.axes.Axes
        The parameters from the most important (top) down, shares in percent.
    """
    ax = axes_for(ax, (6.0, 3.6))
    ranked = importance.ranked()
    y = np.arange(len(ranked))[::-1]
    ax.barh(y, [100.0 * v for _, v in ranked], color="tab:blue")
    ax.set_yticks(y, [n for n, _ in ranked])
    ax.set_xlabel("importance [%] (1/length scale of the GP, normalised)")
    ax.set_title(f"parameter importance, {importance.n} evaluations")
    ax.grid(True, axis="x", alpha=0.3)
    return ax


def plot_slices(names: tuple[str, ...], X: np.ndarray, J: np.ndarray, failed: np.ndarray, fig: Figure) -> Figure:
    """One panel per parameter: ``J`` against its value, successful points coloured by iteration.

    Parameters
    ----------
    names
        Parameter names, length ``d``.
    X
        Shape ``(n, d)``: the evaluated points.
    J
        Shape ``(n,)`` [s].
    failed
        Shape ``(n,)``; failed evaluations are red crosses in a band above the
        successful values (at their ``J``, ``J_fail``, when none succeeded).
    fig
        The figure to fill with a grid of ``d`` axes.

    Returns
    -------
    matplotlib.figure.Figure
    """
    d = len(names)
    cols = 3
    rows = max(1, -(-d // cols))
    axes = fig.subplots(rows, cols, squeeze=False, sharey=True)
    it = np.arange(1, J.size + 1)
    ok = ~failed
    best = int(np.argmin(np.where(ok, J, np.inf))) if ok.any() else None
    y_fail = J[failed]
    if ok.any() and failed.any():  # the failures in a band above the successful values, not at J_fail
        lo, hi = float(J[ok].min()), float(J[ok].max())
        pad = 0.08 * (hi - lo) if hi > lo else 0.1 * max(abs(hi), 1.0)
        y_fail = np.full(int(failed.sum()), hi + 2.0 * pad)
    sc = None
    for k, ax in enumerate(axes.flat):
        if k >= d:
            ax.set_visible(False)
            continue
        if ok.any():
            sc = ax.scatter(X[ok, k], J[ok], c=it[ok], cmap="viridis", s=12)
        if failed.any():
            ax.plot(X[failed, k], y_fail, "x", color="tab:red", markersize=4)
        if best is not None:
            ax.plot([X[best, k]], [J[best]], "*", color="black", markersize=11)
        ax.set_xlabel(names[k])
        ax.grid(True, alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("J [s]")
    if sc is not None:
        fig.colorbar(sc, ax=axes, label="iteration", shrink=0.8)
    fig.suptitle("slices: J against each parameter (★ best; × failed, drawn above the successful values)")
    return fig


def plot_parallel(names: tuple[str, ...], X: np.ndarray, J: np.ndarray, failed: np.ndarray,
                  ax: Axes | None = None) -> Axes:
    """Parallel coordinates: one line per evaluation over the parameters scaled to their observed range.

    Successful evaluations are coloured by ``J`` (darker is better, drawn on
    top), failed ones thin grey, the best black.

    Parameters
    ----------
    names
        Parameter names, length ``d``.
    X
        Shape ``(n, d)``: the evaluated points.
    J
        Shape ``(n,)`` [s].
    failed
        Shape ``(n,)``, bool.
    ax
        Axes to draw on (a new figure if None).

    Returns
    -------
    matplotlib.axes.Axes
        Parameter index on the x axis, each labelled with its name and
        observed range; the scaled value in ``[0, 1]`` on the y axis.
    """
    import matplotlib as mpl

    ax = axes_for(ax, (9.0, 4.2))
    lo, hi = X.min(axis=0), X.max(axis=0)
    span = np.where(hi - lo > 0, hi - lo, 1.0)
    U = (X - lo) / span
    pos = np.arange(len(names))
    ok = ~failed
    for u in U[failed]:
        ax.plot(pos, u, color="0.75", lw=0.5, alpha=0.6)
    if ok.any():
        norm = mpl.colors.Normalize(vmin=float(J[ok].min()), vmax=float(J[ok].max()) or 1.0)
        cmap = mpl.colormaps["viridis"]
        for i in np.flatnonzero(ok)[np.argsort(-J[ok])]:
            ax.plot(pos, U[i], color=cmap(norm(J[i])), lw=0.9, alpha=0.8)
        best = np.flatnonzero(ok)[int(np.argmin(J[ok]))]
        ax.plot(pos, U[best], color="black", lw=2.0, label="best")
        ax.figure.colorbar(mpl.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="J [s] (successful)")
        ax.legend(loc="upper right", fontsize="small")
    ax.set_xticks(pos, [f"{n}\n{lo[k]:.3g}–{hi[k]:.3g}" for k, n in enumerate(names)], fontsize="small")
    ax.set_ylabel("scaled value [-]")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title("parallel coordinates (grey: failed)")
    ax.grid(True, axis="x", alpha=0.5)
    return ax


def plot_failures(reasons: list[str | None], ax: Axes | None = None) -> Axes:
    """Cumulative count of each outcome over the iterations: successes and every failure reason.

    Parameters
    ----------
    reasons
        Per evaluation in log order, its failure reason (the part before
        ``":"``), or ``None`` for a success.

    Returns
    -------
    matplotlib.axes.Axes
        Iteration (1-based, integer ticks) against the count so far.
    """
    ax = axes_for(ax, (7.0, 3.6))
    it = np.arange(1, len(reasons) + 1)
    kinds = ["successful"] + sorted({r for r in reasons if r is not None})
    for kind in kinds:
        hits = np.array([(r is None) if kind == "successful" else (r == kind) for r in reasons], dtype=float)
        style = {"color": "black", "lw": 1.8} if kind == "successful" else {"lw": 1.2}
        ax.step(it, np.cumsum(hits), where="post", label=f"{kind} ({int(hits.sum())})", **style)
    ax.set_xlabel("iteration")
    ax.set_ylabel("evaluations so far")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title("outcomes over the run")
    ax.grid(True, alpha=0.3)
    if reasons:
        ax.legend(fontsize="small", loc="upper left")
    return ax
