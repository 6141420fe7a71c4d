"""Settings of the Bayesian optimizer (:class:`OptimizerConfig`) and their allowed values."""

from __future__ import annotations

import math
import typing
from dataclasses import asdict, dataclass
from typing import Any, Literal

from vpbo._config import Integer, Range, check_fields, checked, from_mapping
from vpbo.errors import ConfigError

__all__ = ["CONSTANT_MEANS", "FAILURE_HANDLING", "LIARS", "PENDING_STRATEGIES", "OptimizerConfig"]

FailureHandling = Literal["clip", "raw"]
PendingStrategy = Literal["constant_liar", "kriging_believer"]
Liar = Literal["min", "mean", "max"]
ConstantMean = Literal["gls", "sample"]

FAILURE_HANDLING: tuple[str, ...] = typing.get_args(FailureHandling)
"""Allowed values of :attr:`OptimizerConfig.failure_handling`."""

PENDING_STRATEGIES: tuple[str, ...] = typing.get_args(PendingStrategy)
"""Allowed values of :attr:`OptimizerConfig.pending_strategy`."""

LIARS: tuple[str, ...] = typing.get_args(Liar)
"""Allowed values of :attr:`OptimizerConfig.liar`."""

CONSTANT_MEANS: tuple[str, ...] = typing.get_args(ConstantMean)
"""Allowed values of :attr:`OptimizerConfig.constant_mean`."""


