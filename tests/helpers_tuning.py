"""Tuning helpers shared by the tuning tests: an evaluation's outcome by its exact bits."""
from __future__ import annotations

from vpbo.tuning.evaluation import EvaluationOutcome


def outcome_bits(outcome: EvaluationOutcome) -> tuple[object, ...]:
    """Everything an evaluation reports but its timings, the floats by their exact bits (NaN equal to NaN)."""
    def exact(value: object) -> object:
        return value.hex() if isinstance(value, float) else value

    laps = tuple((s.index, exact(s.lap_time), exact(s.J), s.failed, s.reason,
                  tuple(sorted((k, exact(v)) for k, v in s.terms.items()))) for s in outcome.laps)
    terms = tuple(sorted((k, exact(v)) for k, v in outcome.terms.items()))
    return (exact(outcome.J), outcome.failed, outcome.status, outcome.reason, outcome.failed_lap, terms, laps)