@dataclass(frozen=True)
class OptimizerConfig:
    """Settings of :class:`BayesianOptimizer`.

    Attributes
    ----------
    n_initial
        Size of the scrambled Sobol initial design (after ``initial_points``).
    seed
        Seed of every random choice (design, GP restarts, candidates).
    n_candidates
        Quasi-random candidates scored per proposal; as many again are drawn
        around the best observations.
    n_restarts_optimizer
        Random restarts of the GP hyperparameter fit, beside the start from the
        kernel's initial values. On Hartmann-6 a restart changed no regret
        beyond noise and doubled the ask time at 200 observations.
    n_refine
        L-BFGS-B refinements of the acquisition, from the best candidates.
    failure_handling
        ``"clip"`` fits failed evaluations at the worst successful value,
        ``"raw"`` at the value told.
    pending_strategy
        Value given to pending points (asked, not yet told) while proposing:
        ``"kriging_believer"`` (the GP posterior mean there) or
        ``"constant_liar"`` (the ``liar`` value). On Hartmann-6 with four
        evaluations always pending, the believer keeps refining the best
        region where the constant liar (``"min"``) stops 0.02 short of it
        (``benchmarks/bench_optimizer.py``).
    liar
        Constant-liar value: ``"min"``, ``"mean"`` or ``"max"`` of the fitted
        values.
    constant_mean
        The GP's constant prior mean, the value predicted far from every
        observation: ``"gls"`` estimates it by generalised least squares
        with the fitted kernel (ordinary kriging, ``1' K^-1 y / 1' K^-1 1``),
        so that the many evaluations a search places near its best points
        count about as one; ``"sample"`` uses the plain mean of the fitted
        values, which those evaluations pull towards the best value, making
        every unexplored region look promising.
    xi
        Expected-improvement jitter in units of the objective: the
        improvement is counted from ``best - xi``.
    initial_points
        Known parameter vectors evaluated first, each of length ``d``.
    length_scale_bounds
        Bounds of the Matern length scales on the unit cube.
    noise_bounds
        Bounds of the white-noise variance relative to the standardised
        output variance.
    amplitude_bounds
        Bounds of the constant kernel (signal variance, standardised).
    blas_threads
        BLAS threads used while fitting and proposing (``0`` leaves the
        process setting alone). The matrices are small, and one thread
        avoids the large slow-downs of threaded BLAS on a busy machine; the
        thread count also changes round-off, so keep it fixed for runs that
        must reproduce each other.
    probe_budget
        Model-based proposals, right after the initial design, shared in turn
        between the global search and local searches in the regions of the
        ``probe_regions`` runner-up design points (``0``, the default: every
        proposal is global; 15 is the setting measured). A proposal made
        while an evaluation is pending is always global (a probe needs the
        result of the one before it). See ``docs/optimizer.md``, "Probing the
        design's regions": on Hartmann-6 the probes changed which seeds end
        in the -3.20 local minimum more than how many, and are off by
        default.
    probe_regions
        Number of runner-up design regions searched locally during the
        first ``probe_budget`` proposals.
    length_scale_prior
        ``(shape, rate)`` of a Gamma prior on every length scale (unit-cube
        coordinates; mode ``(shape - 1) / rate``), making the fit a MAP
        estimate; ``None`` for plain maximum likelihood. The default
        ``(3, 6)`` (mode 1/3) stops early fits from declaring a dimension
        irrelevant (length scale at its upper bound), after which expected
        improvement would park that coordinate on a bound.

    Notes
    -----
    With ``failure_handling="clip"`` and fewer than two successful
    evaluations, the fit uses the values as told. While fewer than two
    distinct fitted values exist, proposals continue the Sobol sequence.
    """

    n_initial: int = checked(10, Integer(0))
    seed: int = checked(0, Integer(0))
    n_candidates: int = checked(2000, Integer(1))
    n_restarts_optimizer: int = checked(0, Integer(0))
    n_refine: int = checked(5, Integer(0))
    failure_handling: FailureHandling = "clip"
    pending_strategy: PendingStrategy = "kriging_believer"
    liar: Liar = "min"
    constant_mean: ConstantMean = "gls"
    xi: float = checked(0.0, Range(0))
    initial_points: tuple[tuple[float, ...], ...] = ()
    length_scale_bounds: tuple[float, float] = (1e-2, 1e2)
    noise_bounds: tuple[float, float] = (1e-6, 1e-1)
    amplitude_bounds: tuple[float, float] = (1e-2, 1e2)
    blas_threads: int = checked(1, Integer(0))
    length_scale_prior: tuple[float, float] | None = (3.0, 6.0)
    probe_budget: int = checked(0, Integer(0))
    probe_regions: int = checked(2, Integer(0))

    def __post_init__(self) -> None:
        check_fields(self, what="optimizer")
        pts = tuple(tuple(float(v) for v in p) for p in self.initial_points)
        for p in pts:
            if not all(math.isfinite(v) for v in p):
                raise ConfigError(f"optimizer initial_points: non-finite value in {p}")
        object.__setattr__(self, "initial_points", pts)
        for name in ("length_scale_bounds", "noise_bounds", "amplitude_bounds"):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
                raise ConfigError(f"optimizer {name}: must satisfy 0 < low < high, got {(lo, hi)}")
            object.__setattr__(self, name, (lo, hi))
        if self.length_scale_prior is not None:
            shape, rate = (float(v) for v in self.length_scale_prior)
            if not (math.isfinite(shape) and math.isfinite(rate) and shape >= 1.0 and rate > 0.0):
                raise ConfigError(
                    "optimizer length_scale_prior: must be (shape >= 1, rate > 0), "
                    f"got {self.length_scale_prior!r}"
                )
            object.__setattr__(self, "length_scale_prior", (shape, rate))

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping accepted by :meth:`from_dict` (JSON/YAML-ready)."""
        data = asdict(self)
        data["initial_points"] = [list(p) for p in self.initial_points]
        data["length_scale_bounds"] = list(self.length_scale_bounds)
        data["noise_bounds"] = list(self.noise_bounds)
        data["amplitude_bounds"] = list(self.amplitude_bounds)
        prior = self.length_scale_prior
        data["length_scale_prior"] = None if prior is None else list(prior)
        return data

    @classmethod
    def from_dict(cls, data: Any, source: str = "optimizer") -> OptimizerConfig:
        """Strictly build settings from a mapping (unknown keys are an error)."""
        return from_mapping(cls, data, source)
